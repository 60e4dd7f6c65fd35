"""SMPL-family joint positions as pg_motion's 17 canonical joints.

    joints = np.load("amass_clip.npz")["joints"]          # (frames, 22 or more, 3), metres
    clip = pg_motion.from_smpl(joints, up="z")             # AMASS: Z up
    clip = pg_motion.from_smpl(humanml3d_joints)           # HumanML3D new_joints: Y up
    conn.execute("INSERT INTO motions (name, fps, joints) VALUES (%s, %s, %s)", ("walk", 30, clip))

SMPL, SMPL-H and SMPL-X share their first 22 joints (the body; the hands, fingers, jaw and eyes
come after and are not used), in this order: pelvis, left hip, right hip, spine 1, left knee,
right knee, spine 2, left ankle, right ankle, spine 3, left foot, right foot, neck, left collar,
right collar, head, left shoulder, right shoulder, left elbow, right elbow, left wrist, right
wrist. The AMASS and HumanML3D joint files use that order. `SMPL_JOINT_MAP` says which stands for
each canonical joint (SMPL's "foot" joint is at the ball of the foot, the canonical toe).
"""

import numpy as np

# The first 22 joints of the SMPL family, by index.
SMPL_BODY_JOINTS = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)

# Canonical joint (motion_joint_names(), in its order) -> SMPL body joint.
SMPL_JOINT_MAP = {
    "root": "pelvis", "lhip": "left_hip", "rhip": "right_hip", "lknee": "left_knee",
    "rknee": "right_knee", "lankle": "left_ankle", "rankle": "right_ankle", "ltoe": "left_foot",
    "rtoe": "right_foot", "chest": "spine3", "head": "head", "lshoulder": "left_shoulder",
    "rshoulder": "right_shoulder", "lelbow": "left_elbow", "relbow": "right_elbow",
    "lwrist": "left_wrist", "rwrist": "right_wrist",
}

_INDEX = [SMPL_BODY_JOINTS.index(SMPL_JOINT_MAP[c]) for c in SMPL_JOINT_MAP]


def from_smpl(joints, up="y", scale=1.0):
    """The 17 canonical joints, float32 (frames, 17, 3), Y up, from SMPL-family joint positions
    (frames, J, 3) with J >= 22 (SMPL 24, SMPL-H 52, SMPL-X 55, or the 22 body joints alone).
    `up` is the axis pointing up in the input: "y" (SMPL's own frame, HumanML3D) or "z" (AMASS),
    turned to Y up keeping the frame right-handed; `scale` turns its units to metres."""
    a = np.asarray(joints, dtype=np.float64)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[1] < len(SMPL_BODY_JOINTS):
        raise ValueError(f"SMPL joints are (frames, 22 or more, 3); these are {a.shape}")
    if not np.isfinite(a[:, _INDEX]).all():
        raise ValueError("SMPL joints must be finite")
    out = a[:, _INDEX] * scale
    if up == "z":
        # (x, y, z) Z up -> (x, z, -y) Y up: a quarter turn about x.
        out = np.stack([out[..., 0], out[..., 2], -out[..., 1]], axis=-1)
    elif up != "y":
        raise ValueError(f'up is "y" or "z", not {up!r}')
    return np.ascontiguousarray(out, dtype=np.float32)
