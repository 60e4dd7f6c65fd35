"""Joints as the browser receives them: a small binary form, not nested JSON.

Little-endian, one clip per response:

    offset  type        field
    0       4 bytes     b"PGMJ"
    4       uint16      version (1)
    6       uint16      joints per frame (17)
    8       uint32      frames sent
    12      uint32      first_frame: the source frame the first one sent is (takes send windows)
    16      uint32      step: source frames per frame sent
    20      float32     fps of the frames sent (the source's divided by step)
    24      float32[3]  origin: the smallest x, y and z of the clip
    36      float32[3]  scale: metres (or the file's unit) per quantum, per axis
    48      uint16[frames][joints][3]  (position - origin) / scale, rounded

Frames are thinned to at most `MAX_FPS` a second: a screen draws no more, and a 4 s clip of 120 fps
mocap is 24 KB instead of 98 KB of float32. A quantum of a 2 m extent is 0.03 mm.
"""

import struct

import numpy as np

MAGIC = b"PGMJ"
VERSION = 1
HEADER = struct.Struct("<4sHHIIIf3f3f")
# What a browser's animation loop draws at most; also what most mocap players show.
MAX_FPS = 60.0
QUANTA = 65535


def encode(joints, fps, first_frame=0):
    """`joints` (frames, 17, 3) float32 as the binary form above."""
    joints = np.asarray(joints, np.float32)
    if joints.ndim == 2:
        joints = joints.reshape(joints.shape[0], -1, 3)
    step = max(1, int(np.ceil(fps / MAX_FPS - 1e-6)))
    sent = joints[::step]
    if sent.size == 0:
        origin = np.zeros(3, np.float32)
        scale = np.ones(3, np.float32)
    else:
        origin = sent.min(axis=(0, 1))
        extent = sent.max(axis=(0, 1)) - origin
        scale = np.where(extent > 0, extent / QUANTA, 1.0).astype(np.float32)
    q = np.rint((sent - origin) / scale).clip(0, QUANTA).astype("<u2")
    header = HEADER.pack(MAGIC, VERSION, joints.shape[1], sent.shape[0], first_frame, step,
                         fps / step, *origin.tolist(), *scale.tolist())
    return header + q.tobytes()


def decode(data):
    """The inverse of `encode` (for tests and clients): (positions float32 (frames, joints, 3),
    fps of the frames, first_frame, step)."""
    magic, version, joints, frames, first, step, fps, ox, oy, oz, sx, sy, sz = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION:
        raise ValueError("not a pg_motion joints message of version 1")
    q = np.frombuffer(data, "<u2", frames * joints * 3, HEADER.size).reshape(frames, joints, 3)
    return q * np.array([sx, sy, sz], np.float32) + np.array([ox, oy, oz], np.float32), fps, first, step
