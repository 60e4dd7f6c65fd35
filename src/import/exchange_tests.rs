//! The FBX and glTF importers: a glTF written here from known poses, and broken files. Files
//! made by Blender's exporters from real clips are checked against the clips' BVH import by the
//! Python tests (tests/test_import_formats.py), which make them.

use super::{fbx, gltf, Clip};
use crate::error::ErrorKind;
use crate::method::coding::skeleton::*;

/// Unreal mannequin names for the 17 canonical joints, and each one's parent among them.
const UNREAL: [(&str, Option<usize>); JOINT_COUNT] = [
    ("pelvis", None),
    ("thigh_l", Some(ROOT)),
    ("thigh_r", Some(ROOT)),
    ("calf_l", Some(LHIP)),
    ("calf_r", Some(RHIP)),
    ("foot_l", Some(LKNEE)),
    ("foot_r", Some(RKNEE)),
    ("ball_l", Some(LANKLE)),
    ("ball_r", Some(RANKLE)),
    ("spine_03", Some(ROOT)),
    ("head", Some(CHEST)),
    ("upperarm_l", Some(CHEST)),
    ("upperarm_r", Some(CHEST)),
    ("lowerarm_l", Some(LSHOULDER)),
    ("lowerarm_r", Some(RSHOULDER)),
    ("hand_l", Some(LELBOW)),
    ("hand_r", Some(RELBOW)),
];

/// A joint's offset from its parent in the synthetic rig, in metres.
fn offset(joint: usize) -> [f32; 3] {
    let side = if joint % 2 == 1 { 1.0 } else { -1.0 };
    match joint {
        ROOT => [0.0, 1.0, 0.0],
        LHIP | RHIP => [0.1 * side, -0.05, 0.0],
        LKNEE | RKNEE | LANKLE | RANKLE => [0.0, -0.42, 0.0],
        LTOE | RTOE => [0.0, -0.05, 0.12],
        CHEST => [0.0, 0.4, 0.0],
        HEAD => [0.0, 0.25, 0.0],
        LSHOULDER | RSHOULDER => [0.18 * side, 0.1, 0.0],
        _ => [0.27 * side, 0.0, 0.0],
    }
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in bytes.chunks(3) {
        let v = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                out.push(A[(v >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A `.gltf` with its buffer embedded: the synthetic rig, its pelvis moving along x at 1 m/s and
/// its left elbow turning a quarter about z over 1 s, keys at 10 fps.
fn synthetic_gltf(interpolation: &str) -> Vec<u8> {
    let keys = 11;
    let mut bin = Vec::new();
    for k in 0..keys {
        bin.extend((k as f32 / 10.0).to_le_bytes());
    }
    for k in 0..keys {
        let x = k as f32 / 10.0;
        for v in [x, 1.0, 0.0] {
            bin.extend(v.to_le_bytes());
        }
    }
    for k in 0..keys {
        let a = std::f32::consts::FRAC_PI_4 * k as f32 / 10.0; // half angle, to a quarter turn
        for v in [0.0, 0.0, a.sin(), a.cos()] {
            bin.extend(v.to_le_bytes());
        }
    }
    let nodes: Vec<String> = (0..JOINT_COUNT)
        .map(|j| {
            let children: Vec<String> = (0..JOINT_COUNT)
                .filter(|&c| UNREAL[c].1 == Some(j))
                .map(|c| c.to_string())
                .collect();
            let o = offset(j);
            format!(
                r#"{{"name":"{}","translation":[{},{},{}],"children":[{}]}}"#,
                UNREAL[j].0,
                o[0],
                o[1],
                o[2],
                children.join(",")
            )
        })
        .collect();
    let n = keys * 4;
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{}],
"buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{}"}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{}}},{{"buffer":0,"byteOffset":{},"byteLength":{}}},{{"buffer":0,"byteOffset":{},"byteLength":{}}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":{keys},"type":"SCALAR","min":[0],"max":[1]}},
{{"bufferView":1,"componentType":5126,"count":{keys},"type":"VEC3"}},{{"bufferView":2,"componentType":5126,"count":{keys},"type":"VEC4"}}],
"animations":[{{"name":"walk","samplers":[{{"input":0,"output":1,"interpolation":"{interpolation}"}},{{"input":0,"output":2,"interpolation":"{interpolation}"}}],
"channels":[{{"sampler":0,"target":{{"node":0,"path":"translation"}}}},{{"sampler":1,"target":{{"node":{},"path":"rotation"}}}}]}}]}}"#,
        nodes.join(","),
        bin.len(),
        base64(&bin),
        n,
        n,
        keys * 12,
        n + keys * 12,
        keys * 16,
        LELBOW,
    )
    .into_bytes()
}

fn at(clip: &Clip, frame: usize, joint: usize) -> [f32; 3] {
    let i = frame * VALUES_PER_FRAME + joint * 3;
    [
        clip.positions[i],
        clip.positions[i + 1],
        clip.positions[i + 2],
    ]
}

fn close(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5)
}

#[test]
fn gltf_poses_the_rig_at_its_keyframe_rate() {
    let clip = gltf::import(&synthetic_gltf("LINEAR"), None, None, None).unwrap();
    assert_eq!(clip.fps, 10.0);
    assert_eq!(clip.frames(), 11);
    for f in 0..11 {
        let x = f as f32 / 10.0;
        assert!(close(at(&clip, f, ROOT), [x, 1.0, 0.0]), "frame {f}");
        // The chain down the left leg, unturned.
        assert!(close(
            at(&clip, f, LANKLE),
            [x + 0.1, 1.0 - 0.05 - 0.84, 0.0]
        ));
    }
    // The elbow turned a quarter about z at the end: the forearm points up from the elbow.
    let elbow = at(&clip, 10, LELBOW);
    let wrist = at(&clip, 10, LWRIST);
    assert!(
        close(
            [wrist[0] - elbow[0], wrist[1] - elbow[1], wrist[2]],
            [0.0, 0.27, 0.0]
        ),
        "{wrist:?}"
    );
    // Halfway, an eighth of a turn (the rotation is spherically interpolated).
    let clip = gltf::import(&synthetic_gltf("LINEAR"), None, Some("walk"), Some(20.0)).unwrap();
    assert_eq!(clip.frames(), 21);
    let (e, w) = (at(&clip, 10, LELBOW), at(&clip, 10, LWRIST));
    let h = 0.27 * std::f32::consts::FRAC_1_SQRT_2;
    assert!(
        close([w[0] - e[0], w[1] - e[1], w[2]], [h, h, 0.0]),
        "{w:?} {e:?}"
    );
    // Step interpolation holds each key.
    let clip = gltf::import(&synthetic_gltf("STEP"), None, None, Some(20.0)).unwrap();
    assert!(close(at(&clip, 1, ROOT), [0.0, 1.0, 0.0]));
}

#[test]
fn gltf_errors_say_what_is_wrong() {
    let file = synthetic_gltf("LINEAR");
    let e = gltf::import(&file, None, Some("run"), None).unwrap_err();
    assert_eq!(e.kind, ErrorKind::UndefinedObject);
    assert!(e.hint.as_deref().unwrap().contains("walk"), "{e:?}");
    let renamed = String::from_utf8(file.clone())
        .unwrap()
        .replace("\"hand_l\"", "\"palm\"");
    let e = gltf::import(renamed.as_bytes(), None, None, None).unwrap_err();
    assert_eq!(e.kind, ErrorKind::InvalidParameter);
    assert!(
        e.message.contains("unreal") && e.message.contains("lwrist"),
        "{e:?}"
    );
    let mapped = serde_json::json!({"lwrist": "palm"});
    gltf::import(renamed.as_bytes(), Some(&mapped), None, None).unwrap();
    let e = gltf::import(b"{\"asset\": 1}", None, None, None).unwrap_err();
    assert_eq!(e.kind, ErrorKind::InvalidText, "{e:?}");
    let external = String::from_utf8(file)
        .unwrap()
        .replace("data:application/octet-stream;base64,", "walk.bin#");
    let e = gltf::import(external.as_bytes(), None, None, None).unwrap_err();
    assert!(e.message.contains("separate file"), "{e:?}");
    for cut in [0, 10, 100, 1000] {
        let file = synthetic_gltf("LINEAR");
        assert!(gltf::import(&file[..cut], None, None, None).is_err());
    }
    let e = gltf::import(&synthetic_gltf("LINEAR"), None, None, Some(0.0)).unwrap_err();
    assert_eq!(e.kind, ErrorKind::InvalidParameter);
    let e = gltf::import(&synthetic_gltf("LINEAR"), None, None, Some(1e9)).unwrap_err();
    assert_eq!(e.kind, ErrorKind::InvalidParameter);
}

#[test]
fn a_files_animations_are_listed_whichever_its_format() {
    let file = synthetic_gltf("LINEAR");
    let listed = super::animations(&file).unwrap();
    assert_eq!(listed.len(), 1);
    assert_eq!(listed[0].0, "walk");
    assert!((listed[0].2 - 1.0).abs() < 1e-6);
    // Whitespace before the JSON still reads as glTF; anything else as FBX.
    let padded = [&b" \n"[..], &file].concat();
    assert_eq!(super::animations(&padded).unwrap(), listed);
    let e = super::animations(b"; FBX 7.4.0 project file\n").unwrap_err();
    assert!(e.message.starts_with("FBX"), "{e:?}");
}

#[test]
fn fbx_refuses_what_is_not_fbx() {
    for bytes in [
        &b""[..],
        b"Kaydara FBX Binary  \0\x1a\0",
        b"; FBX 7.4.0 project file\nFBXHeaderExtension: {",
    ] {
        let e = fbx::import(bytes, None, None).unwrap_err();
        assert_eq!(e.kind, ErrorKind::InvalidText, "{e:?}");
    }
}
