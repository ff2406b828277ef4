//! DICOM video: H.264 through our Annex-B index and openh264 (frame-exact
//! seeks, as for MP4); MPEG-2 and HEVC, and H.264 for a pass that asks for
//! ffmpeg, through the ffmpeg command line on the stream copied out of the file.
//!
//! The copy is a private temporary file (a folder only the user can read),
//! removed when the last source reading it is dropped.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::pixel::{self, PixelLayout};
use super::{Header, bad};
use crate::io::ffmpeg::FfmpegSource;
use crate::io::h264::annexb::{self, AnnexBError};
use crate::io::h264::{Fragment, H264Source};
use crate::io::source::{FrameSource, SourceError, SourceInfo};

/// The fragments of an encapsulated stream, laid end to end.
fn stream_fragments(path: &Path) -> Result<(File, Vec<Fragment>), SourceError> {
    let mut file =
        File::open(path).map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
    let len =
        file.metadata().map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?.len();
    let PixelLayout::Fragments { fragments, .. } =
        pixel::locate(&mut file, len, true, 0).map_err(|e| bad(path, e))?
    else {
        return Err(bad(path, "the video's pixel data is not encapsulated"));
    };
    let mut stream_start = 0u64;
    let pieces = fragments
        .into_iter()
        .map(|(file_offset, len)| {
            let f = Fragment { stream_start, file_offset, len };
            stream_start += len;
            f
        })
        .collect();
    Ok((file, pieces))
}

fn info(path: &Path, header: &Header, backend: &'static str) -> SourceInfo {
    SourceInfo {
        path: path.to_path_buf(),
        frames: 0,
        // Video IODs require Frame Time or Cine Rate; a file with neither plays at 25 fps.
        fps: header.fps.unwrap_or(25.0),
        width: 0,
        height: 0,
        backend,
        study: Some(Arc::new(header.study.clone())),
    }
}

/// Opens a DICOM H.264 video with openh264.
///
/// # Errors
/// [`SourceError`] naming the file when its fragments or stream are damaged
/// or the stream is a format openh264 cannot decode.
pub fn open_h264(path: &Path, header: &Header) -> Result<H264Source, SourceError> {
    let (file, fragments) = stream_fragments(path)?;
    let index = annexb::index(&mut BufReader::new(file), fragments).map_err(|e| match e {
        AnnexBError::Unsupported(format) => {
            SourceError::UnsupportedH264 { path: path.to_path_buf(), format }
        }
        e => bad(path, format!("the H.264 stream in the pixel data: {e}")),
    })?;
    H264Source::new(info(path, header, "openh264"), index)
}

/// A private copy of a file's video stream, removed on drop.
pub(crate) struct StreamCopy {
    dir: PathBuf,
    pub path: PathBuf,
}

impl Drop for StreamCopy {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn copy_stream(path: &Path) -> Result<StreamCopy, SourceError> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let (mut file, fragments) = stream_fragments(path)?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("stenoscope-{}-{n}", std::process::id()));
    let io = |e: std::io::Error| SourceError::Io { path: dir.clone(), source: e };
    let mut builder = std::fs::DirBuilder::new();
    #[cfg(unix)]
    std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
    builder.create(&dir).map_err(io)?;
    let copy = StreamCopy { path: dir.join("stream"), dir: dir.clone() };
    let mut out = std::io::BufWriter::new(File::create(&copy.path).map_err(io)?);
    let mut buf = vec![0u8; 1 << 20];
    for f in &fragments {
        file.seek(SeekFrom::Start(f.file_offset))
            .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
        let mut left = f.len;
        while left > 0 {
            let k = left.min(buf.len() as u64) as usize;
            file.read_exact(&mut buf[..k])
                .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
            out.write_all(&buf[..k]).map_err(io)?;
            left -= k as u64;
        }
    }
    out.flush().map_err(io)?;
    Ok(copy)
}

/// Opens a DICOM video through ffmpeg, reading the stream from the start for
/// every backward seek (a raw stream has no timestamps to seek by).
/// `frames` is the frame count when it is known from an index.
///
/// # Errors
/// [`SourceError::FfmpegMissing`] when ffmpeg is not installed; other errors name the file.
pub fn open_ffmpeg_with(
    path: &Path,
    header: &Header,
    frames: Option<usize>,
) -> Result<Box<dyn FrameSource>, SourceError> {
    if !crate::io::ffmpeg::available() {
        return Err(SourceError::FfmpegMissing { path: path.to_path_buf() });
    }
    let copy = Arc::new(copy_stream(path)?);
    let source = FfmpegSource::open_stream(path, copy.path.clone(), copy)?;
    let source = match frames {
        Some(n) => source.with_frames(n),
        None => source,
    };
    Ok(Box::new(source.with_study(info(path, header, "ffmpeg").study)))
}

/// As [`open_ffmpeg_with`], with the frame count ffmpeg finds.
///
/// # Errors
/// As [`open_ffmpeg_with`].
pub fn open_ffmpeg(path: &Path, header: &Header) -> Result<Box<dyn FrameSource>, SourceError> {
    open_ffmpeg_with(path, header, None)
}
