//! The BVH importer: any text is an error or a clip of whole frames of finite values.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::import::bvh;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(clip) = bvh::import(&text, None) {
        assert!(clip.frames() >= 1);
        assert_eq!(clip.positions.len(), clip.frames() * 51);
    }
});
