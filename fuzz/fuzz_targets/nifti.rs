//! A NIfTI-1 file, from memory: the input's form is in `volslice_fuzz::nifti`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volslice_fuzz::nifti(data));
