//! OME-Zarr (feature `zarr`): the chunked, compressed, multiscale format microscopy and large
//! volumes are stored in (NGFF v0.4 on Zarr v2, v0.5 on Zarr v3), read and written through
//! the `zarrs` crate (filesystem stores; blosc, gzip, zstd, sharding).
//!
//! A store is a folder whose root group's attributes hold `multiscales` (v0.4: at the top
//! level; v0.5: under `ome`): the axes (the last three spatial, `z, y, x`; before them
//! optionally `time` and `channel`), and one dataset per resolution level, each an array with
//! its `scale` (and optional `translation`) coordinate transformations. [`read_ome_zarr_info`]
//! describes the levels without reading samples; [`read_ome_zarr`] reads one level (one time
//! point and channel) as a [`Volume`]: x fastest, the spacing the level's scale (in the axes'
//! units), no patient orientation (OME-Zarr has none; the translation is reported, not used).
//! [`write_ome_zarr`] writes a volume as a v0.5 multiscale (2x2x2 means per level for
//! scalars, the most common label for label maps).

use std::path::Path;
use std::sync::Arc;

use zarrs::array::{data_type, Array, ArraySubset, DataType};
use zarrs::filesystem::FilesystemStore;
use zarrs::group::Group;

use crate::error::{Error, Result};
use crate::scene::labels::VolumeKind;
use crate::scene::volume::{checked_voxel_count, checked_windowed_voxel_count, ScalarData, Volume};

/// One resolution level of an OME-Zarr multiscale.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct OmeZarrLevel {
    /// The array's path in the store (`0`, `1`, ... by convention).
    pub path: String,
    /// The array's shape, slowest axis first (NGFF order: `[t,] [c,] z, y, x`).
    pub shape: Vec<u64>,
    /// The shape of its chunks (of its first chunk, for irregular grids).
    pub chunk_shape: Vec<u64>,
    /// Its scale per axis (the voxel size along the spatial ones), in the axes' units.
    pub scale: Vec<f64>,
    /// Its translation per axis (zero where the metadata gives none).
    pub translation: Vec<f64>,
    /// Its data type as Zarr names it (`uint8`, `float32`, ...).
    pub data_type: String,
    /// The bytes of its samples, uncompressed (0 for a data type volslice does not read).
    pub bytes: u64,
}

/// One axis of an OME-Zarr multiscale.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct OmeZarrAxis {
    /// Its name (`x`, `y`, `z`, `t`, `c`, ...).
    pub name: String,
    /// `space`, `time`, `channel` (or empty where the metadata gives none).
    pub kind: String,
    /// Its unit (`micrometer`, `millimeter`, ...), if given.
    pub unit: Option<String>,
}

/// What an OME-Zarr store holds, from its metadata alone.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct OmeZarrInfo {
    /// The NGFF version (`0.4`, `0.5`).
    pub version: String,
    /// The Zarr format of its arrays (2 or 3).
    pub zarr_format: u8,
    /// The multiscale's name, if given.
    pub name: Option<String>,
    /// The axes, slowest first.
    pub axes: Vec<OmeZarrAxis>,
    /// The levels, finest first.
    pub levels: Vec<OmeZarrLevel>,
}

/// Which samples of an OME-Zarr store [`read_ome_zarr`] reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ZarrSelection {
    /// The resolution level (0: the finest).
    pub level: usize,
    /// The time point, for arrays with a time axis.
    pub time: u64,
    /// The channel, for arrays with a channel axis.
    pub channel: u64,
}

fn zerr(path: &Path, message: impl Into<String>) -> Error {
    super::format_err(path, message.into())
}

fn open_store(path: &Path) -> Result<Arc<FilesystemStore>> {
    FilesystemStore::new(path)
        .map(Arc::new)
        .map_err(|e| zerr(path, format!("cannot open the Zarr store: {e}")))
}

/// Describes the OME-Zarr store at `path` (a folder) from its metadata: the NGFF version,
/// the axes and every level's shape, chunks, scale, translation, type and size. Refused, by
/// name: a store without `multiscales`, a multiscale whose last three axes are not spatial,
/// a level that is missing, or whose dimensionality differs from the axes'.
pub fn read_ome_zarr_info(path: impl AsRef<Path>) -> Result<OmeZarrInfo> {
    let path = path.as_ref();
    let store = open_store(path)?;
    let group = Group::open(store.clone(), "/")
        .map_err(|e| zerr(path, format!("not a Zarr group: {e}")))?;
    let attrs = group.attributes();
    let (version, multiscales) = if let Some(ome) = attrs.get("ome") {
        let v = ome.get("version").and_then(|v| v.as_str()).unwrap_or("0.5");
        (v.to_string(), ome.get("multiscales"))
    } else {
        let m = attrs.get("multiscales");
        let v = m
            .and_then(|m| m.get(0))
            .and_then(|m| m.get("version"))
            .and_then(|v| v.as_str())
            .unwrap_or("0.4");
        (v.to_string(), m)
    };
    let Some(multiscale) = multiscales.and_then(|m| m.get(0)) else {
        return Err(zerr(
            path,
            "the Zarr group has no OME-Zarr `multiscales` metadata (NGFF v0.4 or v0.5)",
        ));
    };
    let axes = parse_axes(path, multiscale)?;
    let global = transforms(
        path,
        multiscale.get("coordinateTransformations"),
        axes.len(),
    )?;
    let datasets = multiscale
        .get("datasets")
        .and_then(|d| d.as_array())
        .filter(|d| !d.is_empty())
        .ok_or_else(|| zerr(path, "the multiscale lists no `datasets`"))?;
    let mut levels = Vec::with_capacity(datasets.len());
    let mut zarr_format = 3;
    for (i, d) in datasets.iter().enumerate() {
        let p = d
            .get("path")
            .and_then(|p| p.as_str())
            .ok_or_else(|| zerr(path, format!("dataset {i} has no `path`")))?;
        let array = Array::open(store.clone(), &format!("/{}", p.trim_matches('/')))
            .map_err(|e| zerr(path, format!("level {i} (`{p}`): {e}")))?;
        if array.shape().len() != axes.len() {
            return Err(zerr(
                path,
                format!(
                    "level {i} (`{p}`) has {} dimensions, the axes {}",
                    array.shape().len(),
                    axes.len()
                ),
            ));
        }
        if matches!(array.metadata(), zarrs::array::ArrayMetadata::V2(_)) {
            zarr_format = 2;
        }
        let (mut scale, mut translation) =
            transforms(path, d.get("coordinateTransformations"), axes.len())?;
        for a in 0..axes.len() {
            scale[a] *= global.0[a];
            translation[a] = translation[a] * global.0[a] + global.1[a];
        }
        let chunk_shape = array
            .chunk_shape(&vec![0; axes.len()])
            .map(|c| c.iter().map(|n| n.get()).collect())
            .unwrap_or_default();
        let (data_type, size) = type_name(array.data_type());
        levels.push(OmeZarrLevel {
            path: p.to_string(),
            shape: array.shape().to_vec(),
            chunk_shape,
            scale,
            translation,
            data_type,
            // Saturating: the shape is the metadata's, and its product may pass u64.
            bytes: array.shape().iter().fold(size, |b, &n| b.saturating_mul(n)),
        });
    }
    Ok(OmeZarrInfo {
        version,
        zarr_format,
        name: multiscale
            .get("name")
            .and_then(|n| n.as_str())
            .map(str::to_string),
        axes,
        levels,
    })
}

fn parse_axes(path: &Path, multiscale: &serde_json::Value) -> Result<Vec<OmeZarrAxis>> {
    let axes = multiscale
        .get("axes")
        .and_then(|a| a.as_array())
        .ok_or_else(|| zerr(path, "the multiscale has no `axes`"))?;
    let axes: Vec<OmeZarrAxis> = axes
        .iter()
        .map(|a| match a {
            // v0.3 wrote bare names.
            serde_json::Value::String(name) => OmeZarrAxis {
                name: name.clone(),
                kind: String::new(),
                unit: None,
            },
            _ => OmeZarrAxis {
                name: a
                    .get("name")
                    .and_then(|n| n.as_str())
                    .unwrap_or("?")
                    .to_string(),
                kind: a
                    .get("type")
                    .and_then(|n| n.as_str())
                    .unwrap_or("")
                    .to_string(),
                unit: a.get("unit").and_then(|n| n.as_str()).map(str::to_string),
            },
        })
        .collect();
    let n = axes.len();
    let spatial = |a: &OmeZarrAxis| a.kind == "space" || matches!(a.name.as_str(), "x" | "y" | "z");
    if !(3..=5).contains(&n) || !axes[n - 3..].iter().all(spatial) {
        let names: Vec<&str> = axes.iter().map(|a| a.name.as_str()).collect();
        return Err(zerr(
            path,
            format!(
                "axes {names:?}: volslice reads 3-D volumes, optionally with time and channel \
                 axes before the three spatial ones (z, y, x)"
            ),
        ));
    }
    Ok(axes)
}

/// The `scale` and `translation` of a `coordinateTransformations` list (ones and zeros where
/// absent), each checked finite (and the scale positive).
fn transforms(
    path: &Path,
    list: Option<&serde_json::Value>,
    n: usize,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut scale = vec![1.0; n];
    let mut translation = vec![0.0; n];
    for t in list.and_then(|l| l.as_array()).into_iter().flatten() {
        let kind = t.get("type").and_then(|k| k.as_str()).unwrap_or("");
        let (key, out) = match kind {
            "scale" => ("scale", &mut scale),
            "translation" => ("translation", &mut translation),
            "identity" => continue,
            other => {
                return Err(zerr(
                    path,
                    format!(
                        "coordinate transformation `{other}` is not one volslice reads (scale, \
                         translation)"
                    ),
                ))
            }
        };
        let values: Vec<f64> = t
            .get(key)
            .and_then(|v| v.as_array())
            .map(|v| v.iter().filter_map(|x| x.as_f64()).collect())
            .unwrap_or_default();
        if values.len() != n || values.iter().any(|v| !v.is_finite()) {
            return Err(zerr(
                path,
                format!("`{key}` {values:?} must hold {n} finite numbers, one per axis"),
            ));
        }
        if key == "scale" && values.iter().any(|&v| v <= 0.0) {
            return Err(zerr(path, format!("`scale` {values:?} must be positive")));
        }
        *out = values;
    }
    Ok((scale, translation))
}

/// A data type's Zarr v3 name and its size in bytes.
fn type_name(t: &DataType) -> (String, u64) {
    let known = [
        (data_type::uint8(), "uint8", 1),
        (data_type::int8(), "int8", 1),
        (data_type::uint16(), "uint16", 2),
        (data_type::int16(), "int16", 2),
        (data_type::uint32(), "uint32", 4),
        (data_type::int32(), "int32", 4),
        (data_type::float32(), "float32", 4),
        (data_type::uint64(), "uint64", 8),
        (data_type::int64(), "int64", 8),
        (data_type::float64(), "float64", 8),
    ];
    match known.iter().find(|(k, _, _)| k == t) {
        Some((_, name, size)) => (name.to_string(), *size),
        // Another type (read refuses it): its name as zarrs writes it, its size unknown.
        None => (t.to_string(), 0),
    }
}

/// Reads one level (one time point and channel) of the OME-Zarr store at `path` as a
/// volume ([module docs](self)): u8, u16, i16 and f32 kept, i8 widened to i16, the other
/// numeric types converted to f32. Refused by name: a level, time point or channel past the
/// store's, a level too large to hold ([`crate::scene::volume::MAX_VOXELS`]), an unsupported
/// data type.
pub fn read_ome_zarr(path: impl AsRef<Path>, selection: ZarrSelection) -> Result<Volume> {
    let path = path.as_ref();
    let (dims, spacing, data) = read_level(path, selection, None)?;
    super::new_volume(path, dims, spacing, data, None)
}

/// The voxels of `window` alone of level 0 (first time point and channel), read chunk by
/// chunk: what [`super::read_volume_window`] returns for an OME-Zarr store.
pub(crate) fn read_ome_zarr_window(
    path: &Path,
    window: crate::scene::volume::VoxelBox,
) -> Result<Volume> {
    let (dims, spacing, data) = read_level(path, ZarrSelection::default(), Some(window))?;
    super::window::window_volume(path, dims, spacing, window, data, None)
}

/// What level 0 of an OME-Zarr store holds, from its metadata ([`super::VolumeInfo`]).
pub(crate) fn read_ome_zarr_volume_info(path: &Path) -> Result<super::VolumeInfo> {
    let info = read_ome_zarr_info(path)?;
    let level = &info.levels[0];
    let (dims, spacing) = level_geometry(path, &info, 0)?;
    let scalar_type = match level.data_type.as_str() {
        "uint8" => crate::ScalarType::U8,
        "uint16" => crate::ScalarType::U16,
        "int8" | "int16" => crate::ScalarType::I16,
        _ => crate::ScalarType::F32,
    };
    Ok(super::VolumeInfo {
        dims,
        spacing,
        scalar_type,
        orientation: None,
    })
}

/// The bytes per sample of a level of Zarr type `name` once read (i8 widened to i16, the
/// types not kept converted to f32; [`read_ome_zarr`]).
pub(super) fn read_sample_bytes(name: &str) -> u64 {
    match name {
        "uint8" => 1,
        "uint16" | "int16" | "int8" => 2,
        _ => 4,
    }
}

/// A level's dims (x, y, z) and spacing, checked.
pub(super) fn level_geometry(
    path: &Path,
    info: &OmeZarrInfo,
    level: usize,
) -> Result<([u32; 3], [f64; 3])> {
    let l = info.levels.get(level).ok_or_else(|| {
        zerr(
            path,
            format!(
                "level {level} requested; the store has levels 0..{}",
                info.levels.len() - 1
            ),
        )
    })?;
    let n = info.axes.len();
    let dims = [n - 1, n - 2, n - 3].map(|a| u32::try_from(l.shape[a]).unwrap_or(u32::MAX));
    // A level may span more voxels than memory holds; what is read of it is checked below.
    checked_windowed_voxel_count(dims).map_err(|e| super::in_file(path, e))?;
    Ok((dims, [n - 1, n - 2, n - 3].map(|a| l.scale[a])))
}

/// The samples of `selection` (and of `window` alone, where given) with the level's dims and
/// spacing.
pub(super) fn read_level(
    path: &Path,
    selection: ZarrSelection,
    window: Option<crate::scene::volume::VoxelBox>,
) -> Result<([u32; 3], [f64; 3], ScalarData)> {
    read_level_of(path, &read_ome_zarr_info(path)?, selection, window, None)
}

/// A cache of one level's decoded chunks, least recently used out past its size: what a
/// reader of many windows of one level ([`super::lod::LodStore`]) keeps between reads.
pub(super) struct LevelCache {
    /// The level it caches.
    pub(super) level: usize,
    cache: zarrs::array::chunk_cache::ChunkCacheDecodedLruSizeLimit,
}

impl std::fmt::Debug for LevelCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LevelCache")
            .field("level", &self.level)
            .field(
                "chunks",
                &zarrs::array::chunk_cache::ChunkCache::len(&self.cache),
            )
            .finish()
    }
}

impl LevelCache {
    /// A cache of at most `bytes` of level `level`'s decoded chunks.
    pub(super) fn new(
        path: &Path,
        info: &OmeZarrInfo,
        level: usize,
        bytes: u64,
    ) -> Result<LevelCache> {
        let l = info.levels.get(level).ok_or_else(|| {
            zerr(
                path,
                format!(
                    "level {level} requested; the store has {} levels",
                    info.levels.len()
                ),
            )
        })?;
        let store: Arc<dyn zarrs::storage::ReadableStorageTraits> = open_store(path)?;
        let array = Array::open(store, &format!("/{}", l.path.trim_matches('/')))
            .map_err(|e| zerr(path, format!("level {level}: {e}")))?;
        Ok(LevelCache {
            level,
            cache: zarrs::array::chunk_cache::ChunkCacheDecodedLruSizeLimit::new(
                Arc::new(array),
                bytes,
            ),
        })
    }

    /// The decoded chunks it holds.
    pub(super) fn chunks(&self) -> usize {
        zarrs::array::chunk_cache::ChunkCache::len(&self.cache)
    }
}

/// [`read_level`] with the store's metadata read already.
pub(super) fn read_level_of(
    path: &Path,
    info: &OmeZarrInfo,
    selection: ZarrSelection,
    window: Option<crate::scene::volume::VoxelBox>,
    cache: Option<&LevelCache>,
) -> Result<([u32; 3], [f64; 3], ScalarData)> {
    let cache = cache.filter(|c| c.level == selection.level);
    let (dims, spacing) = level_geometry(path, info, selection.level)?;
    let level = &info.levels[selection.level];
    let n = info.axes.len();
    let mut ranges = Vec::with_capacity(n);
    for (a, axis) in info.axes[..n - 3].iter().enumerate() {
        let (what, index) = if axis.kind == "channel" || axis.name == "c" {
            ("channel", selection.channel)
        } else {
            ("time point", selection.time)
        };
        if index >= level.shape[a] {
            return Err(zerr(
                path,
                format!(
                    "{what} {index} requested; axis `{}` has {}",
                    axis.name, level.shape[a]
                ),
            ));
        }
        ranges.push(index..index + 1);
    }
    if n > 3 {
        log::info!(
            "{}: {}-D OME-Zarr, reading {}",
            path.display(),
            n,
            info.axes[..n - 3]
                .iter()
                .zip(&ranges)
                .map(|(a, r)| format!("{} = {}", a.name, r.start))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let window = match window {
        Some(w) => {
            super::window::check_window(path, dims, w)?;
            w
        }
        None => crate::scene::volume::VoxelBox::whole(dims),
    };
    checked_voxel_count(window.dims()).map_err(|e| super::in_file(path, e))?;
    for a in [2, 1, 0] {
        ranges.push(u64::from(window.lo[a])..u64::from(window.hi[a]));
    }
    let store = open_store(path)?;
    let array = Array::open(store, &format!("/{}", level.path.trim_matches('/')))
        .map_err(|e| zerr(path, format!("level {}: {e}", selection.level)))?;
    let subset = ArraySubset::new_with_ranges(&ranges);
    let read = |e: zarrs::array::ArrayError| {
        zerr(
            path,
            format!("reading level {} (`{}`): {e}", selection.level, level.path),
        )
    };
    macro_rules! get {
        ($t:ty) => {
            match cache {
                Some(c) => zarrs::array::chunk_cache::ChunkCache::retrieve_array_subset::<Vec<$t>>(
                    &c.cache,
                    &subset,
                    &zarrs::array::CodecOptions::default(),
                )
                .map_err(read)?,
                None => array
                    .retrieve_array_subset::<Vec<$t>>(&subset)
                    .map_err(read)?,
            }
        };
    }
    let t = array.data_type();
    let to_f32 = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect();
    let data = if *t == data_type::uint8() {
        ScalarData::U8(get!(u8))
    } else if *t == data_type::uint16() {
        ScalarData::U16(get!(u16))
    } else if *t == data_type::int16() {
        ScalarData::I16(get!(i16))
    } else if *t == data_type::float32() {
        ScalarData::F32(get!(f32))
    } else if *t == data_type::int8() {
        ScalarData::I16(get!(i8).into_iter().map(i16::from).collect())
    } else if *t == data_type::uint32() {
        ScalarData::F32(to_f32(get!(u32).into_iter().map(f64::from).collect()))
    } else if *t == data_type::int32() {
        ScalarData::F32(to_f32(get!(i32).into_iter().map(f64::from).collect()))
    } else if *t == data_type::float64() {
        ScalarData::F32(to_f32(get!(f64)))
    } else if *t == data_type::uint64() {
        ScalarData::F32(to_f32(get!(u64).into_iter().map(|x| x as f64).collect()))
    } else if *t == data_type::int64() {
        ScalarData::F32(to_f32(get!(i64).into_iter().map(|x| x as f64).collect()))
    } else {
        return Err(zerr(
            path,
            format!(
                "data type {t} is not one volslice reads (u8, i8, u16, i16, u32, i32, u64, \
                 i64, f32, f64)"
            ),
        ));
    };
    Ok((dims, spacing, data))
}

/// How [`write_ome_zarr`] lays out a store.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ZarrWriteOptions {
    /// Chunk edge in voxels (chunks are cubes, cut at the array's edge).
    pub chunk: u32,
    /// The most levels written (the finest included); levels stop once every side of the
    /// coarsest fits one chunk.
    pub max_levels: usize,
}

impl Default for ZarrWriteOptions {
    /// 64^3-voxel chunks (256 KiB of u8, 1 MiB of f32: a GPU brick's size, and many per
    /// file system block of compressed data), up to 8 levels.
    fn default() -> ZarrWriteOptions {
        ZarrWriteOptions {
            chunk: 64,
            max_levels: 8,
        }
    }
}

/// Writes `volume` as an OME-Zarr v0.5 multiscale (Zarr v3, zstd-compressed chunks) into the
/// new folder `path`: level 0 the samples as they are, each further level half the previous
/// along every axis longer than 1 (the mean of each 2x2x2 block for scalars, rounded for
/// integer types; the most common label, ties to the smaller, for label maps), with the scale
/// doubled and the translation moved to the block centres, until the coarsest fits one chunk.
/// The axes are `z, y, x` of type `space` without a unit (volslice's spacing units). A
/// volume's patient orientation is not stored (OME-Zarr v0.5 has none). Refused: an existing
/// `path`, a chunk of 0 voxels, a volume holding only a window. Returns what was written.
pub fn write_ome_zarr(
    volume: &Volume,
    path: impl AsRef<Path>,
    options: ZarrWriteOptions,
) -> Result<OmeZarrInfo> {
    if volume.is_partial() {
        return Err(Error::param(
            "volume",
            "the volume holds only a window of its voxels",
        ));
    }
    let info = super::VolumeInfo::of(volume);
    write_ome_zarr_from(
        &info,
        volume.kind(),
        |w| Ok(volume.window(w)?.data().clone()),
        path,
        options,
        |_, _| {},
    )
}

/// [`write_ome_zarr`] of a volume described by `info` (of kind `kind`) that is read a slab at
/// a time: `read(window)` returns the samples of a window (x fastest) spanning x and y and
/// at most `options.chunk` slices of z, so memory holds one such slab (and, for the coarser
/// levels, which are read back from the store, a few slices of the level above), never the
/// volume: a raw file larger than memory converts in bounded memory
/// ([`super::read_volume_window`] or [`super::RawSpec::read_window`] as `read`).
/// `progress(done, total)` counts the voxels written over all levels.
pub fn write_ome_zarr_from(
    info: &super::VolumeInfo,
    kind: VolumeKind,
    mut read: impl FnMut(crate::scene::volume::VoxelBox) -> Result<ScalarData>,
    path: impl AsRef<Path>,
    options: ZarrWriteOptions,
    mut progress: impl FnMut(u64, u64),
) -> Result<OmeZarrInfo> {
    let path = path.as_ref();
    if options.chunk == 0 || options.max_levels == 0 {
        return Err(Error::param(
            "chunk",
            "chunks of at least 1 voxel and at least 1 level",
        ));
    }
    // Written a slab at a time: the volume may be larger than memory.
    checked_windowed_voxel_count(info.dims)?;
    if path.exists() {
        return Err(zerr(path, "already exists; give a new folder"));
    }
    let werr = |e: &dyn std::fmt::Display| zerr(path, format!("writing: {e}"));
    std::fs::create_dir_all(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        error: e,
    })?;
    let store = open_store(path)?;
    // Every level's dims (x, y, z) and spacing.
    let mut dims = vec![info.dims];
    let mut spacing = vec![info.spacing];
    while dims.len() < options.max_levels {
        let (d, s) = (dims[dims.len() - 1], spacing[spacing.len() - 1]);
        if d.iter().all(|&n| n <= options.chunk) {
            break;
        }
        let f = d.map(|n| if n > 1 { 2 } else { 1 });
        dims.push([0, 1, 2].map(|a| d[a].div_ceil(f[a])));
        spacing.push([0, 1, 2].map(|a| s[a] * f64::from(f[a])));
    }
    let total: u64 = dims
        .iter()
        .map(|d| d.iter().map(|&n| u64::from(n)).product::<u64>())
        .sum();
    let mut done = 0u64;
    let c = options.chunk;
    let labels = kind == VolumeKind::Labels;
    let mut arrays: Vec<Array<FilesystemStore>> = Vec::new();
    for (l, d) in dims.iter().enumerate() {
        let [nx, ny, nz] = d.map(u64::from);
        let cu = u64::from(c);
        let (t, fill) = match info.scalar_type {
            crate::ScalarType::U8 => (data_type::uint8(), zarrs::array::FillValue::from(0u8)),
            crate::ScalarType::U16 => (data_type::uint16(), 0u16.into()),
            crate::ScalarType::I16 => (data_type::int16(), 0i16.into()),
            crate::ScalarType::F32 => (data_type::float32(), 0f32.into()),
        };
        let mut builder = zarrs::array::ArrayBuilder::new(
            vec![nz, ny, nx],
            vec![cu.min(nz), cu.min(ny), cu.min(nx)],
            t,
            fill,
        );
        builder
            .bytes_to_bytes_codecs(vec![Arc::new(zarrs::array::codec::ZstdCodec::new(
                3, false,
            ))])
            .dimension_names(Some(["z", "y", "x"]));
        let array = builder
            .build(store.clone(), &format!("/{l}"))
            .map_err(|e| werr(&e))?;
        array.store_metadata().map_err(|e| werr(&e))?;
        // Slabs of `c` slices (whole chunks along z).
        for z0 in (0..d[2]).step_by(c as usize) {
            let z1 = z0.saturating_add(c).min(d[2]);
            let slab = match l {
                0 => {
                    let window = crate::scene::volume::VoxelBox {
                        lo: [0, 0, z0],
                        hi: [d[0], d[1], z1],
                    };
                    let data = read(window)?;
                    if data.len() as u64 != window.voxel_count() {
                        return Err(zerr(
                            path,
                            format!("the source gave {} samples for {window}", data.len()),
                        ));
                    }
                    data
                }
                _ => coarser_slab(path, &arrays[l - 1], dims[l - 1], (z0, z1), labels)?,
            };
            let ranges = [u64::from(z0)..u64::from(z1), 0..ny, 0..nx];
            let subset = ArraySubset::new_with_ranges(&ranges);
            match &slab {
                ScalarData::U8(v) => array.store_array_subset(&subset, v.as_slice()),
                ScalarData::U16(v) => array.store_array_subset(&subset, v.as_slice()),
                ScalarData::I16(v) => array.store_array_subset(&subset, v.as_slice()),
                ScalarData::F32(v) => array.store_array_subset(&subset, v.as_slice()),
            }
            .map_err(|e| werr(&e))?;
            done += slab.len() as u64;
            progress(done, total);
        }
        arrays.push(array);
    }
    let s0 = spacing[0];
    let datasets: Vec<serde_json::Value> = spacing
        .iter()
        .enumerate()
        .map(|(l, s)| {
            // Level l's voxel 0 is the centre of level 0's first 2^l block.
            let t = [0, 1, 2].map(|a| (s[a] - s0[a]) * 0.5);
            serde_json::json!({
                "path": l.to_string(),
                "coordinateTransformations": [
                    {"type": "scale", "scale": [s[2], s[1], s[0]]},
                    {"type": "translation", "translation": [t[2], t[1], t[0]]},
                ],
            })
        })
        .collect();
    let axes: Vec<serde_json::Value> = ["z", "y", "x"]
        .iter()
        .map(|a| serde_json::json!({"name": a, "type": "space"}))
        .collect();
    let mut group = zarrs::group::GroupBuilder::new()
        .build(store.clone(), "/")
        .map_err(|e| werr(&e))?;
    group.attributes_mut().insert(
        "ome".into(),
        serde_json::json!({
            "version": "0.5",
            "multiscales": [{
                "name": "volslice",
                "axes": axes,
                "datasets": datasets,
                "metadata": {
                    "method": if labels {
                        "volslice: most common label of 2x2x2"
                    } else {
                        "volslice: mean of 2x2x2"
                    },
                },
            }],
        }),
    );
    group.store_metadata().map_err(|e| werr(&e))?;
    read_ome_zarr_info(path)
}

/// Slices `z0..z1` of the level below `finer` (of dims `fd`), read back from its array a few
/// slices at a time: each axis longer than 1 halved (a last odd voxel its own block), each
/// block's mean (rounded for integer types) or most common label.
fn coarser_slab(
    path: &Path,
    finer: &Array<FilesystemStore>,
    fd: [u32; 3],
    (z0, z1): (u32, u32),
    labels: bool,
) -> Result<ScalarData> {
    let f = fd.map(|n| if n > 1 { 2u32 } else { 1 });
    let nd = [0, 1, 2].map(|a| fd[a].div_ceil(f[a]));
    // Output slices per read: 8 (16 slices of the finer level in memory).
    const STEP: u32 = 8;
    let mut out: Vec<f64> =
        Vec::with_capacity(nd[0] as usize * nd[1] as usize * (z1 - z0) as usize);
    for s0 in (z0..z1).step_by(STEP as usize) {
        let s1 = (s0 + STEP).min(z1);
        let (i0, i1) = (s0 * f[2], (s1 * f[2]).min(fd[2]));
        let ranges = [
            u64::from(i0)..u64::from(i1),
            0..u64::from(fd[1]),
            0..u64::from(fd[0]),
        ];
        let finer_slab = retrieve(path, finer, &ranges)?;
        let sd = [fd[0], fd[1], i1 - i0];
        let mut block: Vec<f64> = Vec::with_capacity(8);
        for k in 0..(s1 - s0) {
            for j in 0..nd[1] {
                for i in 0..nd[0] {
                    block.clear();
                    for dk in 0..f[2] {
                        for dj in 0..f[1] {
                            for di in 0..f[0] {
                                let (x, y, z) = (i * f[0] + di, j * f[1] + dj, k * f[2] + dk);
                                if x < sd[0] && y < sd[1] && z < sd[2] {
                                    block.push(finer_slab.get(
                                        x as usize
                                            + sd[0] as usize
                                                * (y as usize + sd[1] as usize * z as usize),
                                    ));
                                }
                            }
                        }
                    }
                    out.push(if labels {
                        most_common(&block)
                    } else {
                        block.iter().sum::<f64>() / block.len() as f64
                    });
                }
            }
        }
    }
    Ok(match finer.data_type() {
        t if *t == data_type::uint8() => {
            ScalarData::U8(out.iter().map(|x| x.round() as u8).collect())
        }
        t if *t == data_type::uint16() => {
            ScalarData::U16(out.iter().map(|x| x.round() as u16).collect())
        }
        t if *t == data_type::int16() => {
            ScalarData::I16(out.iter().map(|x| x.round() as i16).collect())
        }
        _ => ScalarData::F32(out.iter().map(|&x| x as f32).collect()),
    })
}

/// The samples of `ranges` of an array this module wrote (u8, u16, i16 or f32).
fn retrieve(
    path: &Path,
    array: &Array<FilesystemStore>,
    ranges: &[std::ops::Range<u64>],
) -> Result<ScalarData> {
    let subset = ArraySubset::new_with_ranges(ranges);
    let err = |e: zarrs::array::ArrayError| zerr(path, format!("reading back: {e}"));
    let t = array.data_type();
    Ok(if *t == data_type::uint8() {
        ScalarData::U8(
            array
                .retrieve_array_subset::<Vec<u8>>(&subset)
                .map_err(err)?,
        )
    } else if *t == data_type::uint16() {
        ScalarData::U16(
            array
                .retrieve_array_subset::<Vec<u16>>(&subset)
                .map_err(err)?,
        )
    } else if *t == data_type::int16() {
        ScalarData::I16(
            array
                .retrieve_array_subset::<Vec<i16>>(&subset)
                .map_err(err)?,
        )
    } else {
        ScalarData::F32(
            array
                .retrieve_array_subset::<Vec<f32>>(&subset)
                .map_err(err)?,
        )
    })
}

/// The most common value of `block`, ties to the smaller.
fn most_common(block: &[f64]) -> f64 {
    let mut best = (0usize, f64::INFINITY);
    for &x in block {
        let count = block.iter().filter(|&&y| y == x).count();
        if count > best.0 || (count == best.0 && x < best.1) {
            best = (count, x);
        }
    }
    best.1
}
