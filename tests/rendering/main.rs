//! The rendering methods and what they stand on: the GPU methods against the f64 reference,
//! bricking, parts, pre-integration, skipping, precision at the defaults, the artifacts the
//! lecture names, the shaders, the reference itself, the metrics and the phantoms.
//!
//! One binary with a module per area (tests/common/harness.rs): it builds and links once,
//! and its trials share one context per backend.

#[path = "../common/mod.rs"]
mod common;

mod artifacts;
mod axis_aligned;
mod bricking;
mod clipping;
mod embedding;
mod estimate;
mod gpu_smoke;
mod labels;
#[cfg(feature = "zarr")]
mod lod;
mod metrics;
mod modes;
mod orientation;
mod overlay;
mod parts;
mod phantom;
mod precision;
#[cfg(feature = "measure")]
mod preintegration;
mod proxy;
mod raycast;
mod reference;
mod shaders;
#[cfg(feature = "measure")]
mod skipping;
mod stability;
mod target;
mod view_aligned;
mod volume_format;

fn main() -> std::process::ExitCode {
    common::harness::run_groups(vec![
        ("artifacts", artifacts::tests()),
        ("axis_aligned", axis_aligned::tests()),
        ("bricking", bricking::tests()),
        ("clipping", clipping::tests()),
        ("embedding", embedding::tests()),
        ("estimate", estimate::tests()),
        ("labels", labels::tests()),
        #[cfg(feature = "zarr")]
        ("lod", lod::tests()),
        ("gpu_smoke", gpu_smoke::tests()),
        ("metrics", metrics::tests()),
        ("modes", modes::tests()),
        ("orientation", orientation::tests()),
        ("overlay", overlay::tests()),
        ("parts", parts::tests()),
        ("phantom", phantom::tests()),
        ("precision", precision::tests()),
        #[cfg(feature = "measure")]
        ("preintegration", preintegration::tests()),
        ("proxy", proxy::tests()),
        ("raycast", raycast::tests()),
        ("reference", reference::tests()),
        ("shaders", shaders::tests()),
        #[cfg(feature = "measure")]
        ("skipping", skipping::tests()),
        ("stability", stability::tests()),
        ("target", target::tests()),
        ("view_aligned", view_aligned::tests()),
        ("volume_format", volume_format::tests()),
    ])
}
