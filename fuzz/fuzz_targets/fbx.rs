//! The FBX importer (ufbx underneath): any bytes are an error or a clip of whole frames of finite
//! values, and listing the takes never fails otherwise.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::import::fbx;

fuzz_target!(|data: &[u8]| {
    let _ = fbx::takes(data);
    if let Ok(clip) = fbx::import(data, None, None) {
        assert!(clip.frames() >= 1);
        assert_eq!(clip.positions.len(), clip.frames() * 51);
        assert!(clip.positions.iter().all(|v| v.is_finite()));
    }
});
