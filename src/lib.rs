//! Stenoscope: subglottic stenosis measured from bronchoscopy video alone.
//!
//! | module | role |
//! |---|---|
//! | [`pipeline`] | pure stages: frames, FOV, segmentation, tracking |
//! | [`io`] | frame sources (MP4/H.264, frame folders, ffmpeg) |
//! | [`workflow`] | runs step 1 over a source in parallel, with progress and cancel |

pub mod eval;
pub mod io;
pub mod pipeline;
pub mod render;
pub mod report;
pub mod synth;
pub mod workflow;
