//! The opener: picks the frame source for a path (a folder of frames, an H.264
//! MP4 through openh264, a DICOM file, DICOMDIR or folder, or the ffmpeg
//! command line) and the decoder for a pass: by default the one that gives the
//! ffmpeg CLI's frames fastest.
//! It sits above the sources, so no source imports it.

use std::path::Path;

use super::dicom;
use super::ffmpeg::{self, FfmpegSource};
use super::folder::FolderSource;
use super::h264::H264Source;
use super::mp4;
use super::source::{FrameSource, SourceError};

/// Which decoder reads a video file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decoder {
    /// For a pass over the whole video, the frames of the ffmpeg CLI (the
    /// decoder and colour conversion OpenCV uses, so step 1 matches an OpenCV
    /// implementation pixel for pixel), by the fastest way that gives them:
    /// openh264 with ffmpeg's YUV→RGB arithmetic ([`super::h264::yuv`]) for
    /// H.264 (MP4 or DICOM) without B-frames, the ffmpeg CLI when it is
    /// installed for H.264 with B-frames (where openh264's pictures differ from
    /// ffmpeg's by a few levels in a few macroblocks) and for other codecs;
    /// openh264 for any H.264 when ffmpeg is missing.
    #[default]
    Auto,
    /// openh264 for H.264 MP4 and DICOM (fast exact seeks), ffmpeg for other formats.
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
    let resolved = dicom_video(path)?;
    let path = resolved.as_deref().unwrap_or(path);
    let is_file = std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.len() > 0);
    if !is_file {
        return open(path);
    }
    match choice {
        Decoder::Openh264 => open(path),
        Decoder::Ffmpeg => through_ffmpeg(path, None),
        Decoder::Auto => match open_h264(path)? {
            // Without B-frames openh264's YUV is ffmpeg's, and so are the frames.
            Some(own) if !own.has_b_frames() || !ffmpeg::available() => Ok(Box::new(own)),
            own if ffmpeg::available() => through_ffmpeg(path, own.as_ref()),
            _ => open(path),
        },
    }
}

/// The file's H.264 video (MP4 or DICOM) opened by openh264; `None` when it
/// holds another codec or H.264 that openh264 cannot decode.
///
/// # Errors
/// A damaged or unreadable file, as [`open`] says it.
fn open_h264(path: &Path) -> Result<Option<H264Source>, SourceError> {
    if dicom::is_dicom(path)? {
        let header = dicom::read_header(path)?;
        if dicom::coding(&header.transfer_syntax) != Some(dicom::Coding::H264) {
            return Ok(None);
        }
        return match dicom::video::open_h264(path, &header) {
            Ok(s) => Ok(Some(s)),
            Err(SourceError::UnsupportedH264 { .. }) => Ok(None),
            Err(e) => Err(e),
        };
    }
    if !mp4::looks_like_mp4(path)? {
        return Ok(None);
    }
    match mp4::open(path) {
        Ok(s) => Ok(Some(s)),
        Err(e) if for_ffmpeg(&e) => Ok(None),
        Err(e) => Err(e),
    }
}

/// The pass through the ffmpeg CLI; `own` is the file already opened by
/// openh264, when it was (its index gives the frame count and the chunks).
///
/// # Errors
/// As [`open`]; [`SourceError::FfmpegMissing`] when ffmpeg is missing.
fn through_ffmpeg(
    path: &Path,
    own: Option<&H264Source>,
) -> Result<Box<dyn FrameSource>, SourceError> {
    if dicom::is_dicom(path)? {
        // The DICOM's H.264 through ffmpeg, as an MP4's would be, with the
        // frame count of our own index.
        let header = dicom::read_header(path)?;
        if dicom::coding(&header.transfer_syntax) == Some(dicom::Coding::H264) {
            let frames = match own {
                Some(s) => s.info().frames,
                None => dicom::video::open_h264(path, &header)?.info().frames,
            };
            return dicom::video::open_ffmpeg_with(path, &header, Some(frames));
        }
        return dicom::open(path);
    }
    // Reject renamed non-MP4 files with the same message either way.
    if mp4::looks_like_mp4(path)? {
        // Our own MP4 checks come first (truncation, damage); the index gives
        // the keyframes, so chunks decode in parallel, and a frame count that
        // honours the edit list, as ffmpeg's output does (the probe counts
        // packets, including frames the edit list hides).
        let index = |m: &H264Source| (m.info().frames, m.chunk_starts(), m.has_non_idr_syncs());
        let (index, refused) = match own {
            Some(m) => (Some(index(m)), None),
            None => match mp4::open(path) {
                Ok(m) => (Some(index(&m)), None),
                Err(e) if for_ffmpeg(&e) => (None, Some(e)),
                Err(e) => return Err(e),
            },
        };
        let ff = ffmpeg_after(path, refused.as_ref())?;
        return Ok(Box::new(match index {
            // ffmpeg's seek starts at any keyframe the container marks; where
            // some are not IDR pictures, seeks start at our IDR pictures.
            Some((frames, idr, true)) => {
                ff.with_frames(frames).with_chunks(idr.clone()).with_exact_starts(idr)
            }
            Some((frames, chunks, false)) => ff.with_frames(frames).with_chunks(chunks),
            None => ff,
        }));
    }
    Ok(Box::new(FfmpegSource::open(path)?))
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
    if let Some(file) = dicom_video(path)? {
        return dicom::open(&file);
    }
    if meta.is_dir() {
        return Ok(Box::new(FolderSource::open(path)?));
    }
    if meta.len() == 0 {
        return Err(SourceError::Empty { path: path.to_path_buf() });
    }
    if dicom::is_dicom(path)? {
        return dicom::open(path);
    }
    if mp4::looks_like_mp4(path)? {
        match mp4::open(path) {
            Ok(s) => return Ok(Box::new(s)),
            Err(e) if for_ffmpeg(&e) && ffmpeg::available() => {
                return Ok(Box::new(ffmpeg_after(path, Some(&e))?));
            }
            Err(e) => return Err(e),
        }
    }
    Ok(Box::new(FfmpegSource::open(path)?))
}

/// An MP4 that the built-in reader leaves to the ffmpeg CLI: video that is
/// not H.264 (HEVC, MPEG-4 part 2, …), H.264 that openh264 cannot decode
/// (4:2:2, 4:4:4, 10-bit, interlaced), and movie fragments.
fn for_ffmpeg(e: &SourceError) -> bool {
    matches!(
        e,
        SourceError::NoVideoTrack { .. }
            | SourceError::UnsupportedH264 { .. }
            | SourceError::FragmentedMp4 { .. }
    )
}

/// The ffmpeg CLI's source for an MP4, counted as the built-in reader's
/// refusal (`refused`, if it refused) says: a fragmented MP4 that ends inside
/// its last fragment leaves out its partial packet.
fn ffmpeg_after(path: &Path, refused: Option<&SourceError>) -> Result<FfmpegSource, SourceError> {
    let ff = FfmpegSource::open(path)?;
    let cut = matches!(refused, Some(SourceError::FragmentedMp4 { cut_short: true, .. }));
    Ok(if cut { ff.cut_short() } else { ff })
}

/// The video file that a DICOMDIR, or a folder of DICOM files (and no image
/// frames), holds; `None` for any other path. The folder is listed once.
///
/// # Errors
/// [`SourceError::Dicom`] listing the series when there is no video or more than one.
fn dicom_video(path: &Path) -> Result<Option<std::path::PathBuf>, SourceError> {
    let may_hold_dicom = if path.is_dir() {
        path.join("DICOMDIR").is_file()
            || (super::folder::list_frames(path).is_err() && !path.join("frames").is_dir())
    } else {
        // A DICOMDIR by its SOP class alone is resolved by `dicom::open`, which
        // reads the header anyway.
        dicom::series::named_dicomdir(path)
    };
    if !may_hold_dicom {
        return Ok(None);
    }
    let series = dicom::series::list(path)?;
    // A folder with neither frames nor DICOM files is the folder source's to refuse.
    if path.is_dir() && series.is_empty() && !path.join("DICOMDIR").is_file() {
        return Ok(None);
    }
    dicom::series::single_video(path, &series).map(Some)
}
