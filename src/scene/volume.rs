//! The scalar volume: dims, spacing, samples in data units.
//!
//! Conventions (see `ARCHITECTURE.md`): the box is centred at the origin, its extent is
//! `dims * spacing` from the outer edge of the first voxel to the outer edge of the last, and the
//! centre of voxel `(i, j, k)` sits at `(i + 0.5, j + 0.5, k + 0.5) * spacing` from the box corner.
//! Sampling is trilinear with clamp-to-edge, exactly like a GPU texture.

use glam::{DMat3, DMat4, DVec3};

use crate::error::{Error, Result};
use crate::scene::labels::VolumeKind;
use crate::scene::orientation::Orientation;

/// The largest number of voxels a volume may have (4 Gi): larger requests are refused before any
/// allocation, so a lying header cannot ask for terabytes.
pub const MAX_VOXELS: u64 = 1 << 32;

/// The largest number of voxels a volume read a window at a time may span (16 Ti, 32 TiB of
/// u16): its dims only describe the geometry; what is held is still at most [`MAX_VOXELS`]
/// ([`Volume::from_window`], multiscale stores read by level of detail).
pub const MAX_WINDOWED_VOXELS: u64 = 1 << 44;

/// Scalar samples in their native type, x fastest, then y, then z.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ScalarData {
    /// Unsigned 8-bit samples.
    U8(Vec<u8>),
    /// Unsigned 16-bit samples.
    U16(Vec<u16>),
    /// Signed 16-bit samples (CT in Hounsfield units, for example).
    I16(Vec<i16>),
    /// 32-bit float samples.
    F32(Vec<f32>),
}

/// The sample type of a [`ScalarData`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScalarType {
    /// `u8`
    U8,
    /// `u16`
    U16,
    /// `i16`
    I16,
    /// `f32`
    F32,
}

impl ScalarType {
    /// The type's short name (`u8`, `u16`, `i16`, `f32`), as raw specs and messages write it.
    pub fn name(self) -> &'static str {
        match self {
            ScalarType::U8 => "u8",
            ScalarType::U16 => "u16",
            ScalarType::I16 => "i16",
            ScalarType::F32 => "f32",
        }
    }

    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            ScalarType::U8 => 1,
            ScalarType::U16 | ScalarType::I16 => 2,
            ScalarType::F32 => 4,
        }
    }
}

impl ScalarData {
    /// Number of samples.
    pub fn len(&self) -> usize {
        match self {
            ScalarData::U8(v) => v.len(),
            ScalarData::U16(v) => v.len(),
            ScalarData::I16(v) => v.len(),
            ScalarData::F32(v) => v.len(),
        }
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The sample type.
    pub fn scalar_type(&self) -> ScalarType {
        match self {
            ScalarData::U8(_) => ScalarType::U8,
            ScalarData::U16(_) => ScalarType::U16,
            ScalarData::I16(_) => ScalarType::I16,
            ScalarData::F32(_) => ScalarType::F32,
        }
    }

    /// Sample `i` in data units.
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        match self {
            ScalarData::U8(v) => f64::from(v[i]),
            ScalarData::U16(v) => f64::from(v[i]),
            ScalarData::I16(v) => f64::from(v[i]),
            ScalarData::F32(v) => f64::from(v[i]),
        }
    }
}

/// A scalar volume on a regular grid with (possibly anisotropic) voxel spacing.
#[derive(Clone, Debug)]
pub struct Volume {
    dims: [u32; 3],
    spacing: DVec3,
    data: ScalarData,
    range: (f64, f64),
    orientation: Option<Orientation>,
    /// The voxels `data` holds: the whole volume, or one process's part of it with its apron
    /// ([`Volume::window`]).
    held: VoxelBox,
    /// How its samples are read (scalars or labels).
    kind: VolumeKind,
}

/// A box of voxels, `[lo, hi)` along each axis: a part of a volume (one process's share in
/// sort-last rendering), or the voxels a [`Volume`] holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct VoxelBox {
    /// First voxel along x, y, z.
    pub lo: [u32; 3],
    /// One past the last voxel.
    pub hi: [u32; 3],
}

impl VoxelBox {
    /// Every voxel of a volume of `dims`.
    pub fn whole(dims: [u32; 3]) -> VoxelBox {
        VoxelBox {
            lo: [0; 3],
            hi: dims,
        }
    }

    /// Voxels along x, y, z (0 where empty).
    pub fn dims(&self) -> [u32; 3] {
        [0, 1, 2].map(|a| self.hi[a].saturating_sub(self.lo[a]))
    }

    /// True when the box holds no voxel.
    pub fn is_empty(&self) -> bool {
        self.dims().contains(&0)
    }

    /// Number of voxels.
    pub fn voxel_count(&self) -> u64 {
        self.dims().iter().map(|&d| u64::from(d)).product()
    }

    /// True when every voxel of `other` lies in this box.
    pub fn contains_box(&self, other: &VoxelBox) -> bool {
        (0..3).all(|a| self.lo[a] <= other.lo[a] && other.hi[a] <= self.hi[a])
    }

    /// The box grown by `by[a]` voxels on each side along axis `a`, within a volume of `dims`.
    pub fn grown(&self, by: [u32; 3], dims: [u32; 3]) -> VoxelBox {
        VoxelBox {
            lo: [0, 1, 2].map(|a| self.lo[a].saturating_sub(by[a])),
            hi: [0, 1, 2].map(|a| self.hi[a].saturating_add(by[a]).min(dims[a])),
        }
    }

    /// True when the box is the whole of a volume of `dims`.
    pub fn is_whole(&self, dims: [u32; 3]) -> bool {
        *self == VoxelBox::whole(dims)
    }

    /// Parses `X0:X1,Y0:Y1,Z0:Z1` (`--crop`): half-open voxel index ranges, a side left
    /// empty meaning the volume's first or last voxel (`:` is the whole axis). Refused: not
    /// three ranges, a bound that is not an integer, an empty range or one past `dims`.
    pub fn parse(s: &str, dims: [u32; 3]) -> Result<VoxelBox> {
        let bad = |why: String| {
            Error::param(
                "crop",
                format!("{s:?}: {why} (X0:X1,Y0:Y1,Z0:Z1, half-open voxel ranges)"),
            )
        };
        let ranges: Vec<&str> = s.split(',').map(str::trim).collect();
        if ranges.len() != 3 {
            return Err(bad(format!("{} ranges, not 3", ranges.len())));
        }
        let mut b = VoxelBox::whole(dims);
        for (a, r) in ranges.iter().enumerate() {
            let (lo, hi) = r
                .split_once(':')
                .ok_or_else(|| bad(format!("{r:?} has no ':'")))?;
            let bound = |t: &str, default: u32| -> Result<u32> {
                let t = t.trim();
                if t.is_empty() {
                    return Ok(default);
                }
                t.parse::<u32>()
                    .map_err(|_| bad(format!("{t:?} is not a voxel index")))
            };
            b.lo[a] = bound(lo, 0)?;
            b.hi[a] = bound(hi, dims[a])?;
            if b.lo[a] >= b.hi[a] || b.hi[a] > dims[a] {
                return Err(bad(format!(
                    "{}:{} along {} is empty or reaches past its {} voxels",
                    b.lo[a],
                    b.hi[a],
                    ["x", "y", "z"][a],
                    dims[a]
                )));
            }
        }
        Ok(b)
    }
}

impl std::fmt::Display for VoxelBox {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "voxels [{}, {}) x [{}, {}) x [{}, {})",
            self.lo[0], self.hi[0], self.lo[1], self.hi[1], self.lo[2], self.hi[2]
        )
    }
}

impl Volume {
    /// A volume from its samples (x fastest), dims and spacing in world units.
    ///
    /// Fails when a dim is zero, the sample count does not match, the spacing is not finite and
    /// positive, or a sample is NaN or infinite (volslice rejects non-finite data at load rather
    /// than guessing what it should mean).
    pub fn new(dims: [u32; 3], spacing: [f64; 3], data: ScalarData) -> Result<Volume> {
        let n = checked_voxel_count(dims)?;
        if data.len() as u64 != n {
            return Err(Error::InvalidVolume(format!(
                "dims {}x{}x{} need {n} samples, got {}",
                dims[0],
                dims[1],
                dims[2],
                data.len()
            )));
        }
        check_geometry(dims, spacing)?;
        let range = value_range(&data)?;
        Ok(Volume {
            dims,
            spacing: DVec3::from_array(spacing),
            data,
            range,
            orientation: None,
            held: VoxelBox::whole(dims),
            kind: VolumeKind::Scalar,
        })
    }

    /// A volume of `dims` voxels of which `data` holds only the box `held` (x fastest): what a
    /// reader that reads a part of a file alone returns ([`Volume::window`] for what that
    /// means). Its value range is its samples' until [`Volume::with_value_range`] widens it to
    /// the whole volume's. The checks of [`Volume::new`], and `held` must lie in the volume.
    pub fn from_window(
        dims: [u32; 3],
        spacing: [f64; 3],
        held: VoxelBox,
        data: ScalarData,
    ) -> Result<Volume> {
        checked_windowed_voxel_count(dims)?;
        if held.is_empty() || !VoxelBox::whole(dims).contains_box(&held) {
            return Err(Error::InvalidVolume(format!(
                "the window {held} is empty or reaches past the volume of {dims:?} voxels"
            )));
        }
        let mut v = Volume::new(held.dims(), spacing, data)?;
        check_geometry(dims, spacing)?;
        v.dims = dims;
        v.held = held;
        Ok(v)
    }

    /// The voxels of `part` (within the voxels this volume holds) as a volume of the same
    /// dims, spacing, orientation and value range that holds only them: what one process of
    /// a sort-last renderer keeps of a volume (its part with an apron). Every sample and
    /// gradient a renderer takes inside the part reads held voxels; a voxel outside reads the
    /// nearest held one (as clamp-to-edge reads past a face), and the GPU methods classify
    /// skip-grid bricks wholly outside as empty.
    pub fn window(&self, part: VoxelBox) -> Result<Volume> {
        if part.is_empty() || !self.held.contains_box(&part) {
            return Err(Error::InvalidVolume(format!(
                "the window {part} is empty or not within the held {}",
                self.held
            )));
        }
        let n = part.dims().map(|d| d as usize);
        let hd = self.held.dims().map(|d| d as usize);
        let rows = (0..n[2]).flat_map(move |z| (0..n[1]).map(move |y| (y, z)));
        let start = |(y, z): (usize, usize)| {
            let [x0, y0, z0] = [0, 1, 2].map(|a| (part.lo[a] - self.held.lo[a]) as usize);
            x0 + hd[0] * ((y0 + y) + hd[1] * (z0 + z))
        };
        fn crop<T: Copy>(
            v: &[T],
            rows: impl Iterator<Item = (usize, usize)>,
            start: impl Fn((usize, usize)) -> usize,
            nx: usize,
        ) -> Vec<T> {
            rows.flat_map(|r| v[start(r)..start(r) + nx].iter().copied())
                .collect()
        }
        let data = match &self.data {
            ScalarData::U8(v) => ScalarData::U8(crop(v, rows, start, n[0])),
            ScalarData::U16(v) => ScalarData::U16(crop(v, rows, start, n[0])),
            ScalarData::I16(v) => ScalarData::I16(crop(v, rows, start, n[0])),
            ScalarData::F32(v) => ScalarData::F32(crop(v, rows, start, n[0])),
        };
        Ok(Volume {
            dims: self.dims,
            spacing: self.spacing,
            data,
            range: self.range,
            orientation: self.orientation,
            held: part,
            kind: self.kind,
        })
    }

    /// The voxels of `crop` as a volume of their own: the box's dims, the same spacing and
    /// value range (so that its samples normalise as the whole volume's do), the orientation
    /// moved so that its voxel `(0, 0, 0)` is this volume's voxel `crop.lo`. What a scene
    /// cropped to `crop` renders ([`Scene::with_crop`](crate::Scene::with_crop)). Refused:
    /// an empty box, one past the volume, or one past the voxels a window holds.
    pub fn cropped(&self, crop: VoxelBox) -> Result<Volume> {
        if crop.is_empty() || !VoxelBox::whole(self.dims).contains_box(&crop) {
            return Err(Error::param(
                "crop",
                format!(
                    "{crop} is empty or reaches past the volume of {:?} voxels",
                    self.dims
                ),
            ));
        }
        if !self.held.contains_box(&crop) {
            return Err(Error::param(
                "crop",
                format!(
                    "the volume holds only {} of its voxels (a window); {crop} reaches past it",
                    self.held
                ),
            ));
        }
        let mut v = self.window(crop)?;
        v.dims = crop.dims();
        v.held = VoxelBox::whole(v.dims);
        let lo = DVec3::from_array(crop.lo.map(f64::from));
        v.orientation = self
            .orientation
            .map(|o| o.with_origin(self.world_from_voxel().transform_point3(lo)));
        Ok(v)
    }

    /// [`Volume::cropped`] that moves the samples where the volume holds exactly `crop` (a
    /// window read for one view) instead of copying them.
    pub fn into_cropped(mut self, crop: VoxelBox) -> Result<Volume> {
        if self.held != crop || crop.is_empty() {
            return self.cropped(crop);
        }
        let lo = DVec3::from_array(crop.lo.map(f64::from));
        self.orientation = self
            .orientation
            .map(|o| o.with_origin(self.world_from_voxel().transform_point3(lo)));
        self.dims = crop.dims();
        self.held = VoxelBox::whole(self.dims);
        Ok(self)
    }

    /// The volume with `range` as its value range, which must hold the samples' own: the
    /// range of the whole volume, for a [`window`](Volume::window) made from a part read
    /// alone, so that every process normalises its samples the same way.
    pub fn with_value_range(mut self, range: (f64, f64)) -> Result<Volume> {
        let own = value_range(&self.data)?;
        if !(range.0 <= own.0 && own.1 <= range.1) {
            return Err(Error::InvalidVolume(format!(
                "the value range [{}, {}] does not hold the samples' [{}, {}]",
                range.0, range.1, own.0, own.1
            )));
        }
        self.range = range;
        Ok(self)
    }

    /// The voxels the samples cover: the whole volume, or a [`window`](Volume::window).
    pub fn held(&self) -> VoxelBox {
        self.held
    }

    /// True when the volume holds only a window of its voxels.
    pub fn is_partial(&self) -> bool {
        !self.held.is_whole(self.dims)
    }

    /// Returns the volume placed in the patient frame (what its file said); see
    /// [`orientation`](crate::scene::orientation).
    pub fn with_orientation(mut self, orientation: Orientation) -> Volume {
        self.orientation = Some(orientation);
        self
    }

    /// The volume's placement in the patient frame, when its file gave one. `None` renders
    /// the voxel axes as the world axes (and reports them as RAS).
    pub fn orientation(&self) -> Option<&Orientation> {
        self.orientation.as_ref()
    }

    /// The volume's orientation, or the voxel axes as RAS with voxel `(0, 0, 0)`'s centre where
    /// the box convention puts it (`box_min + spacing / 2`).
    pub fn orientation_or_axes(&self) -> Orientation {
        self.orientation
            .unwrap_or_else(|| Orientation::axes_at(self.box_min() + 0.5 * self.spacing))
    }

    /// Voxel indices of voxel centres to the patient frame (RAS+, mm): the orientation's
    /// [`world_from_voxel`](Orientation::world_from_voxel) with this volume's spacing.
    pub fn world_from_voxel(&self) -> DMat4 {
        self.orientation_or_axes().world_from_voxel(self.spacing)
    }

    /// The rotation (or rotation and reflection) from the box frame to the world frame: the
    /// orientation's axes, the identity without one.
    pub fn world_from_box(&self) -> DMat3 {
        self.orientation.map_or(DMat3::IDENTITY, |o| o.axes())
    }

    /// Voxels along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Voxel spacing in world units.
    pub fn spacing(&self) -> DVec3 {
        self.spacing
    }

    /// The samples held, x fastest, over [`held`](Volume::held) (the whole volume unless
    /// it is a window).
    pub fn data(&self) -> &ScalarData {
        &self.data
    }

    /// The samples, given up (what [`Volume::data`] borrows).
    pub fn into_data(self) -> ScalarData {
        self.data
    }

    /// Smallest and largest sample value, in data units.
    pub fn value_range(&self) -> (f64, f64) {
        self.range
    }

    /// Number of voxels held (the whole volume's unless it is a window).
    pub fn voxel_count(&self) -> usize {
        self.data.len()
    }

    /// Bytes the samples take in their native type (what GPU memory is measured against).
    pub fn data_bytes(&self) -> u64 {
        self.data.len() as u64 * self.data.scalar_type().size() as u64
    }

    /// Box extent in world units: `dims * spacing`.
    pub fn extent(&self) -> DVec3 {
        DVec3::new(
            f64::from(self.dims[0]),
            f64::from(self.dims[1]),
            f64::from(self.dims[2]),
        ) * self.spacing
    }

    /// Box corner with the smallest coordinates (`-extent / 2`).
    pub fn box_min(&self) -> DVec3 {
        -0.5 * self.extent()
    }

    /// Box corner with the largest coordinates (`extent / 2`).
    pub fn box_max(&self) -> DVec3 {
        0.5 * self.extent()
    }

    /// Radius of the sphere around the box (half its diagonal).
    pub fn bounding_radius(&self) -> f64 {
        0.5 * self.extent().length()
    }

    /// Smallest voxel spacing.
    pub fn min_spacing(&self) -> f64 {
        self.spacing.min_element()
    }

    /// The sample at voxel `(i, j, k)`, in data units.
    #[inline]
    pub fn voxel(&self, i: u32, j: u32, k: u32) -> f64 {
        if self.is_partial() {
            let h = &self.held;
            let [nx, ny, _] = h.dims();
            let at = |a: usize, v: u32| v.clamp(h.lo[a], h.hi[a] - 1) - h.lo[a];
            let (i, j, k) = (at(0, i), at(1, j), at(2, k));
            return self
                .data
                .get(i as usize + nx as usize * (j as usize + ny as usize * k as usize));
        }
        let [nx, ny, _] = self.dims;
        self.data
            .get(i as usize + nx as usize * (j as usize + ny as usize * k as usize))
    }

    /// Returns the volume read as `kind`: a label map ([`VolumeKind::Labels`]) is sampled by
    /// the winning label ([`crate::scene::labels`]). Refused for labels: samples that are not
    /// integers, or values spanning more than [`crate::scene::labels::MAX_LABEL_SPAN`].
    pub fn with_kind(mut self, kind: VolumeKind) -> Result<Volume> {
        if kind == VolumeKind::Labels {
            let (lo, hi) = self.range;
            if hi - lo > crate::scene::labels::MAX_LABEL_SPAN {
                return Err(Error::param(
                    "labels",
                    format!(
                        "the values span {lo} .. {hi}, more than {} labels apart",
                        crate::scene::labels::MAX_LABEL_SPAN
                    ),
                ));
            }
            if let ScalarData::F32(v) = &self.data {
                if let Some(x) = v.iter().find(|x| x.fract() != 0.0) {
                    return Err(Error::param(
                        "labels",
                        format!("sample {x} is not an integer: not a label map"),
                    ));
                }
            }
        }
        self.kind = kind;
        Ok(self)
    }

    /// How the samples are read.
    pub fn kind(&self) -> VolumeKind {
        self.kind
    }

    /// True for a label map.
    pub fn is_labels(&self) -> bool {
        self.kind == VolumeKind::Labels
    }

    /// The sample at a world position, clamp-to-edge: trilinear for scalars, the winning label
    /// for a label map ([`crate::scene::labels::label_sample`]).
    pub fn sample(&self, p: DVec3) -> f64 {
        if self.kind == VolumeKind::Labels {
            return crate::scene::labels::label_sample(self, p);
        }
        self.trilinear(p)
    }

    /// Trilinear sample at a world position, clamp-to-edge (the texture convention), whatever
    /// the kind.
    pub fn trilinear(&self, p: DVec3) -> f64 {
        // Continuous voxel coordinate whose integer values are voxel centres.
        let g = (p - self.box_min()) / self.spacing - DVec3::splat(0.5);
        let mut i0 = [0u32; 3];
        let mut i1 = [0u32; 3];
        let mut f = [0f64; 3];
        for a in 0..3 {
            let max = f64::from(self.dims[a] - 1);
            let c = g[a].clamp(0.0, max);
            let fl = c.floor();
            i0[a] = fl as u32;
            i1[a] = (i0[a] + 1).min(self.dims[a] - 1);
            f[a] = c - fl;
        }
        let v = |x: u32, y: u32, z: u32| self.voxel(x, y, z);
        let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
        let c00 = lerp(v(i0[0], i0[1], i0[2]), v(i1[0], i0[1], i0[2]), f[0]);
        let c10 = lerp(v(i0[0], i1[1], i0[2]), v(i1[0], i1[1], i0[2]), f[0]);
        let c01 = lerp(v(i0[0], i0[1], i1[2]), v(i1[0], i0[1], i1[2]), f[0]);
        let c11 = lerp(v(i0[0], i1[1], i1[2]), v(i1[0], i1[1], i1[2]), f[0]);
        lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2])
    }

    /// Gradient of the trilinear field by central differences one voxel apart along each
    /// axis, in data units per world unit; for a label map, the gradient of the winning
    /// label's indicator ([`crate::scene::labels::indicator_gradient`]) times the value span.
    pub fn gradient(&self, p: DVec3) -> DVec3 {
        if self.kind == VolumeKind::Labels {
            // The winning label's boundary normal, in data units as the scalars' (the
            // indicator's unit is the whole value span, as a normalised sample's).
            let (lo, hi) = self.range;
            return crate::scene::labels::indicator_gradient(self, p) * (hi - lo);
        }
        let h = self.spacing;
        DVec3::new(
            self.sample(p + DVec3::X * h.x) - self.sample(p - DVec3::X * h.x),
            self.sample(p + DVec3::Y * h.y) - self.sample(p - DVec3::Y * h.y),
            self.sample(p + DVec3::Z * h.z) - self.sample(p - DVec3::Z * h.z),
        ) / (2.0 * h)
    }

    /// The samples mapped to `[0, 1]` over the value range, as f32 (what GPU textures hold),
    /// over the whole volume (a window's outside reads its nearest held voxel).
    /// A constant volume maps to 0.
    pub fn normalized_f32(&self) -> Vec<f32> {
        let (lo, hi) = self.range;
        let scale = if hi > lo { 1.0 / (hi - lo) } else { 0.0 };
        if self.is_partial() {
            let [nx, ny, nz] = self.dims;
            return (0..nz)
                .flat_map(|k| (0..ny).flat_map(move |j| (0..nx).map(move |i| (i, j, k))))
                .map(|(i, j, k)| ((self.voxel(i, j, k) - lo) * scale) as f32)
                .collect();
        }
        (0..self.data.len())
            .map(|i| ((self.data.get(i) - lo) * scale) as f32)
            .collect()
    }
}

/// The smallest voxel spacing and box extent volslice accepts, in world units.
pub const MIN_WORLD_LENGTH: f64 = 1e-12;

/// The largest voxel spacing and box extent volslice accepts, in world units.
pub const MAX_WORLD_LENGTH: f64 = 1e12;

/// The largest ratio of the box's longest extent to its shortest.
pub const MAX_EXTENT_RATIO: f64 = 1e5;

/// Refuses spacings and box extents the GPU's f32 geometry cannot carry.
///
/// The image does not depend on the unit, but the GPU methods compute in f32: lengths beyond
/// about 1e19 overflow when squared and below about 1e-19 underflow, and perspective distances
/// and slice offsets multiply them further (spacings of 1e-45, 1e-160, 1e30 and 1e150 rendered
/// empty images where the f64 reference did not). [`MIN_WORLD_LENGTH`] and
/// [`MAX_WORLD_LENGTH`] leave many orders of magnitude of margin either side (clinical data in
/// metres, 1e-3, and microscopy in metres, 1e-7, are well inside). Within one box, an f32
/// position resolves 6e-8 of the longest extent, so [`MAX_EXTENT_RATIO`] keeps the shortest
/// extent at least about 160 f32 steps wide (a 1e-6 x 1 x 1 spacing rendered empty slicer
/// images); a 2D image of 16384 x 16384 pixels stored as one slice is still accepted.
fn check_geometry(dims: [u32; 3], spacing: [f64; 3]) -> Result<()> {
    const AXES: [&str; 3] = ["x", "y", "z"];
    let range = format!("[{MIN_WORLD_LENGTH:e}, {MAX_WORLD_LENGTH:e}] world units");
    for (axis, s) in spacing.iter().enumerate() {
        if !(s.is_finite() && *s > 0.0) {
            return Err(Error::InvalidVolume(format!(
                "spacing along {} is {s}; it must be finite and positive",
                AXES[axis]
            )));
        }
        if !(MIN_WORLD_LENGTH..=MAX_WORLD_LENGTH).contains(s) {
            return Err(Error::InvalidVolume(format!(
                "spacing along {} is {s:e}; volslice accepts spacings in {range} (the GPU \
                 methods compute in f32): rescale the volume's unit",
                AXES[axis]
            )));
        }
    }
    let extent: Vec<f64> = (0..3).map(|a| f64::from(dims[a]) * spacing[a]).collect();
    for (axis, e) in extent.iter().enumerate() {
        if !(MIN_WORLD_LENGTH..=MAX_WORLD_LENGTH).contains(e) {
            return Err(Error::InvalidVolume(format!(
                "the box extent along {} is {e:e} ({} voxels x spacing {:e}); volslice accepts \
                 extents in {range} (the GPU methods compute in f32): rescale the volume's unit",
                AXES[axis], dims[axis], spacing[axis]
            )));
        }
    }
    let (lo, hi) = (0..3).fold((0, 0), |(lo, hi), a| {
        (
            if extent[a] < extent[lo] { a } else { lo },
            if extent[a] > extent[hi] { a } else { hi },
        )
    });
    let ratio = extent[hi] / extent[lo];
    if ratio > MAX_EXTENT_RATIO {
        return Err(Error::InvalidVolume(format!(
            "the box is {ratio:.3e} times longer along {} ({:e}) than along {} ({:e}, spacing \
             {:e}); volslice accepts a ratio of at most {MAX_EXTENT_RATIO:e} (f32 positions \
             could not resolve the short axis)",
            AXES[hi], extent[hi], AXES[lo], extent[lo], spacing[lo]
        )));
    }
    Ok(())
}

/// `dims[0] * dims[1] * dims[2]`, refusing zero and absurd sizes before anything is allocated.
pub fn checked_voxel_count(dims: [u32; 3]) -> Result<u64> {
    voxel_count_within(dims, MAX_VOXELS)
}

/// [`checked_voxel_count`] for the dims of a volume read a window at a time: up to
/// [`MAX_WINDOWED_VOXELS`].
pub fn checked_windowed_voxel_count(dims: [u32; 3]) -> Result<u64> {
    voxel_count_within(dims, MAX_WINDOWED_VOXELS)
}

fn voxel_count_within(dims: [u32; 3], limit: u64) -> Result<u64> {
    if dims.contains(&0) {
        return Err(Error::InvalidVolume(format!(
            "dims {}x{}x{} contain a zero",
            dims[0], dims[1], dims[2]
        )));
    }
    // In u128: three u32 factors can exceed u64 (and wrap below the limit in release builds).
    let n = u128::from(dims[0]) * u128::from(dims[1]) * u128::from(dims[2]);
    if n > u128::from(limit) {
        return Err(Error::InvalidVolume(format!(
            "dims {}x{}x{} ask for {n} voxels, more than the {limit} volslice accepts",
            dims[0], dims[1], dims[2]
        )));
    }
    Ok(n as u64)
}

fn value_range(data: &ScalarData) -> Result<(f64, f64)> {
    fn minmax<T: Copy + PartialOrd + Into<f64>>(v: &[T]) -> (f64, f64) {
        let mut lo = v[0];
        let mut hi = v[0];
        for &x in v {
            if x < lo {
                lo = x;
            }
            if x > hi {
                hi = x;
            }
        }
        (lo.into(), hi.into())
    }
    if data.is_empty() {
        return Err(Error::InvalidVolume("no samples".into()));
    }
    Ok(match data {
        ScalarData::U8(v) => minmax(v),
        ScalarData::U16(v) => minmax(v),
        ScalarData::I16(v) => minmax(v),
        ScalarData::F32(v) => {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::InvalidVolume(format!(
                    "sample {i} is {}; volslice rejects NaN and infinite data",
                    v[i]
                )));
            }
            minmax(v)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_parses_and_cuts_in_place() {
        let dims = [4, 3, 2];
        let b = VoxelBox::parse("1:3, :, 1:", dims).unwrap();
        assert_eq!(
            b,
            VoxelBox {
                lo: [1, 0, 1],
                hi: [3, 3, 2]
            }
        );
        for bad in [
            "1:3,:",
            "1:3,:,2:2",
            "1:5,:,:",
            "a:2,:,:",
            "1,:,:",
            "-1:2,:,:",
        ] {
            let e = VoxelBox::parse(bad, dims).unwrap_err().to_string();
            assert!(e.contains("crop"), "{bad}: {e}");
        }
        let data: Vec<f32> = (0..24).map(|i| i as f32).collect();
        let o = Orientation::from_ras(
            [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [5.0, 0.0, 0.0],
        )
        .unwrap();
        let v = Volume::new(dims, [2.0, 1.0, 1.0], ScalarData::F32(data))
            .unwrap()
            .with_orientation(o);
        let c = v.cropped(b).unwrap();
        assert_eq!(c.dims(), [2, 3, 1]);
        assert!(!c.is_partial());
        // Voxel (0, 0, 0) of the crop is voxel (1, 0, 1) of the whole, value 1 + 12.
        assert_eq!(c.voxel(0, 0, 0), 13.0);
        assert_eq!(c.voxel(1, 2, 0), 2.0 + 4.0 * 2.0 + 12.0);
        // The same value range, and the same place in the patient frame.
        assert_eq!(c.value_range(), (0.0, 23.0));
        let at = |v: &Volume, p: [f64; 3]| v.world_from_voxel().transform_point3(DVec3::from(p));
        assert_eq!(at(&c, [1.0, 2.0, 0.0]), at(&v, [2.0, 2.0, 1.0]));
        assert!(v
            .cropped(VoxelBox {
                lo: [0; 3],
                hi: [5, 1, 1]
            })
            .is_err());
        // A window crops within what it holds (copied, or moved where it holds just that),
        // and refuses a crop past it.
        let window = v.window(b).unwrap();
        let same = |x: &Volume| {
            (
                x.dims(),
                x.data(),
                x.value_range(),
                x.held(),
                x.world_from_voxel(),
            ) == (
                c.dims(),
                c.data(),
                c.value_range(),
                c.held(),
                c.world_from_voxel(),
            )
        };
        assert!(same(&window.cropped(b).unwrap()));
        assert!(same(&window.clone().into_cropped(b).unwrap()));
        assert!(window.cropped(VoxelBox::whole(v.dims())).is_err());
    }
}
