"""Errors reach Python as the right exception with the library's message; volumes too large for
volslice are refused before anything is allocated."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import volslice
from conftest import run_cli


def rss_kib() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


VOL = None


def vol():
    global VOL
    if VOL is None:
        VOL = volslice.phantom("sphere", 16)
    return VOL


@pytest.mark.parametrize("call, match", [
    (lambda: volslice.Renderer("bogus"), "unknown method \"bogus\""),
    (lambda: volslice.Renderer("reference", size=(0, 10)), "each side must be in 1..=16384"),
    (lambda: volslice.Renderer("reference", early_termination="sometimes"), "early-termination"),
    (lambda: volslice.Renderer("reference", classification="magic"), "unknown classification"),
    (lambda: volslice.Renderer("reference", stack="w"), "use auto, x, y or z"),
    (lambda: volslice.Renderer("view", format="rgb9"), "rgb9"),
    (lambda: volslice.Renderer("reference").render(vol(), mode="xray"), "xray"),
    (lambda: volslice.Renderer("reference").render(vol(), clip=[(0, 0, 0, 1)]), "normal must be finite and non-zero"),
    (lambda: volslice.Renderer("reference").render(vol(), crop="0:99,:,:"), "reaches past"),
    (lambda: volslice.Renderer("reference").render(vol(), camera=volslice.Camera(0, 95)), "elevation"),
    (lambda: volslice.Renderer("reference", sample_distance=-1.0).render(vol()), "must be finite and positive"),
    (lambda: volslice.Camera(view="sideways"), "sideways"),
    (lambda: volslice.TransferFunction([(1, 0, 0, 0, 0), (0, 1, 1, 1, 1)]), "not sorted"),
    (lambda: volslice.TransferFunction([(0, 0, 0, 0, 2)]), r"\[0, 1\]"),
    (lambda: volslice.TransferFunction([(0, 0, 0, 0)]), "4 numbers"),
    (lambda: volslice.TransferFunction([]), "no control points"),
    (lambda: volslice.TransferFunction.from_json("{"), "bad JSON"),
    (lambda: volslice.Volume(np.zeros((4, 4)), spacing=(1, 1, 1)), "3D array"),
    (lambda: volslice.Volume(np.zeros((4, 4, 0), np.uint8)), "contain a zero"),
    (lambda: volslice.Volume(np.full((4, 4, 4), np.nan, np.float32)), "NaN|non-finite|not finite"),
    (lambda: volslice.Volume(np.zeros((4, 4, 4), np.complex64)), "complex64"),
    (lambda: volslice.Volume(np.zeros((4, 4, 4), ">u2")), "native byte order"),
    (lambda: volslice.Volume(np.zeros((4, 4, 4), np.uint8), spacing=(1, 0, 1)), "spacing along y"),
    (lambda: volslice.Volume(np.zeros((4, 4, 4), np.uint8), kind="maybe"), "scalar"),
    (lambda: volslice.phantom("teapot"), "teapot"),
])
def test_bad_parameters_are_value_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_unknown_keywords_are_type_errors():
    with pytest.raises(TypeError, match="unexpected keyword argument \"colour\""):
        volslice.Renderer("reference", colour="red")
    with pytest.raises(TypeError, match="camera"):
        volslice.Renderer("reference").render(vol(), camera="front")
    with pytest.raises(TypeError, match="numpy.ndarray"):
        volslice.Volume([[[1]]])


def test_the_message_is_the_command_lines(cli, tmp_path):
    """A file the CLI refuses: the same message (the CLI prints `error: MESSAGE`)."""
    bad = tmp_path / "bad.nrrd"
    bad.write_bytes(b"NRRD0004\ntype: float\ndimension: 3\nsizes: 4 4\nencoding: raw\n\n")
    r = run_cli(cli, "inspect", "--no-gpu", str(bad))
    assert r.returncode != 0
    with pytest.raises(OSError) as e:
        volslice.read(bad)
    assert f"error: {e.value}" in r.stderr


def test_missing_files_are_file_not_found(tmp_path):
    missing = tmp_path / "nope.nii"
    with pytest.raises(FileNotFoundError) as e:
        volslice.read(missing)
    assert e.value.errno == 2 and str(missing) in e.value.strerror
    with pytest.raises(FileNotFoundError):
        volslice.inspect(missing)
    (tmp_path / "notes.txt").write_text("not a volume")
    with pytest.raises(OSError, match="unknown file type"):
        volslice.read(tmp_path / "notes.txt")
    with pytest.raises(OSError):
        volslice.read_exr(missing)
    with pytest.raises(OSError):
        volslice.TransferFunction.from_file(missing)


def test_gpu_errors_are_gpu_errors():
    assert issubclass(volslice.GpuError, RuntimeError)
    # Linux has no Metal: the library's "no GPU adapter found (...)" message.
    with pytest.raises(volslice.GpuError, match="no GPU adapter found"):
        volslice.Renderer("raycast", backend="metal")


def test_more_voxels_than_volslice_takes_are_refused_without_allocating():
    # 2048 x 2048 x 1025 voxels (4.3 G, more than MAX_VOXELS = 4 Gi) broadcast from one byte.
    huge = np.broadcast_to(np.zeros(1, np.uint8), (2048, 2048, 1025))
    before = rss_kib()
    with pytest.raises(ValueError, match="more than the 4294967296 volslice accepts"):
        volslice.Volume(huge)
    assert rss_kib() - before < 64 * 1024


def test_a_volume_over_2_gib_that_memory_cannot_hold_is_a_memory_error(tmp_path):
    """A 2.1 GiB float32 volume (a broadcast array: no memory behind it) where the process may
    not allocate that much: a MemoryError saying how much was needed, and no crash. Run in a
    child process whose address space is limited (RLIMIT_AS), so the test allocates nothing."""
    code = textwrap.dedent("""
        import resource, numpy as np, volslice
        resource.setrlimit(resource.RLIMIT_AS, (1 << 31, 1 << 31))
        big = np.broadcast_to(np.float32(1.0), (1024, 1024, 540))   # 2.16 GiB as float32
        try:
            volslice.Volume(big)
        except MemoryError as e:
            print("MemoryError:", e)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "MemoryError: out of memory: the volume's samples need 2264924160 bytes (2160.0 MiB)" \
        in r.stdout, r.stdout + r.stderr


def test_a_combination_the_library_does_not_draw_is_a_value_error(backend):
    labels = np.zeros((8, 8, 8), np.uint8)
    labels[2:6, 2:6, 2:6] = 1
    with pytest.raises(ValueError, match="not supported: a label map renders in composite mode only"):
        volslice.Renderer("view", (16, 16), backend=backend).render(
            volslice.Volume(labels, kind="labels"), mode="mip")
