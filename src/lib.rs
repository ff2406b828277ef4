//! Stenoscope: subglottic stenosis measured from bronchoscopy video alone.
//!
//! | module | role |
//! |---|---|
//! | [`pipeline`] | pure stages: frames, FOV, segmentation, tracking, camera, depth, 3D model, sections, grade |
//! | [`io`] | frame sources (MP4/H.264, frame folders, ffmpeg), calibration, ONNX models, npy, PLY |
//! | [`workflow`] | the keyframe pass and the measurement over a procedure, and [`workflow::analyze()`], the one service |
//! | [`synth`] | phantom procedures with ground truth |
//! | [`eval`] | dataset benchmark: Tables 2 and 3, baselines, statistics |
//! | [`render`] | wgpu renderer of the 3D model |
//! | [`report`] | the clinical PDF report of an analysis |
//! | [`app`] | the review application: egui-free state and jobs, and the window |

pub mod app;
pub mod eval;
pub mod io;
pub mod pipeline;
pub mod render;
pub mod report;
pub mod synth;
pub mod workflow;
