//! The frame-source trait; [`super::open()`] picks a source for a path.
//!
//! Sources stream: no source holds a whole video in memory. Each reports frame
//! count, fps and size, and gives frame-exact random access by 0-based index.

use std::path::PathBuf;

use crate::pipeline::frame::{GrayPlane, RgbFrame};

/// What a source knows about its frames.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceInfo {
    pub path: PathBuf,
    pub frames: usize,
    pub fps: f64,
    pub width: usize,
    pub height: usize,
    /// A short name of the decoder, e.g. "openh264", "png-folder", "ffmpeg".
    pub backend: &'static str,
    /// The patient, study and series of a DICOM recording; `None` for other inputs.
    pub study: Option<std::sync::Arc<super::study::StudyInfo>>,
}

#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("{path}: file not found")]
    NotFound { path: PathBuf },
    #[error("{path}: cannot read: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: the file is empty (0 bytes)")]
    Empty { path: PathBuf },
    #[error("{path}: not a valid MP4 file: {reason}")]
    BadMp4 { path: PathBuf, reason: String },
    #[error("{path}: no H.264 video track ({reason})")]
    NoVideoTrack { path: PathBuf, reason: String },
    #[error(
        "{path}: the video is {format} H.264, which openh264 cannot decode (it reads progressive 8-bit 4:2:0 only); install ffmpeg (e.g. `apt-get install ffmpeg`) to read it, or re-encode it as progressive 8-bit 4:2:0"
    )]
    UnsupportedH264 { path: PathBuf, format: String },
    #[error(
        "{path}: a fragmented MP4 (movie fragments, as recorders write to survive a crash), which the built-in reader does not index; install ffmpeg (e.g. `apt-get install ffmpeg`) to read it, or remux it with `ffmpeg -i IN -c copy OUT.mp4`"
    )]
    /// `cut_short`: the file ends inside its last fragment.
    FragmentedMp4 { path: PathBuf, cut_short: bool },
    #[error("{path}: H.264 decoding failed at frame {frame}: {reason}")]
    Decode { path: PathBuf, frame: usize, reason: String },
    #[error("{path}: the folder holds no PNG or JPEG frames")]
    NoFrames { path: PathBuf },
    #[error(
        "{path}: frame {index} is {got_w}x{got_h}, but the sequence is {want_w}x{want_h}; all frames must have one size"
    )]
    MixedSizes {
        path: PathBuf,
        index: usize,
        got_w: usize,
        got_h: usize,
        want_w: usize,
        want_h: usize,
    },
    #[error("{path}: cannot decode image: {reason}")]
    BadImage { path: PathBuf, reason: String },
    #[error(
        "{path}: this container or codec needs ffmpeg, which was not found on PATH; install it (e.g. `apt-get install ffmpeg`) or convert the file to H.264 MP4 or a folder of PNG frames"
    )]
    FfmpegMissing { path: PathBuf },
    #[error("{path}: ffmpeg could not read the file: {reason}")]
    Ffmpeg { path: PathBuf, reason: String },
    #[error(
        "{path}: frame {index} is out of range (the video has {frames} frames, indexed from 0)"
    )]
    OutOfRange { path: PathBuf, index: usize, frames: usize },
    #[error("{path}: {reason}")]
    Dicom { path: PathBuf, reason: String },
    #[error("{path}: the video has no frames")]
    NoVideoFrames { path: PathBuf },
}

/// A sequence of frames with random access.
pub trait FrameSource: Send {
    fn info(&self) -> &SourceInfo;

    /// Frame `index`, 0-based in presentation order. Reading consecutive indices
    /// is fast; any other index seeks exactly.
    fn frame(&mut self, index: usize) -> Result<RgbFrame, SourceError>;

    /// As [`FrameSource::frame`], into a reused buffer (no allocation per frame
    /// where the source supports it).
    fn frame_into(&mut self, index: usize, dst: &mut RgbFrame) -> Result<(), SourceError> {
        *dst = self.frame(index)?;
        Ok(())
    }

    /// Frame `index` in OpenCV gray ([`crate::pipeline::segment::gray_into`]
    /// of [`FrameSource::frame`]), into a reused plane: what step 1 reads. A
    /// source that decodes YUV converts straight to the same gray.
    fn gray_into(&mut self, index: usize, dst: &mut GrayPlane) -> Result<(), SourceError> {
        crate::pipeline::segment::gray_into(&self.frame(index)?, dst);
        Ok(())
    }

    /// Indices where decoding can start without earlier frames (sync samples for
    /// MP4). Consecutive chunks can be decoded in parallel by reopened sources.
    fn chunk_starts(&self) -> Vec<usize> {
        vec![0]
    }

    /// A second, independent handle on the same input.
    fn reopen(&self) -> Result<Box<dyn FrameSource>, SourceError>;

    /// The range check every source applies before decoding.
    fn check_index(&self, index: usize) -> Result<(), SourceError> {
        let info = self.info();
        if index < info.frames {
            Ok(())
        } else {
            Err(SourceError::OutOfRange { path: info.path.clone(), index, frames: info.frames })
        }
    }
}
