//! One DICOM file, from memory: the input is the file after its 128-byte preamble and `DICM`
//! magic (the target puts them back), so that no mutation is spent on the preamble.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volslice_fuzz::dicom(data));
