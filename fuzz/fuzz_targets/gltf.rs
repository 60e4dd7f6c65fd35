//! The glTF importer: any bytes are an error or a clip of whole frames of finite values, at the
//! keyframes' rate or at a given one.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::import::gltf;

fuzz_target!(|data: &[u8]| {
    let _ = gltf::takes(data);
    for fps in [None, Some(240.0)] {
        if let Ok(clip) = gltf::import(data, None, None, fps) {
            assert!(clip.frames() >= 1);
            assert_eq!(clip.positions.len(), clip.frames() * 51);
            assert!(clip.positions.iter().all(|v| v.is_finite()));
        }
    }
});
