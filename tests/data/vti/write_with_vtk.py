"""Writes the .vti files in this folder with VTK's own writer (vtkXMLImageDataWriter, VTK 9.7.2)
for tests/files/vti.rs: every data mode, encoding and compression, UInt64 headers with big endian,
the types volslice keeps and three it converts, and one 3-component array. Needs `pip install
vtk numpy`; run as `python3 tests/data/vti/write_with_vtk.py tests/data/vti`.
"""
import os, sys
import numpy as np
import vtk
from vtk.util import numpy_support

out = sys.argv[1]
os.makedirs(out, exist_ok=True)
r = np.array([i + 5 * j + 20 * k for k in range(3) for j in range(4) for i in range(5)], dtype=np.float64)
types = {
    "UInt8": (r.astype(np.uint8), vtk.VTK_UNSIGNED_CHAR),
    "UInt16": ((r * 1000).astype(np.uint16), vtk.VTK_UNSIGNED_SHORT),
    "Int16": ((r * 100 - 3000).astype(np.int16), vtk.VTK_SHORT),
    "Float32": ((r * 0.25 - 3.5).astype(np.float32), vtk.VTK_FLOAT),
    "Float64": (r * 0.125 - 1.0, vtk.VTK_DOUBLE),
    "Int32": ((r * 1000 - 20000).astype(np.int32), vtk.VTK_INT),
    "Int8": ((r - 30).astype(np.int8), vtk.VTK_SIGNED_CHAR),
}

def image(name, values, vtype, comps=1):
    img = vtk.vtkImageData()
    img.SetExtent(2, 6, -1, 2, 10, 12)
    img.SetOrigin(10, 20, 30)
    img.SetSpacing(0.5, 2, 1.5)
    img.SetDirectionMatrix(0, -1, 0, 1, 0, 0, 0, 0, 1)
    a = numpy_support.numpy_to_vtk(values, deep=1, array_type=vtype)
    a.SetNumberOfComponents(comps)
    a.SetName(name)
    img.GetPointData().SetScalars(a)
    return img

def write(path, img, mode, encode=False, zlib=False, h64=False, big=False):
    w = vtk.vtkXMLImageDataWriter()
    w.SetInputData(img)
    w.SetFileName(path)
    {"ascii": w.SetDataModeToAscii, "binary": w.SetDataModeToBinary,
     "appended": w.SetDataModeToAppended}[mode]()
    w.SetEncodeAppendedData(1 if encode else 0)
    if zlib:
        w.SetCompressorTypeToZLib()
        w.SetBlockSize(16)
    else:
        w.SetCompressorTypeToNone()
    w.SetHeaderTypeToUInt64() if h64 else w.SetHeaderTypeToUInt32()
    w.SetByteOrderToBigEndian() if big else w.SetByteOrderToLittleEndian()
    assert w.Write() == 1, path

modes = [
    ("ascii", dict(mode="ascii")),
    ("binary", dict(mode="binary")),
    ("binary_zlib", dict(mode="binary", zlib=True)),
    ("appended_raw", dict(mode="appended")),
    ("appended_raw_zlib", dict(mode="appended", zlib=True)),
    ("appended_base64", dict(mode="appended", encode=True)),
    ("appended_base64_zlib", dict(mode="appended", encode=True, zlib=True)),
]
for tname in ["UInt8", "UInt16", "Int16", "Float32"]:
    v, t = types[tname]
    for mname, kw in modes:
        write(f"{out}/{tname}_{mname}.vti", image("density", v, t), **kw)
for tname in ["UInt16", "Float32"]:
    v, t = types[tname]
    for mname, kw in modes[1:]:
        write(f"{out}/{tname}_{mname}_u64_be.vti", image("density", v, t), h64=True, big=True, **kw)
for tname in ["Float64", "Int32", "Int8"]:
    v, t = types[tname]
    write(f"{out}/{tname}_appended_raw_zlib.vti", image("density", v, t), mode="appended", zlib=True)
# A 3-component array: refused, naming it.
v = np.repeat(types["Float32"][0], 3)
write(f"{out}/bad_vector.vti", image("velocity", v, vtk.VTK_FLOAT, comps=3), mode="binary", zlib=True)
print(len(os.listdir(out)), "files,", sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out)), "bytes")
