//! SAM (or MobileSAM) prompted with one point, through ort, for the paper's SAM
//! baseline (§4.2). The interface is the common ONNX export: the encoder takes
//! the image resized to a 1024 longest side, normalised with ImageNet's mean and
//! standard deviation (0–255 scale) and padded to 1024×1024; the decoder takes
//! `image_embeddings`, `point_coords`, `point_labels`, `mask_input`,
//! `has_mask_input` and `orig_im_size`, and gives `masks` (logits at the
//! original size, or a square low-resolution mask over the padded input) and
//! `iou_predictions`. Names are configurable.

use std::path::{Path, PathBuf};

use ort::session::Session;
use ort::value::Tensor;

use super::onnx_runtime::{ModelError, open_session};
use crate::pipeline::frame::{BoxXywh, RgbFrame};

/// Tensor names of the decoder interface.
#[derive(Clone, Debug)]
pub struct SamNames {
    pub image_embeddings: String,
    pub point_coords: String,
    pub point_labels: String,
    pub mask_input: String,
    pub has_mask_input: String,
    pub orig_im_size: String,
    pub masks: String,
    pub iou_predictions: String,
}

impl Default for SamNames {
    fn default() -> Self {
        let s = |v: &str| v.to_string();
        Self {
            image_embeddings: s("image_embeddings"),
            point_coords: s("point_coords"),
            point_labels: s("point_labels"),
            mask_input: s("mask_input"),
            has_mask_input: s("has_mask_input"),
            orig_im_size: s("orig_im_size"),
            masks: s("masks"),
            iou_predictions: s("iou_predictions"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SamError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("SAM {path}: {what}")]
    Run { path: PathBuf, what: String },
}

/// A loaded encoder/decoder pair.
pub struct Sam {
    encoder: Session,
    decoder: Session,
    encoder_path: PathBuf,
    decoder_path: PathBuf,
    names: SamNames,
}

const SIDE: usize = 1024;
const MEAN: [f32; 3] = [123.675, 116.28, 103.53];
const STD: [f32; 3] = [58.395, 57.12, 57.375];

impl Sam {
    /// Loads both models.
    ///
    /// # Errors
    /// [`SamError`] naming the file at fault.
    pub fn load(encoder: &Path, decoder: &Path, names: SamNames) -> Result<Self, SamError> {
        Ok(Self {
            encoder: open_session(encoder, "SAM encoder")?,
            decoder: open_session(decoder, "SAM decoder")?,
            encoder_path: encoder.to_path_buf(),
            decoder_path: decoder.to_path_buf(),
            names,
        })
    }

    /// The image as the encoder wants it: longest side 1024 (nearest neighbour), normalised, padded.
    fn preprocess(frame: &RgbFrame) -> (Vec<f32>, f32) {
        let (w, h) = (frame.width, frame.height);
        let scale = SIDE as f32 / w.max(h).max(1) as f32;
        let (nw, nh) = (
            ((w as f32 * scale).round() as usize).min(SIDE),
            ((h as f32 * scale).round() as usize).min(SIDE),
        );
        let mut out = vec![0f32; 3 * SIDE * SIDE];
        for y in 0..nh {
            let sy = ((y as f32 + 0.5) / scale) as usize;
            for x in 0..nw {
                let sx = ((x as f32 + 0.5) / scale) as usize;
                let px = frame.get(sx.min(w - 1), sy.min(h - 1)).unwrap_or([0, 0, 0]);
                for c in 0..3 {
                    out[c * SIDE * SIDE + y * SIDE + x] = (f32::from(px[c]) - MEAN[c]) / STD[c];
                }
            }
        }
        (out, scale)
    }

    /// The mask of the object at `point` (pixel of the original frame), best by predicted IoU.
    ///
    /// # Errors
    /// [`SamError::Run`] when a model fails or returns unexpected shapes.
    pub fn segment(&mut self, frame: &RgbFrame, point: (i64, i64)) -> Result<Vec<bool>, SamError> {
        let enc_err = |what: String| SamError::Run { path: self.encoder_path.clone(), what };
        let (img, scale) = Self::preprocess(frame);
        let input = Tensor::from_array(([1usize, 3, SIDE, SIDE], img))
            .map_err(|e| enc_err(e.to_string()))?;
        let out = self.encoder.run(ort::inputs![input]).map_err(|e| enc_err(e.to_string()))?;
        let (shape, emb) =
            out[0].try_extract_tensor::<f32>().map_err(|e| enc_err(e.to_string()))?;
        let emb_shape: Vec<usize> =
            shape.iter().map(|&d| usize::try_from(d).unwrap_or(0)).collect();
        let emb = emb.to_vec();
        drop(out);
        let dec_path = self.decoder_path.clone();
        let dec_err = |what: String| SamError::Run { path: dec_path.clone(), what };
        let t = |shape: Vec<usize>, v: Vec<f32>| {
            Tensor::from_array((shape, v)).map_err(|e| dec_err(e.to_string()))
        };
        let (px, py) = (point.0 as f32 * scale, point.1 as f32 * scale);
        let n = &self.names;
        let inputs = ort::inputs![
            n.image_embeddings.as_str() => t(emb_shape, emb)?,
            n.point_coords.as_str() => t(vec![1, 2, 2], vec![px, py, 0.0, 0.0])?,
            n.point_labels.as_str() => t(vec![1, 2], vec![1.0, -1.0])?,
            n.mask_input.as_str() => t(vec![1, 1, 256, 256], vec![0.0; 256 * 256])?,
            n.has_mask_input.as_str() => t(vec![1], vec![0.0])?,
            n.orig_im_size.as_str() => t(vec![2], vec![frame.height as f32, frame.width as f32])?,
        ];
        let out = self.decoder.run(inputs).map_err(|e| dec_err(e.to_string()))?;
        let masks = out
            .get(&self.names.masks)
            .ok_or_else(|| dec_err(format!("no output `{}`", self.names.masks)))?;
        let (mshape, mdata) =
            masks.try_extract_tensor::<f32>().map_err(|e| dec_err(e.to_string()))?;
        let (k, mh, mw) = match **mshape {
            [1, k, mh, mw] if k > 0 => (k as usize, mh as usize, mw as usize),
            _ => return Err(dec_err(format!("masks of shape {mshape:?}, expected [1, K, H, W]"))),
        };
        let full = (mh, mw) == (frame.height, frame.width);
        if !full && mh != mw {
            return Err(dec_err(format!(
                "masks of {mw}x{mh}: expected the frame's {}x{} or a square low-resolution mask over the padded input",
                frame.width, frame.height
            )));
        }
        let best = match out.get(&self.names.iou_predictions) {
            Some(v) => {
                let (_, iou) = v.try_extract_tensor::<f32>().map_err(|e| dec_err(e.to_string()))?;
                iou.iter()
                    .take(k)
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .map_or(0, |(i, _)| i)
            }
            None => 0,
        };
        let plane = mh * mw;
        let m = mdata
            .get(best * plane..(best + 1) * plane)
            .ok_or_else(|| dec_err("too few mask values".into()))?;
        if full {
            return Ok(m.iter().map(|&v| v > 0.0).collect());
        }
        // A low-resolution mask covers the padded 1024×1024 input: sample it per frame pixel.
        let k = mw as f32 / SIDE as f32 * scale;
        let mut out = Vec::with_capacity(frame.width * frame.height);
        for y in 0..frame.height {
            for x in 0..frame.width {
                let (mx, my) = (
                    (((x as f32 + 0.5) * k) as usize).min(mw - 1),
                    (((y as f32 + 0.5) * k) as usize).min(mh - 1),
                );
                out.push(m[my * mw + mx] > 0.0);
            }
        }
        Ok(out)
    }
}

/// The box of a mask, `None` when empty.
pub fn mask_box(mask: &[bool], width: usize) -> Option<BoxXywh> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = (i % width, i / width);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    (x0 != usize::MAX)
        .then(|| BoxXywh::new(x0 as i64, y0 as i64, (x1 - x0 + 1) as i64, (y1 - y0 + 1) as i64))
}
