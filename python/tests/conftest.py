"""Shared helpers: the backends present, the `volslice` command line, a NIfTI-1 writer."""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

import volslice

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent

# Both wgpu backends are tried; one that cannot open here is skipped with the library's
# message. VOLSLICE_REQUIRE_BACKENDS=vulkan,gl (as .ci/run sets it) turns that skip into a
# failure.
BACKENDS = ["vulkan", "gl"]
REQUIRED = [b for b in os.environ.get("VOLSLICE_REQUIRE_BACKENDS", "").split(",") if b]
_opened: dict = {}


def backend_or_skip(backend: str) -> str:
    if backend not in _opened:
        try:
            volslice.gpu_info(backend)
            _opened[backend] = None
        except volslice.GpuError as e:
            _opened[backend] = str(e)
    why = _opened[backend]
    if why is not None:
        if backend in REQUIRED:
            pytest.fail(f"backend {backend} is required (VOLSLICE_REQUIRE_BACKENDS) but: {why}")
        pytest.skip(f"backend {backend} did not open: {why}")
    return backend


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    return backend_or_skip(request.param)


def cli_path() -> Path | None:
    """The `volslice` binary: $VOLSLICE_CLI (which must exist), else a release build."""
    given = os.environ.get("VOLSLICE_CLI")
    if given:
        p = Path(given)
        if not p.is_file():
            pytest.fail(f"VOLSLICE_CLI={given} does not exist")
        return p
    for d in [os.environ.get("CARGO_TARGET_DIR"), REPO / "target"]:
        if d and (Path(d) / "release" / "volslice").is_file():
            return Path(d) / "release" / "volslice"
    found = shutil.which("volslice")
    return Path(found) if found else None


@pytest.fixture(scope="session")
def cli() -> Path:
    p = cli_path()
    if p is None:
        pytest.skip("no volslice binary (set VOLSLICE_CLI, or cargo build --release)")
    return p


def run_cli(cli: Path, *args: str, backend: str | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if backend:
        env["WGPU_BACKEND"] = backend
    return subprocess.run([str(cli), *args], env=env, capture_output=True, text=True, timeout=600)


NIFTI_TYPES = {
    np.dtype(np.uint8): 2,
    np.dtype(np.int16): 4,
    np.dtype(np.int32): 8,
    np.dtype(np.float32): 16,
    np.dtype(np.float64): 64,
    np.dtype(np.int8): 256,
    np.dtype(np.uint16): 512,
    np.dtype(np.uint32): 768,
    np.dtype(np.int64): 1024,
    np.dtype(np.uint64): 1280,
}


def write_nifti(path: Path, data: np.ndarray, spacing=(1.0, 1.0, 1.0), affine=None) -> Path:
    """A minimal NIfTI-1 file (.nii, little endian) of `data` indexed [x, y, z]; with `affine`,
    an sform (code 1, aligned)."""
    data = np.asarray(data)
    h = bytearray(352)
    struct.pack_into("<i", h, 0, 348)
    struct.pack_into("<8h", h, 40, 3, *data.shape, 1, 1, 1, 1)
    struct.pack_into("<h", h, 70, NIFTI_TYPES[data.dtype])
    struct.pack_into("<h", h, 72, data.dtype.itemsize * 8)
    struct.pack_into("<8f", h, 76, 1.0, *spacing, 1.0, 1.0, 1.0, 1.0)
    struct.pack_into("<f", h, 108, 352.0)
    struct.pack_into("<f", h, 112, 0.0)
    h[123] = 2  # xyzt_units: mm
    if affine is not None:
        a = np.asarray(affine, dtype=np.float64)
        struct.pack_into("<h", h, 254, 1)
        for r in range(3):
            struct.pack_into("<4f", h, 280 + 16 * r, *a[r])
    h[344:348] = b"n+1\0"
    path.write_bytes(bytes(h) + data.astype(data.dtype.newbyteorder("<")).tobytes(order="F"))
    return path


def bits(a: np.ndarray) -> np.ndarray:
    """The float32 array's bit patterns (so NaN, -0 and +0 compare as what they are)."""
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)
