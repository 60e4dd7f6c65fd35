//! A binary FBX with its compressed arrays inflated ahead of ufbx, by libdeflate.
//!
//! A binary FBX keeps each animation curve's key times and key values as zlib streams of their
//! own: Blender's exports of 208 Bandai-2 clips hold 86,112, of 780 bytes on average, each with
//! Huffman codes of its own. ufbx decodes such a short stream on its careful path and builds its
//! tables for each, which was half of the time it took to read the files
//! (`bench/results/fbx_reading.md`). This pass rewrites the file's records with every such array
//! stored plain (encoding 0) and the records' offsets moved to match, inflating each distinct
//! stream once: a take keys all its curves at the same times, so most `KeyTime` arrays of a file
//! are the same stream, copied rather than inflated again.
//!
//! The pass only makes reading faster, never different: anything it does not recognise (an ASCII
//! file, a record out of bounds, an unknown property type, a stream that does not inflate to the
//! length its array declares, an output over the memory allowance) gives the file back as it
//! was, for ufbx to read or reject with its own error.
//!
//! The binary layout (as every reader of it documents): a 27-byte header (the magic, two bytes,
//! the version as u32); then records, each `end offset, property count, property bytes` (u32
//! each, u64 from version 7500), a name (u8 length), its properties, its children, the children
//! closed by a record of zeros; the top level closed the same way, then a footer.

use std::collections::HashMap;

/// The magic a binary FBX starts with.
const MAGIC: &[u8] = b"Kaydara FBX Binary  \0";
/// Bytes before the first node record: the magic, `0x1a 0x00`, the version.
const HEADER: usize = 27;
/// The first version whose record headers are u64.
const WIDE_FROM_VERSION: u32 = 7500;
/// Deeper than any file a tool writes (Blender's and MotionBuilder's nest 6 levels); a guard
/// against recursion driven by the input.
const MAX_DEPTH: usize = 64;

/// The file with its arrays inflated, or `None` where it is kept as it is (see the module).
/// `allowance` bounds the bytes of the rewritten file.
pub fn inflated(data: &[u8], allowance: usize) -> Option<Vec<u8>> {
    if data.len() < HEADER || !data.starts_with(MAGIC) {
        return None;
    }
    let mut pass = Pass::new(data, allowance);
    pass.file()?;
    (pass.compressed > 0).then_some(pass.out)
}

/// One rewriting of a file.
struct Pass<'a> {
    data: &'a [u8],
    /// Record headers of u64 rather than u32.
    wide: bool,
    out: Vec<u8>,
    allowance: usize,
    /// Kept for every array of the file.
    inflater: libdeflater::Decompressor,
    /// Records read, for the interrupt checks.
    records: usize,
    /// Arrays inflated: a file with none is given back as it was.
    compressed: usize,
    /// Streams inflated, by length, inflated length and checksum: where each was in the input
    /// and where its bytes are in the output.
    seen: HashMap<(usize, usize, u32), (usize, usize)>,
    /// The tests' inverse: plain arrays compressed, as the exporters write them.
    #[cfg(test)]
    deflating: bool,
}

impl<'a> Pass<'a> {
    /// A pass over `data`, a file with the binary magic.
    fn new(data: &'a [u8], allowance: usize) -> Self {
        let version = u32::from_le_bytes(data[23..27].try_into().unwrap());
        Pass {
            data,
            wide: version >= WIDE_FROM_VERSION,
            out: Vec::new(),
            allowance,
            inflater: libdeflater::Decompressor::new(),
            records: 0,
            compressed: 0,
            seen: HashMap::new(),
            #[cfg(test)]
            deflating: false,
        }
    }

    /// The header, the top-level records, the footer as it was. `None`: keep the file.
    fn file(&mut self) -> Option<()> {
        // Room for the plain file: an array inflates to a few times its stream.
        self.out
            .reserve(self.data.len().saturating_mul(3).min(self.allowance));
        self.out.extend_from_slice(&self.data[..HEADER]);
        let mut at = HEADER;
        loop {
            let (end, _, _) = self.header(at)?;
            if end == 0 {
                // The top level's closing record and the footer, as they were.
                self.out.extend_from_slice(&self.data[at..]);
                return Some(());
            }
            at = self.record(at, 0)?;
        }
    }

    /// The record header at `at`: end offset, property count, property bytes.
    fn header(&self, at: usize) -> Option<(usize, u64, usize)> {
        let width = if self.wide { 8 } else { 4 };
        let field = |i: usize| -> Option<u64> {
            let start = at.checked_add(i * width)?;
            let bytes = self.data.get(start..start + width)?;
            Some(if self.wide {
                u64::from_le_bytes(bytes.try_into().unwrap())
            } else {
                u32::from_le_bytes(bytes.try_into().unwrap()) as u64
            })
        };
        Some((
            usize::try_from(field(0)?).ok()?,
            field(1)?,
            usize::try_from(field(2)?).ok()?,
        ))
    }

    /// Writes `value` as a header field of this file's width at `at` of the output.
    fn patch(&mut self, at: usize, value: usize) {
        if self.wide {
            self.out[at..at + 8].copy_from_slice(&(value as u64).to_le_bytes());
        } else {
            self.out[at..at + 4].copy_from_slice(&(value as u32).to_le_bytes());
        }
    }

    /// Rewrites the record at `at` (not a closing one) and its children; gives where the next
    /// record starts in the input.
    fn record(&mut self, at: usize, depth: usize) -> Option<usize> {
        self.records += 1;
        crate::interrupt::check_every(self.records);
        let width = if self.wide { 8 } else { 4 };
        let (end, count, prop_bytes) = self.header(at)?;
        let name_at = at + 3 * width;
        let &name_len = self.data.get(name_at)?;
        let props_at = name_at + 1 + name_len as usize;
        let props_end = props_at.checked_add(prop_bytes)?;
        if depth >= MAX_DEPTH || end > self.data.len() || props_end > end || end <= at {
            return None;
        }
        // In the output: a header to patch, the name as it was, the properties rewritten.
        let out_at = self.out.len();
        self.out.extend_from_slice(&self.data[at..props_at]);
        let out_props = self.out.len();
        let mut p = props_at;
        for _ in 0..count {
            p = self.property(p, props_end)?;
        }
        if p != props_end {
            return None;
        }
        let written = self.out.len() - out_props;
        // The children up to the end offset, closing records copied as they are.
        let null = 3 * width + 1;
        let mut c = props_end;
        while c < end {
            let (child_end, _, _) = self.header(c)?;
            if child_end == 0 {
                if c + null > end {
                    return None;
                }
                self.out.extend_from_slice(&self.data[c..c + null]);
                c += null;
                continue;
            }
            c = self.record(c, depth + 1).filter(|&next| next <= end)?;
        }
        if self.out.len() > self.allowance || (!self.wide && self.out.len() > u32::MAX as usize) {
            return None;
        }
        let out_end = self.out.len();
        self.patch(out_at, out_end);
        self.patch(out_at + 2 * width, written);
        Some(end)
    }

    /// Copies the property at `at`, an array inflated; gives where the next one starts.
    fn property(&mut self, at: usize, limit: usize) -> Option<usize> {
        let &kind = self.data.get(at).filter(|_| at < limit)?;
        let u32_at = |i: usize| -> Option<usize> {
            let bytes = self.data.get(i..i.checked_add(4)?)?;
            Some(u32::from_le_bytes(bytes.try_into().unwrap()) as usize)
        };
        let size = match kind {
            b'C' => 1,
            b'Y' => 2,
            b'I' | b'F' => 4,
            b'D' | b'L' => 8,
            b'S' | b'R' => 4 + u32_at(at + 1)?,
            b'b' | b'i' | b'f' | b'd' | b'l' => {
                let element = match kind {
                    b'b' => 1,
                    b'i' | b'f' => 4,
                    _ => 8,
                };
                let (len, encoding, stream) = (u32_at(at + 1)?, u32_at(at + 5)?, u32_at(at + 9)?);
                let body = at + 13;
                if body + stream > limit {
                    return None;
                }
                if encoding == 0 {
                    #[cfg(test)]
                    if self.deflating {
                        return self.deflate(at, stream);
                    }
                    12 + stream
                } else {
                    let plain = len.checked_mul(element).filter(|&n| {
                        n <= u32::MAX as usize && self.out.len() + n + 13 <= self.allowance
                    })?;
                    if encoding != 1 || !self.inflate(kind, len, plain, body, stream) {
                        return None;
                    }
                    return Some(body + stream);
                }
            }
            _ => return None,
        };
        let next = at + 1 + size;
        if next > limit {
            return None;
        }
        self.out.extend_from_slice(&self.data[at..next]);
        Some(next)
    }

    /// Writes an array property of `len` elements stored plain, its `plain` bytes inflated from
    /// the zlib stream of `stream` bytes at `at`; false where the stream does not give exactly
    /// those bytes. A stream the file held before (Blender keys every curve of a take at the same
    /// times, so most `KeyTime` arrays are one stream) is copied from where it was inflated.
    fn inflate(&mut self, kind: u8, len: usize, plain: usize, at: usize, stream: usize) -> bool {
        let data = self.data;
        let bytes = &data[at..at + stream];
        let start = self.out.len();
        self.out.push(kind);
        self.out.extend_from_slice(&(len as u32).to_le_bytes());
        self.out.extend_from_slice(&0u32.to_le_bytes());
        self.out.extend_from_slice(&(plain as u32).to_le_bytes());
        let body = self.out.len();
        // A zlib stream ends with the Adler-32 of what it inflates to: with the lengths, a key
        // that finds an earlier copy, confirmed byte for byte.
        let trailer = bytes.len().checked_sub(4).map(|t| &bytes[t..]);
        let key = trailer.map(|t| (stream, plain, u32::from_be_bytes(t.try_into().unwrap())));
        if let Some(&(earlier, inflated)) = key.as_ref().and_then(|k| self.seen.get(k)) {
            if data[earlier..earlier + stream] == *bytes {
                self.out.extend_from_within(inflated..inflated + plain);
                self.compressed += 1;
                return true;
            }
        }
        self.out.resize(body + plain, 0);
        if self.inflater.zlib_decompress(bytes, &mut self.out[body..]) != Ok(plain) {
            self.out.truncate(start);
            return false;
        }
        if let Some(k) = key {
            self.seen.entry(k).or_insert((at, body));
        }
        self.compressed += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl Pass<'_> {
        /// Writes the plain array property at `at` (of `bytes` bytes) compressed.
        pub(super) fn deflate(&mut self, at: usize, bytes: usize) -> Option<usize> {
            use std::io::Write;
            let body = &self.data[at + 13..at + 13 + bytes];
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            z.write_all(body).unwrap();
            let stream = z.finish().unwrap();
            self.out.extend_from_slice(&self.data[at..at + 5]);
            self.out.extend_from_slice(&1u32.to_le_bytes());
            self.out
                .extend_from_slice(&(stream.len() as u32).to_le_bytes());
            self.out.extend_from_slice(&stream);
            self.compressed += 1;
            Some(at + 13 + bytes)
        }
    }

    /// A kick exported by Blender (the fuzzing seed; its arrays are too short for Blender to
    /// compress them) and the same file with every array compressed.
    fn kick() -> (&'static [u8], Vec<u8>) {
        let plain: &[u8] = include_bytes!("../../fuzz/seeds/fbx/kick.fbx");
        assert_eq!(
            inflated(plain, usize::MAX),
            None,
            "the seed has no compressed array"
        );
        let mut pass = Pass {
            deflating: true,
            ..Pass::new(plain, usize::MAX)
        };
        pass.file().unwrap();
        assert!(pass.compressed > 500);
        (plain, pass.out)
    }

    #[test]
    fn inflating_gives_back_the_file_byte_for_byte() {
        let (plain, compressed) = kick();
        assert_ne!(compressed.len(), plain.len());
        // What the exporters would have written reads in ufbx, and inflates to the plain file
        // exactly: every record's offsets and sizes moved back.
        let scene = ufbx::load_memory(&compressed, Default::default()).unwrap();
        assert!(scene.nodes.len() > 10 && !scene.anim_stacks.is_empty());
        assert_eq!(inflated(&compressed, usize::MAX).as_deref(), Some(plain));
        // So does the fuzzing seed compressed the same way by another zlib (Python's).
        let seed: &[u8] = include_bytes!("../../fuzz/seeds/fbx/kick_compressed.fbx");
        assert_eq!(inflated(seed, usize::MAX).as_deref(), Some(plain));
        // Every curve is keyed at the same four times: one stream inflated, the rest copied.
        let mut pass = Pass::new(&compressed, usize::MAX);
        pass.file().unwrap();
        assert!(
            pass.seen.len() * 4 < pass.compressed,
            "{} streams of {}",
            pass.seen.len(),
            pass.compressed
        );
    }

    #[test]
    fn anything_unexpected_leaves_the_file_to_ufbx() {
        let (plain, compressed) = kick();
        assert_eq!(inflated(b"; FBX 7.4.0 project file\n", usize::MAX), None);
        // Over the allowance.
        assert_eq!(inflated(&compressed, plain.len() / 2), None);
        // Cut anywhere: never a panic, never a file longer than the allowance.
        for cut in (0..compressed.len()).step_by(509) {
            if let Some(out) = inflated(&compressed[..cut], usize::MAX) {
                assert!(out.len() < 4 * cut);
            }
        }
        // A damaged stream or record: the file is kept as it is, or rewritten with nothing lost.
        let mut hits = 0;
        for i in (27..compressed.len()).step_by(331) {
            let mut bad = compressed.clone();
            bad[i] ^= 0x5a;
            match inflated(&bad, usize::MAX) {
                None => hits += 1,
                Some(out) => assert!(out.len() <= plain.len() + 64),
            }
        }
        assert!(hits > 0);
    }
}
