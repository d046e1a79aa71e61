//! volslice: texture-slicing direct volume rendering on wgpu, measured against a ray-cast
//! reference.

pub mod error;
pub mod image;
pub mod volume;

pub use error::{Error, Result};
pub use image::Image;
pub use volume::{ScalarData, ScalarType, Volume};
