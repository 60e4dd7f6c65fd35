#!/usr/bin/env python3
"""Procedural mocap for demos and tests: BVH clips of walk, run, jump, kick, punch and wave,
with variation (speed, amplitude, duration, heading, side, body size, noise).

    python3 tools/generate_motions.py OUT_DIR [--per-class 8] [--seed 1]

Writes OUT_DIR/<class>_<nnn>.bvh and OUT_DIR/labels.tsv (file, class, variant). The rig uses the
Bandai Namco joint names, so motion_joints_from_bvh maps it without a joint map. Joints carry
rotations only (ZXY, as the Bandai files), the hips carry the translation, Y is up, centimetres.
"""

import argparse
import math
import pathlib
import random

# (joint, parent, rest offset in cm at body scale 1). Arms hang down, legs point down.
RIG = [
    ("Hips", None, (0, 0, 0)),
    ("UpperLeg_L", "Hips", (10, -5, 0)),
    ("LowerLeg_L", "UpperLeg_L", (0, -42, 0)),
    ("Foot_L", "LowerLeg_L", (0, -40, 0)),
    ("Toes_L", "Foot_L", (0, -6, 12)),
    ("UpperLeg_R", "Hips", (-10, -5, 0)),
    ("LowerLeg_R", "UpperLeg_R", (0, -42, 0)),
    ("Foot_R", "LowerLeg_R", (0, -40, 0)),
    ("Toes_R", "Foot_R", (0, -6, 12)),
    ("Chest", "Hips", (0, 35, 0)),
    ("Head", "Chest", (0, 30, 2)),
    ("UpperArm_L", "Chest", (18, 10, 0)),
    ("LowerArm_L", "UpperArm_L", (0, -28, 0)),
    ("Hand_L", "LowerArm_L", (0, -26, 0)),
    ("UpperArm_R", "Chest", (-18, 10, 0)),
    ("LowerArm_R", "UpperArm_R", (0, -28, 0)),
    ("Hand_R", "LowerArm_R", (0, -26, 0)),
]
CLASSES = ["walk", "run", "jump", "kick", "punch", "wave"]
LEG_LENGTH = 87.0  # hip to knee to ankle at scale 1, cm: the pelvis sits this high above the ankle


def hierarchy(scale):
    children = {}
    for name, parent, _ in RIG:
        children.setdefault(parent, []).append(name)
    offsets = {name: off for name, _, off in RIG}
    lines = ["HIERARCHY"]

    def emit(name, depth):
        pad = "  " * depth
        kind = "ROOT" if depth == 0 else "JOINT"
        lines.append(f"{pad}{kind} {name}")
        lines.append(f"{pad}{{")
        ox, oy, oz = (v * scale for v in offsets[name])
        lines.append(f"{pad}  OFFSET {ox:.4f} {oy:.4f} {oz:.4f}")
        if depth == 0:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation")
        kids = children.get(name, [])
        for kid in kids:
            emit(kid, depth + 1)
        if not kids:
            lines.append(f"{pad}  End Site")
            lines.append(f"{pad}  {{")
            lines.append(f"{pad}    OFFSET 0 {-5 * scale:.4f} 0")
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    emit("Hips", 0)
    return lines


def pose(kind, t, p):
    """Joint angles (degrees, as (z, x, y)) and the root (position, yaw) at time t for a class.
    Flexion of a hip or shoulder forward is a negative X rotation; raising an arm sideways is
    +Z for the left arm and -Z for the right."""
    a = {name: [0.0, 0.0, 0.0] for name, _, _ in RIG}
    w = 2 * math.pi * p["hz"] * t
    forward = 0.0
    lift = 0.0
    amp = p["amp"]
    s = p["side"]  # the acting side for kick, punch, wave: "L" or "R"
    o = "R" if s == "L" else "L"
    if kind in ("walk", "run"):
        hip = (28 if kind == "walk" else 45) * amp
        knee = (35 if kind == "walk" else 80) * amp
        arm = (20 if kind == "walk" else 40) * amp
        for side, ph in (("L", 0.0), ("R", math.pi)):
            a[f"UpperLeg_{side}"][1] = -hip * math.sin(w + ph)
            a[f"LowerLeg_{side}"][1] = knee * max(0.0, math.sin(w + ph + 1.2))
            a[f"UpperArm_{side}"][1] = arm * math.sin(w + ph)
            a[f"LowerArm_{side}"][1] = -(15 if kind == "walk" else 70) * amp
        forward = p["speed"] * t
        lift = (1.5 if kind == "walk" else 6.0) * abs(math.sin(w))
        a["Chest"][1] = -(3 if kind == "walk" else 12)
    elif kind == "jump":
        phase = (t * p["hz"]) % 1.0
        crouch = math.sin(math.pi * min(1.0, phase / 0.35)) if phase < 0.35 else 0.0
        air = math.sin(math.pi * (phase - 0.35) / 0.4) if 0.35 <= phase < 0.75 else 0.0
        for side in ("L", "R"):
            a[f"UpperLeg_{side}"][1] = -50 * amp * crouch
            a[f"LowerLeg_{side}"][1] = 90 * amp * crouch
            a[f"Foot_{side}"][1] = -35 * amp * crouch
            a[f"UpperArm_{side}"][1] = 40 * crouch - 150 * amp * air
        lift = -30 * crouch * amp + 35 * air * amp
        a["Chest"][1] = -25 * crouch
    elif kind == "kick":
        phase = (t * p["hz"]) % 1.0
        k = math.sin(math.pi * phase) ** 2
        a[f"UpperLeg_{s}"][1] = -85 * amp * k
        a[f"LowerLeg_{s}"][1] = 60 * amp * math.sin(math.pi * phase) * (1 - k) + 5
        a[f"UpperLeg_{o}"][1] = 8 * k
        a[f"UpperArm_{s}"][2] = (25 if s == "L" else -25) * k
        a[f"UpperArm_{o}"][2] = (-25 if s == "L" else 25) * k
        a["Chest"][1] = 12 * k
    elif kind == "punch":
        phase = (t * p["hz"]) % 1.0
        k = math.sin(math.pi * phase) ** 4
        a[f"UpperArm_{s}"][1] = -40 - 50 * amp * k
        a[f"LowerArm_{s}"][1] = -110 * (1 - k)
        a[f"UpperArm_{o}"][1] = -40
        a[f"LowerArm_{o}"][1] = -110
        a["Chest"][2] = (10 if s == "L" else -10) * k
    elif kind == "wave":
        up = 1.0 - math.exp(-4 * t)
        a[f"UpperArm_{s}"][2] = (150 if s == "L" else -150) * up * amp
        a[f"LowerArm_{s}"][2] = (30 if s == "L" else -30) * math.sin(w) * up
    root = (math.sin(p["yaw"]) * forward, LEG_LENGTH + 8 + lift, math.cos(p["yaw"]) * forward)
    return a, root


def clip(kind, rng, index):
    scale = rng.uniform(0.85, 1.2)
    p = {
        "hz": {"walk": 0.9, "run": 1.4, "jump": 0.8, "kick": 0.7, "punch": 1.2, "wave": 1.5}[kind] * rng.uniform(0.8, 1.25),
        "amp": rng.uniform(0.8, 1.2),
        "speed": {"walk": 120.0, "run": 300.0}.get(kind, 0.0) * rng.uniform(0.8, 1.2),
        "yaw": rng.uniform(-math.pi, math.pi),
        "side": rng.choice("LR"),
    }
    seconds = rng.uniform(1.6, 3.2)
    fps = 30
    frames = int(seconds * fps)
    text = hierarchy(scale)
    text += ["MOTION", f"Frames: {frames}", f"Frame Time: {1 / fps:.7f}"]
    jitter = rng.uniform(0.3, 1.2)
    for f in range(frames):
        t = f / fps
        angles, root = pose(kind, t, p)
        values = [root[0] * scale, root[1] * scale, root[2] * scale, 0.0, 0.0, math.degrees(p["yaw"])]
        for name, _, _ in RIG[1:]:
            z, x, y = (v + rng.gauss(0, jitter) for v in angles[name])
            values += [z, x, y]
        text.append(" ".join(f"{v:.4f}" for v in values))
    return "\n".join(text) + "\n", f"scale={scale:.2f} side={p['side']} hz={p['hz']:.2f}"


def generate(out, per_class, seed):
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    rows = ["file\tclass\tvariant"]
    for kind in CLASSES:
        for i in range(per_class):
            text, variant = clip(kind, rng, i)
            name = f"{kind}_{i + 1:03d}.bvh"
            (out / name).write_text(text)
            rows.append(f"{name}\t{kind}\t{variant}")
    (out / "labels.tsv").write_text("\n".join(rows) + "\n")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--per-class", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    out = generate(args.out, args.per_class, args.seed)
    print(f"wrote {args.per_class * len(CLASSES)} clips to {out}")


if __name__ == "__main__":
    main()
