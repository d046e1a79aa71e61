//! volslice: texture-slicing direct volume rendering on wgpu, measured against a ray-cast
//! reference.
//!
//! # From the top
//!
//! A [`Scene`] holds a [`Volume`] (scalar samples with anisotropic spacing), a
//! [`TransferFunction`] (scalar to colour and opacity), a [`Camera`] and an optional headlight.
//! Every rendering method implements [`Renderer`]: give it the scene and a [`FrameSpec`] (image
//! size, sample distance) and it returns a [`Frame`], an [`Image`] of linear premultiplied RGBA
//! plus what it measured. GPU methods (feature `gpu`, on by default) run on a `gpu::GpuContext`.
//!
//! Conventions (also in `ARCHITECTURE.md`): the volume box is centred at the origin with extent
//! `dims * spacing`; voxel centres sit at `(i + 0.5) * spacing` from the box corner; sampling
//! is trilinear, clamp-to-edge. Azimuth rotates about +Y, elevation tilts toward +Y; azimuth 0,
//! elevation 0 looks from +Z toward -Z. A transfer-function opacity is the opacity of a
//! segment of length `opacity_unit_distance`; other lengths go through
//! `a' = 1 - (1 - a)^(dt'/dt)` ([`scene::optics::correct_opacity`]).

pub mod distributed;
pub mod error;
mod files;
pub mod format;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod image;
#[cfg(feature = "gpu")]
pub mod inspect;
pub mod io;
pub mod measure;
pub mod methods;
#[cfg(feature = "gpu")]
pub mod quality;
pub mod render;
pub mod scene;
#[cfg(feature = "gpu")]
pub mod shaders;
#[cfg(feature = "viewer")]
pub mod viewer;

pub use error::{Error, Result};
pub use image::Image;
pub use render::{Frame, FrameSpec, FrameStats, Method, Renderer};
pub use scene::camera::{Camera, CameraFrame, Projection, Ray};
pub use scene::optics::Light;
pub use scene::orientation::{Orientation, View};
pub use scene::transfer::{ControlPoint, TransferFunction};
pub use scene::volume::{ScalarData, ScalarType, Volume, VoxelBox};
pub use scene::Scene;
