//! Sort-last distributed rendering, the CPU side: each rank renders its part of the volume,
//! and the partial images are composited in visibility order.
//!
//! - [`KdTree`]: the bricks cut into one [`Part`] per rank, balanced by weight, shaped for
//!   binary swap with folding.
//! - [`Comm`]: the messages the compositor needs; [`LocalComm`] runs ranks as threads, and
//!   with feature `mpi`, `MpiComm` over MPI.
//! - [`composite()`]: binary swap with folding; [`agree`] and the `all_reduce_*` helpers for
//!   error agreement and small reductions.
//! - [`binary_swap_model`]: the cost model of the compositing.
//! - [`check`]: random partial images and the sequential composite the tests compare with.

pub mod check;
pub mod comm;
pub mod composite;
pub mod frame;
pub mod kdtree;
pub mod model;
#[cfg(feature = "mpi")]
pub mod mpi;
#[cfg(test)]
mod tests;

pub use comm::{
    agree, all_reduce_max_f32, all_reduce_max_u64, all_reduce_min_f32, all_reduce_sum_f64,
    all_reduce_sum_u64, Comm, LocalComm,
};
pub use composite::{composite, over, swap_range, CompositeStats};
pub use kdtree::{KdTree, Node, NodeKind, Part, Split};
pub use model::{binary_swap_model, ModelRow};
#[cfg(feature = "mpi")]
pub use mpi::{MpiComm, MpiUniverse};
