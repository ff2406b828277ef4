//! Runs pipeline stages over frame sources: threads, progress and cancellation
//! live here so that the stages stay pure.

pub mod step1;
pub mod step2;
