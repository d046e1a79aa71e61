//! Stream adapters: zlib blocks inflated one at a time, base64 decoded on the fly.

use super::*;

/// The blocks of a zlib-compressed array, inflated one at a time, each to exactly its declared
/// size.
pub(super) struct Blocks<R> {
    pub(super) source: R,
    /// Compressed size of each block.
    pub(super) sizes: Vec<u64>,
    pub(super) block_size: u64,
    /// Uncompressed size of the last block.
    pub(super) last: u64,
    pub(super) next: usize,
    pub(super) compressed: Vec<u8>,
    pub(super) block: Vec<u8>,
    pub(super) pos: usize,
}

impl<R: Read> Blocks<R> {
    pub(super) fn load(&mut self) -> std::io::Result<()> {
        let i = self.next;
        let count = self.sizes.len();
        let size = self.sizes[i];
        let want = if i + 1 == count {
            self.last
        } else {
            self.block_size
        };
        let invalid = |why: String| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("block {} of {count} {why}", i + 1),
            )
        };
        self.compressed.clear();
        (&mut self.source)
            .take(size)
            .read_to_end(&mut self.compressed)?;
        if (self.compressed.len() as u64) < size {
            return Err(invalid(format!(
                "holds {} of its {size} compressed bytes (truncated)",
                self.compressed.len()
            )));
        }
        self.block.clear();
        ZlibDecoder::new(&self.compressed[..])
            .take(want + 1)
            .read_to_end(&mut self.block)?;
        let got = self.block.len() as u64;
        if got > want {
            return Err(invalid(format!(
                "inflates to more than the {want} bytes its header declares"
            )));
        }
        if got < want {
            return Err(invalid(format!(
                "inflates to {got} bytes, not the {want} its header declares"
            )));
        }
        self.next += 1;
        self.pos = 0;
        Ok(())
    }
}

impl<R: Read> Read for Blocks<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.pos == self.block.len() {
            if self.next == self.sizes.len() {
                return Ok(0);
            }
            self.load()?;
        }
        let k = buf.len().min(self.block.len() - self.pos);
        buf[..k].copy_from_slice(&self.block[self.pos..self.pos + k]);
        self.pos += k;
        Ok(k)
    }
}

/// Base64 text decoded as a stream, whitespace skipped. A group with padding ends a stream, and
/// another may follow: VTK encodes a compressed array's header and its blocks separately, one
/// after the other.
pub(super) struct Base64<'a> {
    pub(super) text: &'a [u8],
    pub(super) at: usize,
    pub(super) out: [u8; 3],
    pub(super) out_len: usize,
    pub(super) out_pos: usize,
}

impl<'a> Base64<'a> {
    pub(super) fn new(text: &'a [u8]) -> Base64<'a> {
        Base64 {
            text,
            at: 0,
            out: [0; 3],
            out_len: 0,
            out_pos: 0,
        }
    }

    /// The most bytes the text can decode to.
    pub(super) fn max_len(&self) -> u64 {
        let chars = self
            .text
            .iter()
            .filter(|b| !b.is_ascii_whitespace())
            .count() as u64;
        chars / 4 * 3
    }

    /// Decodes the next group of four characters into `out`; false at the end of the text.
    pub(super) fn group(&mut self) -> std::io::Result<bool> {
        let invalid = |why: String| std::io::Error::new(std::io::ErrorKind::InvalidData, why);
        let start = self.at;
        let mut chars = [0u8; 4];
        let mut k = 0;
        while k < 4 {
            let Some(&c) = self.text.get(self.at) else {
                break;
            };
            self.at += 1;
            if !c.is_ascii_whitespace() {
                chars[k] = c;
                k += 1;
            }
        }
        if k == 0 {
            return Ok(false);
        }
        if k < 4 {
            self.at = start;
            return Err(std::io::Error::new(
                std::io::ErrorKind::UnexpectedEof,
                "its base64 text ends inside a group of 4 characters (truncated)",
            ));
        }
        let pad = match chars {
            [_, _, b'=', b'='] => 2,
            [_, _, _, b'='] => 1,
            _ => 0,
        };
        let mut bits = 0u32;
        for &c in &chars[..4 - pad] {
            let v = match c {
                b'A'..=b'Z' => c - b'A',
                b'a'..=b'z' => c - b'a' + 26,
                b'0'..=b'9' => c - b'0' + 52,
                b'+' => 62,
                b'/' => 63,
                _ => {
                    self.at = start;
                    let at = start + self.text[start..].iter().position(|&b| b == c).unwrap_or(0);
                    let before = self.text[..at]
                        .iter()
                        .filter(|b| !b.is_ascii_whitespace())
                        .count();
                    return Err(invalid(format!(
                        "base64 character {before} (counting from 0, whitespace skipped) is `{}`, \
                         not a base64 character",
                        char::from(c).escape_default()
                    )));
                }
            };
            bits = (bits << 6) | u32::from(v);
        }
        bits <<= 6 * pad as u32;
        self.out = [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8];
        self.out_len = 3 - pad;
        self.out_pos = 0;
        Ok(true)
    }
}

impl Read for Base64<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let mut written = 0;
        while written < buf.len() {
            if self.out_pos == self.out_len {
                match self.group() {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(e) if written == 0 => return Err(e),
                    // The bytes decoded so far first: the group is read again, and fails again,
                    // on the next call.
                    Err(_) => break,
                }
            }
            let k = (self.out_len - self.out_pos).min(buf.len() - written);
            buf[written..written + k].copy_from_slice(&self.out[self.out_pos..self.out_pos + k]);
            self.out_pos += k;
            written += k;
        }
        Ok(written)
    }
}
