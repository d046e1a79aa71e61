//! The rendering methods, one module each, and [`MethodConfig`]: the one place that turns a
//! method and its options into a renderer (feature `gpu`), so the command line, the comparison demo, the
//! viewer, the benchmarks and the tests build renderers the same way.
//!
//! | method | module | GPU renderer | offscreen [`Renderer`](crate::Renderer) |
//! |---|---|---|---|
//! | CPU f64 reference | [`mod@reference`] | | [`reference::ReferenceRenderer`] |
//! | GPU ray caster | [`raycast`] | [`raycast::Raycaster`] | [`raycast::RaycastRenderer`] |
//! | axis-aligned slicing | [`axis_aligned`] | [`axis_aligned::AxisAlignedSlicer`] | [`axis_aligned::AxisAlignedRenderer`] |
//! | view-aligned slicing | [`view_aligned`] (+ [`proxy`]) | [`view_aligned::ViewAlignedSlicer`] | [`view_aligned::ViewAlignedRenderer`] |
//!
//! Without the `gpu` feature only the CPU reference (and the proxy geometry) is built.
#![cfg_attr(
    not(feature = "gpu"),
    allow(
        rustdoc::broken_intra_doc_links,
        reason = "the table names the GPU modules"
    )
)]

#[cfg(feature = "gpu")]
pub mod axis_aligned;
pub mod levels;
pub mod proxy;
#[cfg(feature = "gpu")]
pub mod raycast;
pub mod reference;
#[cfg(feature = "gpu")]
pub mod skipping;
#[cfg(feature = "gpu")]
pub mod view_aligned;

#[cfg(feature = "gpu")]
mod config;
#[cfg(feature = "gpu")]
mod memory;
#[cfg(feature = "gpu")]
pub use config::{context_for, AllOptions, MethodConfig};
#[cfg(feature = "gpu")]
pub use memory::{budget_bytes, estimate_bytes, MemoryEstimate};
