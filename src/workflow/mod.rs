//! Runs pipeline stages over frame sources: threads, progress and cancellation
//! live here so that the stages stay pure. [`analyze()`] is the one entry point
//! every consumer calls.

pub mod analysis_json;
pub mod analyze;
pub mod keyframe;
pub mod measure;
pub mod uncertainty;

pub use analyze::{AnalysisError, ProcedureAnalysis, Request, TrackingStart, analyze};
