//! The text form of motion_features: any string either fails to parse or gives a value that
//! writes back to the same text and encodes to bytes binary receive accepts unchanged.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::error::ErrorKind;
use pg_motion::method::value::features::MotionFeatures;
use pg_motion::method::value::text::{from_text, to_text};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(value) = from_text(text) {
        let bytes = value.encode();
        let back = MotionFeatures::decode_checked(&bytes, ErrorKind::InvalidBinary)
            .expect("what text input accepts, binary input accepts");
        assert_eq!(back.encode(), bytes);
        assert_eq!(from_text(&to_text(&value)).unwrap().encode(), bytes);
    }
});
