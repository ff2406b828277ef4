//! Dataset evaluation: the paper's Tables 2 and 3, baselines and statistics.

pub mod batch;
pub mod bench;
pub mod dataset;
pub mod metrics;
pub mod mismatch;
pub mod tables;
