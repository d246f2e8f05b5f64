//! Fuzz the trainer protocol: the input's lines are a trainer's stdout, recorded as events, and
//! the artifacts they name are checked; never a panic (`momo_data::fuzzing::trainer_events`,
//! also run on 10 000 random trainers by `cargo test`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| momo_data::fuzzing::trainer_events(data));
