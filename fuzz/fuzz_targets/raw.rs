//! A raw brick and its parameters, from memory: the input's form is in `volslice_fuzz::raw`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volslice_fuzz::raw(data));
