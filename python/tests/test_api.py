"""The rest of the API: inspect as the CLI prints it, compare, transfer functions, statistics,
the GIL released while rendering, Ctrl-C between frames, Jupyter's PNG."""

from __future__ import annotations

import _thread
import json
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import volslice
from conftest import REPO, backend_or_skip, bits, run_cli, write_nifti


def small_nifti(tmp_path, labels=False):
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, n) for n in (22, 18, 12)], indexing="ij")
    if labels:
        a = ((x > 0).astype(np.uint8) + (y > 0.3).astype(np.uint8) * 2)
    else:
        a = np.round(900 * np.exp(-2 * (x**2 + y**2 + z**2))).astype(np.int16) - 300
    return write_nifti(tmp_path / ("labels.nii" if labels else "v.nii"), np.asfortranarray(a),
                       spacing=(1.0, 1.2, 2.0))


@pytest.mark.parametrize("which", ["scalar", "labels", "shared"])
def test_inspect_is_the_cli_json(cli, tmp_path, which):
    if which == "shared":
        path = REPO.parent / "shared" / "data" / "KmeansTest_T1UCharRaw.nii.gz"
        if not path.is_file():
            pytest.skip(f"{path} is not here")
    else:
        path = small_nifti(tmp_path, labels=which == "labels")
    r = run_cli(cli, "inspect", "--json", "--no-gpu", str(path))
    assert r.returncode == 0, r.stderr
    assert volslice.inspect(path, gpu=False) == json.loads(r.stdout)


def test_inspect_with_the_gpu_is_the_cli_json(cli, tmp_path):
    backend_or_skip("vulkan")
    path = small_nifti(tmp_path)
    r = run_cli(cli, "inspect", "--json", str(path))
    assert r.returncode == 0, r.stderr
    got = volslice.inspect(path)
    assert got == json.loads(r.stdout)
    assert got["gpu_memory"]["auto_format"] is not None


def test_read_takes_label_maps_as_the_cli_does(tmp_path):
    v = volslice.read(small_nifti(tmp_path, labels=True))
    assert v.kind == "labels"
    assert volslice.read(small_nifti(tmp_path, labels=True), kind="scalar").kind == "scalar"


def test_transfer_functions_and_presets(tmp_path):
    tf = volslice.TransferFunction([(0, 0, 0, 0, 0), (10, 1, 0.5, 0, 0.8)], opacity_unit_distance=2.0)
    assert tf.points[1] == (10, 1, 0.5, 0, 0.8) and tf.opacity_unit_distance == 2.0
    assert tf(5.0) == pytest.approx((0.5, 0.25, 0, 0.4))
    assert volslice.TransferFunction.from_json(tf.to_json()) == tf
    assert volslice.TransferFunction(np.array([[0, 0, 0, 0, 0], [10, 1, 0.5, 0, 0.8]])).points == tf.points
    (tmp_path / "tf.json").write_text(tf.to_json())
    assert volslice.TransferFunction.from_file(tmp_path / "tf.json") == tf
    assert volslice.presets.ct() == volslice.TransferFunction.ct()
    assert volslice.presets.by_name("mri", 0, 100) == volslice.presets.mri(0, 100)
    # A file's default is the preset for its values (a phantom's is its own: the CLI-equality
    # tests render phantoms without `tf`).
    v = volslice.read(small_nifti(tmp_path))
    assert v.default_transfer_function == volslice.presets.for_volume(v)


def test_a_given_transfer_function_is_what_the_cli_renders_with_tf(cli, tmp_path, backend):
    tf = volslice.TransferFunction([(0, 0, 0, 0, 0), (0.5, 0.2, 0.6, 1, 0.3), (1, 1, 1, 1, 0.9)])
    (tmp_path / "tf.json").write_text(tf.to_json())
    out = tmp_path / "o.exr"
    r = run_cli(cli, "render", "--method", "view", "--phantom", "marschner-lobb", "--phantom-size",
                "24", "--size", "40x40", "--tf", str(tmp_path / "tf.json"), "--out", str(out),
                backend=backend)
    assert r.returncode == 0, r.stderr
    got = volslice.render(volslice.phantom("marschner-lobb", 24), "view", (40, 40), tf=tf,
                          backend=backend)
    assert np.array_equal(bits(got), bits(volslice.read_exr(out)))


def test_last_stats_has_the_frame_stats(backend):
    r = volslice.Renderer("view", (48, 40), backend=backend)
    assert r.last_stats is None
    img = r.render(volslice.phantom("ct", 24))
    s = r.last_stats
    for k in ["wall_ms", "gpu_ms", "call_ms", "geometry_cpu_ms", "slices", "passes", "fragments",
              "bricks", "gpu_memory_bytes", "format", "composite", "format_label",
              "classification", "classification_reason", "early_termination", "sample_distance",
              "size", "backend", "adapter", "method"]:
        assert k in s, k
    assert s["backend"] == backend and s["size"] == (48, 40) and s["slices"] > 0
    assert img.stats == s and r.gpu_memory_bytes > 0 and r.backend == backend


@pytest.fixture(scope="session")
def cost_cache(tmp_path_factory) -> Path:
    """A cache directory for the target's cost model, shared by the session's target tests
    (each backend calibrates once, seconds on the CPU drivers)."""
    return tmp_path_factory.mktemp("cost-cache")


def test_render_to_a_target_error(backend, cost_cache, monkeypatch):
    monkeypatch.setenv("VOLSLICE_CACHE_DIR", str(cost_cache))
    vol = volslice.phantom("ct", 24)
    img = volslice.render(vol, size=(32, 32), backend=backend, target_error=3e-3)
    s = img.stats
    t = s["target"]
    assert t["target_rmse"] == 3e-3 and abs(t["target_psnr_db"] - 50.46) < 0.01
    assert len(t["candidates"]) == 6
    chosen = [c for c in t["candidates"] if c["method"] == s["method"] and c["meets"]
              and c["sample_distance"] == s["sample_distance"]]
    assert chosen, t
    assert t["estimated_rmse"] <= 3e-3
    assert "target RMSE 3.00e-3" in t["explain"]
    assert "cached in" in t["cost_model"] or "calibrated" in t["cost_model"]
    # The 32x32 frame's reference is cheap: measured (auto), within the target.
    assert s["measured_note"] == "measured"
    assert 0 < s["measured_rmse"] <= 3e-3
    assert abs(s["measured_psnr_db"] + 20 * np.log10(s["measured_rmse"])) < 1e-9
    # A method restricts the choice; a PSNR is the same target.
    img = volslice.render(vol, "raycast", (32, 32), backend=backend, target_psnr=50,
                          measure_error="off")
    assert img.stats["method"] == "raycast"
    assert len(img.stats["target"]["candidates"]) == 2
    assert img.stats["measured_rmse"] is None
    assert img.stats["measured_note"] == "not measured: measure-error off"


def test_a_renderer_renders_each_frame_to_its_target(backend, cost_cache, monkeypatch):
    monkeypatch.setenv("VOLSLICE_CACHE_DIR", str(cost_cache))
    vol = volslice.phantom("ct", 24)
    r = volslice.Renderer(size=(32, 32), backend=backend, target_error=3e-3)
    assert r.method == "auto" and r.target_error == 3e-3 and r.last_stats is None
    for camera in [(30, 20), (120, -10)]:
        img = r.render(vol, camera)
        s = img.stats
        assert r.method == s["method"] and s["method"] in ("raycast", "axis", "view")
        t = s["target"]
        assert t["target_rmse"] == 3e-3 and t["estimated_rmse"] <= 3e-3
        assert len(t["candidates"]) == 6
        # The 32x32 frame's reference is cheap: measured (auto), within the target.
        assert s["measured_note"] == "measured" and 0 < s["measured_rmse"] <= 3e-3, s
    assert r.gpu_memory_bytes > 0
    # The target chooses the step: a frame's own is refused.
    with pytest.raises(ValueError, match="sample_distance"):
        r.render(vol, sample_distance=0.5)
    # A method restricts the choice; a fixed renderer has no target.
    r = volslice.Renderer("raycast", (32, 32), backend=backend, target_psnr=50,
                          measure_error="off")
    assert r.render(vol).stats["method"] == "raycast" and r.method == "raycast"
    assert volslice.Renderer("view", (8, 8), backend=backend).target_error is None
    with pytest.raises(ValueError, match="reference"):
        volslice.Renderer("reference", target_error=3e-3)


def test_measure_error_without_a_target(backend):
    vol = volslice.phantom("sphere", 16)
    s = volslice.render(vol, "raycast", (32, 32), backend=backend).stats
    assert s["measured_rmse"] is None and "auto measures with a target" in s["measured_note"]
    s = volslice.render(vol, "raycast", (32, 32), backend=backend, measure_error="on").stats
    assert 0 < s["measured_rmse"] < 1e-2
    assert s["measured_reference_sample_distance"] == 1 / 16


@pytest.mark.parametrize("kw, needle", [
    (dict(target_error=3e-3, target_psnr=50), "not both"),
    (dict(target_error=0.0), "target-error"),
    (dict(target_psnr=300), "target-psnr"),
    (dict(target_error=3e-3, sample_distance=0.5), "sample_distance"),
    (dict(target_error=3e-3, early_termination=0.99), "early_termination"),
    (dict(target_error=3e-3, method="reference"), "reference"),
    (dict(measure_error="sometimes"), "measure-error"),
])
def test_bad_targets_are_refused(kw, needle):
    with pytest.raises(ValueError, match=needle):
        volslice.render(volslice.phantom("sphere", 8), size=(8, 8), **kw)


def test_compare_rows_and_heat_maps(cli, tmp_path, backend):
    vol = volslice.phantom("ct", 24)
    out = volslice.compare(vol, size=(40, 32), repeats=1, backend=backend)
    rows = out["rows"]
    assert [r["method"] for r in rows] == ["reference", "raycast", "axis", "axis", "view"]
    ref = out["reference"]
    assert ref.shape == (32, 40, 4)
    for row in rows:
        err = np.abs(np.asarray(row["image"], np.float64) - np.asarray(ref, np.float64)).max(axis=2)
        assert row["error_map"].shape == (32, 40)
        assert np.allclose(row["error_map"], err, atol=1e-7)
        assert row["max_rgb"] <= row["error_map"].max() + 1e-7
    assert rows[0]["rmse_rgb"] == 0
    assert out["sheet"].dtype == np.uint8 and out["sheet"].shape[2] == 3
    # The same metrics as `volslice compare --table x.json` (frame times aside).
    table = tmp_path / "t.json"
    r = run_cli(cli, "compare", "--phantom", "ct", "--phantom-size", "24", "--size", "40x32",
                "--repeats", "1", "--out", str(tmp_path / "c.png"), "--table", str(table),
                backend=backend)
    assert r.returncode == 0, r.stderr
    want = json.loads(table.read_text())["methods"]
    for mine, theirs in zip(rows, want):
        assert set(theirs) <= set(mine)
        for k in ["label", "rmse_rgb", "max_rgb", "psnr_rgb", "rmse_alpha", "ssim", "slices",
                  "format_label", "classification", "early_termination"]:
            assert mine[k] == theirs[k], (mine["label"], k)
    only = volslice.compare(vol, size=(24, 24), repeats=1, backend=backend, methods=["view"])
    assert [r["method"] for r in only["rows"]] == ["view"]


def test_the_gil_is_released_while_rendering():
    vol = volslice.phantom("ct", 48)
    r = volslice.Renderer("reference", (96, 96))
    done = threading.Event()
    ticks = 0

    def render():
        r.render(vol)
        done.set()

    t = threading.Thread(target=render)
    t0 = time.perf_counter()
    t.start()
    while not done.is_set():
        ticks += 1
    t.join()
    took = time.perf_counter() - t0
    # Held GIL: the loop would run only in the interpreter's 5 ms switch slices, a few hundred
    # times a second; released, it spins freely (tens of thousands of times a second here).
    assert took > 0.05 and ticks / took > 20000, (ticks, took)


def test_ctrl_c_is_raised_after_the_frame():
    # A frame of about a second here; the interrupt comes 50 ms into it (the reference holds
    # both cores, so on a loaded machine the timer thread may start late: when it fired only
    # after the frame, there was nothing to test, and the trial says so as a skip).
    vol = volslice.phantom("ct", 48)
    r = volslice.Renderer("reference", (160, 160), sample_distance=0.25)
    fired = []

    def interrupt():
        _thread.interrupt_main()
        fired.append(time.monotonic())

    # A process started in the background by a non-interactive shell (`cmd &`) inherits
    # SIGINT ignored, and Python then installs no handler: `interrupt_main` does nothing. A
    # user's Ctrl-C reaches Python's handler; the test installs it where it is missing.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        timer = threading.Timer(0.05, interrupt)
        timer.start()
        try:
            r.render(vol)
            end = time.monotonic()
        except KeyboardInterrupt:
            return
        try:
            timer.join()
            time.sleep(0.5)  # the late interrupt lands here, not in a later test
        except KeyboardInterrupt:
            pass
    finally:
        signal.signal(signal.SIGINT, previous)
    assert fired and fired[0] >= end, "interrupted during the frame, but nothing was raised"
    pytest.skip("the 50 ms timer fired only after the frame ended (a loaded machine)")


def test_image_shows_in_jupyter(backend):
    img = volslice.render(volslice.phantom("ct", 16), "raycast", (20, 16), backend=backend)
    assert isinstance(img, np.ndarray) and isinstance(img, volslice.Image)
    png = img._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert img[..., 3]._repr_png_() is None
    assert img.png((1, 1, 1)) != png


def test_stubs_cover_the_extension_module():
    """`_volslice.pyi` names what the extension defines, and the wheel ships it with py.typed."""
    import ast
    from pathlib import Path

    pkg = Path(volslice.__file__).parent
    assert (pkg / "py.typed").is_file() and (pkg / "_volslice.pyi").is_file()
    tree = ast.parse((pkg / "_volslice.pyi").read_text())
    stubbed = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    stubbed |= {t.target.id for t in tree.body if isinstance(t, ast.AnnAssign)}
    public = {n for n in dir(volslice._volslice) if not n.startswith("_")} | {"__version__"}
    assert public - {"__version__"} <= stubbed, public - stubbed
    for name in ["Volume", "Renderer", "TransferFunction", "Camera", "read", "render", "compare"]:
        assert getattr(volslice, name).__doc__, name
