//! The fuzz suite's shared parts: the mutation engine, the child-process
//! harness and the table of targets (used by `tests/fuzz_parsers.rs`).

pub mod harness;
pub mod mutate;
pub mod targets;
