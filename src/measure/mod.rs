//! Measurement: image metrics against the reference (always built), and behind the `measure`
//! feature the benchmarks and the comparison demo's engine: the sweep, the fragment-cost
//! ladder, the compare sheet, the turntable and the drawing they share.

#[cfg(feature = "measure")]
pub mod compare;
#[cfg(feature = "measure")]
pub mod draw;
pub mod estimate;
#[cfg(feature = "measure")]
pub mod ladder;
#[cfg(feature = "gpu")]
#[doc(hidden)]
pub mod layouts;
pub mod metrics;
#[cfg(feature = "measure")]
pub mod sweep;
#[cfg(feature = "measure")]
pub mod turntable;
