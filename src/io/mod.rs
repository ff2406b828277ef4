//! Input and output with no GUI and no GPU: frame sources.

pub mod calib;
pub mod ffmpeg;
pub mod folder;
pub mod mp4;
pub mod mp4_writer;
pub mod npy;
pub mod onnx_depth;
pub mod ply;
pub mod sam;
pub mod source;

pub use source::{Decoder, FrameSource, SourceError, SourceInfo, open, open_with};
