//! Level of detail on a volume larger than memory (issue 36): writes a synthetic u16 OME-Zarr
//! store (default 4096 x 4096 x 2048, 32 GiB of samples, compressible: a sphere of smooth
//! values in zeros), then renders it with the `volslice` binary at 512x512 for every GPU
//! method under a 2 GiB CPU and a 512 MiB GPU budget at the defaults (`--lod-error 1`),
//! quoting the level read, peak RSS, first-frame and warm-frame times; and on a centred
//! 1024^3 crop (where level 0 fits) LOD against `--lod-error 0`: PSNR and the frame-time ratio.
//!
//! ```text
//! cargo build --release && cargo run --release --example lod -- [--dims 4096x4096x2048] [--dir /tmp/volslice-lod]
//! ```
//! The store is kept in `--dir` and reused by a later run with the same dims; `--skip-fit`
//! measures the crop alone; `--levels` measures parts from several levels in one frame
//! against one level, at a perspective view with depth (`--dims 256x256x256` for a quick run).

mod common;
use common::{flag, value};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use volslice::io::{write_ome_zarr_from, VolumeInfo, ZarrWriteOptions};
use volslice::scene::labels::VolumeKind;
use volslice::scene::volume::{ScalarData, ScalarType, VoxelBox};

/// The synthetic field: inside a sphere of 0.45 of the shortest side, a separable smooth sum
/// (three 1D tables) quantized to steps of 64; zero outside.
fn writer(dims: [u32; 3]) -> impl FnMut(VoxelBox) -> volslice::Result<ScalarData> {
    let c = dims.map(|n| f64::from(n) * 0.5);
    let r = 0.45 * f64::from(*dims.iter().min().unwrap());
    let tables: Vec<(Vec<f64>, Vec<f64>)> = (0..3)
        .map(|a| {
            (0..dims[a])
                .map(|i| {
                    let u = (f64::from(i) + 0.5 - c[a]) / r;
                    let f = 20000.0 * (0.5 + 0.5 * (3.0 * u + a as f64).sin()) / 3.0;
                    (f, u * u)
                })
                .unzip()
        })
        .collect();
    move |w: VoxelBox| {
        let mut out = Vec::with_capacity(w.voxel_count() as usize);
        for z in w.lo[2]..w.hi[2] {
            let (fz, qz) = (tables[2].0[z as usize], tables[2].1[z as usize]);
            for y in w.lo[1]..w.hi[1] {
                let (fy, qy) = (tables[1].0[y as usize], tables[1].1[y as usize]);
                for x in w.lo[0]..w.hi[0] {
                    let (fx, qx) = (tables[0].0[x as usize], tables[0].1[x as usize]);
                    let v = if qx + qy + qz <= 1.0 {
                        (((fx + fy + fz) as u16) & !63).max(64)
                    } else {
                        0
                    };
                    out.push(v);
                }
            }
        }
        Ok(ScalarData::U16(out))
    }
}

/// One `volslice render` run (512x512 unless `extra` names a --size): its --stats JSON and
/// image.
fn render(bin: &Path, store: &Path, dir: &Path, name: &str, extra: &[&str]) -> serde_json::Value {
    let stats = dir.join(format!("{name}.json"));
    let out = dir.join(format!("{name}.exr"));
    let status = Command::new(bin)
        .args(["render", "--volume"])
        .arg(store)
        .args(if extra.contains(&"--size") {
            &[][..]
        } else {
            &["--size", "512x512"][..]
        })
        .args(["--frames", "3", "--stats"])
        .arg(&stats)
        .arg("--out")
        .arg(&out)
        .args(extra)
        .status()
        .expect("volslice runs");
    assert!(status.success(), "volslice render {name} failed");
    serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap()
}

fn main() {
    let dims: Vec<u32> = value("--dims")
        .unwrap_or_else(|| "4096x4096x2048".into())
        .split('x')
        .map(|s| s.parse().expect("--dims WxHxD"))
        .collect();
    let dims = [dims[0], dims[1], dims[2]];
    let dir = PathBuf::from(value("--dir").unwrap_or_else(|| "/tmp/volslice-lod".into()));
    std::fs::create_dir_all(&dir).unwrap();
    let store = dir.join(format!(
        "synthetic-{}x{}x{}.ome.zarr",
        dims[0], dims[1], dims[2]
    ));
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("volslice");
    assert!(
        bin.is_file(),
        "build the binary first: cargo build --release ({} is missing)",
        bin.display()
    );
    let gib = dims.iter().map(|&n| n as f64).product::<f64>() * 2.0 / (1u64 << 30) as f64;
    if !store.exists() {
        let info = VolumeInfo {
            dims,
            spacing: [1.0; 3],
            scalar_type: ScalarType::U16,
            orientation: None,
        };
        let t = Instant::now();
        let written = write_ome_zarr_from(
            &info,
            VolumeKind::Scalar,
            writer(dims),
            &store,
            ZarrWriteOptions::default(),
            |_, _| {},
        )
        .unwrap();
        let on_disk: u64 = walk(&store);
        println!(
            "wrote {} ({gib:.1} GiB of samples, {} levels, {:.2} GiB on disk) in {:.0} s",
            store.display(),
            written.levels.len(),
            on_disk as f64 / (1u64 << 30) as f64,
            t.elapsed().as_secs_f64()
        );
    }
    if flag("--levels") {
        levels(&bin, &store, &dir, dims);
        return;
    }
    let skip_fit = flag("--skip-fit");
    if !skip_fit {
        println!("| method | level read | voxel on screen | window MiB | peak RSS MiB | first frame ms | warm frame ms (wall, median of 3) |");
        println!("|---|---|---|---|---|---|---|");
        let budgets = ["--cpu-memory-budget", "2048", "--gpu-memory-budget", "512"];
        for m in ["raycast", "axis", "view"] {
            let mut extra = vec!["--method", m];
            extra.extend(budgets);
            let s = render(&bin, &store, &dir, &format!("fit-{m}"), &extra);
            let lod = &s["lod"];
            println!(
                "| {m} | {} of {} | {:.2} px | {:.0} | {:.0} | {:.0} | {:.1} |",
                lod["level"],
                lod["levels"],
                lod["voxel_px"].as_f64().unwrap(),
                lod["bytes"].as_f64().unwrap() / (1u64 << 20) as f64,
                s["peak_rss_bytes"].as_f64().unwrap_or(f64::NAN) / (1u64 << 20) as f64,
                s["first_frame_ms"].as_f64().unwrap(),
                s["wall_ms_median"].as_f64().unwrap(),
            );
        }
    }
    // A centred crop of at most 1024 per side, fitted to the view: LOD against level 0.
    let side = dims.map(|n| n.min(1024));
    let lo = [0, 1, 2].map(|a| (dims[a] - side[a]) / 2);
    let crop = format!(
        "{}:{},{}:{},{}:{}",
        lo[0],
        lo[0] + side[0],
        lo[1],
        lo[1] + side[1],
        lo[2],
        lo[2] + side[2]
    );
    // Seen two ways: by the camera fitted to the whole volume (the crop small on screen,
    // zoomed out), and by a perspective camera whose distance fits the crop's bounding sphere
    // (fov 40: the crop fills the view).
    let r = 0.5
        * side
            .map(f64::from)
            .iter()
            .map(|x| x * x)
            .sum::<f64>()
            .sqrt();
    let t = 20f64.to_radians().tan();
    let fill = format!("{:.1}", r * (1.0 + t * t).sqrt() / t);
    let views: [(&str, Vec<&str>); 2] = [
        ("fitted to the whole volume", vec![]),
        (
            "perspective, filling the view",
            vec![
                "--projection",
                "perspective",
                "--fov",
                "40",
                "--distance",
                &fill,
            ],
        ),
    ];
    for (i, (what, view)) in views.iter().enumerate() {
        println!(
            "\ncrop {crop} ({}x{}x{}), 512x512, {what}:",
            side[0], side[1], side[2]
        );
        println!("| method | level at --lod-error 1 | PSNR vs --lod-error 0 (dB) | LOD frame ms | level 0 frame ms | ratio |");
        println!("|---|---|---|---|---|---|");
        for m in ["raycast", "axis", "view"] {
            let mut extra = vec![
                "--method",
                m,
                "--crop",
                &crop,
                "--gpu-memory-budget",
                "4096",
            ];
            extra.extend(view.iter().copied());
            let full = {
                // Level 0 of the crop: 2 GiB of u16 at 1024^3.
                let mut extra0 = extra.clone();
                extra0.extend(["--lod-error", "0", "--cpu-memory-budget", "8192"]);
                render(&bin, &store, &dir, &format!("crop{i}-full-{m}"), &extra0)
            };
            extra.extend(["--cpu-memory-budget", "2048"]);
            let lod = render(&bin, &store, &dir, &format!("crop{i}-lod-{m}"), &extra);
            let read = |n: &str| {
                volslice::io::output::read_exr(dir.join(format!("crop{i}-{n}-{m}.exr"))).unwrap()
            };
            let metrics =
                volslice::measure::metrics::compare_all(&read("full"), &read("lod")).unwrap();
            let (tl, tf) = (
                lod["wall_ms_median"].as_f64().unwrap(),
                full["wall_ms_median"].as_f64().unwrap(),
            );
            println!(
                "| {m} | {} ({:.2} px) | {:.1} | {tl:.1} | {tf:.1} | {:.2} |",
                lod["lod"]["level"],
                lod["lod"]["voxel_px"].as_f64().unwrap(),
                metrics.psnr_rgba(),
                tf / tl
            );
        }
    }
}

/// `--levels`: one perspective view with depth (60 degrees, the eye 0.78 of the longest side
/// from the centre, 128x128), every method: one level and parts from several
/// (`--lod-levels one|mixed`) with an ample budget, then with a budget between what the parts
/// and one level need (`one` takes a coarser level there, the default `auto` draws parts);
/// each image's PSNR against `--lod-error 0`, the bytes read and the frame times.
fn levels(bin: &Path, store: &Path, dir: &Path, dims: [u32; 3]) {
    let distance = format!("{:.1}", 0.78 * f64::from(*dims.iter().max().unwrap()));
    let view = [
        "--projection",
        "perspective",
        "--fov",
        "60",
        "--distance",
        &distance,
        "--azimuth",
        "0",
        "--elevation",
        "0",
        "--size",
        "128x128",
    ];
    println!("perspective view from {distance}, 128x128:");
    println!("| method | run | levels read | MiB read | PSNR vs --lod-error 0 (dB) | warm frame ms (wall) | GPU ms |");
    println!("|---|---|---|---|---|---|---|");
    let mib = |b: &serde_json::Value| b.as_f64().unwrap_or(f64::NAN) / (1u64 << 20) as f64;
    for m in ["raycast", "axis", "view"] {
        let run = |name: &str, extra: &[&str]| {
            let mut args = vec!["--method", m];
            args.extend(view);
            args.extend(extra);
            render(bin, store, dir, &format!("levels-{m}-{name}"), &args)
        };
        // The truth: level 0 whole.
        run("full", &["--lod-error", "0"]);
        let mixed = run("mixed", &["--lod-levels", "mixed"]);
        let (parts, single) = (
            mixed["levels"]["bytes"].as_u64().unwrap_or(0),
            mixed["levels"]["single"]["bytes"].as_u64().unwrap_or(0),
        );
        let budget = (parts + single).div_ceil(2).div_ceil(1 << 20).to_string();
        let rows = [
            ("one, ample budget", run("one", &["--lod-levels", "one"])),
            ("mixed, ample budget", mixed.clone()),
            (
                "one, budget between",
                run(
                    "one-tight",
                    &["--lod-levels", "one", "--cpu-memory-budget", &budget],
                ),
            ),
            (
                "auto (default), budget between",
                run("auto-tight", &["--cpu-memory-budget", &budget]),
            ),
        ];
        let names = ["one", "mixed", "one-tight", "auto-tight"];
        let truth =
            volslice::io::output::read_exr(dir.join(format!("levels-{m}-full.exr"))).unwrap();
        for ((what, s), n) in rows.iter().zip(names) {
            let image =
                volslice::io::output::read_exr(dir.join(format!("levels-{m}-{n}.exr"))).unwrap();
            let psnr = volslice::measure::metrics::compare_all(&truth, &image)
                .unwrap()
                .psnr_rgba();
            let (read, bytes) = match s["levels"]["parts"].as_array() {
                Some(parts) => {
                    let mut l: Vec<u64> =
                        parts.iter().filter_map(|p| p["level"].as_u64()).collect();
                    l.dedup();
                    (format!("parts of {l:?}"), mib(&s["levels"]["bytes"]))
                }
                None => (
                    format!("level {}", s["lod"]["level"]),
                    mib(&s["lod"]["bytes"]),
                ),
            };
            println!(
                "| {m} | {what}{} | {read} | {bytes:.1} | {psnr:.1} | {:.1} | {:.1} |",
                if n.ends_with("tight") {
                    format!(" ({budget} MiB)")
                } else {
                    String::new()
                },
                s["wall_ms_median"].as_f64().unwrap_or(f64::NAN),
                s["gpu_ms_median"].as_f64().unwrap_or(f64::NAN),
            );
        }
    }
}

/// Bytes of the files under `path`.
fn walk(path: &Path) -> u64 {
    std::fs::read_dir(path)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| {
                    let p = e.path();
                    if p.is_dir() {
                        walk(&p)
                    } else {
                        e.metadata().map_or(0, |m| m.len())
                    }
                })
                .sum()
        })
        .unwrap_or(0)
}
