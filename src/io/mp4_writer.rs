//! Writes RGB frames as an H.264 MP4 with openh264's encoder (for phantoms,
//! demo procedures and benchmarks). No system codec is involved.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use openh264::OpenH264API;
use openh264::encoder::{
    Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, QpRange, RateControlMode,
};
use openh264::formats::{RgbSliceU8, YUVBuffer};

use crate::pipeline::frame::RgbFrame;

#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{path}: cannot write: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error("{path}: H.264 needs even frame sizes, got {width}x{height}")]
    OddSize { path: PathBuf, width: usize, height: usize },
    #[error("{path}: frame {index} is {got_w}x{got_h}, the video is {want_w}x{want_h}")]
    SizeChanged {
        path: PathBuf,
        index: usize,
        got_w: usize,
        got_h: usize,
        want_w: usize,
        want_h: usize,
    },
    #[error("{path}: H.264 encoding failed at frame {index}: {reason}")]
    Encode { path: PathBuf, index: usize, reason: String },
}

/// A streaming MP4 writer: frames are encoded and written as they come.
pub struct Mp4Encoder {
    path: PathBuf,
    width: usize,
    height: usize,
    fps: f64,
    encoder: Encoder,
    writer: Option<mp4::Mp4Writer<BufWriter<File>>>,
    file: Option<BufWriter<File>>,
    index: usize,
}

const TIMESCALE: u32 = 90_000;

impl Mp4Encoder {
    /// Creates `path` for a `width × height` video at `fps`, one keyframe every
    /// `gop` frames, quantised with QP at most `max_qp` (0–51; about 24 is
    /// visually lossless, 38 small). Frames are never skipped.
    ///
    /// # Errors
    /// [`WriteError`] naming the file.
    pub fn create(
        path: &Path,
        width: usize,
        height: usize,
        fps: f64,
        max_qp: u8,
        gop: u32,
    ) -> Result<Self, WriteError> {
        if width % 2 == 1 || height % 2 == 1 || width == 0 || height == 0 {
            return Err(WriteError::OddSize { path: path.to_path_buf(), width, height });
        }
        let io = |e: &dyn std::fmt::Display| WriteError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let max_qp = max_qp.min(51);
        let config = EncoderConfig::new()
            .max_frame_rate(FrameRate::from_hz(fps as f32))
            .intra_frame_period(IntraFramePeriod::from_num_frames(gop))
            .skip_frames(false)
            .rate_control_mode(RateControlMode::Bufferbased)
            .qp(QpRange::new(max_qp.saturating_sub(14), max_qp));
        let encoder =
            Encoder::with_api_config(OpenH264API::from_source(), config).map_err(|e| io(&e))?;
        let file = File::create(path).map_err(|e| io(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            width,
            height,
            fps,
            encoder,
            writer: None,
            file: Some(BufWriter::new(file)),
            index: 0,
        })
    }

    /// Encodes and writes one frame.
    ///
    /// # Errors
    /// [`WriteError`] when the frame size changes or encoding or writing fails.
    pub fn push(&mut self, frame: &RgbFrame) -> Result<(), WriteError> {
        if frame.width != self.width
            || frame.height != self.height
            || frame.data.len() != self.width * self.height * 3
        {
            return Err(WriteError::SizeChanged {
                path: self.path.clone(),
                index: self.index,
                got_w: frame.width,
                got_h: frame.height,
                want_w: self.width,
                want_h: self.height,
            });
        }
        let enc_err = |e: &dyn std::fmt::Display, index| WriteError::Encode {
            path: self.path.clone(),
            index,
            reason: e.to_string(),
        };
        let yuv =
            YUVBuffer::from_rgb8_source(RgbSliceU8::new(&frame.data, (frame.width, frame.height)));
        let bits = self.encoder.encode(&yuv).map_err(|e| enc_err(&e, self.index))?;
        let is_sync = matches!(bits.frame_type(), FrameType::IDR | FrameType::I);
        let (mut sps, mut pps, mut sample) = (None, None, Vec::new());
        for l in 0..bits.num_layers() {
            let Some(layer) = bits.layer(l) else { continue };
            for n in 0..layer.nal_count() {
                let Some(nal) = layer.nal_unit(n) else { continue };
                let body = strip_start_code(nal);
                match body.first().map(|b| b & 0x1f) {
                    Some(7) => sps = Some(body.to_vec()),
                    Some(8) => pps = Some(body.to_vec()),
                    Some(_) => {
                        sample.extend_from_slice(&(body.len() as u32).to_be_bytes());
                        sample.extend_from_slice(body);
                    }
                    None => {}
                }
            }
        }
        if matches!(bits.frame_type(), FrameType::Skip) {
            return Err(enc_err(&"the encoder skipped a frame", self.index));
        }
        if self.writer.is_none() {
            let (Some(sps), Some(pps)) = (sps, pps) else {
                return Err(enc_err(&"the first frame carried no SPS/PPS", self.index));
            };
            let file = self.file.take().ok_or_else(|| enc_err(&"writer closed", self.index))?;
            let config = mp4::Mp4Config {
                major_brand: str::parse("isom").map_err(|e: mp4::Error| enc_err(&e, 0))?,
                minor_version: 512,
                compatible_brands: ["isom", "iso2", "avc1", "mp41"]
                    .iter()
                    .filter_map(|b| str::parse(b).ok())
                    .collect(),
                timescale: 1000,
            };
            let mut w = mp4::Mp4Writer::write_start(file, &config).map_err(|e| enc_err(&e, 0))?;
            let track = mp4::TrackConfig {
                track_type: mp4::TrackType::Video,
                timescale: TIMESCALE,
                language: "und".into(),
                media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                    width: self.width as u16,
                    height: self.height as u16,
                    seq_param_set: sps,
                    pic_param_set: pps,
                }),
            };
            w.add_track(&track).map_err(|e| enc_err(&e, 0))?;
            self.writer = Some(w);
        }
        let duration = (f64::from(TIMESCALE) / self.fps).round() as u32;
        let s = mp4::Mp4Sample {
            start_time: self.index as u64 * u64::from(duration),
            duration,
            rendering_offset: 0,
            is_sync,
            bytes: sample.into(),
        };
        let index = self.index;
        let w = self.writer.as_mut().ok_or_else(|| enc_err(&"writer closed", index))?;
        w.write_sample(1, &s).map_err(|e| enc_err(&e, index))?;
        self.index += 1;
        Ok(())
    }

    /// Writes the index and closes the file.
    ///
    /// # Errors
    /// [`WriteError`] when nothing was written or the index cannot be written.
    pub fn finish(mut self) -> Result<(), WriteError> {
        let path = self.path.clone();
        let io = |e: &dyn std::fmt::Display| WriteError::Io {
            path: path.clone(),
            reason: e.to_string(),
        };
        let Some(mut w) = self.writer.take() else {
            return Err(io(&"no frames were written"));
        };
        w.write_end().map_err(|e| io(&e))?;
        let mut file = w.into_writer();
        std::io::Write::flush(&mut file).map_err(|e| io(&e))?;
        Ok(())
    }
}

fn strip_start_code(nal: &[u8]) -> &[u8] {
    if nal.starts_with(&[0, 0, 0, 1]) {
        &nal[4..]
    } else if nal.starts_with(&[0, 0, 1]) {
        &nal[3..]
    } else {
        nal
    }
}
