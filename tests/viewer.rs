//! The interactive viewer: its quality drop while moving keeps brightness (headless, through
//! the viewer's own `VolumeView`), a label map's Labels section reaches the frame (a hidden
//! label's colour leaves it, a new colour changes it), and the window itself under Xvfb:
//! `volslice view --autotest` drags the volume, switches the method, enables a clipping plane
//! and a crop (which must cover fewer pixels), on a label map hides a label (fewer pixels
//! again) and writes a screenshot, which is checked for content.
//!
//! With a quality target: a choice of `quality::Chooser` sets the frames' step (times the
//! interaction factor while moving), classification and termination through `VolumeView`;
//! `volslice view --target-psnr DB --autotest` checks that its last frame took the step chosen
//! for the final scene; a bad target is refused before the window opens.
//!
//! Run with `cargo test --release --features viewer --test viewer` (or scripts/viewer_test.sh,
//! which installs Xvfb first); Cargo builds it only with the `viewer` feature.

mod common;

use common::harness::{self, cpu, gpu, note, Backend};

use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use volslice::scene::phantom::Phantom;
use volslice::viewer::{Settings, ViewFrame, ViewerMode, VolumeView, VIEWER_METHODS};
use volslice::{Camera, Scene};

fn mean_alpha(
    ctx: &volslice::gpu::GpuContext,
    view: &mut VolumeView,
    scene: &Scene,
    s: &Settings,
    moving: bool,
) -> (f64, ViewFrame) {
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    let vf = view.encode(scene, s, 64, 64, moving, &mut enc).unwrap();
    ctx.queue().submit([enc.finish()]);
    let img = view.target().unwrap().read(ctx).unwrap();
    let a = img.pixels().iter().map(|p| f64::from(p[3])).sum::<f64>() / img.pixels().len() as f64;
    (a, vf)
}

/// While the camera moves the viewer doubles the sample distance; opacity correction must
/// keep the frame's brightness. Mean alpha of a 64x64 frame at d and 2d, per method.
fn quality_drop_keeps_brightness(backend: &Backend) {
    let volume = Arc::new(Phantom::Sphere.volume(32).unwrap());
    let scene = Scene::new(volume, Phantom::Sphere.transfer_function())
        .with_camera(Camera::orbit(35.0, 25.0));
    let (backend, ctx) = (backend.name, &backend.ctx);
    let mut view = VolumeView::new(ctx).unwrap();
    for method in VIEWER_METHODS {
        let s = Settings {
            method,
            ..Settings::default()
        };
        let (still, f_still) = mean_alpha(ctx, &mut view, &scene, &s, false);
        let (moving, f_moving) = mean_alpha(ctx, &mut view, &scene, &s, true);
        let rel = (moving - still).abs() / still;
        note!(
            "{backend} {}: mean alpha {still:.5} at d = {:.3}, {moving:.5} at {:.3}, \
             relative change {rel:.2e}, slices {:?} -> {:?}",
            method.name(),
            f_still.sample_distance,
            f_moving.sample_distance,
            f_still.slices,
            f_moving.slices,
        );
        // The drop happened: twice the distance (and half the slices for the slicer
        // that reports them).
        assert!((f_moving.sample_distance / f_still.sample_distance - 2.0).abs() < 1e-12);
        if let (Some(a), Some(b)) = (f_still.slices, f_moving.slices) {
            assert!(b * 2 <= a + 2, "{a} -> {b} slices");
        }
        assert!(still > 0.05, "the sphere covers part of the frame: {still}");
        // Measured on lavapipe and llvmpipe GL alike: relative changes 2e-5 (raycast),
        // 6e-4 (axis), 9e-4 (view), the coarser quadrature of a smooth shell; without
        // opacity correction half the samples would absorb half as much. 5e-3 leaves room
        // for other drivers.
        assert!(
            rel < 5e-3,
            "{backend} {}: brightness jumps by {rel:.3}",
            method.name()
        );
    }
}

/// The panel's mode switch reaches the scene live: every viewer method draws each mode (the
/// projections and the isosurface differ from compositing and from one another), and
/// switching back restores the composite frame exactly.
fn mode_switch_is_live(backend: &Backend) {
    let volume = Arc::new(Phantom::Ct.volume(32).unwrap());
    let mut scene =
        Scene::new(volume, Phantom::Ct.transfer_function()).with_camera(Camera::orbit(35.0, 25.0));
    let ctx = &backend.ctx;
    let mut view = VolumeView::new(ctx).unwrap();
    for method in VIEWER_METHODS {
        let mut frames = Vec::new();
        for mode in ViewerMode::ALL.into_iter().chain([ViewerMode::Composite]) {
            let s = Settings {
                method,
                mode,
                ..Settings::default()
            };
            s.apply_to_scene(&mut scene).unwrap();
            assert_eq!(scene.mode().name(), mode.name());
            let mut enc = ctx.device().create_command_encoder(&Default::default());
            view.encode(&scene, &s, 48, 48, false, &mut enc).unwrap();
            ctx.queue().submit([enc.finish()]);
            frames.push(view.target().unwrap().read(ctx).unwrap());
        }
        let n = frames.len();
        for i in 0..n - 1 {
            for j in i + 1..n - 1 {
                assert_ne!(
                    frames[i].pixels(),
                    frames[j].pixels(),
                    "{} {}: {} and {} drew the same frame",
                    backend.name,
                    method.name(),
                    ViewerMode::ALL[i].name(),
                    ViewerMode::ALL[j].name()
                );
            }
        }
        assert_eq!(frames[0].pixels(), frames[n - 1].pixels());
    }
}

/// Pixels of a frame with alpha above 0.01.
fn covered(img: &volslice::Image) -> usize {
    img.pixels().iter().filter(|p| p[3] > 0.01).count()
}

/// The panel's clip section reaches the scene live: the clipping plane and the crop each cover
/// fewer pixels (both together fewer than either), every viewer method draws the settings'
/// crop exactly as a scene cropped by `Scene::with_crop` itself, switching both off restores
/// the first frame exactly, the crop is re-cut only when its region changes, and a region the
/// library refuses is an error naming the crop that leaves the scene as it was.
fn clip_and_crop_are_live(backend: &Backend) {
    use volslice::viewer::ClipControl;
    use volslice::VoxelBox;
    let volume = Arc::new(Phantom::Ct.volume(32).unwrap());
    let base_scene = Scene::new(volume.clone(), Phantom::Ct.transfer_function())
        .with_camera(Camera::orbit(35.0, 25.0));
    let mut scene = base_scene.clone();
    let ctx = &backend.ctx;
    let mut view = VolumeView::new(ctx).unwrap();
    let clip = ClipControl {
        enabled: true,
        ..ClipControl::default()
    }
    .with_normal(glam::DVec3::X)
    .unwrap();
    let crop = VoxelBox {
        lo: [0, 10, 0],
        hi: [32, 22, 32],
    };
    let mut draw = |scene: &Scene, s: &Settings| {
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        view.encode(scene, s, 48, 48, false, &mut enc).unwrap();
        ctx.queue().submit([enc.finish()]);
        view.target().unwrap().read(ctx).unwrap()
    };
    for method in VIEWER_METHODS {
        let base = Settings {
            method,
            ..Settings::default()
        };
        let cases = [
            ("none", ClipControl::default(), None),
            ("clip", clip, None),
            ("crop", ClipControl::default(), Some(crop)),
            ("both", clip, Some(crop)),
            ("none again", ClipControl::default(), None),
        ];
        let mut frames = Vec::new();
        for (label, clip, crop) in cases {
            let s = Settings { clip, crop, ..base };
            s.apply_to_scene(&mut scene).unwrap();
            assert_eq!(scene.crop(), crop, "{label}");
            assert_eq!(
                scene.clip_planes().len(),
                usize::from(clip.enabled),
                "{label}"
            );
            // The same settings again: the crop's volume is kept, not cut again.
            let held = scene.volume_arc().clone();
            s.apply_to_scene(&mut scene).unwrap();
            assert!(
                Arc::ptr_eq(&held, scene.volume_arc()),
                "{label}: cropped again"
            );
            frames.push(draw(&scene, &s));
            if let Some(region) = crop {
                // As a scene cropped (and cut) by the library directly.
                let direct = base_scene
                    .clone()
                    .with_crop(region)
                    .unwrap()
                    .with_clip_planes(clip.plane().unwrap().into_iter().collect())
                    .unwrap();
                let img = draw(&direct, &s);
                assert_eq!(
                    img.pixels(),
                    frames.last().unwrap().pixels(),
                    "{} {label}: the settings' crop differs from Scene::with_crop's",
                    method.name()
                );
            }
        }
        let n: Vec<usize> = frames.iter().map(covered).collect();
        note!(
            "{} {}: covered pixels none {}, clip {}, crop {}, both {}",
            backend.name,
            method.name(),
            n[0],
            n[1],
            n[2],
            n[3]
        );
        assert!(n[1] < n[0] && n[2] < n[0], "{}: {n:?}", method.name());
        assert!(n[3] < n[1] && n[3] < n[2], "{}: {n:?}", method.name());
        assert_eq!(frames[0].pixels(), frames[4].pixels(), "{}", method.name());
    }
    // A region past the volume: the crop's error, the scene untouched.
    let bad = Settings {
        crop: Some(VoxelBox {
            lo: [0, 0, 0],
            hi: [40, 32, 32],
        }),
        ..Settings::default()
    };
    let e = bad.apply_to_scene(&mut scene).unwrap_err().to_string();
    assert!(e.contains("crop"), "{e}");
    assert_eq!(scene.crop(), None);
}

/// A 24^3 `u8` label map: background 0, and two touching 16 x 8 x 16 blocks, label 4 at
/// y in 4..12 and label 7 at y in 12..20 (both x and z in 4..20).
fn two_blocks() -> volslice::Volume {
    let n = 24usize;
    let data = (0..n * n * n)
        .map(|i| {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            let inside = |c: usize| (4..20).contains(&c);
            match (inside(x) && inside(z), y) {
                (true, 4..=11) => 4,
                (true, 12..=19) => 7,
                _ => 0,
            }
        })
        .collect();
    volslice::Volume::new([24; 3], [1.0; 3], volslice::ScalarData::U8(data)).unwrap()
}

/// The largest value of channel `c` over a frame's pixels.
fn channel_max(img: &volslice::Image, c: usize) -> f32 {
    img.pixels().iter().map(|p| p[c]).fold(0.0, f32::max)
}

/// The Labels section's edits reach the frame, on every viewer method: with label 4 pure red
/// and label 7 pure blue, both show; hiding label 4 takes every trace of red out of the frame
/// (and covers fewer pixels); turning label 7 green takes the blue out and changes the frame;
/// undoing both restores the first frame exactly. A refused edit names the label and leaves
/// the table as it was.
fn labels_are_live(backend: &Backend) {
    use volslice::scene::labels::{LabelTable, VolumeKind};
    use volslice::viewer::LabelEditor;
    let volume = two_blocks().with_kind(VolumeKind::Labels).unwrap();
    let mut editor = LabelEditor::new(LabelTable::default_for(&volume).unwrap(), &volume);
    assert_eq!(editor.voxels(4), Some(16 * 8 * 16));
    assert_eq!(editor.voxels(0), Some(24 * 24 * 24 - 2 * 16 * 8 * 16));
    let values: Vec<(i64, bool)> = editor
        .table()
        .entries()
        .iter()
        .map(|e| (e.value, e.visible))
        .collect();
    assert_eq!(values, [(0, false), (4, true), (7, true)]);
    let (red, green, blue) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
    editor.set_color(4, red).unwrap();
    editor.set_color(7, blue).unwrap();
    let mut scene = Scene::new(volume, editor.table().transfer_function().unwrap())
        .with_camera(Camera::orbit(35.0, 25.0));
    let ctx = &backend.ctx;
    let mut view = VolumeView::new(ctx).unwrap();
    let mut draw = |scene: &Scene, s: &Settings| {
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        view.encode(scene, s, 48, 48, false, &mut enc).unwrap();
        ctx.queue().submit([enc.finish()]);
        view.target().unwrap().read(ctx).unwrap()
    };
    for method in VIEWER_METHODS {
        let s = Settings {
            method,
            ..Settings::default()
        };
        let name = format!("{} {}", backend.name, method.name());
        let both = draw(&scene, &s);
        editor.set_visible(4, false).unwrap();
        editor.apply(&mut scene).unwrap();
        let hidden = draw(&scene, &s);
        editor.set_color(7, green).unwrap();
        editor.apply(&mut scene).unwrap();
        let recoloured = draw(&scene, &s);
        editor.set_visible(4, true).unwrap();
        editor.set_color(7, blue).unwrap();
        editor.apply(&mut scene).unwrap();
        let restored = draw(&scene, &s);
        let [r, b, g] = [0, 2, 1].map(|c| [&both, &hidden, &recoloured].map(|i| channel_max(i, c)));
        note!(
            "{name}: max red {:.3} -> {:.3} hidden, max blue {:.3} -> {:.3} green (green \
             {:.3}); covered pixels {} -> {} hidden",
            r[0],
            r[1],
            b[1],
            b[2],
            g[2],
            covered(&both),
            covered(&hidden)
        );
        assert!(
            r[0] > 0.05 && b[0] > 0.05,
            "{name}: both labels show: {r:?} {b:?}"
        );
        assert!(
            r[1] < 1e-6 && b[1] > 0.05,
            "{name}: label 4 hidden: {r:?} {b:?}"
        );
        assert!(covered(&hidden) < covered(&both), "{name}");
        assert!(
            b[2] < 1e-6 && g[2] > 0.05,
            "{name}: label 7 green: {b:?} {g:?}"
        );
        assert_ne!(recoloured.pixels(), hidden.pixels(), "{name}");
        assert_eq!(restored.pixels(), both.pixels(), "{name}: undone");
    }
    let before = editor.clone();
    let e = editor.set_visible(5, false).unwrap_err().to_string();
    assert!(e.contains("label") && e.contains('5'), "{e}");
    assert!(editor.set_color(7, [1.5, 0.0, 0.0]).is_err());
    assert!(editor.set_opacity(7, f64::NAN).is_err());
    assert_eq!(editor, before);
}

/// The window opens at 85% of the screen, never below 800x520 where the screen has room (the
/// panel and a useful view), never past the screen, and 1024x640 where the screen is unknown.
fn window_size_suits_the_screen() {
    use volslice::viewer::window_size_for;
    assert_eq!(window_size_for(None), (1024, 640));
    assert_eq!(window_size_for(Some((1920, 1080))), (1632, 918));
    assert_eq!(window_size_for(Some((1280, 800))), (1088, 680));
    assert_eq!(window_size_for(Some((900, 600))), (800, 520));
    assert_eq!(window_size_for(Some((640, 480))), (640, 480));
    assert_eq!(window_size_for(Some((0, 0))), (1024, 640));
}

fn have(cmd: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {cmd} >/dev/null 2>&1")])
        .status()
        .is_ok_and(|s| s.success())
}

/// Checks a viewer screenshot: a volume region with varied, non-black pixels right of the
/// panel, and UI pixels (panel and text) in it.
fn check_screenshot(path: &Path) {
    let img = image::open(path).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    let lum = |x: u32, y: u32| {
        let p = img.get_pixel(x, y);
        (u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2])) / 3
    };
    // The panel is 270 points wide (1 pixel per point under Xvfb); the volume is to its right.
    let (panel, volume) = ((0..250, 0..h), (300..w, 0..h));
    let stats = |(xs, ys): (std::ops::Range<u32>, std::ops::Range<u32>)| {
        let (mut n, mut bright, mut sum, mut sum2) = (0u64, 0u64, 0f64, 0f64);
        let mut levels = std::collections::HashSet::new();
        for y in ys {
            for x in xs.clone() {
                let l = lum(x, y);
                n += 1;
                bright += u64::from(l > 60);
                sum += f64::from(l);
                sum2 += f64::from(l * l);
                levels.insert(l);
            }
        }
        let mean = sum / n as f64;
        (
            bright as f64 / n as f64,
            (sum2 / n as f64 - mean * mean).sqrt(),
            levels.len(),
        )
    };
    let (vb, vsd, vl) = stats(volume);
    let (pb, psd, pl) = stats(panel);
    note!(
        "screenshot {w}x{h}: volume region {:.1}% bright, sd {vsd:.1}, {vl} levels; \
         panel {:.1}% bright, sd {psd:.1}, {pl} levels",
        100.0 * vb,
        100.0 * pb
    );
    // Measured (48^3 CT phantom, 560x360, lavapipe and llvmpipe GL): the volume region is
    // 15.6 % bright with sd 83 and ~250 levels (8.2 %, sd 62, once the self-test's plane and
    // crop cut it); the panel 7.2 % bright, sd 30, ~190 levels.
    // The bounds only catch a black, uniform or UI-less window.
    assert!(
        vb > 0.03 && vsd > 10.0 && vl > 30,
        "volume region has no content"
    );
    assert!(
        pb > 0.01 && psd > 5.0 && pl > 10,
        "no UI in the panel region"
    );
}

/// Runs `volslice view ARGS --size 560x360 --autotest OUT` under Xvfb on the trial's backend
/// and returns its stdout and the screenshot's path (in `dir`); ignores the trial where the
/// viewer cannot start (no adapter for this backend, no display), fails it where the viewer
/// started and then failed its own checks.
fn run_autotest(backend: &Backend, dir: &Path, args: &[&str]) -> (String, std::path::PathBuf) {
    if !have("xvfb-run") || !have("Xvfb") {
        harness::ignore(
            "xvfb-run/Xvfb not installed (apt-get install xvfb xauth, or scripts/viewer_test.sh)",
        );
    }
    let name = backend.name;
    let out = dir.join(format!("viewer-{name}.png"));
    let start = std::time::Instant::now();
    let run = Command::new("timeout")
        .arg("300")
        .arg("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_volslice"))
        .arg("view")
        .args(args)
        .args(["--size", "560x360"])
        .arg("--autotest")
        .arg(&out)
        .env("WGPU_BACKEND", name)
        // A quality target's cost model comes from (or goes to) the trial's own cache.
        .env("VOLSLICE_CACHE_DIR", dir.join("cache"))
        .env("XDG_RUNTIME_DIR", dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&run.stderr);
    note!(
        "{name}: {:.1} s\n{stdout}{stderr}",
        start.elapsed().as_secs_f64()
    );
    assert!(
        !stderr.contains("unrecognized subcommand"),
        "{} was built without --features viewer (another build in a shared target dir may \
         have replaced it; scripts/viewer_test.sh uses its own target dir)",
        env!("CARGO_BIN_EXE_volslice")
    );
    if !run.status.success() {
        // No adapter for this backend, or no display: say so, but a viewer that started
        // and then failed its own checks is a failure.
        let started = stdout.contains("autotest:");
        let cannot_start =
            stderr.contains("no GPU adapter found") || stderr.contains("window system error");
        if !started && cannot_start {
            harness::ignore(format!(
                "{name}: the viewer could not start: {}",
                stderr.trim()
            ));
        }
        panic!("{name}: the viewer failed: {}", run.status);
    }
    assert!(stdout.contains("autotest:"), "{stdout}");
    assert!(stdout.contains("method raycast -> view"), "{stdout}");
    assert!(stdout.contains("covered pixels"), "{stdout}");
    (stdout, out)
}

/// Starts the viewer under Xvfb on the trial's backend, lets it drag the volume, switch the
/// method and enable the clipping plane and a crop (the viewer fails itself unless they reach
/// the scene and cover fewer pixels, or when the library refuses one), and checks the
/// screenshot it writes.
fn window_autotest_under_xvfb(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--phantom", "ct", "--phantom-size", "48"];
    let (_, out) = run_autotest(backend, dir.path(), &args);
    check_screenshot(&out);
}

/// The same on a label map read from a NRRD file (taken for one by `--labels auto`): the
/// viewer also hides its first visible label through the Labels section (it fails itself
/// unless the label leaves the transfer function and the frame covers fewer pixels).
fn label_window_autotest_under_xvfb(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let nrrd = dir.path().join("blocks.nrrd");
    let v = two_blocks();
    let mut bytes =
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 24 24 24\nencoding: raw\n\n".to_vec();
    bytes.extend((0..v.voxel_count()).map(|i| v.data().get(i) as u8));
    std::fs::write(&nrrd, bytes).unwrap();
    let path = nrrd.to_str().unwrap();
    let (stdout, out) = run_autotest(backend, dir.path(), &["--volume", path]);
    assert!(
        stdout.contains("label map of 3 labels, label 4 hidden"),
        "{stdout}"
    );
    // The panel shows the Labels section; the screenshot has UI and some volume.
    let img = image::open(&out).unwrap().to_rgb8();
    let lit = img.pixels().filter(|p| p.0.iter().any(|&c| c > 40)).count();
    assert!(lit > 1000, "{lit} lit pixels");
}

/// The self-test on an OME-Zarr store (written by `io::write_ome_zarr`): the viewer reads
/// the level its window needs whole (`--lod-error 10`: level 1 of 48^3 at this window), and
/// zoomed in 3x the still view reads and draws level 0's window (the self-test fails
/// otherwise); the frame shows the volume.
fn zarr_window_autotest_under_xvfb(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("ct.ome.zarr");
    let options = volslice::io::ZarrWriteOptions {
        chunk: 16,
        max_levels: 3,
    };
    volslice::io::write_ome_zarr(&Phantom::Ct.volume(48).unwrap(), &store, options).unwrap();
    let path = store.to_str().unwrap();
    let (stdout, out) = run_autotest(
        backend,
        dir.path(),
        &["--volume", path, "--lod-error", "10"],
    );
    assert!(
        stdout.contains("zoomed 3x, level 0 of 3, the view's window"),
        "{stdout}"
    );
    check_screenshot(&out);
}

/// One frame of `scene` through the viewer's `VolumeView` at 96x96 (ray casting, defaults).
fn view_frame(
    ctx: &volslice::gpu::GpuContext,
    view: &mut VolumeView,
    scene: &Scene,
) -> volslice::Image {
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    view.encode(scene, &Settings::default(), 96, 96, false, &mut enc)
        .unwrap();
    ctx.queue().submit([enc.finish()]);
    view.target().unwrap().read(ctx).unwrap()
}

/// Progressive level of detail: an OME-Zarr store whose fitted view takes level 1 whole,
/// zoomed in 3x along an axis. A moving frame draws level 1; a still frame starts reading the finer level's
/// window on the refiner's thread (which wakes the window when done) and then draws it: a
/// window of level 0, smaller than the level, whose image matches level 0 read whole (PSNR
/// over 50 dB: the same samples, only the texture's extent differs) and is closer to it than
/// level 1's. The detail follows the scene's transfer function, and the renderers of both
/// volumes are kept (no upload when they alternate).
fn a_still_zoomed_view_refines_to_a_finer_level(backend: &Backend) {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use volslice::io::lod::{LevelOfDetail, LodStore};
    use volslice::measure::metrics::compare_all;
    use volslice::viewer::{LodSource, Orbit, Refinement, Refiner};
    let (name, ctx) = (backend.name, &backend.ctx);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ct.ome.zarr");
    let ct = Phantom::Ct.volume(64).unwrap();
    let options = volslice::io::ZarrWriteOptions {
        chunk: 16,
        max_levels: 3,
    };
    volslice::io::write_ome_zarr(&ct, &path, options).unwrap();
    let store = LodStore::open(&path).unwrap();
    let size = (96, 96);
    // Along an axis, so that the view's window is a third of the box across (an oblique
    // view's axis-aligned window spans more of it).
    let fitted = Camera::orbit(0.0, 0.0);
    // Two pixels a voxel: level 1 fits the fitted view (level 0's voxels span 0.87 px).
    let lod = LevelOfDetail {
        max_voxel_px: 2.0,
        cpu_budget: 1 << 30,
        view_window: false,
    };
    let base_plan = store.plan(&fitted, size, None, lod).unwrap();
    assert_eq!(base_plan.level, 1, "{}", base_plan.describe());
    let selection = volslice::io::ZarrSelection::default();
    let level1 = store.read(selection, &base_plan).unwrap();
    let tf = Phantom::Ct.transfer_function();
    let mut base = base_plan.scene(level1, tf.clone()).unwrap();
    let mut orbit = Orbit::from_camera(&fitted);
    orbit.zoom = 3.0;
    base.camera = orbit.camera(
        &fitted,
        base.whole_volume().bounding_radius(),
        size.0,
        size.1,
    );

    let woken = Arc::new(AtomicUsize::new(0));
    let w = woken.clone();
    let source = LodSource {
        store,
        selection,
        lod,
        base: base_plan,
        gpu_budget: volslice::viewer::DEFAULT_DETAIL_GPU_BUDGET,
    };
    let mut refiner = Refiner::new(source, move || {
        w.fetch_add(1, Ordering::SeqCst);
    });
    assert!(refiner.frame(&base, size, false).is_none());
    assert_eq!(refiner.last(), &Refinement::Base);
    let start = std::time::Instant::now();
    let detail = loop {
        if let Some(d) = refiner.frame(&base, size, true) {
            break d.clone();
        }
        assert!(
            matches!(refiner.last(), Refinement::Reading),
            "{name}: {:?}",
            refiner.last()
        );
        assert!(start.elapsed().as_secs() < 60, "{name}: no detail in 60 s");
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    assert_eq!(
        woken.load(Ordering::SeqCst),
        1,
        "{name}: the read woke the window once"
    );
    note!("{name}: {}", refiner.describe());
    let held = detail.volume().dims();
    assert!(
        held.iter().product::<u32>() < 64 * 64 * 64 / 2,
        "{name}: the detail holds {held:?} of level 0's 64^3"
    );
    assert_eq!(detail.whole_volume().dims(), [64; 3], "{name}");
    // Moving again: the whole level.
    assert!(refiner.frame(&base, size, false).is_none());

    let mut view = VolumeView::new(ctx).unwrap();
    let finest = Scene::new(
        Arc::new(ct),
        tf.clone()
            .with_opacity_unit_distance(Some(base.opacity_unit_distance()))
            .unwrap(),
    )
    .with_camera(base.camera);
    let truth = view_frame(ctx, &mut view, &finest);
    let coarse = view_frame(ctx, &mut view, &base);
    let fine = view_frame(ctx, &mut view, &detail);
    let (c, f) = (
        compare_all(&coarse, &truth).unwrap().psnr_rgba(),
        compare_all(&fine, &truth).unwrap().psnr_rgba(),
    );
    note!("{name}: against level 0 whole: level 1 {c:.1} dB, the detail {f:.1} dB");
    assert!(
        f > 50.0 && f > c + 3.0,
        "{name}: level 1 {c:.1} dB, detail {f:.1} dB"
    );
    assert_eq!(view.kept_renderers(), 2, "{name}");

    // The detail follows the scene's transfer function.
    let (lo, hi) = base.volume().value_range();
    let brighter = volslice::TransferFunction::ramp(lo, hi, 0.3).unwrap();
    base.set_transfer_function(brighter.clone());
    let d = refiner
        .frame(&base, size, true)
        .expect("the same view keeps its detail");
    assert_eq!(
        d.transfer_function().points(),
        brighter.points(),
        "{name}: the detail's transfer function"
    );
}

/// A quality target's choice reaches the frames through the viewer's own `VolumeView`: the
/// chosen step, classification and termination for the selected method (a choice for another
/// method is not used), the step times the interaction factor while moving. The choice is
/// `quality::Chooser`'s over the settings' candidates, with the probes' options the frames'.
fn a_target_choice_sets_the_frames(backend: &Backend) {
    use volslice::quality::Chooser;
    use volslice::viewer::Aimed;
    let volume = Arc::new(Phantom::Sphere.volume(32).unwrap());
    let scene = Scene::new(volume, Phantom::Sphere.transfer_function())
        .with_camera(Camera::orbit(35.0, 25.0));
    let ctx = &backend.ctx;
    let voxel = scene.volume().min_spacing();
    let mut view = VolumeView::new(ctx).unwrap();
    for method in VIEWER_METHODS {
        let s = Settings {
            method,
            target_psnr_db: Some(40.0),
            ..Settings::default()
        };
        let (methods, classifications) = s.aim_candidates(&scene).unwrap();
        assert_eq!(methods, [method]);
        let model = common::fixtures::cost_model(ctx, |_, _| false);
        let mut chooser = Chooser::new(ctx, model, s.options());
        let target = s.target_rmse().unwrap().unwrap();
        let choice = chooser
            .choose(
                &scene,
                &volslice::FrameSpec::new(64, 64),
                target,
                &methods,
                &classifications,
            )
            .unwrap();
        let a = Aimed::from_choice(&choice, voxel);
        assert_eq!(a.method, method);
        assert!(a.estimated_rmse <= target, "{a:?}");
        let mut draw = |aimed: Option<&Aimed>, moving: bool| {
            let mut enc = ctx.device().create_command_encoder(&Default::default());
            let vf = view
                .encode_aimed(&scene, &s, aimed, 64, 64, moving, &mut enc)
                .unwrap();
            ctx.queue().submit([enc.finish()]);
            vf
        };
        let still = draw(Some(&a), false);
        let moving = draw(Some(&a), true);
        note!(
            "{} {}: {} at {:.3} voxel, termination {}, estimated RMSE {:.2e} (order {:.2}); \
             moving at {:.3} voxel, error about {:.1e}",
            backend.name,
            method.name(),
            a.classification.name(),
            a.step_voxels,
            a.termination,
            a.estimated_rmse,
            a.order,
            moving.sample_distance / voxel,
            a.relaxed_error(s.interaction_factor)
        );
        assert!((still.sample_distance / voxel - a.step_voxels).abs() < 1e-9);
        assert!(
            (moving.sample_distance / still.sample_distance - s.interaction_factor).abs() < 1e-12
        );
        assert_eq!(
            s.frame_config(Some(&a)),
            choice.config(&s.options()),
            "{}: the frames' options are the probes'",
            method.name()
        );
        // A choice for another method: the explicit step.
        let other = Aimed {
            method: VIEWER_METHODS[(VIEWER_METHODS.iter().position(|&m| m == method).unwrap() + 1)
                % VIEWER_METHODS.len()],
            ..a
        };
        let explicit = draw(Some(&other), false);
        assert!((explicit.sample_distance / voxel - s.sample_distance_voxels).abs() < 1e-12);
    }
}

/// `volslice view --target-psnr` is checked before the scene loads or a window opens: out
/// of range, not finite, not a number.
fn view_refuses_a_bad_target() {
    for (value, needle) in [
        ("300", "target-psnr"),
        ("5", "outside"),
        ("-20", "target-psnr"),
        ("nan", "not finite"),
        ("loud", "--target-psnr"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_volslice"))
            .args(["view", "--phantom", "sphere", "--target-psnr", value])
            .env("DISPLAY", "")
            .env("WAYLAND_DISPLAY", "")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{value} succeeded");
        assert!(err.contains(needle), "{value}: {err}");
        assert!(!err.contains("panicked"), "{value} panicked: {err}");
        assert!(
            !err.contains("volslice view:"),
            "{value} loaded the scene first: {err}"
        );
    }
}

/// The window self-test with the quality target on (`--target-psnr 40`, the cost model
/// written to the trial's cache for this adapter so that it does not calibrate where the
/// viewer picks the same adapter): the viewer fails itself unless the last outcome was made
/// for the final scene and its last frame took the chosen step.
fn target_window_autotest_under_xvfb(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let model = common::fixtures::cost_model(&backend.ctx, |_, _| false);
    common::fixtures::write_cost_model(&dir.path().join("cache"), &backend.ctx, &model);
    let args = [
        "--phantom",
        "ct",
        "--phantom-size",
        "48",
        "--target-psnr",
        "40",
    ];
    let (stdout, out) = run_autotest(backend, dir.path(), &args);
    assert!(
        stdout.contains("autotest: target 40.0 dB: view "),
        "{stdout}"
    );
    check_screenshot(&out);
}

fn main() -> std::process::ExitCode {
    harness::run(vec![
        gpu!(quality_drop_keeps_brightness),
        gpu!(mode_switch_is_live),
        gpu!(a_target_choice_sets_the_frames),
        cpu!(view_refuses_a_bad_target),
        gpu!(clip_and_crop_are_live),
        gpu!(labels_are_live),
        cpu!(window_size_suits_the_screen),
        gpu!(window_autotest_under_xvfb),
        gpu!(label_window_autotest_under_xvfb),
        gpu!(zarr_window_autotest_under_xvfb),
        gpu!(a_still_zoomed_view_refines_to_a_finer_level),
        gpu!(target_window_autotest_under_xvfb),
    ])
}
