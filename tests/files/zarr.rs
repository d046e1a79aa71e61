//! OME-Zarr (issue 36): a store written by the Python `ome-zarr` package (NGFF v0.4 on Zarr
//! v2, tests/data/make_ome_zarr.py) and one written by `io::write_ome_zarr` (v0.5 on Zarr v3)
//! read back equal to their sources; the metadata agrees with what was written; bad stores
//! and selections are refused by name.

use std::path::PathBuf;

use crate::common::harness::{cpu, Test};

use volslice::io::{
    read_ome_zarr, read_ome_zarr_info, read_volume, read_volume_info, read_volume_window,
    write_ome_zarr, ZarrSelection, ZarrWriteOptions,
};
use volslice::scene::labels::VolumeKind;
use volslice::{ScalarData, Volume, VoxelBox};

fn v04_store() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/ome_zarr_v04.zarr")
}

/// The Python package's store: 2 channels of 12 x 10 x 8 u16, sample 1000 c + 100 z + 10 y + x,
/// zstd-compressed chunks of 1 x 4 x 5 x 6, three levels halved in y and x.
fn python_v04_store_reads_back() {
    let info = read_ome_zarr_info(v04_store()).unwrap();
    assert_eq!(info.version, "0.4");
    assert_eq!(info.zarr_format, 2);
    let names: Vec<&str> = info.axes.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["c", "z", "y", "x"]);
    assert_eq!(info.levels.len(), 3);
    assert_eq!(info.levels[0].shape, [2, 8, 10, 12]);
    assert_eq!(info.levels[0].chunk_shape, [1, 4, 5, 6]);
    assert_eq!(info.levels[0].data_type, "uint16");
    assert_eq!(info.levels[0].bytes, 2 * 8 * 10 * 12 * 2);
    assert_eq!(info.levels[1].scale, [1.0, 1.0, 2.0, 2.0]);
    for c in 0..2u64 {
        let v = read_ome_zarr(
            v04_store(),
            ZarrSelection {
                channel: c,
                ..ZarrSelection::default()
            },
        )
        .unwrap();
        assert_eq!(v.dims(), [12, 10, 8]);
        let ScalarData::U16(samples) = v.data() else {
            panic!("{:?}", v.data().scalar_type());
        };
        for z in 0..8u32 {
            for y in 0..10u32 {
                for x in 0..12u32 {
                    let want = 1000 * c as u32 + 100 * z + 10 * y + x;
                    let got = samples[(x + 12 * (y + 10 * z)) as usize];
                    assert_eq!(u32::from(got), want, "channel {c} voxel ({x}, {y}, {z})");
                }
            }
        }
    }
    // read_volume takes the first channel of level 0, and knows the folder for OME-Zarr.
    let v = read_volume(v04_store()).unwrap();
    assert_eq!(v.voxel(3, 2, 1), 123.0);
    let coarse = read_ome_zarr(
        v04_store(),
        ZarrSelection {
            level: 2,
            ..ZarrSelection::default()
        },
    )
    .unwrap();
    // The package floors odd sizes: y 10 -> 5 -> 2.
    assert_eq!(coarse.dims(), [3, 2, 8]);
    // Its metadata gives the scale as the size ratio: 10 / 2 = 5 along y.
    assert_eq!(coarse.spacing().to_array(), [4.0, 5.0, 1.0]);
}

/// A volume of `dims` whose voxel (x, y, z) holds `f(x, y, z)`, f32.
fn field(dims: [u32; 3], f: impl Fn(u32, u32, u32) -> f32) -> Volume {
    let mut data = Vec::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                data.push(f(x, y, z));
            }
        }
    }
    Volume::new(dims, [0.5, 0.75, 2.0], ScalarData::F32(data)).unwrap()
}

/// `write_ome_zarr` then read: level 0 the samples exactly, level 1 the 2x2x2 means (a last
/// odd voxel its own block), the scale doubled and the translation at the block centres; a
/// window read chunk by chunk equals the window of the whole; the header info agrees.
fn written_store_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.ome.zarr");
    let dims = [9, 6, 5];
    let v = field(dims, |x, y, z| {
        (x * x) as f32 + 0.25 * y as f32 - 3.0 * z as f32
    });
    let options = ZarrWriteOptions {
        chunk: 4,
        max_levels: 8,
    };
    let info = write_ome_zarr(&v, &path, options).unwrap();
    assert_eq!(info.version, "0.5");
    assert_eq!(info.zarr_format, 3);
    // 9x6x5 -> 5x3x3 -> 3x2x2: the coarsest fits a 4^3 chunk.
    assert_eq!(info.levels.len(), 3);
    assert_eq!(info.levels[1].shape, [3, 3, 5]);
    assert_eq!(info.levels[1].scale, [4.0, 1.5, 1.0]);
    assert_eq!(info.levels[1].translation, [1.0, 0.375, 0.25]);
    let back = read_volume(&path).unwrap();
    assert_eq!(back.dims(), dims);
    assert_eq!(back.spacing(), v.spacing());
    assert_eq!(back.data(), v.data());
    let l1 = read_ome_zarr(
        &path,
        ZarrSelection {
            level: 1,
            ..ZarrSelection::default()
        },
    )
    .unwrap();
    assert_eq!(l1.dims(), [5, 3, 3]);
    for (x, y, z) in [(0, 0, 0), (4, 2, 2), (2, 1, 1)] {
        let mut sum = 0.0;
        let mut count = 0.0;
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let (i, j, k) = (2 * x + dx, 2 * y + dy, 2 * z + dz);
                    if i < dims[0] && j < dims[1] && k < dims[2] {
                        sum += v.voxel(i, j, k);
                        count += 1.0;
                    }
                }
            }
        }
        let got = l1.voxel(x, y, z);
        assert!(
            (got - sum / count).abs() < 1e-4,
            "({x}, {y}, {z}): {got} vs {}",
            sum / count
        );
    }
    let window = VoxelBox {
        lo: [2, 1, 1],
        hi: [8, 5, 4],
    };
    let part = read_volume_window(&path, window).unwrap();
    assert_eq!(part.data(), v.window(window).unwrap().data());
    let header = read_volume_info(&path).unwrap();
    assert_eq!(header.dims, dims);
    assert_eq!(header.spacing, [0.5, 0.75, 2.0]);
    // Over an existing store: refused.
    let e = write_ome_zarr(&v, &path, options).unwrap_err().to_string();
    assert!(e.contains("already exists"), "{e}");
}

/// A label map's levels take the most common label, not a mean (which would invent labels).
fn label_levels_take_the_most_common_label() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("l.ome.zarr");
    let mut data = vec![0u8; 4 * 4 * 4];
    // Block (0, 0, 0): five voxels of 3, three of 1; a mean would read 2.
    for (n, i) in [0usize, 1, 4, 5, 16, 17, 20, 21].iter().enumerate() {
        data[*i] = if n < 5 { 3 } else { 1 };
    }
    let v = Volume::new([4; 3], [1.0; 3], ScalarData::U8(data))
        .unwrap()
        .with_kind(VolumeKind::Labels)
        .unwrap();
    write_ome_zarr(
        &v,
        &path,
        ZarrWriteOptions {
            chunk: 2,
            max_levels: 2,
        },
    )
    .unwrap();
    let l1 = read_ome_zarr(
        &path,
        ZarrSelection {
            level: 1,
            ..ZarrSelection::default()
        },
    )
    .unwrap();
    assert_eq!(l1.voxel(0, 0, 0), 3.0);
    assert_eq!(l1.voxel(1, 1, 1), 0.0);
}

/// Bad stores and selections name the problem.
fn bad_stores_are_refused_by_name() {
    let sel = |level, time, channel| ZarrSelection {
        level,
        time,
        channel,
    };
    for (s, word) in [(sel(3, 0, 0), "level 3"), (sel(0, 0, 2), "channel 2")] {
        let e = read_ome_zarr(v04_store(), s).unwrap_err().to_string();
        assert!(e.contains(word) && e.contains("ome_zarr_v04.zarr"), "{e}");
    }
    let dir = tempfile::tempdir().unwrap();
    // A Zarr group without multiscales.
    let plain = dir.path().join("plain.zarr");
    std::fs::create_dir(&plain).unwrap();
    std::fs::write(
        plain.join("zarr.json"),
        r#"{"zarr_format": 3, "node_type": "group", "attributes": {}}"#,
    )
    .unwrap();
    let e = read_volume(&plain).unwrap_err().to_string();
    assert!(e.contains("multiscales"), "{e}");
    // Two spatial axes only.
    let flat = dir.path().join("flat.zarr");
    std::fs::create_dir(&flat).unwrap();
    std::fs::write(
        flat.join("zarr.json"),
        r#"{"zarr_format": 3, "node_type": "group", "attributes": {"ome": {"version": "0.5",
            "multiscales": [{"axes": [{"name": "y", "type": "space"}, {"name": "x", "type": "space"}],
            "datasets": [{"path": "0", "coordinateTransformations": [{"type": "scale", "scale": [1, 1]}]}]}]}}}"#,
    )
    .unwrap();
    let e = read_volume(&flat).unwrap_err().to_string();
    assert!(e.contains("3-D"), "{e}");
    // A missing level array.
    let missing = dir.path().join("missing.zarr");
    std::fs::create_dir(&missing).unwrap();
    std::fs::write(
        missing.join("zarr.json"),
        r#"{"zarr_format": 3, "node_type": "group", "attributes": {"ome": {"version": "0.5",
            "multiscales": [{"axes": ["z", "y", "x"],
            "datasets": [{"path": "0", "coordinateTransformations": [{"type": "scale", "scale": [1, 1, -2]}]}]}]}}}"#,
    )
    .unwrap();
    let e = read_volume(&missing).unwrap_err().to_string();
    assert!(e.contains("level 0") || e.contains("scale"), "{e}");
}

/// A level whose shape's product passes u64 (metadata only: no chunk exists) is described
/// with a saturated size, not a wrapped one (2^96 bytes wrapped to 0), and refused by its
/// voxel count when read.
fn absurd_shapes_saturate_and_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("huge.zarr");
    std::fs::create_dir_all(store.join("0")).unwrap();
    std::fs::write(
        store.join("zarr.json"),
        r#"{"zarr_format": 3, "node_type": "group", "attributes": {"ome": {"version": "0.5",
            "multiscales": [{"axes": ["z", "y", "x"], "datasets": [{"path": "0"}]}]}}}"#,
    )
    .unwrap();
    std::fs::write(
        store.join("0").join("zarr.json"),
        r#"{"zarr_format": 3, "node_type": "array",
            "shape": [4294967296, 4294967296, 4294967296], "data_type": "uint8",
            "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [64, 64, 64]}},
            "chunk_key_encoding": {"name": "default"}, "fill_value": 0,
            "codecs": [{"name": "bytes"}]}"#,
    )
    .unwrap();
    let info = read_ome_zarr_info(&store).unwrap();
    assert_eq!(info.levels[0].bytes, u64::MAX);
    let e = read_volume(&store).unwrap_err().to_string();
    assert!(e.contains("huge.zarr") && e.contains("voxels"), "{e}");
}

/// `LodStore`'s chunk cache: windows read through it equal windows read without it (for two
/// overlapping views and another level), it holds the chunks of the level read last, and it
/// keeps within its size (whole chunks, least recently used out).
fn the_chunk_cache_reads_what_the_store_holds() {
    use volslice::io::lod::{LevelOfDetail, LodStore};
    use volslice::scene::camera::Projection;
    use volslice::Camera;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.ome.zarr");
    let v = field([40, 36, 30], |x, y, z| {
        (x * 7 + y * 3) as f32 - 0.5 * z as f32
    });
    let options = ZarrWriteOptions {
        chunk: 8,
        max_levels: 2,
    };
    write_ome_zarr(&v, &path, options).unwrap();
    let plain = LodStore::open(&path).unwrap();
    let cached = LodStore::open(&path).unwrap().with_chunk_cache(1 << 20);
    assert_eq!(cached.cached_chunks(), None);
    let lod = LevelOfDetail {
        max_voxel_px: 0.0,
        cpu_budget: 1 << 30,
        view_window: true,
    };
    let selection = ZarrSelection::default();
    let mut chunks = Vec::new();
    // Two zoomed views a little apart, then the whole box.
    for (azimuth, height) in [(0.0, Some(20.0)), (8.0, Some(20.0)), (0.0, None)] {
        let mut camera = Camera::orbit(azimuth, 0.0);
        camera.projection = Projection::Orthographic { height };
        let plan = plain.plan(&camera, (64, 64), None, lod).unwrap();
        assert_eq!(plan.level, 0);
        let a = plain.read(selection, &plan).unwrap();
        let b = cached.read(selection, &plan).unwrap();
        assert_eq!(a.data(), b.data(), "azimuth {azimuth}, height {height:?}");
        assert_eq!(a.held(), b.held());
        chunks.push(cached.cached_chunks().unwrap());
    }
    // Level 0 is 5 x 5 x 4 chunks of 8^3 f32 (2 KiB each): all of them fit in 1 MiB.
    assert!(chunks[0].1 > 0 && chunks[1].1 >= chunks[0].1, "{chunks:?}");
    assert_eq!(chunks[2], (0, 100), "{chunks:?}");
    // Level 1 lets level 0's chunks go.
    let one = LevelOfDetail {
        max_voxel_px: 100.0,
        ..lod
    };
    let plan = plain
        .plan(&Camera::orbit(0.0, 0.0), (64, 64), None, one)
        .unwrap();
    assert_eq!(plan.level, 1);
    assert_eq!(
        plain.read(selection, &plan).unwrap().data(),
        cached.read(selection, &plan).unwrap().data()
    );
    assert_eq!(cached.cached_chunks().map(|c| c.0), Some(1));
    // A cache of 10 chunks' bytes holds at most about that many.
    let small = LodStore::open(&path)
        .unwrap()
        .with_chunk_cache(10 * 8 * 8 * 8 * 4);
    let plan = plain
        .plan(&Camera::orbit(0.0, 0.0), (64, 64), None, lod)
        .unwrap();
    assert_eq!(
        plain.read(selection, &plan).unwrap().data(),
        small.read(selection, &plan).unwrap().data()
    );
    let held = small.cached_chunks().unwrap().1;
    assert!(held <= 12, "{held} chunks in a cache of 10 chunks' bytes");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(python_v04_store_reads_back),
        cpu!(written_store_reads_back),
        cpu!(label_levels_take_the_most_common_label),
        cpu!(bad_stores_are_refused_by_name),
        cpu!(absurd_shapes_saturate_and_are_refused),
        cpu!(the_chunk_cache_reads_what_the_store_holds),
    ]
}
