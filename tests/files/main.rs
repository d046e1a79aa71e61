//! What is read and written: the volume readers (NIfTI, NRRD, raw, VTK image data, DICOM) and
//! their errors, the fuzz targets' inputs replayed, image output, and the source tree's layering.
//!
//! One binary with a module per area (tests/common/harness.rs): it builds and links once,
//! and its trials share one context per backend.

#[path = "../common/mod.rs"]
mod common;

#[cfg(feature = "dicom")]
mod dicom;
mod fuzz_regressions;
mod io;
mod layering;
mod output;
mod vti;
#[cfg(feature = "zarr")]
mod zarr;

fn main() -> std::process::ExitCode {
    common::harness::run_groups(vec![
        #[cfg(feature = "dicom")]
        ("dicom", dicom::tests()),
        ("fuzz_regressions", fuzz_regressions::tests()),
        ("io", io::tests()),
        ("layering", layering::tests()),
        ("output", output::tests()),
        ("vti", vti::tests()),
        #[cfg(feature = "zarr")]
        ("zarr", zarr::tests()),
    ])
}
