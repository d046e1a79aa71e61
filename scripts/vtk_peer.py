#!/usr/bin/env python3
"""Peer comparison: VTK's CPU ray caster against volslice on the same scene, in the same run.

    python3 scripts/vtk_peer.py --out /tmp/peer --size 256 --image 512
    python3 scripts/vtk_peer.py --out /tmp/peer-labels --phantom label-map \
        --vtk-sample-distance 0.5,1,2 --sample-distances 0.5,1,2 \
        --methods raycast,raycast-skip,raycast-exact

Steps (all in one run):
0. Dependencies: when `vtk` or `numpy` cannot be imported, the script installs them with
   `python3 -m pip install vtk numpy` (VTK 9.x from PyPI; offscreen rendering through EGL)
   and goes on; `--no-install` makes a missing package an error instead.
1. `cargo run --release --example export_scene` writes the phantom scene (volume, transfer
   function, resolved opacity unit distance, camera) and the f64 CPU reference image into DIR
   (the reference is cached there and re-rendered only when the scene changes).
2. VTK renders the same scene with vtkFixedPointVolumeRayCastMapper (2 threads, sample
   distance fixed, no automatic adjustment, image sample distance 1, trilinear, no shading,
   composite blending) offscreen into a black RGBA window; the median of N forced re-renders
   after a warm-up is its frame time.
3. The same example times volslice's GPU methods at the requested sample distances
   (median GPU time per frame, FrameStats.timing.best()).
4. Every image is compared with the reference (RGB premultiplied over black, linear, in
   [0, 1]): RMSE and max abs error. VTK's image comes through an 8-bit framebuffer, so its
   error floor is about 0.5/255 max and 0.3/255 RMSE (uniform rounding) even when exact.
   VTK is listed twice: as displayed, and against the reference passed through VTK's display
   stretch (vtk_display_model), which isolates the error of its rays.

Prints a table (method, sample distance, median ms, ratio to VTK, RMSE, max error) and writes
it to DIR/peer.csv and DIR/peer.json.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

PIP_PACKAGES = ["vtk", "numpy"]


def ensure_dependencies():
    """Step 0: installs vtk and numpy with this interpreter's pip when either is missing
    (unless --no-install is given)."""
    import importlib.util
    missing = [m for m in ("vtkmodules", "numpy") if importlib.util.find_spec(m) is None]
    if not missing:
        return
    if "--no-install" in sys.argv:
        sys.exit(f"vtk_peer.py needs {', '.join(missing)}: python3 -m pip install vtk numpy")
    cmd = [sys.executable, "-m", "pip", "install", *PIP_PACKAGES]
    print(f"missing {', '.join(missing)}; installing: $ {' '.join(cmd)}", flush=True)
    subprocess.run(cmd, check=True)
    importlib.invalidate_caches()


ensure_dependencies()
import numpy as np  # noqa: E402  (installed by ensure_dependencies when missing)

REPO = Path(__file__).resolve().parent.parent
SCALAR_TYPES = {"uint8": np.uint8, "uint16": np.uint16, "int16": np.int16, "float32": np.float32}


def import_vtk():
    try:
        import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401  (registers the mappers' OpenGL overrides)
        import vtkmodules.vtkRenderingOpenGL2  # noqa: F401
        from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
        import vtkmodules.all as vtk
    except ImportError as e:
        sys.exit(f"VTK is missing ({e}). Install it with: pip install vtk numpy")
    return vtk, numpy_to_vtk, vtk_to_numpy


def run_export(args, extra):
    """Runs the export_scene example with the common scene flags plus `extra`."""
    cmd = [str(args.volslice_bin)] if args.volslice_bin else [
        "cargo", "run", "--quiet", "--release", "--example", "export_scene", "--"]
    cmd += ["--out", str(args.out), "--phantom", args.phantom, "--size", str(args.size),
            "--image", str(args.image), "--azimuth", str(args.azimuth),
            "--elevation", str(args.elevation)]
    if args.u8:
        cmd.append("--u8")
    if args.perspective is not None:
        cmd += ["--perspective", str(args.perspective)]
    cmd += extra
    print("$", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=REPO, check=True)


def read_rgba(path, width, height):
    """Raw float32 RGBA written by export_scene, rows top to bottom."""
    return np.fromfile(path, dtype="<f4").reshape(height, width, 4)


def errors(image, ref):
    """RMSE and max abs error of RGB (premultiplied over black) in [0, 1]."""
    d = image[..., :3].astype(np.float64) - ref[..., :3].astype(np.float64)
    return float(np.sqrt(np.mean(d * d))), float(np.max(np.abs(d)))


def bilinear(a, xs, ys):
    """Samples a[H, W, C] at pixel-centre index coordinates (xs = column), clamped to the edge."""
    x0f, y0f = np.floor(xs), np.floor(ys)
    fx, fy = (xs - x0f)[..., None], (ys - y0f)[..., None]
    x0 = np.clip(x0f.astype(int), 0, a.shape[1] - 1)
    y0 = np.clip(y0f.astype(int), 0, a.shape[0] - 1)
    x1, y1 = np.clip(x0 + 1, 0, a.shape[1] - 1), np.clip(y0 + 1, 0, a.shape[0] - 1)
    return (a[y0, x0] * (1 - fx) * (1 - fy) + a[y0, x1] * fx * (1 - fy)
            + a[y1, x0] * (1 - fx) * fy + a[y1, x1] * fx * fy)


def vtk_display_model(ref, origin, in_use):
    """The reference as VTK's display step would show it, to separate VTK's ray-casting error
    from its display error.

    vtkFixedPointVolumeRayCastMapper casts one ray per pixel centre of a sub-image (origin,
    in-use size) and vtkOpenGLRayCastImageDisplayHelper draws that sub-image as a linearly
    filtered texture whose first and last texel CENTRES land on the quad's EDGES: the image is
    stretched by n / (n - 1) about its centre (about half a pixel outward at each side) and
    resampled. Applying the same mapping to the reference gives what VTK would show if its rays
    were exact.
    """
    h, w = ref.shape[:2]
    up = ref[::-1].astype(np.float64)  # VTK's bottom-up rows
    py, px = np.mgrid[0:h, 0:w].astype(np.float64)
    (ox, oy), (nx, ny) = origin, in_use
    xs = ox + (px - ox + 0.5) * (nx - 1) / nx
    ys = oy + (py - oy + 0.5) * (ny - 1) / ny
    out = bilinear(up, xs, ys)
    inside = (px >= ox) & (px < ox + nx) & (py >= oy) & (py < oy + ny)
    out[~inside] = 0.0
    return out[::-1].astype(np.float32)


def centroid(image):
    """(x, y) centroid of brightness (mean RGB) in pixels, y down, and the total."""
    b = image[..., :3].astype(np.float64).mean(axis=2)
    total = b.sum()
    if total <= 0:
        return float("nan"), float("nan"), 0.0
    ys, xs = np.mgrid[0:b.shape[0], 0:b.shape[1]]
    return float((b * (xs + 0.5)).sum() / total), float((b * (ys + 0.5)).sum() / total), float(total)


def setup_vtk(args, scene, vtk, numpy_to_vtk, vtk_to_numpy, sample_distance):
    """Builds the scene for vtkFixedPointVolumeRayCastMapper at `sample_distance` and renders
    a warm-up frame. Returns (window, time_frames() -> (wall ms, mapper ms), grab_image() ->
    RGBA, display_geometry() -> (image origin, image in-use size), set_sample_distance(h),
    which changes the mapper's sample distance and renders a warm-up frame)."""
    vol = scene["volume"]
    nx, ny, nz = vol["dims"]
    spacing = vol["spacing"]
    data = np.fromfile(args.out / vol["file"], dtype=SCALAR_TYPES[vol["scalar_type"]])
    if data.size != nx * ny * nz:
        sys.exit(f"{vol['file']} holds {data.size} samples, expected {nx * ny * nz}")

    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    # VTK puts voxel centres at origin + i*spacing, volslice at box_min + (i+0.5)*spacing.
    img.SetOrigin(*[bm + 0.5 * s for bm, s in zip(vol["box_min"], spacing)])
    arr = numpy_to_vtk(data, deep=True)  # x fastest, like VTK's point order
    arr.SetName("scalars")
    img.GetPointData().SetScalars(arr)

    tf = scene["transfer_function"]
    ctf = vtk.vtkColorTransferFunction()
    ctf.SetColorSpaceToRGB()
    otf = vtk.vtkPiecewiseFunction()
    for value, r, g, b, a in tf["points"]:
        ctf.AddRGBPoint(value, r, g, b)
        otf.AddPoint(value, a)
    ctf.ClampingOn()
    otf.ClampingOn()

    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(tf["opacity_unit_distance"])
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    prop.IndependentComponentsOn()

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetBlendModeToComposite()
    mapper.AutoAdjustSampleDistancesOff()
    mapper.LockSampleDistanceToInputSpacingOff()
    mapper.SetSampleDistance(sample_distance)
    mapper.SetInteractiveSampleDistance(sample_distance)
    mapper.SetImageSampleDistance(1.0)
    mapper.SetMinimumImageSampleDistance(1.0)
    mapper.SetMaximumImageSampleDistance(1.0)
    mapper.SetNumberOfThreads(args.threads)
    mapper.IntermixIntersectingGeometryOff()

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)

    ren = vtk.vtkRenderer()
    ren.SetBackground(0.0, 0.0, 0.0)
    ren.SetBackgroundAlpha(0.0)
    ren.AddVolume(volume)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetMultiSamples(0)
    win.SetAlphaBitPlanes(1)
    win.AddRenderer(ren)
    w, h = scene["image"]["width"], scene["image"]["height"]
    win.SetSize(w, h)

    cam = scene["camera"]
    c = ren.GetActiveCamera()
    c.SetPosition(*cam["eye"])
    c.SetFocalPoint(*cam["focal_point"])
    c.SetViewUp(*cam["view_up"])
    if cam["perspective"]:
        c.ParallelProjectionOff()
        c.SetViewAngle(cam["view_angle_deg"])  # vertical, like volslice's fov_y
    else:
        c.ParallelProjectionOn()
        c.SetParallelScale(cam["parallel_scale"])
    c.SetClippingRange(cam["near"], cam["far"])

    win.Render()  # warm-up: window, scalar conversion, TF tables, threads
    if win.GetClassName() != "vtkEGLRenderWindow":
        print(f"note: VTK renders through {win.GetClassName()}, not vtkEGLRenderWindow")

    def time_frames():
        times, mapper_times = [], []
        for _ in range(args.frames):
            # The fixed-point mapper re-casts every ray on each Render; marking the mapper
            # modified makes sure no cached image is shown regardless.
            mapper.Modified()
            t0 = time.perf_counter()
            win.Render()
            win.WaitForCompletion()
            times.append((time.perf_counter() - t0) * 1e3)
            mapper_times.append(mapper.GetTimeToDraw() * 1e3)
        return times, mapper_times

    def grab_image():
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(win)
        grab.SetInputBufferTypeToRGBA()
        grab.ReadFrontBufferOff()
        grab.ShouldRerenderOff()
        grab.Update()
        out = grab.GetOutput()
        gw, gh, _ = out.GetDimensions()
        pix = vtk_to_numpy(out.GetPointData().GetScalars()).reshape(gh, gw, -1)
        # VTK's image origin is the bottom-left corner: flip rows to volslice's top-to-bottom.
        return pix[::-1].astype(np.float32) / 255.0

    def display_geometry():
        # Where the mapper's ray-cast image sits in the viewport (VTK's bottom-up pixels).
        rc = mapper.GetRayCastImage()
        return tuple(rc.GetImageOrigin()), tuple(rc.GetImageInUseSize())

    def set_sample_distance(h):
        mapper.SetSampleDistance(h)
        mapper.SetInteractiveSampleDistance(h)
        mapper.Modified()
        win.Render()  # warm-up at the new distance

    return win, time_frames, grab_image, display_geometry, set_sample_distance


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("/tmp/volslice-peer"))
    p.add_argument("--phantom", default="ct")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--image", type=int, default=512)
    p.add_argument("--u8", action="store_true", help="u8 volume (like GPU-NOTES' measurement)")
    p.add_argument("--azimuth", type=float, default=30.0)
    p.add_argument("--elevation", type=float, default=20.0)
    p.add_argument("--perspective", type=float, default=None, help="vertical fov in degrees")
    p.add_argument("--vtk-sample-distance", default="0.5",
                   help="VTK's sample distances in world units (= voxels of the smallest "
                        "spacing for phantoms), comma separated; each volslice run's ratio is "
                        "to VTK at its own sample distance where VTK ran at it, else at the first")
    p.add_argument("--reference-sample-distance", type=float, default=0.125)
    p.add_argument("--methods", default="raycast,raycast-exact,view,axis",
                   help="raycast (skipping + early termination), raycast-skip (skipping only), "
                        "raycast-exact (neither), raycast-1brick (both, one-brick leaps: the "
                        "skipping before the distance field), view, axis")
    p.add_argument("--sample-distances", default="0.5,1,2,4",
                   help="volslice sample distances to time, comma separated")
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--threads", type=int, default=2, help="VTK ray-cast threads")
    p.add_argument("--rounds", type=int, default=1,
                   help="alternate VTK and volslice timing this many times; each keeps its "
                        "smallest round median (the cores are shared)")
    p.add_argument("--volslice-bin", type=Path, default=None,
                   help="export_scene binary (default: cargo run --release --example export_scene)")
    p.add_argument("--skip-volslice", action="store_true")
    p.add_argument("--no-install", action="store_true",
                   help="fail instead of pip-installing vtk and numpy when they are missing")
    args = p.parse_args()
    args.out = args.out.resolve()
    vtk, numpy_to_vtk, vtk_to_numpy = import_vtk()
    if args.volslice_bin is None and shutil.which("cargo") is None:
        sys.exit("cargo not found; pass --volslice-bin target/release/examples/export_scene")

    # 1. scene and reference
    run_export(args, ["--reference-sample-distance", str(args.reference_sample_distance)])
    scene = json.loads((args.out / "scene.json").read_text())
    meta = json.loads((args.out / "reference.json").read_text())
    w, h = scene["image"]["width"], scene["image"]["height"]
    ref = read_rgba(args.out / meta["file"], w, h)

    # 2. VTK, at each of its sample distances
    vtk_hs = [float(x) for x in str(args.vtk_sample_distance).split(",") if x.strip()]
    print(f"VTK {vtk.vtkVersion.GetVTKVersion()}: vtkFixedPointVolumeRayCastMapper, "
          f"{args.threads} threads, sample distances {', '.join(f'{sd:g}' for sd in vtk_hs)}",
          flush=True)
    win, vtk_time, vtk_grab, vtk_geometry, vtk_set_h = setup_vtk(
        args, scene, vtk, numpy_to_vtk, vtk_to_numpy, vtk_hs[0])
    vtk_runs = {}
    for i, sd in enumerate(vtk_hs):
        if i > 0:
            vtk_set_h(sd)
        ms, mapper_ms = vtk_time()
        img = vtk_grab()
        vtk_runs[sd] = {"ms": ms, "mapper_ms": mapper_ms, "rounds": [float(np.median(ms))],
                       "img": img}
        np.ascontiguousarray(img, dtype="<f4").tofile(
            args.out / ("vtk.f32" if i == 0 else f"vtk-sd{sd:g}.f32"))
    vtk_origin, vtk_in_use = vtk_geometry()
    ref_displayed = vtk_display_model(ref, vtk_origin, vtk_in_use)

    def vtk_round():
        for sd in vtk_hs:
            vtk_set_h(sd)
            more_ms, more_mapper_ms = vtk_time()
            vtk_runs[sd]["rounds"].append(float(np.median(more_ms)))
            vtk_runs[sd]["ms"] += more_ms
            vtk_runs[sd]["mapper_ms"] += more_mapper_ms

    # 3. volslice, same run; with --rounds > 1, VTK and volslice alternate and each keeps its
    # least disturbed round (the smallest median): the machine's cores are shared.
    runs = []
    by_run = {}
    for rnd in range(args.rounds if not args.skip_volslice else 0):
        if rnd > 0:
            vtk_round()
        run_export(args, ["--no-reference", "--time-method", args.methods,
                          "--sample-distance", args.sample_distances,
                          "--frames", str(args.frames)])
        runs = json.loads((args.out / "volslice-timing.json").read_text())["runs"]
        for r in runs:
            if r.get("available"):
                by_run.setdefault((r["method"], r["sample_distance"]), []).append(r["median_ms"])
    if not args.skip_volslice:
        # VTK once more after the last volslice round, so drift shows in its rounds.
        vtk_round()
    for sd in vtk_hs:
        print(f"VTK h={sd:g} round medians (ms): "
              + ", ".join(f"{m:.1f}" for m in vtk_runs[sd]["rounds"]))
    for r in runs:
        if r.get("available"):
            r["round_medians_ms"] = by_run[(r["method"], r["sample_distance"])]
            r["median_ms"] = min(r["round_medians_ms"])
    win.Finalize()
    for sd in vtk_hs:
        vtk_runs[sd]["median"] = min(vtk_runs[sd]["rounds"])

    def vtk_h_for(sd):
        return sd if sd in vtk_runs else vtk_hs[0]

    # 4. compare
    rows = []
    for sd in vtk_hs:
        v = vtk_runs[sd]
        rmse, mx = errors(v["img"], ref)
        rows.append({"method": "vtk-fixedpoint", "sample_distance": sd,
                     "median_ms": v["median"], "ratio": 1.0, "vtk_sample_distance": sd,
                     "rmse": rmse, "max_err": mx,
                     "timing": "wall time of Render()", "round_medians_ms": v["rounds"],
                     "mapper_median_ms": float(np.median(v["mapper_ms"])),
                     "centroid": centroid(v["img"])})
        rmse, mx = errors(v["img"], ref_displayed)
        rows.append({"method": "vtk-raycast-only", "sample_distance": sd,
                     "median_ms": v["median"], "ratio": 1.0, "vtk_sample_distance": sd,
                     "rmse": rmse, "max_err": mx,
                     "timing": "same frames; error vs the reference through VTK's display stretch",
                     "centroid": centroid(v["img"])})
    n_vtk_rows = len(rows)
    missing = []
    exact_ms = {r["sample_distance"]: r["median_ms"] for r in runs
                if r.get("available") and r["method"] == "raycast-exact"}
    for r in runs:
        if not r.get("available"):
            missing.append(f"{r['method']}: {r.get('reason', 'not available')}")
            continue
        img = read_rgba(args.out / r["file"], w, h)
        rmse, mx = errors(img, ref)
        vh = vtk_h_for(r["sample_distance"])
        exact = exact_ms.get(r["sample_distance"])
        rows.append({"method": r["method"], "sample_distance": r["sample_distance"],
                     "median_ms": r["median_ms"], "ratio": r["median_ms"] / vtk_runs[vh]["median"],
                     "vtk_sample_distance": vh,
                     "speedup_vs_exact": exact / r["median_ms"] if exact else None,
                     "rmse": rmse, "max_err": mx, "timing": r["timing"],
                     "round_medians_ms": r.get("round_medians_ms"),
                     "centroid": centroid(img)})
    rcx, rcy, rtot = centroid(ref)

    print()
    print(f"scene: {scene['phantom']} {scene['volume']['dims']} {scene['volume']['scalar_type']} "
          f"into {w}x{h}; reference: f64 CPU at h = {meta['sample_distance']}")
    print(f"reference brightness centroid ({rcx:.2f}, {rcy:.2f}) px, total {rtot:.1f}")
    hdr = (f"{'method':<16} {'h':>5} {'median ms':>10} {'vs VTK':>7} {'at h':>5} {'vs exact':>8} "
           f"{'RMSE':>9} {'max err':>8}  centroid (dx, dy), brightness")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        cx, cy, tot = r["centroid"]
        sp = r.get("speedup_vs_exact")
        sp = f"{sp:>7.2f}x" if sp else f"{'':>8}"
        print(f"{r['method']:<16} {r['sample_distance']:>5g} {r['median_ms']:>10.1f} {r['ratio']:>7.3f} "
              f"{r['vtk_sample_distance']:>5g} {sp} "
              f"{r['rmse']:>9.5f} {r['max_err']:>8.4f}  ({cx - rcx:+.2f}, {cy - rcy:+.2f}) "
              f"{tot / rtot if rtot else float('nan'):.3f}")
    for m in missing:
        print(f"(not timed) {m}")
    for r in rows[:n_vtk_rows:2]:
        print(f"VTK h={r['sample_distance']:g}: wall median {r['median_ms']:.1f} ms, its own "
              f"GetTimeToDraw median {r['mapper_median_ms']:.1f} ms")
    print("VTK's 8-bit readback: error floor ~0.002 max, ~0.0011 RMSE; 'vs VTK' is the ratio of "
          "median times to VTK's at the sample distance 'at h'; 'vs exact' the speedup over "
          "raycast-exact (no skipping, no early termination) at the same h")

    print("vtk-raycast-only: VTK's rays alone; its display step stretches the ray-cast image by "
          "n/(n-1) (see vtk_display_model), which is most of vtk-fixedpoint's error")
    best = {}
    for vtk_row in rows[:n_vtk_rows]:
        vtk_err, vtk_max = vtk_row["rmse"], vtk_row["max_err"]
        for what, pred in (("RMSE", lambda r: r["rmse"] <= vtk_err),
                           ("RMSE and max error",
                            lambda r: r["rmse"] <= vtk_err and r["max_err"] <= vtk_max)):
            ok = [r for r in rows[n_vtk_rows:] if pred(r)]
            label = f"{vtk_row['method']} h={vtk_row['sample_distance']:g}: {what}"
            if ok:
                b = min(ok, key=lambda r: r["median_ms"])
                best[label] = b
                print(f"fastest volslice run at {what} <= {label.split(':')[0]}'s: {b['method']} "
                      f"h={b['sample_distance']:g}, {b['median_ms']:.1f} ms, ratio {b['ratio']:.3f}")
            else:
                best[label] = None
                print(f"no volslice run reached {label.split(':')[0]}'s {what}")

    with open(args.out / "peer.csv", "w") as f:
        f.write("method,sample_distance,median_ms,ratio_to_vtk,vtk_sample_distance,"
                "speedup_vs_exact,rmse,max_err,timing\n")
        for r in rows:
            sp = r.get("speedup_vs_exact")
            f.write(f"{r['method']},{r['sample_distance']},{r['median_ms']:.3f},{r['ratio']:.4f},"
                    f"{r['vtk_sample_distance']},{'' if sp is None else f'{sp:.3f}'},"
                    f"{r['rmse']:.6f},{r['max_err']:.6f},{r['timing']}\n")
    summary = {"scene": {k: scene[k] for k in ("phantom", "size", "u8", "image")},
               "reference_sample_distance": meta["sample_distance"],
               "vtk_version": vtk.vtkVersion.GetVTKVersion(), "vtk_threads": args.threads,
               "vtk_frames_ms": {f"{h:g}": vtk_runs[h]["ms"] for h in vtk_hs},
               "vtk_display": {"origin": vtk_origin, "in_use": vtk_in_use}, "rows": rows, "not_timed": missing,
               "fastest_at_vtk_error": best,
               "vtk_median_ms": {f"{h:g}": vtk_runs[h]["median"] for h in vtk_hs},
               "load_average": os.getloadavg()}
    (args.out / "peer.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {args.out / 'peer.csv'} and {args.out / 'peer.json'}")


if __name__ == "__main__":
    main()
