//! The data: attached or detached files, raw or gzip, whole or a window.

use super::*;

pub(super) fn resolve_data_file(header_path: &Path, name: &str) -> Result<PathBuf> {
    let name = name.trim();
    if name.is_empty() {
        return Err(format_err(header_path, "`data file:` names no file"));
    }
    if name.chars().any(|c| c.is_control() || c == '\u{fffd}') {
        // Such a name cannot be opened as written (NUL), or was not UTF-8 and lost its bytes in
        // decoding, and would put raw control bytes into every message naming the data file.
        return Err(format_err(
            header_path,
            format!(
                "`data file: {name}`: the name holds control characters or bytes that are not \
                 UTF-8; volslice opens data files named in plain text"
            ),
        ));
    }
    if name.starts_with("LIST") || name.split_whitespace().count() > 1 {
        return Err(format_err(
            header_path,
            format!(
                "`data file: {name}` spreads the samples over several files; volslice reads \
                 one data file"
            ),
        ));
    }
    let p = Path::new(name);
    Ok(if p.is_absolute() {
        p.to_path_buf()
    } else {
        header_path
            .parent()
            .unwrap_or_else(|| Path::new(""))
            .join(p)
    })
}

/// Skips `n` lines without storing them, reading at most `limit` bytes (what is left of the
/// file), so a file that never ends cannot make this spin.
pub(super) fn skip_lines(
    path: &Path,
    reader: &mut impl BufRead,
    n: u64,
    limit: u64,
) -> Result<u64> {
    let mut skipped = 0u64;
    for line in 0..n {
        loop {
            let buf = reader.fill_buf().map_err(|e| Error::io(path, e))?;
            if buf.is_empty() || skipped >= limit {
                return Err(format_err(
                    path,
                    format!("`line skip: {n}`, but the data ends after {line} lines"),
                ));
            }
            match buf.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    reader.consume(i + 1);
                    skipped += i as u64 + 1;
                    break;
                }
                None => {
                    let len = buf.len();
                    reader.consume(len);
                    skipped += len as u64;
                }
            }
        }
    }
    Ok(skipped)
}

/// The sample bytes from `reader`, which stands `offset` bytes into a file of `file_len`
/// bytes.
pub(super) fn read_data<R: BufRead + Seek>(
    path: &Path,
    mut reader: R,
    offset: u64,
    file_len: u64,
    layout: &Layout,
    expected: u64,
) -> Result<ScalarData> {
    let offset = offset + skip_data_lines(path, &mut reader, offset, file_len, layout)?;
    let samples = layout.dims.iter().map(|&d| u64::from(d)).product();
    match layout.encoding {
        Encoding::Raw => {
            let start = raw_start(path, offset, file_len, layout, expected)?;
            let available = file_len.saturating_sub(start);
            if available < expected {
                let [x, y, z] = layout.dims;
                let ty = layout.scalar_type.name();
                return Err(format_err(
                    path,
                    format!(
                        "truncated: sizes {x}x{y}x{z} of {ty} need {expected} bytes of raw data, \
                         but the file holds only {available} after the header"
                    ),
                ));
            }
            reader
                .seek(SeekFrom::Start(start))
                .map_err(|e| Error::io(path, e))?;
            // Straight into the samples' vector: one copy in memory.
            read_samples(
                path,
                &mut reader,
                samples,
                layout.scalar_type,
                layout.endian,
            )
        }
        Encoding::Gzip => {
            let mut gz = MultiGzDecoder::new(reader);
            skip_gzip_bytes(path, &mut gz, layout)?;
            // Decoded straight into the samples' vector: one copy in memory.
            read_stream_scalars(
                path,
                gz,
                samples,
                layout.scalar_type,
                layout.endian,
                "gzip data",
                Trailing::Refuse,
            )
        }
    }
}

/// [`read_data`] for the voxels of `window` alone: raw data read row by row after a seek
/// (straight from the file, not through the buffer), gzip data decompressed up to the
/// window's end. A raw file shorter than the sizes need is an error only where the window's
/// bytes are missing.
pub(super) fn read_data_window<R: Read + Seek>(
    path: &Path,
    mut reader: BufReader<R>,
    offset: u64,
    file_len: u64,
    layout: &Layout,
    expected: u64,
    window: VoxelBox,
) -> Result<ScalarData> {
    let offset = offset + skip_data_lines(path, &mut reader, offset, file_len, layout)?;
    let mut plan = Plan {
        path,
        dims: layout.dims,
        window,
        endian: layout.endian,
        base: 0,
        what: "file",
        trailing: Trailing::Ignore,
    };
    match layout.encoding {
        Encoding::Raw => {
            plan.base = raw_start(path, offset, file_len, layout, expected)?;
            let source = Seeking::new(reader.into_inner(), plan.base, file_len);
            plan.read_scalars(source, layout.scalar_type)
        }
        Encoding::Gzip => {
            let mut gz = MultiGzDecoder::new(reader);
            plan.base = skip_gzip_bytes(path, &mut gz, layout)?;
            plan.what = "gzip data";
            plan.trailing = Trailing::Refuse;
            plan.read_scalars(Streaming(gz), layout.scalar_type)
        }
    }
}

/// Skips the `line skip` lines at byte `offset` of a file of `file_len`; the bytes skipped.
pub(super) fn skip_data_lines(
    path: &Path,
    reader: &mut impl BufRead,
    offset: u64,
    file_len: u64,
    layout: &Layout,
) -> Result<u64> {
    skip_lines(
        path,
        reader,
        layout.line_skip,
        file_len.saturating_sub(offset),
    )
}

/// Where raw samples start in a file of `file_len` bytes whose data (after the header and the
/// skipped lines) starts at `offset`, refusing a file with more bytes after that than the
/// sizes need (its sizes or type are wrong); fewer is the caller's to judge.
pub(super) fn raw_start(
    path: &Path,
    offset: u64,
    file_len: u64,
    layout: &Layout,
    expected: u64,
) -> Result<u64> {
    let [x, y, z] = layout.dims;
    let ty = layout.scalar_type.name();
    let start = match layout.byte_skip {
        // A skip past the file's end is named as such (a window's read would otherwise seek
        // and count offsets past u64::MAX).
        Some(skip) => offset
            .checked_add(skip)
            .filter(|&start| start <= file_len)
            .ok_or_else(|| {
                format_err(
                    path,
                    format!(
                        "`byte skip: {skip}` reaches past the end of the file: the data starts \
                         at byte {offset} of its {file_len}"
                    ),
                )
            })?,
        None => file_len.checked_sub(expected).ok_or_else(|| {
            format_err(
                path,
                format!(
                    "truncated: sizes {x}x{y}x{z} of {ty} need {expected} bytes, but the whole \
                     file holds only {file_len}"
                ),
            )
        })?,
    };
    let available = file_len.saturating_sub(start);
    if available > expected {
        return Err(format_err(
            path,
            format!(
                "the file holds {available} bytes of raw data after the header, more than the \
                 {expected} that sizes {x}x{y}x{z} of {ty} need; the header's sizes or type are \
                 probably wrong"
            ),
        ));
    }
    Ok(start)
}

/// Drops the `byte skip` bytes at the start of gzip data; returns their number.
pub(super) fn skip_gzip_bytes(path: &Path, gz: &mut impl Read, layout: &Layout) -> Result<u64> {
    let skip = layout.byte_skip.unwrap_or(0);
    let skipped = std::io::copy(&mut gz.by_ref().take(skip), &mut std::io::sink())
        .map_err(|e| stream_err(path, "gzip data", e))?;
    if skipped < skip {
        return Err(format_err(
            path,
            format!("`byte skip: {skip}`, but the gzip data holds only {skipped} bytes"),
        ));
    }
    Ok(skip)
}
