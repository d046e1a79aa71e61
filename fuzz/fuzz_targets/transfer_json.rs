//! The transfer-function JSON, from memory: the input's form is in `volslice_fuzz::transfer_json`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volslice_fuzz::transfer_json(data));
