//! Fuzz the pipeline TOML parser and each stage's command line: must return Ok or Err, never panic, hang or allocate without bound
//! (`momo_data::fuzzing::pipeline_toml`, also run as a bounded mutation test by `cargo test`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| momo_data::fuzzing::pipeline_toml(data));
