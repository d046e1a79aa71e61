"""A small, independent OpenEXR reader: single-part scanline or tiled files of 32-bit float
channels, uncompressed or RLE (what the `image` crate's encoder writes for
`volslice render --out x.exr`). It shares no code with volslice, so an array that equals what
it reads is the CLI's frame bit for bit."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np


def _attributes(b: bytes):
    attrs, i = {}, 8
    while b[i] != 0:
        name_end = b.index(0, i)
        type_end = b.index(0, name_end + 1)
        name, kind = b[i:name_end].decode(), b[name_end + 1:type_end].decode()
        (size,) = struct.unpack_from("<i", b, type_end + 1)
        attrs[name] = (kind, b[type_end + 5:type_end + 5 + size])
        i = type_end + 5 + size
    return attrs, i + 1


def _channels(raw: bytes):
    out, i = [], 0
    while raw[i] != 0:
        end = raw.index(0, i)
        name = raw[i:end].decode()
        (pixel_type,) = struct.unpack_from("<i", raw, end + 1)
        out.append((name, pixel_type))
        i = end + 1 + 16
    return out


def _unrle(data: bytes, expected: int) -> bytes:
    t, i = bytearray(), 0
    while i < len(data):
        n = struct.unpack_from("<b", data, i)[0]
        i += 1
        if n < 0:
            t += data[i:i - n]
            i -= n
        else:
            t += bytes([data[i]]) * (n + 1)
            i += 1
    assert len(t) == expected, (len(t), expected)
    a = np.frombuffer(bytes(t), dtype=np.uint8).astype(np.int64)
    # Undo the predictor (differences + 128) and the interleaving of the two halves.
    a = (np.cumsum(a - 128) + 128) % 256
    a[0] = t[0]
    a = a.astype(np.uint8)
    half = (len(a) + 1) // 2
    out = np.empty_like(a)
    out[0::2] = a[:half]
    out[1::2] = a[half:]
    return out.tobytes()


def read(path: Path) -> np.ndarray:
    """The file as an (H, W, C) float32 array, channels R, G, B, A where present."""
    b = Path(path).read_bytes()
    assert b[:4] == b"v/1\x01", "not an OpenEXR file"
    attrs, pos = _attributes(b)
    chans = _channels(attrs["channels"][1])
    assert all(t == 2 for _, t in chans), "only 32-bit float channels"
    compression = attrs["compression"][1][0]
    assert compression in (0, 1), f"compression {compression} not supported"
    x0, y0, x1, y1 = struct.unpack("<4i", attrs["dataWindow"][1])
    w, h = x1 - x0 + 1, y1 - y0 + 1
    names = [n for n, _ in chans]
    planes = {n: np.zeros((h, w), dtype=np.float32) for n in names}
    tiled = "tiles" in attrs
    if tiled:
        tw, th = struct.unpack_from("<2I", attrs["tiles"][1])
        count = ((w + tw - 1) // tw) * ((h + th - 1) // th)
    else:
        th = 1 if compression in (0, 1) else None
        count = (h + th - 1) // th
    offsets = struct.unpack_from(f"<{count}Q", b, pos)
    for off in offsets:
        if tiled:
            tx, ty, _, _, size = struct.unpack_from("<5i", b, off)
            data = b[off + 20:off + 20 + size]
            cx, cy = tx * tw, ty * th
            cw, ch = min(tw, w - cx), min(th, h - cy)
        else:
            y, size = struct.unpack_from("<2i", b, off)
            data = b[off + 8:off + 8 + size]
            cx, cy, cw, ch = 0, y - y0, w, 1
        expected = cw * ch * len(names) * 4
        if compression == 1 and size < expected:
            data = _unrle(data, expected)
        rows = np.frombuffer(data, dtype="<f4").reshape(ch, len(names), cw)
        for k, n in enumerate(names):
            planes[n][cy:cy + ch, cx:cx + cw] = rows[:, k, :]
    order = [n for n in "RGBA" if n in planes]
    return np.stack([planes[n] for n in order], axis=-1)
