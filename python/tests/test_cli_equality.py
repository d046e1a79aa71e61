"""A frame rendered from Python equals `volslice render --out x.exr` of the same scene, bit for
bit, for every method on both backends.

How equality is proven: the CLI writes its frame as a float32 EXR (values unchanged); the
test reads that file with `exr.py`, an OpenEXR reader of its own that shares no code with
volslice or the `image` crate, and compares the bit patterns (uint32) with the Python array.
`test_exr_round_trip_is_lossless` shows the same file path keeps every bit."""

from __future__ import annotations

import numpy as np
import pytest

import volslice
import exr
from conftest import bits, run_cli, write_nifti

METHODS = ["raycast", "axis", "view"]

# (CLI flags, Python keywords): the same scene said both ways.
SCENES = {
    "default": ([], {}),
    "options": (
        ["--azimuth", "-40", "--elevation", "10", "--shading", "--early-termination", "off",
         "--format", "rgba16float", "--sample-distance", "0.7"],
        dict(camera=volslice.Camera(-40, 10), shading=True, early_termination="off",
             format="rgba16float", sample_distance=0.7),
    ),
    "mip_perspective": (
        ["--mode", "mip", "--projection", "perspective", "--fov", "30", "--view", "axes",
         "--azimuth", "15", "--classification", "post"],
        dict(mode="mip", camera=volslice.Camera(15, view="axes", projection="perspective", fov=30),
             classification="post"),
    ),
}


def cli_frame(cli, tmp_path, backend, args):
    out = tmp_path / "cli.exr"
    r = run_cli(cli, "render", *args, "--out", str(out), backend=backend)
    assert r.returncode == 0, r.stderr
    ours = exr.read(out)
    # The library's own EXR reader reads the same bits (the file is not the question).
    assert np.array_equal(bits(ours), bits(volslice.read_exr(out)))
    return ours


def assert_same_bits(py, cli_img):
    assert py.shape == cli_img.shape and py.dtype == np.float32
    diff = bits(py) != bits(cli_img)
    assert not diff.any(), (
        f"{diff.sum()} of {diff.size} values differ; max |diff| "
        f"{np.nanmax(np.abs(np.asarray(py, np.float64) - cli_img))}"
    )


@pytest.mark.parametrize("scene", sorted(SCENES))
@pytest.mark.parametrize("method", METHODS)
def test_phantom_frame_equals_cli_exr(cli, tmp_path, backend, method, scene):
    flags, kw = SCENES[scene]
    want = cli_frame(cli, tmp_path, backend, ["--method", method, "--phantom", "ct",
                                               "--phantom-size", "40", "--size", "72x56", *flags])
    vol = volslice.phantom("ct", 40)
    got = volslice.render(vol, method, (72, 56), backend=backend, **kw)
    assert_same_bits(got, want)
    # A renderer kept for several frames draws the same frame again.
    r = volslice.Renderer(method, (72, 56), backend=backend,
                          **{k: v for k, v in kw.items() if k not in ("camera", "shading", "mode")})
    for _ in range(2):
        again = r.render(vol, kw.get("camera"), shading=kw.get("shading", False), mode=kw.get("mode"))
    assert_same_bits(again, want)


def test_reference_equals_cli_exr(cli, tmp_path):
    want = cli_frame(cli, tmp_path, None, ["--method", "reference", "--phantom", "sphere",
                                            "--phantom-size", "24", "--size", "40x32"])
    got = volslice.reference(volslice.phantom("sphere", 24), size=(40, 32))
    assert_same_bits(got, want)


@pytest.mark.parametrize("method", METHODS)
def test_file_volume_equals_cli_exr(cli, tmp_path, backend, method):
    """A NIfTI file rendered by the CLI, and the same samples given to Python as an array and
    read from the file: one image."""
    rng = np.random.default_rng(7)
    x, y, z = np.meshgrid(np.linspace(-1, 1, 30), np.linspace(-1, 1, 24), np.linspace(-1, 1, 18),
                          indexing="ij")
    field = np.clip(200 * np.exp(-3 * (x**2 + 1.5 * y**2 + z**2)) + rng.normal(0, 4, x.shape), 0, 255)
    data = np.asfortranarray(field.astype(np.uint8))
    path = write_nifti(tmp_path / "blob.nii", data, spacing=(1.0, 1.25, 2.0))
    want = cli_frame(cli, tmp_path, backend, ["--method", method, "--volume", str(path),
                                               "--size", "48x40"])
    from_file = volslice.render(volslice.read(path), method, (48, 40), backend=backend)
    from_array = volslice.render(volslice.Volume(data, spacing=(1.0, 1.25, 2.0)), method,
                                 (48, 40), backend=backend)
    assert_same_bits(from_file, want)
    assert_same_bits(from_array, want)


def test_exr_round_trip_is_lossless(tmp_path):
    rng = np.random.default_rng(3)
    a = rng.integers(0, 2**32, size=(33, 65, 4), dtype=np.uint64).astype(np.uint32)
    a = a.view(np.float32).copy()
    a[~np.isfinite(a)] = -0.0
    a[0, :8, 0] = [0.0, -0.0, 1e-45, -1e-45, 3.4e38, 1.0, 0.5, 1 / 3]
    volslice.write_exr(a, tmp_path / "r.exr")
    assert np.array_equal(bits(exr.read(tmp_path / "r.exr")), bits(a))
    assert np.array_equal(bits(volslice.read_exr(tmp_path / "r.exr")), bits(a))


def test_png_equals_cli_png(cli, tmp_path):
    """What Jupyter shows (`Image._repr_png_`) is the CLI's PNG, byte for byte."""
    out = tmp_path / "cli.png"
    r = run_cli(cli, "render", "--method", "raycast", "--phantom", "ct", "--phantom-size", "32",
                "--size", "40x40", "--out", str(out), backend="vulkan")
    if r.returncode != 0 and "no GPU adapter" in r.stderr:
        pytest.skip("no Vulkan adapter")
    assert r.returncode == 0, r.stderr
    try:
        img = volslice.render(volslice.phantom("ct", 32), "raycast", (40, 40), backend="vulkan")
    except volslice.GpuError as e:
        pytest.skip(str(e))
    assert img._repr_png_() == out.read_bytes()


@pytest.mark.parametrize("method", METHODS)
def test_ome_zarr_by_level_of_detail_equals_cli_exr(cli, tmp_path, backend, method):
    """An OME-Zarr store read for one view (`read_for_view`) renders what `volslice render`
    renders of it without `--level`: the same level, window and default transfer function, bit
    for bit; `read(level=)` reads one level whole; a crop given to render is refused."""
    x, y, z = np.meshgrid(np.linspace(-1, 1, 32), np.linspace(-1, 1, 32), np.linspace(-1, 1, 32),
                          indexing="ij")
    data = np.asfortranarray(np.clip(220 * np.exp(-3 * (x**2 + y**2 + 2 * z**2)), 0, 255)
                             .astype(np.uint8))
    nii = write_nifti(tmp_path / "blob.nii", data)
    store = tmp_path / "blob.ome.zarr"
    r = run_cli(cli, "convert", str(nii), str(store), "--chunk", "8")
    assert r.returncode == 0, r.stderr
    persp = ["--projection", "perspective", "--fov", "30", "--view", "axes", "--distance", "30"]
    camera = volslice.Camera(0, 0, view="axes", projection="perspective", fov=30, distance=30)
    for flags, cam, size, level in [([], None, (16, 16), 1), (persp, camera, (24, 24), 0)]:
        want = cli_frame(cli, tmp_path, backend, ["--method", method, "--volume", str(store),
                                                   "--size", f"{size[0]}x{size[1]}", *flags])
        vol = volslice.read_for_view(store, camera=cam, size=size)
        assert vol.lod["level"] == level, vol.lod
        assert_same_bits(volslice.render(vol, method, size, cam, backend=backend), want)
    # The perspective view from 30 (14 in front of the face) sees a window of level 0.
    assert vol.lod["window"]["hi"][0] - vol.lod["window"]["lo"][0] < 32, vol.lod
    with pytest.raises(ValueError, match="crop"):
        volslice.render(vol, method, (24, 24), camera, crop="0:8,0:8,0:8", backend=backend)
    assert volslice.read(store, level=1).shape == (16, 16, 16)
    assert volslice.read(store).lod is None
