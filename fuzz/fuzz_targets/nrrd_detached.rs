//! A detached NRRD (header and data file), from memory: the input's form is in `volslice_fuzz::nrrd_detached`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volslice_fuzz::nrrd_detached(data));
