//! An attached NRRD, from memory: the input's form is in `volslice_fuzz::nrrd_attached`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volslice_fuzz::nrrd_attached(data));
