"""glTF files written from known poses, for the tests: a 17-joint rig named as Unreal's mannequin
(or with other names), walking along x."""

import base64
import json
import struct

import numpy as np

# Unreal mannequin names of the 17 canonical joints (motion_joint_names() order), each joint's
# parent among them and its offset from it in metres.
RIG = [
    ("pelvis", None, (0, 1.0, 0)), ("thigh_l", 0, (0.1, -0.05, 0)), ("thigh_r", 0, (-0.1, -0.05, 0)),
    ("calf_l", 1, (0, -0.42, 0)), ("calf_r", 2, (0, -0.42, 0)), ("foot_l", 3, (0, -0.42, 0)),
    ("foot_r", 4, (0, -0.42, 0)), ("ball_l", 5, (0, -0.05, 0.12)), ("ball_r", 6, (0, -0.05, 0.12)),
    ("spine_03", 0, (0, 0.4, 0)), ("head", 9, (0, 0.25, 0)), ("upperarm_l", 9, (0.18, 0.1, 0)),
    ("upperarm_r", 9, (-0.18, 0.1, 0)), ("lowerarm_l", 11, (0.27, 0, 0)), ("lowerarm_r", 12, (-0.27, 0, 0)),
    ("hand_l", 13, (0.27, 0, 0)), ("hand_r", 14, (-0.27, 0, 0)),
]


def world_rest():
    """Each joint's rest position: the offsets summed down the chain."""
    out = []
    for name, parent, offset in RIG:
        base = out[parent] if parent is not None else (0, 0, 0)
        out.append(tuple(b + o for b, o in zip(base, offset)))
    return np.array(out)


def synthetic_gltf(names=None, keys=31, rate=30.0, binary=False):
    """The rig walking along x at 1 m/s (animation `walk`) and running at 2 m/s (`run`), its keys
    at `rate`: a .gltf with a data URI buffer, or a .glb with a binary chunk."""
    names = names or [n for n, _, _ in RIG]
    times = [k / rate for k in range(keys)]
    blob = struct.pack(f"<{keys}f", *times)
    for speed in (1.0, 2.0):
        blob += b"".join(struct.pack("<3f", speed * t, 1.0, 0.0) for t in times)
    nodes = [{"name": names[j], "translation": list(RIG[j][2]),
              "children": [c for c, (_, p, _) in enumerate(RIG) if p == j]} for j in range(len(RIG))]
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": nodes,
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 4 * keys},
                        {"buffer": 0, "byteOffset": 4 * keys, "byteLength": 12 * keys},
                        {"buffer": 0, "byteOffset": 16 * keys, "byteLength": 12 * keys}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": keys, "type": "SCALAR",
                       "min": [times[0]], "max": [times[-1]]},
                      {"bufferView": 1, "componentType": 5126, "count": keys, "type": "VEC3"},
                      {"bufferView": 2, "componentType": 5126, "count": keys, "type": "VEC3"}],
        "animations": [{"name": name, "samplers": [{"input": 0, "output": output}],
                        "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]}
                       for name, output in (("walk", 1), ("run", 2))],
    }
    if not binary:
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
        return json.dumps(doc).encode()
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = struct.pack("<I", len(text)) + b"JSON" + text + struct.pack("<I", len(blob)) + b"BIN\0" + blob
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body
