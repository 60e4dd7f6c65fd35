//! The ASF/AMC importer: input split at the first NUL byte into a skeleton and a motion (or a
//! motion for the fixture skeleton); any pair is an error or a clip of whole frames.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::import::amc;

const TINY_ASF: &str = include_str!("../../tests/fixtures/tiny.asf");

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let (asf, amc) = match text.split_once('\0') {
        Some((asf, amc)) => (asf.to_string(), amc.to_string()),
        None => (TINY_ASF.to_string(), text.into_owned()),
    };
    if let Ok(clip) = amc::import(&asf, &amc, 120.0, None) {
        assert!(clip.frames() >= 1);
        assert_eq!(clip.positions.len(), clip.frames() * 51);
    }
});
