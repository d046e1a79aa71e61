//! Files a user names, read safely: only regular files are opened, and text taken from them is
//! quoted before it goes into a message. Below the readers (`io`) and the scene model (the
//! transfer function's JSON), which both open user files.

use std::fs::File;
use std::path::Path;

use crate::error::{Error, Result};

/// Quotes text taken from a file for a message: control characters (NUL, CR, escape, ...)
/// and the replacement characters of invalid UTF-8 are escaped, so a message stays one
/// readable line whatever the file holds.
pub(crate) fn quote(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() || c == '\u{fffd}' {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Opens a file the user names after checking that it is a regular file, and returns it with
/// its length: a FIFO, a socket or a device (`/dev/zero`, a terminal) would block in `open()`
/// or never end, so it is refused from its metadata, before it is opened, and again on the
/// open handle (a file swapped between the two checks). The refusal says volslice reads `what`
/// (plural) from regular files only, and `error` turns that reason into the caller's error.
pub(crate) fn open_regular_as(
    path: &Path,
    what: &str,
    error: impl Fn(String) -> Error,
) -> Result<(File, u64)> {
    let check = |meta: &std::fs::Metadata| match regular_kind(meta) {
        None => Ok(()),
        Some(kind) => Err(error(format!(
            "not a regular file ({kind}); volslice reads {what} from regular files only"
        ))),
    };
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    check(&meta)?;
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let meta = file.metadata().map_err(|e| Error::io(path, e))?;
    check(&meta)?;
    Ok((file, meta.len()))
}

/// `None` for a regular file, else what it is.
fn regular_kind(meta: &std::fs::Metadata) -> Option<&'static str> {
    if meta.is_file() {
        None
    } else if meta.is_dir() {
        Some("a directory")
    } else {
        Some(file_kind(meta))
    }
}

#[cfg(unix)]
fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a plain file"
    }
}

#[cfg(not(unix))]
fn file_kind(_: &std::fs::Metadata) -> &'static str {
    "not a plain file"
}
