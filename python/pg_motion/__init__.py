"""pg_motion for Python: psycopg adapters and the bulk loader of the pg_motion PostgreSQL extension.

    import numpy as np, psycopg, pg_motion
    conn = psycopg.connect()
    pg_motion.register(conn)                    # numpy joint arrays in, motion_features out
    clip = np.zeros((60, 17, 3), np.float32)    # frames x the 17 joints of motion_joint_names()
    f = conn.execute("SELECT motion_features(%s, %s)", (clip, 30)).fetchone()[0]
    f.frames, f.fps, f.codes["lwrist"], f.runs("lwrist")

`register` makes numpy arrays go to the server as real[] in binary, and motion_features values
come back as `MotionFeatures` objects (decoded from the binary form the server sends, or from its
text form); `register(conn, arrays=True)` brings real[] back as numpy arrays too. `load_motions`
loads folders of BVH, ASF/AMC, FBX and glTF files into a table; `from_smpl` turns SMPL, SMPL-H
and SMPL-X joint positions (AMASS, HumanML3D) into the canonical joints; `join_clips` joins one performer's clips into a long take;
`animate` and `animate_answers` draw clips, or a query beside its answers, as matplotlib animations
(`pip install 'pg_motion[animate]'`). The browser viewer is `pg-motion-view` (pg_motion.viewer).
"""

from .adapters import JointsLoader, register
from .animation import Skeleton, animate, animate_answers, skeleton
from .features import MotionFeatures
from .loader import load as load_motions
from .smpl import SMPL_JOINT_MAP, from_smpl
from .takes import join_clips

__all__ = ["register", "JointsLoader", "MotionFeatures", "load_motions", "from_smpl", "SMPL_JOINT_MAP", "join_clips",
           "animate", "animate_answers", "skeleton", "Skeleton"]
__version__ = "0.14.0"
