"""Long takes made from clips, as a recording session would hold them one after another (for
trying motion_search on a library of clips, and for the project's tests and benchmarks)."""

import numpy as np

# Frames of eased interpolation between two joined clips (1/3 s at 30 fps): no joint jumps.
TRANSITION = 10
# How many times longer one joined clip's legs may be than another's. A take is measured by one
# body scale (its mean leg length), so it must hold one skeleton in one unit of length: one
# performer's clips measure alike and a child's legs are about 0.6 of an adult's, while clips in
# other units (centimetres against metres, inches) differ 25 to 100 times.
MAX_LEG_RATIO = 2.0


def yaw(v):
    return np.arctan2(v[0], v[2])


def turned(joints, angle, pivot):
    """Turns every frame about the vertical through `pivot` by `angle` (radians)."""
    c, s = np.cos(angle), np.sin(angle)
    out = joints - pivot
    x, z = out[..., 0].copy(), out[..., 2].copy()
    out[..., 0] = c * x + s * z
    out[..., 2] = -s * x + c * z
    return out + pivot


def leg_length(clip, names):
    """A clip's mean leg length (hip to knee to ankle, both sides, over its frames), in its units:
    what the extension takes as its body scale (src/method/coding/body_frame.rs)."""
    def leg(hip, knee, ankle):
        h, k, a = (clip[:, names.index(j)] for j in (hip, knee, ankle))
        return np.linalg.norm(h - k, axis=-1) + np.linalg.norm(k - a, axis=-1)
    return float(np.mean(0.5 * (leg("lhip", "lknee", "lankle") + leg("rhip", "rknee", "rankle"))))


def join_clips(clips, names, transition=TRANSITION):
    """One take from clips (numpy arrays, frames x 17 x 3, `names` the joint names of
    motion_joint_names()): each clip turned about the vertical and moved on the floor so that it
    starts where and facing as the previous one ends, with `transition` frames of eased
    interpolation between them (one number for every seam, or a list of one a seam: repetitions
    recorded back to back take a short one). Returns the take's joints (float32) and where each
    clip lies in it, (start, end) frame ranges. Clips whose legs differ more than MAX_LEG_RATIO
    times (other skeletons, or other units of length) are refused: the take's windows would be
    measured by one body scale, and the smaller performer's would hardly move."""
    legs = [leg_length(np.asarray(c, dtype=np.float64), names) for c in clips]
    if legs and min(legs) > 0 and max(legs) > MAX_LEG_RATIO * min(legs):
        short, long = int(np.argmin(legs)), int(np.argmax(legs))
        raise ValueError(f"clip {short}'s legs measure {legs[short]:.3g} and clip {long}'s {legs[long]:.3g}:"
                         " one take holds one performer in one unit of length (join each performer's clips"
                         " apart, or convert them to one unit first)")
    seams = [transition] * max(0, len(clips) - 1) if isinstance(transition, int) else list(transition)
    if len(seams) != max(0, len(clips) - 1):
        raise ValueError(f"{len(clips)} clips have {max(0, len(clips) - 1)} seams, not {len(seams)}")
    root, lhip, rhip = names.index("root"), names.index("lhip"), names.index("rhip")
    parts, spans, at = [], [], 0
    for k, clip in enumerate(clips):
        clip = clip.astype(np.float64)
        if parts:
            last = parts[-1][-1]
            left_prev = last[lhip] - last[rhip]
            left_next = clip[0, lhip] - clip[0, rhip]
            pivot = clip[0, root] * np.array([1, 0, 1])
            clip = turned(clip, yaw(left_next) - yaw(left_prev), pivot)
            clip = clip + (last[root] - clip[0, root]) * np.array([1, 0, 1])
            transition = seams[k - 1]
            ease = (np.arange(1, transition + 1) / (transition + 1))[:, None, None]
            ease = ease * ease * (3 - 2 * ease)
            bridge = (1 - ease) * last[None] + ease * clip[0][None]
            if transition:
                parts.append(bridge)
            at += transition
        parts.append(clip)
        spans.append((at, at + len(clip)))
        at += len(clip)
    return np.concatenate(parts).astype(np.float32), spans
