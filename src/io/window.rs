//! Reading a window (a box of voxels) of a file's samples alone: the byte runs of its rows, in
//! file order, read by seeking in a plain file or by reading and dropping what lies between
//! them in a stream (gzip data), which stops after the window's last row.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::{
    check_trailing, format_err, in_file, out_of_memory, sample_len, stream_err, Endian, Sample,
    Trailing, STREAM_CHUNK,
};
use crate::error::{Error, Result};
use crate::scene::orientation::Orientation;
use crate::scene::volume::{ScalarData, ScalarType, Volume, VoxelBox};

/// Refuses a window that is empty or reaches past a volume of `dims` (read from `path`).
pub(crate) fn check_window(path: &Path, dims: [u32; 3], window: VoxelBox) -> Result<()> {
    if window.is_empty() || !VoxelBox::whole(dims).contains_box(&window) {
        let [x, y, z] = dims;
        let why = if window.is_empty() {
            "is empty"
        } else {
            "reaches past the volume"
        };
        return Err(Error::param(
            "window",
            format!(
                "the window {window} {why}: {} has {x}x{y}x{z} voxels",
                path.display()
            ),
        ));
    }
    Ok(())
}

/// `Volume::from_window` (or `Volume::new` for the whole volume), with its complaints naming
/// the file.
pub(crate) fn window_volume(
    path: &Path,
    dims: [u32; 3],
    spacing: [f64; 3],
    window: VoxelBox,
    data: ScalarData,
    orientation: Option<Orientation>,
) -> Result<Volume> {
    let volume = if window.is_whole(dims) {
        Volume::new(dims, spacing, data)
    } else {
        Volume::from_window(dims, spacing, window, data)
    }
    .map_err(|e| in_file(path, e))?;
    Ok(match orientation {
        Some(o) => volume.with_orientation(o),
        None => volume,
    })
}

/// The byte runs `(offset, length)` that hold `window`'s samples of `size` bytes in a volume of
/// `dims` stored x fastest, offsets counted from the first sample, in file order: one per row,
/// one per slice where the window spans x, one in all where it spans x and y (a z-slab).
pub(crate) fn runs(
    dims: [u32; 3],
    window: VoxelBox,
    size: u64,
) -> Box<dyn Iterator<Item = (u64, u64)>> {
    let [nx, ny, _] = dims.map(u64::from);
    let lo = window.lo.map(u64::from);
    let hi = window.hi.map(u64::from);
    let at = move |y: u64, z: u64| ((z * ny + y) * nx + lo[0]) * size;
    let row = (hi[0] - lo[0]) * size;
    if lo[0] == 0 && hi[0] == nx {
        if lo[1] == 0 && hi[1] == ny {
            return Box::new(std::iter::once((at(0, lo[2]), row * ny * (hi[2] - lo[2]))));
        }
        let rows = row * (hi[1] - lo[1]);
        return Box::new((lo[2]..hi[2]).map(move |z| (at(lo[1], z), rows)));
    }
    Box::new((lo[2]..hi[2]).flat_map(move |z| (lo[1]..hi[1]).map(move |y| (at(y, z), row))))
}

/// One past the last byte of `window`'s samples (counted from the first sample).
pub(crate) fn window_end(dims: [u32; 3], window: VoxelBox, size: u64) -> u64 {
    let [nx, ny, _] = dims.map(u64::from);
    let hi = window.hi.map(u64::from);
    ((hi[2] - 1) * ny + hi[1] - 1) * nx * size + hi[0] * size
}

/// Where a window's bytes come from.
pub(crate) trait Source: Read {
    /// Moves from byte `from` of the samples to byte `to` (`to >= from`) and returns the byte
    /// reached: `to`, or less where the data ends first.
    fn advance(&mut self, from: u64, to: u64) -> std::io::Result<u64>;

    /// The bytes the source holds from its start, where that is known before reading (a
    /// plain file's length): a window that needs more is refused before anything is read.
    fn len(&self) -> Option<u64>;
}

/// A seekable file (or any seekable reader) whose samples start at byte `start` of its
/// `len`: the bytes between runs are not read.
pub(crate) struct Seeking<R> {
    inner: R,
    start: u64,
    len: u64,
    placed: bool,
}

impl<R> Seeking<R> {
    /// The samples of `inner` (`len` bytes in all) from byte `start`; `inner` may stand
    /// anywhere, the first run seeks.
    pub(crate) fn new(inner: R, start: u64, len: u64) -> Seeking<R> {
        Seeking {
            inner,
            start,
            len,
            placed: false,
        }
    }
}

impl<R: Read> Read for Seeking<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.inner.read(buf)
    }
}

impl<R: Read + Seek> Source for Seeking<R> {
    fn advance(&mut self, from: u64, to: u64) -> std::io::Result<u64> {
        if !self.placed || to != from {
            let at = self.start.checked_add(to).ok_or_else(|| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    "an offset past the largest a file can have",
                )
            })?;
            self.inner.seek(SeekFrom::Start(at))?;
            self.placed = true;
        }
        Ok(to)
    }

    fn len(&self) -> Option<u64> {
        Some(self.len)
    }
}

/// A stream (gzip data) standing at its first sample: the bytes between runs are read and
/// dropped, and nothing is read past the window's last byte.
pub(crate) struct Streaming<R>(pub(crate) R);

impl<R: Read> Read for Streaming<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.0.read(buf)
    }
}

impl<R: Read> Source for Streaming<R> {
    fn advance(&mut self, from: u64, to: u64) -> std::io::Result<u64> {
        let mut buf = [0u8; 1 << 16];
        let mut at = from;
        while at < to {
            let want = (to - at).min(buf.len() as u64) as usize;
            let got = fill_to_end(&mut self.0, &mut buf[..want])?;
            at += got as u64;
            if got < want {
                break;
            }
        }
        Ok(at)
    }

    fn len(&self) -> Option<u64> {
        None
    }
}

/// Reads into `buf` until it is full or the data ends; the bytes read. A gzip stream cut short
/// ends with `UnexpectedEof` from the decoder: that is the data's end here too, so that the
/// window's message says where the data ends rather than calling it corrupt.
fn fill_to_end(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// A window to read from a file's samples, and what messages call the data.
pub(crate) struct Plan<'a> {
    /// The file, in messages.
    pub(crate) path: &'a Path,
    /// The whole volume's voxels, as stored.
    pub(crate) dims: [u32; 3],
    /// The voxels to read (checked by [`check_window`]).
    pub(crate) window: VoxelBox,
    /// Byte order of the stored samples.
    pub(crate) endian: Endian,
    /// Where the samples start in the file or stream: offsets in messages count from its
    /// first byte.
    pub(crate) base: u64,
    /// What holds the samples, in messages ("file", "gzip data").
    pub(crate) what: &'a str,
    /// What may follow the samples: checked (as the whole-file readers check it) only when the
    /// window ends where the samples end.
    pub(crate) trailing: Trailing,
}

impl Plan<'_> {
    /// The window's samples of `S` from `source`, each converted by `convert` as it arrives
    /// (what [`read_stream_samples`](super::read_stream_samples) does for a whole file): the
    /// window in memory, and a 1 MiB buffer.
    pub(crate) fn read<S: Sample, T>(
        &self,
        mut source: impl Source,
        convert: impl Fn(S) -> T,
    ) -> Result<Vec<T>> {
        let size = std::mem::size_of::<S>() as u64;
        let total = self.dims.iter().map(|&d| u64::from(d)).product::<u64>() * size;
        let end = window_end(self.dims, self.window, size);
        if let Some(len) = source.len() {
            if self.base.saturating_add(end) > len {
                return Err(self.truncated(end, len.saturating_sub(self.base)));
            }
        }
        let n = self.window.voxel_count();
        let len = sample_len(self.path, n, n * size)?;
        let foreign = self.endian != Endian::native();
        let mut chunk = vec![S::zeroed(); (STREAM_CHUNK / size as usize).clamp(1, len)];
        let mut out: Vec<T> = Vec::new();
        let mut pos = 0u64;
        for (offset, run) in runs(self.dims, self.window, size) {
            pos = source
                .advance(pos, offset)
                .map_err(|e| stream_err(self.path, self.what, e))?;
            if pos < offset {
                return Err(self.truncated(end, pos));
            }
            let mut left = run / size;
            while left > 0 {
                let want = left.min(chunk.len() as u64) as usize;
                let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut chunk[..want]);
                let got = fill_to_end(&mut source, bytes)
                    .map_err(|e| stream_err(self.path, self.what, e))?;
                if got < bytes.len() {
                    return Err(self.truncated(end, pos + got as u64));
                }
                pos += got as u64;
                left -= want as u64;
                if out.capacity() - out.len() < want {
                    // Doubling, never past the window: a header that lies about its sizes
                    // cannot make this allocate more than the data delivers.
                    let more = want.max(out.capacity().min(len - out.len()));
                    out.try_reserve_exact(more)
                        .map_err(|_| out_of_memory(self.path, n * size))?;
                }
                out.extend(chunk[..want].iter().map(|&s| {
                    let s = if foreign { s.swap() } else { s };
                    convert(s)
                }));
            }
        }
        if end == total && self.trailing != Trailing::Ignore {
            check_trailing(
                self.path,
                source,
                total,
                self.what,
                self.trailing == Trailing::Drain,
            )?;
        }
        Ok(out)
    }

    /// The error of data that ends at byte `got` of the samples, before the window's `end`.
    fn truncated(&self, end: u64, got: u64) -> Error {
        let (need, ends) = (self.base.saturating_add(end), self.base.saturating_add(got));
        format_err(
            self.path,
            format!(
                "truncated: the window {} needs the {what}'s bytes up to offset {need}, but the \
                 {what} ends at byte {ends}",
                self.window,
                what = self.what
            ),
        )
    }

    /// The window's samples of `ty`, kept as they are stored.
    pub(crate) fn read_scalars(&self, source: impl Source, ty: ScalarType) -> Result<ScalarData> {
        fn same<T>(x: T) -> T {
            x
        }
        Ok(match ty {
            ScalarType::U8 => ScalarData::U8(self.read(source, same::<u8>)?),
            ScalarType::U16 => ScalarData::U16(self.read(source, same::<u16>)?),
            ScalarType::I16 => ScalarData::I16(self.read(source, same::<i16>)?),
            ScalarType::F32 => ScalarData::F32(self.read(source, same::<f32>)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    /// Counts the bytes read through it.
    struct Counting<R> {
        inner: R,
        read: u64,
    }

    impl<R: Read> Read for Counting<R> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = self.inner.read(buf)?;
            self.read += n as u64;
            Ok(n)
        }
    }

    impl<R: Seek> Seek for Counting<R> {
        fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    fn plan(dims: [u32; 3], window: VoxelBox) -> Plan<'static> {
        Plan {
            path: Path::new("test.raw"),
            dims,
            window,
            endian: Endian::Little,
            base: 3,
            what: "file",
            trailing: Trailing::Ignore,
        }
    }

    /// A u16 ramp with 3 bytes of header: every window reads its own samples, and exactly
    /// their bytes.
    #[test]
    fn reads_only_the_window() {
        let dims = [5, 4, 3];
        let n = 60usize;
        let mut file = vec![9u8; 3];
        file.extend((0..n as u16).flat_map(|v| v.to_le_bytes()));
        let windows = [
            VoxelBox::whole(dims),
            VoxelBox {
                lo: [1, 1, 1],
                hi: [4, 3, 2],
            },
            VoxelBox {
                lo: [0, 0, 2],
                hi: [5, 4, 3],
            },
            VoxelBox {
                lo: [0, 1, 0],
                hi: [5, 3, 3],
            },
            VoxelBox {
                lo: [4, 3, 2],
                hi: [5, 4, 3],
            },
        ];
        for w in windows {
            let mut counting = Counting {
                inner: Cursor::new(&file),
                read: 0,
            };
            let got = plan(dims, w)
                .read(
                    Seeking::new(&mut counting, 3, file.len() as u64),
                    |v: u16| v,
                )
                .unwrap();
            let want: Vec<u16> = (w.lo[2]..w.hi[2])
                .flat_map(|z| {
                    (w.lo[1]..w.hi[1]).flat_map(move |y| {
                        (w.lo[0]..w.hi[0]).map(move |x| (x + 5 * (y + 4 * z)) as u16)
                    })
                })
                .collect();
            assert_eq!(got, want, "{w}");
            assert_eq!(counting.read, 2 * w.voxel_count(), "{w}");
            // A stream reads up to the window's end and no further.
            let mut counting = Counting {
                inner: Cursor::new(&file[3..]),
                read: 0,
            };
            let got = plan(dims, w)
                .read(Streaming(&mut counting), |v: u16| v)
                .unwrap();
            assert_eq!(got, want, "{w}");
            assert_eq!(counting.read, window_end(dims, w, 2), "{w}");
        }
    }

    /// Rows, slices and slabs: one run each.
    #[test]
    fn runs_coalesce() {
        let dims = [5, 4, 3];
        let count = |w| runs(dims, w, 1).count();
        assert_eq!(
            count(VoxelBox {
                lo: [1, 1, 0],
                hi: [4, 3, 3]
            }),
            6
        );
        assert_eq!(
            count(VoxelBox {
                lo: [0, 1, 0],
                hi: [5, 3, 3]
            }),
            3
        );
        assert_eq!(
            count(VoxelBox {
                lo: [0, 0, 1],
                hi: [5, 4, 3]
            }),
            1
        );
        assert_eq!(
            runs(
                dims,
                VoxelBox {
                    lo: [0, 0, 1],
                    hi: [5, 4, 3]
                },
                2
            )
            .collect::<Vec<_>>(),
            vec![(40, 80)]
        );
    }

    /// Data cut short before the window's end: an error naming the offset, from a file before
    /// reading and from a stream where it ends.
    #[test]
    fn truncated_names_the_offset() {
        let dims = [5, 4, 3];
        let file = vec![0u8; 3 + 100];
        let w = VoxelBox {
            lo: [0, 0, 2],
            hi: [5, 4, 3],
        };
        let msg = plan(dims, w)
            .read(
                Seeking::new(Cursor::new(&file), 3, file.len() as u64),
                |v: u16| v,
            )
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("up to offset 123") && msg.contains("ends at byte 103"),
            "{msg}"
        );
        let msg = plan(dims, w)
            .read(Streaming(Cursor::new(&file[3..])), |v: u16| v)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("up to offset 123") && msg.contains("ends at byte 103"),
            "{msg}"
        );
        let first = VoxelBox {
            lo: [0, 0, 0],
            hi: [5, 4, 1],
        };
        plan(dims, first)
            .read(Streaming(Cursor::new(&file[3..])), |v: u16| v)
            .unwrap();
    }
}
