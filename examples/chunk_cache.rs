//! What `LodStore`'s chunk cache saves a viewer (issue 36): the windows of a zoomed view
//! turning in steps of a few degrees, as the viewer reads them when the camera stops, each
//! read from the store alone and through a cache of decoded chunks. Prints each view's level,
//! window and both read times, then their medians; the windows are checked equal.
//!
//! ```text
//! cargo run --release --example chunk_cache -- STORE.ome.zarr [--size 800x520] [--zoom 3] [--cache-mib 4096] [--views 6] [--step 5]
//! ```
//! `examples/lod.rs` writes a store larger than memory to use here.

mod common;
use common::{num, value};

use std::time::{Duration, Instant};

use volslice::io::lod::{LevelOfDetail, LodStore};
use volslice::io::ZarrSelection;
use volslice::scene::camera::Projection;
use volslice::Camera;

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn main() -> volslice::Result<()> {
    let Some(path) = std::env::args().nth(1).filter(|a| !a.starts_with("--")) else {
        eprintln!("usage: chunk_cache STORE.ome.zarr [--size WxH] [--zoom Z] [--cache-mib M] [--views N] [--step DEG]");
        std::process::exit(2);
    };
    let size = value("--size").unwrap_or_else(|| "800x520".into());
    let Some((w, h)) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
    else {
        eprintln!("--size {size:?}: give WxH");
        std::process::exit(2);
    };
    let zoom: f64 = num("--zoom", 3.0);
    let cache_mib: u64 = num("--cache-mib", 4096);
    let views: u32 = num("--views", 6);
    let step: f64 = num("--step", 5.0);
    let plain = LodStore::open(&path)?;
    let cached = LodStore::open(&path)?.with_chunk_cache(cache_mib << 20);
    let d0 = plain.levels()[0];
    let lod = LevelOfDetail {
        max_voxel_px: 1.0,
        cpu_budget: 1 << 30,
        view_window: true,
    };
    // The fitted view's height over level 0's box, zoomed.
    let radius = {
        let info = volslice::io::read_volume_info(&path)?;
        0.5 * (glam::DVec3::from_array(d0.map(f64::from)) * glam::DVec3::from_array(info.spacing))
            .length()
    };
    let (mut t_plain, mut t_cached) = (Vec::new(), Vec::new());
    let selection = ZarrSelection::default();
    for i in 0..views {
        let mut camera = Camera::orbit(30.0 + step * f64::from(i), 20.0);
        camera.projection = Projection::Orthographic {
            height: Some(2.0 * radius / zoom),
        };
        let plan = plain.plan(&camera, (w, h), None, lod)?;
        let t = Instant::now();
        let a = plain.read(selection, &plan)?;
        let tp = t.elapsed();
        let t = Instant::now();
        let b = cached.read(selection, &plan)?;
        let tc = t.elapsed();
        if a.data() != b.data() {
            eprintln!("view {i}: the cached read differs from the store's");
            std::process::exit(1);
        }
        println!(
            "view {i} (azimuth {:.0}): level {} window {} ({:.1} MiB): store {:.3} s, through the cache {:.3} s ({} chunks held)",
            30.0 + step * f64::from(i),
            plan.level,
            plan.window,
            plan.bytes as f64 / (1u64 << 20) as f64,
            tp.as_secs_f64(),
            tc.as_secs_f64(),
            cached.cached_chunks().map_or(0, |c| c.1)
        );
        t_plain.push(tp);
        if i > 0 {
            t_cached.push(tc);
        }
    }
    if !t_cached.is_empty() {
        let (p, c) = (median(t_plain), median(t_cached));
        println!(
            "median read: store {:.3} s; through the cache after the first view {:.3} s ({:.1}x)",
            p.as_secs_f64(),
            c.as_secs_f64(),
            p.as_secs_f64() / c.as_secs_f64()
        );
    }
    Ok(())
}
