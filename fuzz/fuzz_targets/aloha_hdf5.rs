//! Fuzz the ALOHA HDF5 episode reader (structure, then the whole episode resized): must return Ok or Err, never panic, hang or allocate without bound
//! (`momo_data::fuzzing::aloha_hdf5`, also run as a bounded mutation test by `cargo test`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| momo_data::fuzzing::aloha_hdf5(data));
