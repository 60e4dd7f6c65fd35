//! The pass that inflates a binary FBX's arrays before ufbx reads it: any bytes are left as they
//! are or rewritten within the allowance into a file the pass reads again with nothing left to
//! inflate (its records' offsets and sizes consistent). Seeds: `fuzz/seeds/fbx` (a Blender
//! export of a generated kick, and the same file with every array zlib-compressed).
#![no_main]

use libfuzzer_sys::fuzz_target;
use pg_motion::import::fbx_arrays::inflated;

/// The allowance the fuzzer runs with: 64 MiB, as the importer's base allowance.
const ALLOWANCE: usize = 64 << 20;

fuzz_target!(|data: &[u8]| {
    if let Some(plain) = inflated(data, ALLOWANCE) {
        assert!(plain.len() <= ALLOWANCE);
        assert_eq!(inflated(&plain, ALLOWANCE), None);
    }
});
