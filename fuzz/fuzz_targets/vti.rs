//! A VTK image data file (`.vti`), from memory: the input is the file.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volslice_fuzz::vti(data));
