//! Fuzz target `model_use`: the body is `targets::model_use` in ../targets.rs (shared with the replay test).
#![no_main]

#[path = "../targets.rs"]
mod targets;

libfuzzer_sys::fuzz_target!(|data: &[u8]| targets::model_use(data));
