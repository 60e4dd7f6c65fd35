"""`MotionFeatures`: a motion_features value on the client, read from the binary form the server
sends (`motion_features_send`, the stored bytes) or from its JSON text form.

The binary layout is the extension's stored format (src/method/format.rs, format version 2):
a 44-byte little-endian header (its last field the part of the body a query compares), 16 speeds and 16 noise shares (f32), 16 x 16 code samples (u8),
16 x 51 trajectory bytes (i8), then each coded joint's codes as runs. A value of another format
version is refused, as the server refuses it.
"""

import json
import struct
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

FORMAT_VERSION = 2
CODED_JOINTS = 16
CODE_SAMPLES = 16
TRAJECTORY_SAMPLES = 16
SAMPLE_WIDTH = 51
HEADER = struct.Struct("<HHIfffffIHHfI")
SPEED_AT = HEADER.size
NOISE_AT = SPEED_AT + 4 * CODED_JOINTS
CODE_SAMPLES_AT = NOISE_AT + 4 * CODED_JOINTS
TRAJECTORY_AT = CODE_SAMPLES_AT + CODED_JOINTS * CODE_SAMPLES
RUNS_AT = TRAJECTORY_AT + TRAJECTORY_SAMPLES * SAMPLE_WIDTH


@dataclass(frozen=True, eq=False)
class MotionFeatures:
    """One clip's features. `joints` are the 16 coded joints (motion_joint_names() but the root);
    `codes[joint]` holds the joint's space code (0..31) in every frame, `speed` and `noise` its
    transformation speed (transitions per second) and noise share; `trajectory` is the compact
    body-normalised trajectory, samples x 17 rows (the 16 joints, then the root) x (left, up,
    front), in steps of `quantum` body scales. `code_samples` (16 per joint) comes with the
    binary form only. `part` is None for the whole body, and for a query of a part of the body
    (`motion_part`) its joints in motion_joint_names() order; `tracked` is True for a query of
    three tracked points (the head and wrists alone, their trajectory in a frame of their own)."""

    frames: int
    fps: float
    body_scale: float
    lambda_scale: float
    speed_threshold_scale: float
    noise_epsilon: float
    noise_min_frames: int
    quantum: float
    joints: Tuple[str, ...]
    speed: Dict[str, float]
    noise: Dict[str, float]
    codes: Dict[str, np.ndarray]
    trajectory: np.ndarray
    code_samples: Optional[Dict[str, np.ndarray]] = None
    part: Optional[Tuple[str, ...]] = None
    tracked: bool = False

    def runs(self, joint: str) -> List[Tuple[int, int]]:
        """The joint's codes as runs: (space, frames) in order."""
        codes = self.codes[joint]
        if len(codes) == 0:
            return []
        starts = np.flatnonzero(np.diff(codes.astype(np.int16))) + 1
        bounds = np.concatenate(([0], starts, [len(codes)]))
        return [(int(codes[a]), int(b - a)) for a, b in zip(bounds[:-1], bounds[1:])]

    @classmethod
    def from_binary(cls, data: bytes, joints: Tuple[str, ...]) -> "MotionFeatures":
        data = bytes(data)
        if len(data) < RUNS_AT:
            raise ValueError(f"a motion_features value holds at least {RUNS_AT} bytes, not {len(data)}")
        (version, coded, frames, fps, body_scale, lambda_scale, speed_scale, noise_epsilon,
         noise_min_frames, code_samples, trajectory_samples, quantum, part_bits) = HEADER.unpack_from(data)
        if version != FORMAT_VERSION:
            raise ValueError(f"motion_features format version {version}; this client reads {FORMAT_VERSION}")
        if (coded, code_samples, trajectory_samples) != (CODED_JOINTS, CODE_SAMPLES, TRAJECTORY_SAMPLES):
            raise ValueError("a motion_features value of another layout")
        if len(joints) != CODED_JOINTS:
            raise ValueError(f"{len(joints)} joint names for {CODED_JOINTS} coded joints")
        # The part: a bit per joint of motion_joint_names(), the root first (0: the whole body);
        # the top bit marks a query of three tracked points.
        every = ("root",) + tuple(joints)
        tracked = bool(part_bits >> 31)
        part_bits &= ~(1 << 31)
        if part_bits >> len(every):
            raise ValueError(f"a part of joints beyond the skeleton's ({part_bits:#x})")
        part = tuple(j for i, j in enumerate(every) if part_bits >> i & 1) or None
        speed = np.frombuffer(data, "<f4", CODED_JOINTS, SPEED_AT)
        noise = np.frombuffer(data, "<f4", CODED_JOINTS, NOISE_AT)
        samples = np.frombuffer(data, np.uint8, CODED_JOINTS * CODE_SAMPLES, CODE_SAMPLES_AT)
        trajectory = np.frombuffer(data, np.int8, TRAJECTORY_SAMPLES * SAMPLE_WIDTH, TRAJECTORY_AT)
        codes, at = {}, RUNS_AT
        for joint in joints:
            codes[joint], at = _decode_runs(data, at, frames)
        if at != len(data):
            raise ValueError("bytes left over after the runs")
        return cls(frames, float(fps), float(body_scale), float(lambda_scale), float(speed_scale),
                   float(noise_epsilon), noise_min_frames, float(quantum), tuple(joints),
                   {j: float(v) for j, v in zip(joints, speed)}, {j: float(v) for j, v in zip(joints, noise)},
                   codes, trajectory.reshape(TRAJECTORY_SAMPLES, SAMPLE_WIDTH // 3, 3).copy(),
                   {j: samples[i * CODE_SAMPLES:(i + 1) * CODE_SAMPLES].copy() for i, j in enumerate(joints)},
                   part, tracked)

    @classmethod
    def from_text(cls, text: str, joints: Tuple[str, ...]) -> "MotionFeatures":
        v = json.loads(text)
        if v.get("format") != FORMAT_VERSION:
            raise ValueError(f"motion_features format {v.get('format')}; this client reads {FORMAT_VERSION}")
        codes = {}
        for joint in joints:
            runs = [r.split("x") for r in v["joints"][joint]["runs"].split()]
            codes[joint] = np.repeat(np.array([int(s) for s, _ in runs], np.uint8),
                                     [int(n) for _, n in runs]) if runs else np.zeros(0, np.uint8)
        t = v["trajectory"]
        trajectory = np.frombuffer(bytes.fromhex(t["hex"]), np.int8)
        return cls(v["frames"], float(v["fps"]), float(v["body_scale"]), float(v["lambda_scale"]),
                   float(v["speed_threshold_scale"]), float(v["noise_epsilon"]), v["noise_min_frames"],
                   float(t["quantum"]), tuple(joints),
                   {j: float(v["joints"][j]["speed"]) for j in joints},
                   {j: float(v["joints"][j]["noise"]) for j in joints},
                   codes, trajectory.reshape(t["samples"], SAMPLE_WIDTH // 3, 3).copy(),
                   part=tuple(v["part"]) if "part" in v else None, tracked=bool(v.get("tracked", False)))


def _decode_runs(data: bytes, at: int, frames: int):
    """One joint's runs from `data[at:]` until they cover `frames` frames: a byte
    `space | (length - 1) << 5`, length bits 7 meaning `8 +` base-128 digits that follow."""
    spaces, lengths, covered = [], [], 0
    while covered < frames:
        if at >= len(data):
            raise ValueError("the value ends inside the runs")
        head = data[at]
        at += 1
        length = (head >> 5) + 1
        if length == 8:
            rest, shift = 0, 0
            while True:
                if at >= len(data) or shift > 21:
                    raise ValueError("a run length is cut or too long")
                byte = data[at]
                at += 1
                rest |= (byte & 0x7F) << shift
                shift += 7
                if not byte & 0x80:
                    break
            length = 8 + rest
        if covered + length > frames:
            raise ValueError(f"runs cover more than {frames} frames")
        spaces.append(head & 0x1F)
        lengths.append(length)
        covered += length
    return np.repeat(np.array(spaces, np.uint8), lengths), at
