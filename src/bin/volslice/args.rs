//! Arguments shared by the subcommands: which scene, which camera, which method options.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use volslice::gpu::FormatChoice;
use volslice::scene::mode::{IsoOutput, RenderMode};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, Light, Projection, Scene, TransferFunction, Volume};

/// A scene as the flags make it ([`SceneArgs::scene_for_view`]).
pub(crate) struct Loaded {
    /// The scene.
    pub(crate) scene: Scene,
    /// A label map's table, where the scene's transfer function was made from one.
    #[cfg_attr(
        not(feature = "viewer"),
        allow(dead_code, reason = "the viewer edits the table")
    )]
    pub(crate) table: Option<volslice::scene::labels::LabelTable>,
    /// What a read by level of detail chose (an OME-Zarr store without --level).
    pub(crate) lod: Option<volslice::io::lod::ViewPlan>,
}

/// A still view of an OME-Zarr store read as parts from several levels
/// ([`SceneArgs::levels_for_view`]).
pub(crate) struct LevelsLoaded {
    /// The scene of the nearest part (its camera, light, transfer function and the rest are
    /// every part's; `methods::levels::LevelsRenderer` draws the parts).
    pub(crate) scene: Scene,
    /// Every part's volume and the box of it drawn, front to back.
    pub(crate) parts: Vec<(Arc<Volume>, volslice::VoxelBox)>,
    /// What was chosen.
    pub(crate) plan: volslice::io::lod::LevelsPlan,
}

/// Where the volume comes from and how it is classified and seen.
#[derive(Args, Debug, Clone)]
pub(crate) struct SceneArgs {
    /// A volume file: .nrrd, .nhdr, .nii, .nii.gz, .vti, a DICOM series (a folder of its
    /// files, or one .dcm file), or a raw brick with --raw.
    #[arg(long, conflicts_with = "phantom")]
    pub(crate) volume: Option<PathBuf>,
    /// The DICOM series to read from a --volume folder holding several: its index as `volslice
    /// inspect` lists it (from 1) or its SeriesInstanceUID; by default the largest.
    #[arg(long, requires = "volume", conflicts_with = "raw")]
    pub(crate) series: Option<String>,
    /// Describes a raw --volume file: DIMS:TYPE:SPACING[:ENDIAN], e.g. 256x256x128:u16:1x1x2:little.
    #[arg(long, requires = "volume")]
    pub(crate) raw: Option<String>,
    /// An OME-Zarr --volume's resolution level to read (0, the default: the finest; `volslice
    /// inspect` lists them).
    #[arg(long, requires = "volume", value_name = "N")]
    pub(crate) level: Option<usize>,
    /// An OME-Zarr --volume without --level is read by level of detail: the coarsest level
    /// whose voxels span at most this many pixels at the nearest point the view sees, and of
    /// it only the part the view sees (docs/OPTIONS.md, "Level of detail"; 0: level 0).
    #[arg(long, value_name = "PIXELS", default_value_t = 1.0)]
    pub(crate) lod_error: f64,
    /// How a still perspective view of an OME-Zarr --volume read by level of detail takes its
    /// levels: `mixed`, parts of the view each from the coarsest level --lod-error allows at
    /// the part's nearest point (a GPU method in composite mode, without --crop, --clip,
    /// --overlay or a label map); `one`, the level the nearest visible point needs for all of
    /// it; `auto`, mixed where one level would not fit --cpu-memory-budget at that detail,
    /// else one (a frame of parts draws a pass per part, slower per frame: docs/OPTIONS.md,
    /// "Level of detail").
    #[arg(long, value_enum, default_value_t = LodLevelsArg::Auto)]
    pub(crate) lod_levels: LodLevelsArg,
    /// The most MiB of samples an OME-Zarr --volume read by level of detail may hold: a finer
    /// level whose view needs more gives way to a coarser one [default: half the machine's
    /// memory].
    #[arg(long, value_name = "MIB")]
    pub(crate) cpu_memory_budget: Option<u64>,
    /// An OME-Zarr --volume's time point, where it has a time axis [default: 0].
    #[arg(long, requires = "volume", value_name = "T")]
    pub(crate) time: Option<u64>,
    /// An OME-Zarr --volume's channel, where it has a channel axis [default: 0].
    #[arg(long, requires = "volume", value_name = "C")]
    pub(crate) channel: Option<u64>,
    /// A built-in phantom: sphere, marschner-lobb, slab, ct (the default scene).
    #[arg(long)]
    pub(crate) phantom: Option<String>,
    /// Voxels per side of the phantom.
    #[arg(long, default_value_t = 128)]
    pub(crate) phantom_size: u32,
    /// Transfer function JSON: {"points": [[value, r, g, b, a], ...], "opacity_unit_distance": D}.
    #[arg(long)]
    pub(crate) tf: Option<PathBuf>,
    /// Whether the volume is a label map (a segmentation): `auto` takes it for one when it is
    /// unmistakably one (integer samples, 2 to 64 distinct values, piecewise constant;
    /// `inspect` says), `on`, `off`. A label map is sampled by the winning label (no false
    /// labels between two: docs/OPTIONS.md, "Label maps"), post-classified, composite only,
    /// and coloured by a categorical table (--labels-table, or distinct colours with the
    /// background hidden). `--distributed` takes `auto` as `off`.
    #[arg(long, value_enum, default_value_t = LabelsArg::Auto)]
    pub(crate) labels: LabelsArg,
    /// The label map's table: CSV (value,name,r,g,b,a[,visible] per line, linear RGB and
    /// opacity in [0, 1]) or JSON ([{"value": 1, "name": "liver", "color": [r, g, b],
    /// "opacity": a, "visible": true}, ...]); labels it leaves out are transparent.
    #[arg(long, value_name = "FILE")]
    pub(crate) labels_table: Option<PathBuf>,
    /// A segmentation drawn over the volume: a label map in any format --volume reads, on its
    /// own grid, placed by its own orientation (two files without one share their boxes'
    /// centre). Sampled at every sample of the volume by the winning label and combined with
    /// it as one medium (extinctions add; docs/OPTIONS.md, "Overlays"), on every method;
    /// composite, post-classified, the overlay unshaded.
    #[arg(long, value_name = "FILE")]
    pub(crate) overlay: Option<PathBuf>,
    /// The overlay's table (the formats of --labels-table); by default the segmentation's
    /// header (.seg.nrrd) or distinct colours with the background hidden.
    #[arg(long, value_name = "FILE", requires = "overlay")]
    pub(crate) overlay_table: Option<PathBuf>,
    /// Where the camera looks from before --azimuth and --elevation: an anatomical view
    /// (radiological conventions: anterior looks at the face, superior up, the patient's left
    /// on the image's right; docs/CONVENTIONS.md, "Patient orientation"), `axes` for the world axes (0, 0
    /// looks from +Z with +Y up), or `auto`: anterior for a volume whose file gives its
    /// orientation, axes otherwise.
    #[arg(long, default_value = "auto", value_parser = parse_view)]
    pub(crate) view: volslice::View,
    /// Camera azimuth in degrees: a rotation about the view's up, toward the view's right
    /// [default: 0 with --view, else 30].
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) azimuth: Option<f64>,
    /// Camera elevation in degrees, toward the view's up, in [-90, 90] [default: 0 with
    /// --view, else 20].
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) elevation: Option<f64>,
    /// Eye distance from the volume centre in world units (default: fit the volume).
    #[arg(long)]
    pub(crate) distance: Option<f64>,
    /// Projection.
    #[arg(long, value_enum, default_value_t = ProjectionArg::Ortho)]
    pub(crate) projection: ProjectionArg,
    /// Vertical field of view in degrees, for perspective.
    #[arg(long, default_value_t = 40.0)]
    pub(crate) fov: f64,
    /// Gradient shading with a headlight (always on in --mode iso).
    #[arg(long)]
    pub(crate) shading: bool,
    /// What each ray's samples become: composite (emission-absorption compositing), mip
    /// (maximum intensity projection), minip (minimum), average (the mean along the ray), or
    /// iso (the first crossing of --iso, shaded). The projections map the projected value
    /// through the transfer function, whose opacity becomes the pixel's; iso colours the
    /// surface with the transfer function's colour at its value. The ray caster and the
    /// reference draw every mode; the slicers composite only (for now).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(volslice::scene::mode::MODE_NAMES))]
    pub(crate) mode: Option<String>,
    /// Isosurface values in data units, comma-separated (up to 8); implies --mode iso.
    #[arg(
        long,
        value_name = "V[,V...]",
        allow_hyphen_values = true,
        value_delimiter = ','
    )]
    pub(crate) iso: Option<Vec<f64>>,
    /// In --mode iso: write the shaded surface (shaded), or its distance along each ray in
    /// world units from the ray's start on the near plane (depth: RGB, alpha 1; EXR keeps it).
    #[arg(long, value_enum, default_value_t = IsoOutputArg::Shaded)]
    pub(crate) iso_output: IsoOutputArg,
    /// In --mode iso, the GPU methods: bisection steps refining each surface crossing between
    /// the two samples (or slices) that bracket it, before a final linear interpolation (0:
    /// the interpolation alone), 0..=16. Each step halves the crossing's error; 4 put it
    /// within 0.01 voxel at one sample per voxel on the sphere phantom.
    #[arg(long, default_value_t = volslice::scene::mode::DEFAULT_ISO_REFINEMENT)]
    pub(crate) iso_refinement: u32,
    /// A clipping plane keeping NX x + NY y + NZ z <= D, in the world frame (the patient
    /// axes centred on the volume, millimetres for an oriented volume; docs/CONVENTIONS.md);
    /// repeat for up to 6. Every method cuts each ray's interval at the planes before placing
    /// samples (docs/OPTIONS.md: what that costs the slicers).
    #[arg(long, value_name = "NX,NY,NZ,D", allow_hyphen_values = true)]
    pub(crate) clip: Vec<String>,
    /// Crops the volume to half-open voxel index ranges X0:X1,Y0:Y1,Z0:Z1 (a side left empty
    /// is the first or last voxel, `:` the whole axis): every method renders the region as a
    /// volume of its own, in place, with the camera fitted to the whole volume; the GPU
    /// methods hold only the region.
    #[arg(long, value_name = "X0:X1,Y0:Y1,Z0:Z1")]
    pub(crate) crop: Option<String>,
}

/// `--labels`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LabelsArg {
    /// A label map when unmistakably one.
    Auto,
    /// Always a label map.
    On,
    /// Never a label map.
    Off,
}

/// `--iso-output`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum IsoOutputArg {
    /// The shaded surface.
    Shaded,
    /// The surface's distance along each ray.
    Depth,
}

/// `--lod-levels`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LodLevelsArg {
    /// Mixed where one level would not fit the budget at the detail the view needs.
    Auto,
    /// Parts from several levels, where the view's depth asks for them.
    Mixed,
    /// One level for the whole view.
    One,
}

/// The projection on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ProjectionArg {
    /// Parallel projection.
    Ortho,
    /// Perspective projection with --fov.
    Perspective,
}

impl SceneArgs {
    /// Loads the volume (or builds the phantom) and assembles the scene, for images of
    /// `size` (an OME-Zarr store is read by level of detail for that view; `None`: 1024x1024).
    pub(crate) fn scene(&self, size: Option<(u32, u32)>) -> anyhow::Result<Scene> {
        Ok(self.scene_for_view(size, true)?.scene)
    }

    /// [`SceneArgs::scene`] with, for a label map, the table its transfer function was made
    /// from (`--labels-table`, a segmentation's header or the default; the viewer edits it;
    /// `None` for a scalar volume, and where `--tf` replaced the table's transfer function),
    /// and what a read by level of detail chose.
    /// A viewer (`still: false`) reads the level whole, within --crop: its camera moves.
    pub(crate) fn scene_for_view(
        &self,
        size: Option<(u32, u32)>,
        still: bool,
    ) -> anyhow::Result<Loaded> {
        let (camera, _) = self.camera_and_light();
        let mut lod = None;
        let (volume, default_tf) = match (&self.volume, self.lod_selection()) {
            (Some(path), Some(selection)) => {
                let size = size.unwrap_or((1024, 1024));
                let (volume, tf, plan) = self.read_by_lod(path, selection, &camera, size, still)?;
                lod = Some(plan);
                (volume, tf)
            }
            (Some(path), None) => {
                let v = match (self.level, self.time, self.channel) {
                    (None, None, None) => {
                        read_volume(path, self.raw.as_deref(), self.series.as_deref())?
                    }
                    (level, time, channel) => volslice::io::read_ome_zarr(
                        path,
                        volslice::io::ZarrSelection {
                            level: level.unwrap_or(0),
                            time: time.unwrap_or(0),
                            channel: channel.unwrap_or(0),
                        },
                    )
                    .context("--level, --time and --channel select within an OME-Zarr store")?,
                };
                let tf = volslice::scene::transfer::presets::for_volume(&v);
                (v, tf)
            }
            (None, _) => {
                let name = self.phantom.as_deref().unwrap_or("ct");
                let p: Phantom = name.parse()?;
                if !(2..=1024).contains(&self.phantom_size) {
                    bail!("--phantom-size {} must be in 2..=1024", self.phantom_size);
                }
                (p.volume(self.phantom_size)?, p.transfer_function())
            }
        };
        let (volume, default_tf, table) = self.as_labels(volume, default_tf)?;
        let given_tf = self.transfer_function()?;
        let table = table.filter(|_| given_tf.is_none());
        let tf = given_tf.unwrap_or(default_tf);
        let scene = match &lod {
            // A read by level of detail took --crop already: the scene is cropped to its window.
            Some(plan) => plan.scene(volume, tf)?,
            None => {
                let crop = self
                    .crop
                    .as_deref()
                    .map(|c| volslice::VoxelBox::parse(c, volume.dims()))
                    .transpose()?;
                let scene = Scene::new(Arc::new(volume), tf);
                match crop {
                    Some(c) => scene.with_crop(c)?,
                    None => scene,
                }
            }
        };
        let scene = self.seen(scene)?;
        Ok(Loaded { scene, table, lod })
    }

    /// The time point and channel a --volume that is an OME-Zarr store is read by level of
    /// detail at, where it is one (and not read at a --level, nor described by --raw or
    /// --series); `None` otherwise.
    fn lod_selection(&self) -> Option<volslice::io::ZarrSelection> {
        let path = self.volume.as_ref()?;
        (self.level.is_none()
            && self.raw.is_none()
            && self.series.is_none()
            && volslice::io::is_ome_zarr(path))
        .then(|| volslice::io::ZarrSelection {
            level: 0,
            time: self.time.unwrap_or(0),
            channel: self.channel.unwrap_or(0),
        })
    }

    /// `scene` with the overlay, camera, light, mode and clipping planes of the flags.
    fn seen(&self, scene: Scene) -> anyhow::Result<Scene> {
        let (camera, light) = self.camera_and_light();
        Ok(scene
            .with_overlay(self.overlay()?)
            .with_camera(camera)
            .with_light(light)
            .with_mode(self.render_mode()?)
            .with_clip_planes(
                self.clip
                    .iter()
                    .map(|c| volslice::scene::clip::ClipPlane::parse(c))
                    .collect::<volslice::Result<Vec<_>>>()?,
            )?)
    }

    /// A still view of `size` of an OME-Zarr --volume read by level of detail as parts from
    /// several levels (docs/OPTIONS.md, "Level of detail"), drawn through `options`'s bricks:
    /// `None` where one level serves the view (parallel projection, a view whose parts would
    /// all take one level), or where a frame of parts does not draw what the flags ask
    /// (--level, --crop, --clip, --overlay, a mode other than composite, a label map): then
    /// [`SceneArgs::scene_for_view`] reads one level.
    pub(crate) fn levels_for_view(
        &self,
        size: (u32, u32),
        options: &volslice::methods::AllOptions,
        sample_distance: Option<f64>,
    ) -> anyhow::Result<Option<LevelsLoaded>> {
        let (Some(path), Some(selection)) = (&self.volume, self.lod_selection()) else {
            return Ok(None);
        };
        let one_level = self.lod_levels == LodLevelsArg::One
            || self.crop.is_some()
            || !self.clip.is_empty()
            || self.overlay.is_some()
            || self.labels == LabelsArg::On
            || self.labels_table.is_some()
            || self.render_mode()? != RenderMode::Composite;
        if one_level {
            return Ok(None);
        }
        let (camera, _) = self.camera_and_light();
        let lod = self.level_of_detail(true)?;
        let brick = options
            .raycast
            .bricking
            .brick_size
            .or(options.view_aligned.bricking.brick_size);
        let apron = |s: [f64; 3]| volslice::methods::levels::part_apron(sample_distance, s);
        let parts = volslice::io::lod::PartOptions {
            mix: match self.lod_levels {
                LodLevelsArg::Auto => volslice::io::lod::MixLevels::Auto,
                LodLevelsArg::Mixed => volslice::io::lod::MixLevels::Always,
                LodLevelsArg::One => volslice::io::lod::MixLevels::Never,
            },
            brick,
            apron: &apron,
        };
        let read = volslice::io::lod::read_ome_zarr_levels_for_view(
            path, selection, &camera, size, lod, &parts,
        )
        .context(
            "reading the OME-Zarr store by level of detail (--lod-error, --cpu-memory-budget)",
        )?;
        let Some(read) = read else {
            return Ok(None);
        };
        // A label map (as --labels auto takes the nearest part) is read from one level.
        if self.labels_table_for(&read.volumes[0])?.is_some() {
            return Ok(None);
        }
        log::info!("{}: {}", path.display(), read.plan.describe());
        let tf = self
            .transfer_function()?
            .unwrap_or_else(|| read.default_tf.clone());
        Ok(Some(LevelsLoaded {
            scene: self.seen(read.scene(&tf)?)?,
            parts: read.parts(),
            plan: read.plan,
        }))
    }

    /// Reads an OME-Zarr store by level of detail for a view of `size` through `camera`
    /// (`--lod-error`, `--cpu-memory-budget`, `--crop` in level 0's voxels): the window read,
    /// its default transfer function and the plan ([`volslice::io::lod::ViewRead`]).
    fn read_by_lod(
        &self,
        path: &std::path::Path,
        selection: volslice::io::ZarrSelection,
        camera: &Camera,
        size: (u32, u32),
        still: bool,
    ) -> anyhow::Result<(Volume, TransferFunction, volslice::io::lod::ViewPlan)> {
        use volslice::io::lod::read_ome_zarr_for_view;
        let lod = self.level_of_detail(still)?;
        let crop = match &self.crop {
            Some(c) => {
                let info = volslice::io::read_volume_info(path)?;
                Some(volslice::VoxelBox::parse(c, info.dims)?)
            }
            None => None,
        };
        let read = read_ome_zarr_for_view(path, selection, camera, size, crop, lod).context(
            "reading the OME-Zarr store by level of detail (--lod-error, --cpu-memory-budget)",
        )?;
        log::info!("{}: {}", path.display(), read.plan.describe());
        Ok((read.volume, read.default_tf, read.plan))
    }

    /// `--lod-error` and `--cpu-memory-budget` (MiB; default half the machine's memory), for
    /// a still image (`still`: only the view's window is read) or a viewer.
    pub(crate) fn level_of_detail(
        &self,
        still: bool,
    ) -> anyhow::Result<volslice::io::lod::LevelOfDetail> {
        let cpu_budget = match self.cpu_memory_budget {
            Some(m) => volslice::methods::budget_bytes("cpu-memory-budget", m)
                .with_context(|| format!("--cpu-memory-budget {m}"))?,
            None => volslice::io::lod::default_cpu_budget(),
        };
        Ok(volslice::io::lod::LevelOfDetail {
            max_voxel_px: self.lod_error,
            cpu_budget,
            view_window: still,
        })
    }

    /// The rendering mode of `--mode`, `--iso` and `--iso-output`.
    pub(crate) fn render_mode(&self) -> anyhow::Result<RenderMode> {
        let name = match (&self.mode, &self.iso) {
            (Some(m), _) => m.as_str(),
            (None, Some(_)) => "iso",
            (None, None) => "composite",
        };
        let mode = RenderMode::parse(name, self.iso.as_deref())?;
        if let RenderMode::Isosurface(iso) = mode {
            let mut iso = iso.with_refinement(self.iso_refinement)?;
            if self.iso_output == IsoOutputArg::Depth {
                iso.output = IsoOutput::Depth;
            }
            return Ok(RenderMode::Isosurface(iso));
        }
        if self.iso_output == IsoOutputArg::Depth {
            bail!("--iso-output depth applies to --mode iso");
        }
        Ok(mode)
    }

    /// The table `volume` is coloured by where --labels (and --labels-table, or a
    /// segmentation's header) take it for a label map; `None` for a scalar volume.
    fn labels_table_for(
        &self,
        volume: &Volume,
    ) -> anyhow::Result<Option<volslice::scene::labels::LabelTable>> {
        use volslice::scene::labels::{table_for, LabelsChoice};
        // A 3D Slicer segmentation names its segments (value, name, colour) in its header.
        let segments = match &self.volume {
            Some(path) => volslice::io::read_segment_table(path)?,
            None => None,
        };
        let choice = match self.labels {
            LabelsArg::Auto => LabelsChoice::Auto,
            LabelsArg::On => LabelsChoice::On,
            LabelsArg::Off => LabelsChoice::Off,
        };
        Ok(table_for(
            volume,
            choice,
            segments,
            self.labels_table.as_deref(),
        )?)
    }

    /// The volume read as `--labels` says, its default transfer function and, for a label
    /// map, the categorical table that function is made from (`--labels-table`, the
    /// segmentation's header, or distinct colours with the background hidden).
    fn as_labels(
        &self,
        volume: volslice::Volume,
        default_tf: TransferFunction,
    ) -> anyhow::Result<(
        volslice::Volume,
        TransferFunction,
        Option<volslice::scene::labels::LabelTable>,
    )> {
        use volslice::scene::labels::VolumeKind;
        match self.labels_table_for(&volume)? {
            Some(table) => {
                let tf = table.transfer_function()?;
                Ok((volume.with_kind(VolumeKind::Labels)?, tf, Some(table)))
            }
            // A file's own label intent (NIfTI) gives way to --labels off.
            None => Ok((volume.with_kind(VolumeKind::Scalar)?, default_tf, None)),
        }
    }

    /// The segmentation of `--overlay`, with `--overlay-table`, its header's table or the
    /// default one.
    fn overlay(&self) -> anyhow::Result<Option<volslice::scene::overlay::Overlay>> {
        use volslice::scene::labels::{LabelTable, VolumeKind};
        let Some(path) = &self.overlay else {
            return Ok(None);
        };
        let context = || format!("--overlay {}", path.display());
        let volume = volslice::io::read_volume(path).with_context(context)?;
        let table = match &self.overlay_table {
            Some(t) => LabelTable::from_file(t)
                .with_context(|| format!("--overlay-table {}", t.display()))?,
            None => match volslice::io::read_segment_table(path)? {
                Some(table) => table,
                None => LabelTable::default_for(&volume).with_context(context)?,
            },
        };
        let volume = volume.with_kind(VolumeKind::Labels).with_context(context)?;
        Ok(Some(
            volslice::scene::overlay::Overlay::new(volume, table).with_context(context)?,
        ))
    }

    /// The transfer function of `--tf`, if given.
    pub(crate) fn transfer_function(&self) -> anyhow::Result<Option<TransferFunction>> {
        self.tf
            .as_ref()
            .map(|path| {
                TransferFunction::from_json_file(path)
                    .with_context(|| format!("reading --tf {}", path.display()))
            })
            .transpose()
    }

    /// The camera and the headlight the flags ask for.
    pub(crate) fn camera_and_light(&self) -> (Camera, Option<Light>) {
        // An explicit view is an exact view; offsets from it default to none.
        let explicit = self.view != volslice::View::Auto;
        let mut camera = Camera::orbit(
            self.azimuth.unwrap_or(if explicit { 0.0 } else { 30.0 }),
            self.elevation.unwrap_or(if explicit { 0.0 } else { 20.0 }),
        )
        .with_view(self.view);
        camera.distance = self.distance;
        if self.projection == ProjectionArg::Perspective {
            camera.projection = Projection::Perspective {
                fov_y_deg: self.fov,
            };
        }
        (camera, self.shading.then(Light::default))
    }

    /// A short description for logs: source, dims, spacing.
    pub(crate) fn describe(scene: &Scene) -> String {
        let v: &Volume = scene.volume();
        let d = v.dims();
        let s = v.spacing();
        let (lo, hi) = v.value_range();
        format!(
            "{}x{}x{} voxels, spacing {:.3}x{:.3}x{:.3}, values {lo}..{hi}",
            d[0], d[1], d[2], s.x, s.y, s.z
        )
    }
}

/// The volume at `path`: a raw brick described by `raw`, the DICOM series `series` of a
/// folder, or any file `io::read_volume` reads (`io::Source`).
pub(crate) fn read_volume(
    path: &std::path::Path,
    raw: Option<&str>,
    series: Option<&str>,
) -> anyhow::Result<Volume> {
    Ok(volslice::io::Source { raw, series }.read(path)?)
}

/// A `--view` name.
fn parse_view(s: &str) -> anyhow::Result<volslice::View> {
    Ok(volslice::View::parse(s)?)
}

/// `WxH` image size.
pub(crate) fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let Some((w, h)) = s.split_once(['x', 'X']) else {
        bail!("size {s:?} must look like 512x512");
    };
    let w: u32 = w
        .trim()
        .parse()
        .with_context(|| format!("width in {s:?}"))?;
    let h: u32 = h
        .trim()
        .parse()
        .with_context(|| format!("height in {s:?}"))?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        bail!("size {w}x{h}: each side must be in 1..=16384");
    }
    Ok((w, h))
}

/// `r,g,b` in [0, 1].
pub(crate) fn parse_rgb(s: &str) -> anyhow::Result<[f32; 3]> {
    let parts: Vec<&str> = s.split(',').collect();
    let [r, g, b] = parts.as_slice() else {
        bail!("colour {s:?} must be r,g,b with each in [0, 1]");
    };
    let mut out = [0f32; 3];
    for (o, p) in out.iter_mut().zip([r, g, b]) {
        *o = p.trim().parse().with_context(|| format!("colour {s:?}"))?;
        if !(0.0..=1.0).contains(o) {
            bail!("colour {s:?}: each component must be in [0, 1]");
        }
    }
    Ok(out)
}

/// A framebuffer format name, or `auto`.
pub(crate) fn parse_format(s: &str) -> anyhow::Result<FormatChoice> {
    Ok(s.parse::<FormatChoice>()?)
}

/// `--slices-per-pass`: `auto` or a positive count.
pub(crate) fn parse_slices_per_pass(s: &str) -> anyhow::Result<Option<u32>> {
    if s == "auto" {
        return Ok(None);
    }
    match s.parse::<u32>() {
        Ok(n) if n > 0 => Ok(Some(n)),
        _ => bail!("--slices-per-pass {s:?}: use auto or a whole number from 1"),
    }
}

/// `--stats FILE`: a `.json` file in a folder that exists and can be written.
pub(crate) fn check_stats_path(p: &std::path::Path) -> anyhow::Result<()> {
    let json = p
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if !json {
        anyhow::bail!("--stats {}: use a .json file", p.display());
    }
    if p.is_dir() {
        anyhow::bail!("--stats {}: is a folder", p.display());
    }
    if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            anyhow::bail!(
                "--stats {}: folder {} does not exist",
                p.display(),
                dir.display()
            );
        }
    }
    // Read-only folders and /sys: say so before the render.
    volslice::io::output::check_writable(p).map_err(|e| anyhow::anyhow!("--stats: {e}"))?;
    Ok(())
}

/// `--out FILE`: a `.png` or `.exr` file in a folder that exists and can be written.
pub(crate) fn check_output_path(p: &std::path::Path) -> anyhow::Result<()> {
    let ext = p
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if ext != "png" && ext != "exr" {
        anyhow::bail!("--out {}: the extension must be .png or .exr", p.display());
    }
    if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            anyhow::bail!(
                "--out {}: folder {} does not exist",
                p.display(),
                dir.display()
            );
        }
    }
    // Read-only folders, /sys, a directory given as the file: say so before the render.
    volslice::io::output::check_writable(p).map_err(|e| anyhow::anyhow!("--out: {e}"))?;
    Ok(())
}
