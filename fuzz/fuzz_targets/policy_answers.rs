//! Fuzz the policy protocol: the input's lines are a policy's answers driving a real rollout,
//! which must end with success or an error, never a panic or a hang
//! (`momo_data::fuzzing::policy_answers`, also run on 10 000 random policies by `cargo test`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    momo_data::fuzzing::policy_answers(data);
});
