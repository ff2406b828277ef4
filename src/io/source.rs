//! The frame-source trait and the opener that picks a source for a path.
//!
//! Sources stream: no source holds a whole video in memory. Each reports frame
//! count, fps and size, and gives frame-exact random access by 0-based index.

use std::path::{Path, PathBuf};

use crate::pipeline::frame::RgbFrame;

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
    #[error("{path}: H.264 decoding failed at frame {frame}: {reason}")]
    Decode { path: PathBuf, frame: usize, reason: String },
    #[error("{path}: the folder holds no PNG or JPEG frames")]
    NoFrames { path: PathBuf },
    #[error("{path}: frame {index} is {got_w}x{got_h}, but the sequence is {want_w}x{want_h}; all frames must have one size")]
    MixedSizes { path: PathBuf, index: usize, got_w: usize, got_h: usize, want_w: usize, want_h: usize },
    #[error("{path}: cannot decode image: {reason}")]
    BadImage { path: PathBuf, reason: String },
    #[error(
        "{path}: this container or codec needs ffmpeg, which was not found on PATH; install it (e.g. `apt-get install ffmpeg`) or convert the file to H.264 MP4 or a folder of PNG frames"
    )]
    FfmpegMissing { path: PathBuf },
    #[error("{path}: ffmpeg could not read the file: {reason}")]
    Ffmpeg { path: PathBuf, reason: String },
    #[error("{path}: frame {index} is out of range (the video has {frames} frames, indexed from 0)")]
    OutOfRange { path: PathBuf, index: usize, frames: usize },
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

/// Which decoder reads a video file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decoder {
    /// For a pass over the whole video: the ffmpeg CLI when it is installed
    /// (the decoder and colour conversion OpenCV uses, so step 1 matches an
    /// OpenCV implementation pixel for pixel), openh264 otherwise.
    #[default]
    Auto,
    /// openh264 for H.264 MP4 (fast exact seeks), ffmpeg for other formats.
    Openh264,
    /// The ffmpeg CLI for every video file.
    Ffmpeg,
}

/// Opens a procedure for a sequential pass, with the decoder chosen as `choice` says.
/// Frame folders are read directly whatever the choice.
///
/// # Errors
/// As [`open`]; [`SourceError::FfmpegMissing`] when ffmpeg is asked for and missing.
pub fn open_with(path: &Path, choice: Decoder) -> Result<Box<dyn FrameSource>, SourceError> {
    let is_file = std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.len() > 0);
    let use_ffmpeg = match choice {
        Decoder::Openh264 => false,
        Decoder::Ffmpeg => true,
        Decoder::Auto => super::ffmpeg::available(),
    };
    if is_file && use_ffmpeg {
        // Reject renamed non-MP4 files with the same message either way.
        if super::mp4::looks_like_mp4(path)? {
            // Our own MP4 checks first (truncation, damage), and the index gives
            // the keyframes, so chunks decode in parallel.
            let chunks = match super::mp4::Mp4Source::open(path) {
                Ok(m) => m.chunk_starts(),
                Err(SourceError::NoVideoTrack { .. }) => vec![0],
                Err(e) => return Err(e),
            };
            return Ok(Box::new(super::ffmpeg::FfmpegSource::open(path)?.with_chunks(chunks)));
        }
        return Ok(Box::new(super::ffmpeg::FfmpegSource::open(path)?));
    }
    open(path)
}

/// Opens a procedure: a folder of frames, an H.264 MP4 through openh264, or
/// anything else through the ffmpeg command line.
///
/// # Errors
/// A [`SourceError`] naming the path and the problem.
pub fn open(path: &Path) -> Result<Box<dyn FrameSource>, SourceError> {
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => SourceError::NotFound { path: path.to_path_buf() },
        _ => SourceError::Io { path: path.to_path_buf(), source: e },
    })?;
    if meta.is_dir() {
        return Ok(Box::new(super::folder::FolderSource::open(path)?));
    }
    if meta.len() == 0 {
        return Err(SourceError::Empty { path: path.to_path_buf() });
    }
    if super::mp4::looks_like_mp4(path)? {
        match super::mp4::Mp4Source::open(path) {
            Ok(s) => return Ok(Box::new(s)),
            // An MP4 whose video is not H.264 (HEVC, MPEG-4 part 2, …) goes to ffmpeg.
            Err(SourceError::NoVideoTrack { .. }) if super::ffmpeg::available() => {}
            Err(e) => return Err(e),
        }
    }
    Ok(Box::new(super::ffmpeg::FfmpegSource::open(path)?))
}
