//! A folder of PNG or JPEG frames, in the numeric order of the file names.
//!
//! `000123.png` and `frame_00123.png` sort by the last number in the name; index
//! 0 is the first file, whatever its number (METHOD step 1.1).

use std::path::{Path, PathBuf};

use super::source::{FrameSource, SourceError, SourceInfo};
use crate::pipeline::frame::RgbFrame;

/// Frames per second assumed for frame folders (the paper's frames were extracted at 25 fps).
pub const FOLDER_FPS: f64 = 25.0;

pub struct FolderSource {
    info: SourceInfo,
    files: Vec<PathBuf>,
}

/// The last run of ASCII digits in a file stem, if any.
fn last_number(stem: &str) -> Option<u64> {
    let bytes = stem.as_bytes();
    let end = bytes.iter().rposition(u8::is_ascii_digit)? + 1;
    let start = bytes[..end].iter().rposition(|b| !b.is_ascii_digit()).map_or(0, |p| p + 1);
    stem.get(start..end)?.parse().ok()
}

fn is_frame_file(p: &Path) -> bool {
    let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    p.is_file() && matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg"))
}

/// Lists the frame files of a folder in numeric order of their names
/// (names without a number come last, by name).
///
/// # Errors
/// An I/O error naming the folder, or [`SourceError::NoFrames`].
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let rd = std::fs::read_dir(dir)
        .map_err(|e| SourceError::Io { path: dir.to_path_buf(), source: e })?;
    let mut files: Vec<PathBuf> = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| SourceError::Io { path: dir.to_path_buf(), source: e })?;
        let p = entry.path();
        if is_frame_file(&p) {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(SourceError::NoFrames { path: dir.to_path_buf() });
    }
    files.sort_by_cached_key(|p| {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        (last_number(&stem).map_or((1, 0), |n| (0, n)), stem)
    });
    Ok(files)
}

impl FolderSource {
    /// Opens a folder of frames. Every frame's header is read once, so frames of
    /// mixed sizes are reported before any work starts.
    ///
    /// # Errors
    /// [`SourceError::NoFrames`], [`SourceError::BadImage`] or [`SourceError::MixedSizes`], naming the file.
    pub fn open(dir: &Path) -> Result<Self, SourceError> {
        // A `frames/` subfolder (the paper's dataset layout) is used when the folder itself holds no frames.
        let files = match list_frames(dir) {
            Err(SourceError::NoFrames { .. }) if dir.join("frames").is_dir() => {
                list_frames(&dir.join("frames"))?
            }
            other => other?,
        };
        let dims = |p: &PathBuf| {
            image::image_dimensions(p)
                .map_err(|e| SourceError::BadImage { path: p.clone(), reason: e.to_string() })
        };
        let (w, h) = dims(&files[0])?;
        for (i, f) in files.iter().enumerate().skip(1) {
            let (fw, fh) = dims(f)?;
            if (fw, fh) != (w, h) {
                return Err(SourceError::MixedSizes {
                    path: f.clone(),
                    index: i,
                    got_w: fw as usize,
                    got_h: fh as usize,
                    want_w: w as usize,
                    want_h: h as usize,
                });
            }
        }
        Ok(Self {
            info: SourceInfo {
                path: dir.to_path_buf(),
                frames: files.len(),
                fps: FOLDER_FPS,
                width: w as usize,
                height: h as usize,
                backend: "image-folder",
                study: None,
            },
            files,
        })
    }

    /// The file behind frame `index`.
    pub fn file(&self, index: usize) -> Option<&Path> {
        self.files.get(index).map(PathBuf::as_path)
    }
}

impl FrameSource for FolderSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn frame(&mut self, index: usize) -> Result<RgbFrame, SourceError> {
        self.check_index(index)?;
        let path = &self.files[index];
        let img = image::open(path)
            .map_err(|e| SourceError::BadImage { path: path.clone(), reason: e.to_string() })?;
        let rgb = img.into_rgb8();
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        if (w, h) != (self.info.width, self.info.height) {
            return Err(SourceError::MixedSizes {
                path: path.clone(),
                index,
                got_w: w,
                got_h: h,
                want_w: self.info.width,
                want_h: self.info.height,
            });
        }
        Ok(RgbFrame { width: w, height: h, data: rgb.into_raw() })
    }

    /// Every frame is independent, so any split works; chunks of 16 frames.
    fn chunk_starts(&self) -> Vec<usize> {
        (0..self.info.frames).step_by(16).collect()
    }

    fn reopen(&self) -> Result<Box<dyn FrameSource>, SourceError> {
        Ok(Box::new(Self { info: self.info.clone(), files: self.files.clone() }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn last_number_finds_the_trailing_number() {
        assert_eq!(last_number("000123"), Some(123));
        assert_eq!(last_number("frame_00123"), Some(123));
        assert_eq!(last_number("seq2_frame_0042_left"), Some(42));
        assert_eq!(last_number("frame"), None);
    }
}
