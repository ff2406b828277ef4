//! DICOM images frame by frame: JPEG Baseline (one JPEG per frame, PS3.5
//! §A.4.1) or uncompressed pixel data, as in VL Endoscopic Image and
//! Multi-frame True Color Secondary Capture. Frames are read from the file
//! when asked for.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Arc;

use super::pixel::{self, PixelLayout};
use super::{Coding, Header, bad, coding};
use crate::io::source::{FrameSource, SourceError, SourceInfo};
use crate::pipeline::frame::RgbFrame;

/// How one frame is stored.
#[derive(Clone, Copy, Debug)]
enum Pixels {
    /// 8-bit RGB, interleaved (planar configuration 0) or by plane (1).
    Rgb {
        planar: bool,
    },
    /// 8-bit gray; MONOCHROME1 is inverted (0 is white).
    Gray {
        inverted: bool,
    },
    Jpeg,
}

pub struct DicomFrames {
    info: SourceInfo,
    /// Byte ranges of each frame: one or more (offset, length) pieces.
    frames: Arc<Vec<Vec<(u64, u64)>>>,
    pixels: Pixels,
    reader: BufReader<File>,
}

/// Groups fragments into frames (PS3.5 §A.4): one fragment a frame when the
/// counts agree, else by the Basic Offset Table, else a new frame at each
/// fragment that starts a JPEG image (SOI marker).
fn group(
    file: &mut File,
    offset_table: &[u32],
    fragments: &[(u64, u64)],
    frames: usize,
) -> Vec<Vec<(u64, u64)>> {
    if fragments.len() == frames {
        return fragments.iter().map(|&f| vec![f]).collect();
    }
    let mut out: Vec<Vec<(u64, u64)>> = Vec::new();
    if offset_table.len() == frames && frames > 1 {
        // Offsets count from the first fragment's item header, 8 bytes before its data.
        let base = fragments.first().map_or(0, |f| f.0 - 8);
        let mut k = 0;
        for &(at, len) in fragments {
            while k < offset_table.len() && base + u64::from(offset_table[k]) + 8 <= at {
                out.push(Vec::new());
                k += 1;
            }
            if let Some(last) = out.last_mut() {
                last.push((at, len));
            }
        }
        if out.len() == frames {
            return out;
        }
        out.clear();
    }
    for &(at, len) in fragments {
        let mut soi = [0u8; 2];
        let starts = file
            .seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut soi))
            .is_ok_and(|()| soi == [0xff, 0xd8]);
        match out.last_mut() {
            Some(last) if !starts => last.push((at, len)),
            _ => out.push(vec![(at, len)]),
        }
    }
    out
}

impl DicomFrames {
    /// Opens the frames of a JPEG or uncompressed DICOM image.
    ///
    /// # Errors
    /// [`SourceError::Dicom`] naming the file when the image attributes are
    /// missing or not 8-bit, or the pixel data is missing or damaged.
    pub fn open(path: &Path, header: Header) -> Result<Self, SourceError> {
        let (w, h) = (header.columns, header.rows);
        if w == 0 || h == 0 {
            return Err(bad(path, "the image has no Rows or Columns"));
        }
        if header.bits_allocated != 8 {
            return Err(bad(
                path,
                format!(
                    "the pixels are {}-bit; Stenoscope reads 8-bit video frames",
                    header.bits_allocated
                ),
            ));
        }
        let jpeg = coding(&header.transfer_syntax) == Some(Coding::Jpeg);
        let pixels = match (jpeg, header.samples_per_pixel, header.photometric.as_str()) {
            (true, _, _) => Pixels::Jpeg,
            (false, 3, "RGB") => Pixels::Rgb { planar: header.planar_configuration == 1 },
            (false, 1, "MONOCHROME2") => Pixels::Gray { inverted: false },
            (false, 1, "MONOCHROME1") => Pixels::Gray { inverted: true },
            (false, n, p) => {
                return Err(bad(
                    path,
                    format!(
                        "uncompressed pixels with {n} samples as '{p}' are not supported (RGB or MONOCHROME only)"
                    ),
                ));
            }
        };
        let mut file = File::open(path)
            .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
        let len = file
            .metadata()
            .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?
            .len();
        let frame_len = (w * h * header.samples_per_pixel) as u64;
        let native_len = frame_len.saturating_mul(header.frames as u64);
        let frames =
            match pixel::locate(&mut file, len, jpeg, native_len).map_err(|e| bad(path, e))? {
                PixelLayout::Native { offset, .. } => (0..header.frames as u64)
                    .map(|k| vec![(offset + k * frame_len, frame_len)])
                    .collect(),
                PixelLayout::Fragments { offset_table, fragments } => {
                    group(&mut file, &offset_table, &fragments, header.frames)
                }
            };
        let info = SourceInfo {
            path: path.to_path_buf(),
            frames: frames.len(),
            fps: header.fps.unwrap_or(25.0),
            width: w,
            height: h,
            backend: if jpeg { "dicom-jpeg" } else { "dicom-native" },
            study: Some(Arc::new(header.study)),
        };
        if frames.is_empty() {
            return Err(SourceError::NoVideoFrames { path: path.to_path_buf() });
        }
        let mut source =
            Self { info, frames: Arc::new(frames), pixels, reader: BufReader::new(file) };
        // Fail early on a frame that does not decode.
        source.frame(0)?;
        Ok(source)
    }

    fn read(&mut self, index: usize) -> Result<Vec<u8>, SourceError> {
        let path = &self.info.path;
        let mut bytes = Vec::new();
        for &(at, len) in &self.frames[index] {
            let start = bytes.len();
            bytes.resize(start + len as usize, 0);
            self.reader
                .seek(SeekFrom::Start(at))
                .and_then(|_| self.reader.read_exact(&mut bytes[start..]))
                .map_err(|e| SourceError::Io { path: path.clone(), source: e })?;
        }
        Ok(bytes)
    }
}

impl FrameSource for DicomFrames {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn frame(&mut self, index: usize) -> Result<RgbFrame, SourceError> {
        self.check_index(index)?;
        let (w, h) = (self.info.width, self.info.height);
        let bytes = self.read(index)?;
        let decode_err = |reason: String| SourceError::Decode {
            path: self.info.path.clone(),
            frame: index,
            reason,
        };
        let data = match self.pixels {
            Pixels::Rgb { planar: false } => bytes,
            Pixels::Rgb { planar: true } => {
                let n = w * h;
                (0..n * 3).map(|i| bytes[(i % 3) * n + i / 3]).collect()
            }
            Pixels::Gray { inverted } => bytes
                .iter()
                .flat_map(|&g| {
                    let g = if inverted { 255 - g } else { g };
                    [g, g, g]
                })
                .collect(),
            Pixels::Jpeg => {
                let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
                    .map_err(|e| decode_err(format!("the JPEG frame does not decode: {e}")))?
                    .to_rgb8();
                if img.width() as usize != w || img.height() as usize != h {
                    return Err(decode_err(format!(
                        "the JPEG frame is {}x{}, but the image attributes say {w}x{h}",
                        img.width(),
                        img.height()
                    )));
                }
                img.into_raw()
            }
        };
        Ok(RgbFrame { width: w, height: h, data })
    }

    fn reopen(&self) -> Result<Box<dyn FrameSource>, SourceError> {
        let file = File::open(&self.info.path)
            .map_err(|e| SourceError::Io { path: self.info.path.clone(), source: e })?;
        Ok(Box::new(Self {
            info: self.info.clone(),
            frames: self.frames.clone(),
            pixels: self.pixels,
            reader: BufReader::new(file),
        }))
    }
}
