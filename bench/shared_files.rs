//! Reading the shared data's files, for the benchmarks.

use std::io::Read;
use std::path::Path;

/// A gzipped mocap file's text. HDM05's AMC headers carry a Latin-1 path in a comment: decoded
/// leniently, as the loader converts it.
pub fn gunzip(path: &Path) -> String {
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    String::from_utf8_lossy(&bytes).into_owned()
}
