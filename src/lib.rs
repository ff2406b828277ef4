//! Stenoscope: subglottic stenosis measured from bronchoscopy video alone.
//!
//! | module | role |
//! |---|---|
//! | [`pipeline`] | pure stages: frames, FOV, segmentation, tracking, camera, depth, 3D model, sections, grade |
//! | [`io`] | frame sources (MP4/H.264, frame folders, ffmpeg), calibration, ONNX depth, npy, PLY |
//! | [`workflow`] | runs step 1 over a source in parallel (progress, cancel) and step 2 at a frame |
//! | [`synth`] | phantom procedures with ground truth |
//! | [`eval`] | dataset benchmark: Tables 2 and 3, baselines, statistics |
//! | [`render`] | wgpu offscreen renderer |
//! | [`report`] | the clinical PDF report |

pub mod app;
pub mod eval;
pub mod io;
pub mod pipeline;
pub mod render;
pub mod report;
pub mod synth;
pub mod workflow;
