//! Input and output with no GUI and no GPU: frame sources and their opener,
//! calibration files, ONNX models, npy and PLY.

pub mod atomic;
pub mod calib;
pub mod dicom;
pub mod ffmpeg;
pub mod folder;
pub mod fov_png;
pub mod h264;
pub mod mp4;
pub mod mp4_boxes;
pub mod mp4_writer;
pub mod npy;
pub mod onnx_depth;
pub mod onnx_runtime;
pub mod open;
pub mod ply;
pub mod sam;
pub mod source;
pub mod study;

pub use open::{Decoder, open, open_with};
pub use source::{FrameSource, SourceError, SourceInfo};
