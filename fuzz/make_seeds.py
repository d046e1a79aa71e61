#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora into fuzz/seeds/<target>/ (committed; a few KB each).

The seeds are the files tests/files/io.rs writes (NRRD, NIfTI, raw, good and a few bad; VTK image
data as tests/files/vti.rs writes it), in each
target's input form (see the doc comment of fuzz_targets/<target>.rs), plus two NIfTI crops of
the real volumes in ../shared/data (their headers as written by real tools, an 8x8x4 block of
their samples). Run from anywhere: python3 fuzz/make_seeds.py

The `dicom` target's seeds (fuzz/seeds/dicom/) are not written here but by the DICOM writers of
tests/files/dicom.rs (`VOLSLICE_UPDATE_FUZZ_SEEDS=1 cargo test --release --test files --
dicom_fuzz_seeds`), which also check that the committed ones are current.
"""
import gzip
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SEEDS = os.path.join(HERE, "seeds")
SHARED = os.path.join(HERE, "..", "..", "shared", "data")

# x + 10 y + 100 z on a 4x3x2 grid, as in tests/files/io.rs.
RAMP = [x + 10 * y + 100 * z for z in range(2) for y in range(3) for x in range(4)]


def pack(fmt, values):
    return b"".join(struct.pack(fmt, v) for v in values)


RAMP_U8 = bytes(RAMP)
RAMP_LE = pack("<H", RAMP)
RAMP_BE = pack(">H", RAMP)


def gz(b):
    # mtime 0: the same seeds on every run.
    return gzip.compress(b, compresslevel=6, mtime=0)


def write(target, name, data):
    d = os.path.join(SEEDS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def nrrd(header, data):
    return header.encode() + b"\n" + data


def nrrd_seeds():
    t = "nrrd_attached"
    write(t, "u8_spacings", nrrd(
        "NRRD0004\n# a comment\ntype: uchar\ndimension: 3\nsizes: 4 3 2\n"
        "spacings: 0.5 1 2.5\nencoding: raw\ncontent:=ignored: really\n", RAMP_U8))
    write(t, "u16_big_directions", nrrd(
        "NRRD0005\ntype: unsigned short\ndimension: 3\nspace: left-posterior-superior\n"
        "sizes: 4 3 2\nspace directions: (0,0.8,0) (0.6, 0, 0) (0,0,-3)\n"
        "space origin: (1,2,3)\nkinds: domain domain domain\nendian: big\nencoding: raw\n",
        RAMP_BE))
    i16 = pack("<h", [v - 50 for v in RAMP])
    write(t, "i16_gzip", nrrd(
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: gzip\n",
        gz(i16)))
    f32 = [v * 0.25 - 3.5 for v in RAMP]
    write(t, "f32_big_raw", nrrd(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 3 2\nendian: big\nencoding: raw\n",
        pack(">f", f32)))
    write(t, "f32_little_gz", nrrd(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: gz\n",
        gz(pack("<f", f32))))
    write(t, "crlf_v1", nrrd(
        "NRRD0001\r\ntype: uchar\r\ndimension: 3\r\nsizes: 4 3 2\r\nencoding: raw\r\n\r", RAMP_U8))
    write(t, "four_d_none", nrrd(
        "NRRD0005\ntype: uchar\ndimension: 4\nsizes: 1 4 3 2\n"
        "space directions: none (2,0,0) (0,3,0) (0,0,4)\nencoding: raw\n", RAMP_U8))
    write(t, "four_d_spacings", nrrd(
        "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 1 4 3 2\nspacings: nan 2 3 4\n"
        "encoding: raw\n", RAMP_U8))
    write(t, "line_byte_skip", nrrd(
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nline skip: 2\n"
        "byte skip: 4\n", b"junk\nmore junk\n0123" + RAMP_U8))
    write(t, "byte_skip_end", nrrd(
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nbyte skip: -1\n",
        b"a header of some other tool" + RAMP_U8))
    write(t, "gzip_byte_skip", nrrd(
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: gzip\nbyte skip: 10\n",
        gz(bytes([7] * 10) + RAMP_U8)))
    write(t, "multi_member_gzip", nrrd(
        "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: gzip\n",
        gz(RAMP_LE[:20]) + gz(RAMP_LE[20:])))
    # Refused: truncated, and a detached header read as attached.
    write(t, "truncated", nrrd(
        "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\n",
        RAMP_LE[:30]))
    write(t, "names_data_file",
          b"NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\n"
          b"encoding: raw\ndata file: bits/ramp.raw\n")

    t = "nrrd_detached"

    def detached(name, header, data):
        h = header.encode()
        write(t, name, struct.pack("<H", len(h)) + h + data)

    detached("raw_u16", "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nspacings: 1 1 2\n"
             "endian: little\nencoding: raw\ndata file: bits/ramp.raw\n", RAMP_LE)
    detached("gzip_big_blank_line", "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\n"
             "endian: big\nencoding: gzip\ndatafile: ramp.raw.gz\n\n", gz(RAMP_BE))
    detached("absolute_line_skip", "NRRD0005\ntype: uint8\ndimension: 3\nsizes: 4 3 2\n"
             "space directions: (3,4,0) (0,1,1) (1,2,2)\nencoding: raw\nline skip: 1\n"
             "data file: /data/ramp.raw\n", b"# a line\n" + RAMP_U8)
    detached("list", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n"
             "data file: LIST\na.raw\nb.raw\n", RAMP_U8)


class Nii:
    """A NIfTI-1 header as tests/files/io.rs writes it (nifti1.h offsets)."""

    def __init__(self, datatype, bitpix):
        self.dim = [3, 4, 3, 2, 1, 1, 1, 1]
        self.datatype = datatype
        self.bitpix = bitpix
        self.pixdim = [1.0, 0.9, 1.1, 2.5, 1.0, 1.0, 1.0, 1.0]
        self.vox_offset = 352.0
        self.slope = 0.0
        self.inter = 0.0
        self.magic = b"n+1\0"
        self.big = False

    def bytes(self, data):
        e = ">" if self.big else "<"
        h = bytearray(352)
        struct.pack_into(e + "i", h, 0, 348)
        struct.pack_into(e + "8h", h, 40, *self.dim)
        struct.pack_into(e + "hh", h, 70, self.datatype, self.bitpix)
        struct.pack_into(e + "8f", h, 76, *self.pixdim)
        struct.pack_into(e + "fff", h, 108, self.vox_offset, self.slope, self.inter)
        h[344:348] = self.magic
        return bytes(h) + data


def real_crops():
    """8x8x4 blocks from the middle of the shared volumes, behind their own headers."""
    out = []
    for name in ["KmeansTest_T1UCharRaw.nii.gz", "aniso_vox.nii.gz"]:
        p = os.path.join(SHARED, name)
        if not os.path.isfile(p):
            print(f"make_seeds: {p} not found; its crop is left out", file=sys.stderr)
            continue
        with gzip.open(p, "rb") as f:
            b = f.read()
        e = "<" if struct.unpack("<i", b[:4])[0] == 348 else ">"
        dim = list(struct.unpack(e + "8h", b[40:56]))
        datatype, bitpix = struct.unpack(e + "hh", b[70:74])
        vox = int(struct.unpack(e + "f", b[108:112])[0])
        size = bitpix // 8
        nx, ny, nz = dim[1:4]
        cx, cy, cz = nx // 2 - 4, ny // 2 - 4, nz // 2 - 2
        block = bytearray()
        for z in range(cz, cz + 4):
            for y in range(cy, cy + 8):
                at = vox + ((z * ny + y) * nx + cx) * size
                block += b[at:at + 8 * size]
        h = bytearray(b[:352])
        dim[1:4] = [8, 8, 4]
        struct.pack_into(e + "8h", h, 40, *dim)
        struct.pack_into(e + "f", h, 108, 352.0)
        out.append((name.split(".")[0], bytes(h) + bytes(block)))
    return out


def nifti_seeds():
    files = []
    files.append(("u8", Nii(2, 8).bytes(RAMP_U8)))
    files.append(("u16", Nii(512, 16).bytes(RAMP_LE)))
    scaled = Nii(4, 16)
    scaled.slope, scaled.inter = 2.0, -3.0
    files.append(("i16_scaled", scaled.bytes(pack("<h", RAMP))))
    files.append(("f32", Nii(16, 32).bytes(pack("<f", [v * 0.5 for v in RAMP]))))
    files.append(("int8", Nii(256, 8).bytes(pack("<b", [v % 100 - 50 for v in RAMP]))))
    files.append(("f64", Nii(64, 64).bytes(pack("<d", [v * 0.125 for v in RAMP]))))
    files.append(("i32", Nii(8, 32).bytes(pack("<i", [v - 60 for v in RAMP]))))
    big = Nii(512, 16)
    big.big = True
    files.append(("u16_big", big.bytes(RAMP_BE)))
    ext = Nii(512, 16)
    ext.vox_offset = 368.0
    files.append(("extension", ext.bytes(bytes([1, 0, 0, 0]) + bytes(16) + RAMP_LE)))
    zero = Nii(512, 16)
    zero.vox_offset = 0.0
    files.append(("vox_offset_0", zero.bytes(RAMP_LE)))
    five = Nii(2, 8)
    five.dim = [5, 4, 3, 2, 1, 1, 1, 1]
    files.append(("five_d_ones", five.bytes(RAMP_U8)))
    files.append(("padded", Nii(2, 8).bytes(RAMP_U8 + bytes(8))))
    files.append(("truncated", Nii(512, 16).bytes(RAMP_LE[:40])))
    files += real_crops()
    for name, b in files:
        write("nifti", name, b)
        write("nifti_gz", name + ".gz", b"\x00" + gz(b))
    for name, b in files[:4] + files[-2:]:
        write("nifti_gz", name + ".plain", b"\x01" + b)
        write("nifti_gz", name + ".members", b"\x03" + b)
    write("nifti_gz", "trailing", b"\x05" + files[0][1])
    # A wrong CRC past the samples (issue 19, item 3a).
    b = bytearray(gz(files[1][1] + bytes(64)))
    b[-8] ^= 0xFF
    write("nifti_gz", "bad_crc", b"\x00" + bytes(b))


def raw_seeds():
    def params(flags, dims, spacing):
        return bytes([flags, 0]) + struct.pack("<3H", *dims) + struct.pack("<3d", *spacing)

    # flags: bits 0-1 type (u8, u16, i16, f32), bit 2 big endian, bit 4 z from the length.
    write("raw", "u8", params(0, (4, 3, 2), (1, 1, 1)) + RAMP_U8)
    write("raw", "u16_le", params(1, (4, 3, 2), (0.5, 0.5, 2)) + RAMP_LE)
    write("raw", "u16_be", params(1 | 4, (4, 3, 2), (1, 1, 1)) + RAMP_BE)
    write("raw", "i16_fit_z", params(2 | 16, (4, 3, 0), (1, 1, 1)) + pack("<h", RAMP))
    write("raw", "f32_be", params(3 | 4, (4, 3, 2), (1, 2, 3)) + pack(">f", RAMP))
    write("raw", "f32_nan", params(3, (2, 1, 1), (1, 1, 1)) + pack("<f", [1.0, float("nan")]))
    write("raw", "short", params(1, (4, 3, 2), (1, 1, 1)) + RAMP_LE[:47])
    # bit 3: a RawSpec text, `\n`, then the file.
    write("raw", "spec_u16", b"\x084x3x2:u16:1x1x2.5:little\n" + RAMP_LE)
    write("raw", "spec_i16_big", b"\x084x3x2:i16:0.5x0.5x1:big\n" + RAMP_BE)
    write("raw", "spec_defaults", b"\x084X3X2:uint8\n" + RAMP_U8)


def vti_seeds():
    import base64
    import zlib

    t = "vti"
    b64 = base64.b64encode

    def word(v, big, h64):
        return struct.pack((">" if big else "<") + ("Q" if h64 else "I"), v)

    def binary(data, big=False, h64=False, block=None):
        """[header][data] as VTK writes them: (header, data) bytes, zlib blocks with `block`."""
        if block is None:
            return word(len(data), big, h64), data
        blocks = [zlib.compress(data[i:i + block]) for i in range(0, len(data), block)]
        header = word(len(blocks), big, h64) + word(block, big, h64)
        header += word(len(data) % block, big, h64)
        header += b"".join(word(len(b), big, h64) for b in blocks)
        return header, b"".join(blocks)

    def vti(vtk_type, fmt, content, big=False, h64=False, zlib_on=False, appended=None,
            comps=1, direction="0 -1 0 1 0 0 0 0 1"):
        head = '<?xml version="1.0"?>\n<VTKFile type="ImageData" version="%s" byte_order="%s"%s%s>\n' % (
            "1.0" if h64 else "0.1", "BigEndian" if big else "LittleEndian",
            ' header_type="UInt64"' if h64 else "",
            ' compressor="vtkZLibDataCompressor"' if zlib_on else "")
        head += ('<ImageData WholeExtent="1 4 -1 1 5 6" Origin="1 2 3" Spacing="0.5 1 2" '
                 'Direction="%s">\n<Piece Extent="1 4 -1 1 5 6">\n<PointData Scalars="v">\n'
                 % direction)
        array = '<DataArray type="%s" Name="v" NumberOfComponents="%d" format="%s"' % (
            vtk_type, comps, fmt)
        if appended is None:
            body = (array + ">\n").encode() + content + b"\n</DataArray>\n"
            tail = b"</PointData>\n</Piece>\n</ImageData>\n</VTKFile>\n"
        else:
            body = (array + ' offset="0"/>\n').encode()
            tail = (b'</PointData>\n</Piece>\n</ImageData>\n<AppendedData encoding="'
                    + appended.encode() + b'">\n_' + content
                    + b"\n</AppendedData>\n</VTKFile>\n")
        return head.encode() + body + tail

    write(t, "ascii_u8", vti("UInt8", "ascii", " ".join(map(str, RAMP)).encode()))
    h, d = binary(RAMP_LE)
    write(t, "binary_u16", vti("UInt16", "binary", b64(h + d)))
    h, d = binary(pack("<h", [v - 50 for v in RAMP]), block=16)
    write(t, "binary_zlib_i16", vti("Int16", "binary", b64(h) + b64(d), zlib_on=True))
    h, d = binary(pack(">f", RAMP), big=True, h64=True, block=32)
    write(t, "appended_raw_zlib_f32_be_u64", vti("Float32", "appended", h + d, big=True,
                                                 h64=True, zlib_on=True, appended="raw"))
    h, d = binary(pack("<d", RAMP))
    write(t, "appended_raw_f64", vti("Float64", "appended", h + d, appended="raw"))
    h, d = binary(RAMP_LE, block=20)
    write(t, "appended_b64_zlib_u16", vti("UInt16", "appended", b64(h) + b64(d),
                                          zlib_on=True, appended="base64"))
    write(t, "bad_vector", vti("Float32", "ascii", b"0 " * 72, comps=3))
    write(t, "bad_shear", vti("UInt8", "ascii", " ".join(map(str, RAMP)).encode(),
                              direction="1 0.6 0 0 0.8 0 0 0 1"))


def transfer_seeds():
    seeds = {
        "readme": '{"points": [[0, 0, 0, 0, 0], [80, 0.8, 0.5, 0.4, 0.05], '
                  '[255, 1, 1, 1, 0.8]], "opacity_unit_distance": 1.0}',
        "ramp": '{"points": [[0, 0,0,0, 0], [255, 1,1,1, 0.5]]}',
        "step": '{"points": [[0, 0,0,0, 0], [3, 0,0,0, 0], [3, 1,0.5,0.25, 1], [9, 1,1,1, 1]]}',
        "ct": '{"points": [[-1000, 0,0,0, 0], [-500, 0.55,0.25,0.15, 0], '
              '[-400, 0.88,0.6,0.45, 0.02], [200, 1,0.95,0.9, 0.1], [1200, 1,1,1, 0.9]], '
              '"opacity_unit_distance": 0.5}',
        "extremes": '{"points": [[-1e308, 0,0,0, 0], [1e308, 1,1,1, 1]]}',
        "one_point": '{"points": [[5, 0.1,0.2,0.3, 1e-300]]}',
        "bad_unsorted": '{"points": [[5, 0,0,0, 0], [1, 0,0,0, 0]]}',
        "bad_field": '{"points": [[0, 0,0,0, 0]], "opacity": 1}',
    }
    for name, text in seeds.items():
        write("transfer_json", name, text.encode())


def main():
    nrrd_seeds()
    nifti_seeds()
    raw_seeds()
    transfer_seeds()
    vti_seeds()
    total = 0
    for root, _, names in os.walk(SEEDS):
        total += sum(os.path.getsize(os.path.join(root, n)) for n in names)
    print(f"make_seeds: {total} bytes of seeds under {SEEDS}")


if __name__ == "__main__":
    main()
