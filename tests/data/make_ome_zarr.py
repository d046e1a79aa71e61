"""Writes tests/data/ome_zarr_v04.zarr with the Python `ome-zarr` package (NGFF v0.4 on
Zarr v2), for tests/files/zarr.rs: a 2-channel u16 volume of 12 x 10 x 8 voxels (x, y, z)
whose sample at channel c, voxel (x, y, z) is 1000 c + 100 z + 10 y + x, with the package's
default scaler (2 more levels, halved in y and x) and 0.5 x 0.5 x 2 micrometre voxels.

    python3 -m venv /tmp/v && /tmp/v/bin/pip install ome-zarr==0.18.0
    /tmp/v/bin/python tests/data/make_ome_zarr.py

The store is committed; this script says how it was made.
"""

import pathlib
import shutil

import numpy as np
import zarr
from ome_zarr.format import FormatV04
from ome_zarr.io import parse_url
from ome_zarr.writer import write_image

out = pathlib.Path(__file__).with_name("ome_zarr_v04.zarr")
shutil.rmtree(out, ignore_errors=True)
c, z, y, x = np.meshgrid(np.arange(2), np.arange(8), np.arange(10), np.arange(12), indexing="ij")
data = (1000 * c + 100 * z + 10 * y + x).astype(np.uint16)
store = parse_url(str(out), mode="w", fmt=FormatV04()).store
root = zarr.group(store=store, zarr_format=2)
write_image(
    image=data,
    group=root,
    axes=[
        {"name": "c", "type": "channel"},
        {"name": "z", "type": "space", "unit": "micrometer"},
        {"name": "y", "type": "space", "unit": "micrometer"},
        {"name": "x", "type": "space", "unit": "micrometer"},
    ],
    fmt=FormatV04(),
    coordinate_transformations=[
        [{"type": "scale", "scale": [1.0, 2.0, 0.5 * 2**i, 0.5 * 2**i]}] for i in range(3)
    ],
    scaler=__import__("ome_zarr.scale", fromlist=["Scaler"]).Scaler(max_layer=2),
    storage_options={"chunks": (1, 4, 5, 6)},
)
print("wrote", out)
