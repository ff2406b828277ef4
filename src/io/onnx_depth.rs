//! Monocular depth from an ONNX model, through `ort` on ONNX Runtime or tract.
//!
//! # The model contract
//!
//! * **Input**: exactly one float32 tensor, NCHW RGB with values in [0, 1]:
//!   `[1, 3, H, W]`. H and W are the model's fixed size, read from its input
//!   metadata; a dynamic H or W (−1) is fed as 256 × 320 (H × W).
//! * **Output 0**: depth `[1, 1, h, w]` (float32), larger meaning farther,
//!   read as z-depth up to scale. h × w may differ from H × W.
//! * **Optional output `albedo`**: `[1, 3, h, w]`. Its shape is checked when
//!   present; its values are not used.
//!
//! The frame is resized (bilinear, pixel centres aligned) to H × W, and the
//! depth is resized (bilinear) back to the frame's size. Outside the field of
//! view the returned depth is NaN (unknown), as with the photometric estimator;
//! inside it, NaN, infinite, non-positive or constant depth is an error (see
//! [`depth::validate`]).
//!
//! Sessions come from [`super::onnx_runtime`], which picks the backend once per process.

use ort::session::Session;
use ort::value::{Tensor, ValueType};
use std::path::{Path, PathBuf};

use super::onnx_runtime::{ModelError, backend, open_session};
use crate::pipeline::camera::Camera;
use crate::pipeline::depth::{self, DepthError, DepthEstimator, DepthMap};
use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::RgbFrame;

/// Model size used when the input's H or W is dynamic (H × W).
pub const DEFAULT_SIZE: (usize, usize) = (256, 320);

/// Why an ONNX depth model could not be loaded; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    #[error(transparent)]
    Session(#[from] ModelError),
    #[error("depth model {}: {what}", .path.display())]
    Input { path: PathBuf, what: String },
    #[error("depth model {}: {what}", .path.display())]
    Output { path: PathBuf, what: String },
}

/// A depth estimator backed by an ONNX model (see the module docs for the contract).
pub struct OnnxDepth {
    session: Session,
    path: PathBuf,
    /// Model input size, H × W.
    size: (usize, usize),
    depth_output: String,
    albedo_output: bool,
}

impl std::fmt::Debug for OnnxDepth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxDepth")
            .field("path", &self.path)
            .field("size", &self.size)
            .field("backend", &backend())
            .finish()
    }
}

fn fmt_shape(s: &[i64]) -> String {
    let v: Vec<String> =
        s.iter().map(|&d| if d < 0 { "?".into() } else { d.to_string() }).collect();
    format!("[{}]", v.join(", "))
}

/// True when a dimension from metadata is dynamic (−1) or equals `want`.
fn fits(dim: i64, want: i64) -> bool {
    dim < 0 || dim == want
}

fn tensor_f32(t: &ValueType) -> Option<&[i64]> {
    match t {
        ValueType::Tensor { ty: ort::value::TensorElementType::Float32, shape, .. } => Some(shape),
        _ => None,
    }
}

impl OnnxDepth {
    /// Loads the model at `path` and checks its inputs and outputs against the contract.
    ///
    /// # Errors
    /// [`OnnxError`] naming the file: missing, not ONNX, or shapes that break the contract.
    pub fn load(path: &Path) -> Result<OnnxDepth, OnnxError> {
        let p = || path.to_path_buf();
        let session = open_session(path, "depth model")?;

        let input_err = |what: String| OnnxError::Input { path: p(), what };
        let [input] = session.inputs() else {
            return Err(input_err(format!(
                "expected exactly one input, found {}",
                session.inputs().len()
            )));
        };
        let shape = tensor_f32(input.dtype()).ok_or_else(|| {
            input_err(format!("input `{}` is not a float32 tensor", input.name()))
        })?;
        let [n, c, h, w] = *shape else {
            return Err(input_err(format!(
                "input `{}` has shape {}, expected rank 4 [1, 3, H, W]",
                input.name(),
                fmt_shape(shape)
            )));
        };
        if !fits(n, 1) || !fits(c, 3) {
            return Err(input_err(format!(
                "input `{}` has shape {}, expected [1, 3, H, W] (RGB, NCHW)",
                input.name(),
                fmt_shape(shape)
            )));
        }
        let dim = |d: i64, default: usize| {
            if d > 0 { usize::try_from(d).unwrap_or(default) } else { default }
        };
        let size = (dim(h, DEFAULT_SIZE.0), dim(w, DEFAULT_SIZE.1));

        let output_err = |what: String| OnnxError::Output { path: p(), what };
        let first = session
            .outputs()
            .first()
            .ok_or_else(|| output_err("the model has no outputs".into()))?;
        let shape = tensor_f32(first.dtype()).ok_or_else(|| {
            output_err(format!("output `{}` is not a float32 tensor", first.name()))
        })?;
        let depth_hw = match *shape {
            [n, c, h, w] if fits(n, 1) && fits(c, 1) => (h, w),
            _ => {
                return Err(output_err(format!(
                    "output `{}` has shape {}, expected depth [1, 1, h, w]",
                    first.name(),
                    fmt_shape(shape)
                )));
            }
        };
        let depth_output = first.name().to_string();
        let mut albedo_output = false;
        if let Some(albedo) = session.outputs().iter().skip(1).find(|o| o.name() == "albedo") {
            let ok = tensor_f32(albedo.dtype()).is_some_and(|s| match *s {
                [n, c, h, w] => {
                    fits(n, 1)
                        && fits(c, 3)
                        && (h < 0 || depth_hw.0 < 0 || h == depth_hw.0)
                        && (w < 0 || depth_hw.1 < 0 || w == depth_hw.1)
                }
                _ => false,
            });
            if !ok {
                let s = tensor_f32(albedo.dtype())
                    .map_or_else(|| "a non-float32 type".to_string(), fmt_shape);
                return Err(output_err(format!(
                    "output `albedo` has {s}, expected float32 [1, 3, h, w] matching the depth"
                )));
            }
            albedo_output = true;
        }
        Ok(OnnxDepth { session, path: path.to_path_buf(), size, depth_output, albedo_output })
    }

    /// The model's input size, H × W.
    pub fn input_size(&self) -> (usize, usize) {
        self.size
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Runs the model on an NCHW tensor of the model's size; returns depth (w, h, values).
    fn run(&mut self, nchw: Vec<f32>) -> Result<(usize, usize, Vec<f32>), DepthError> {
        let (h, w) = self.size;
        let model = |e: ort::Error| DepthError::Model(format!("{}: {e}", self.path.display()));
        let input = Tensor::from_array(([1usize, 3, h, w], nchw)).map_err(model)?;
        let outputs = self.session.run(ort::inputs![input]).map_err(model)?;
        let bad = |what: String| DepthError::BadOutput { what };
        let value = outputs
            .get(&self.depth_output)
            .ok_or_else(|| bad(format!("no output `{}`", self.depth_output)))?;
        let (shape, data) = value.try_extract_tensor::<f32>().map_err(|e| {
            bad(format!("output `{}` that is not a float32 tensor ({e})", self.depth_output))
        })?;
        let (dh, dw) = match **shape {
            [1, 1, dh, dw] if dh > 0 && dw > 0 => (dh, dw),
            _ => {
                return Err(bad(format!(
                    "depth of shape {}, expected [1, 1, h, w]",
                    fmt_shape(shape)
                )));
            }
        };
        if self.albedo_output
            && let Some(albedo) = outputs.get("albedo")
        {
            let s = albedo.try_extract_tensor::<f32>().map(|(s, _)| s.to_vec()).unwrap_or_default();
            if s != [1, 3, dh, dw] {
                return Err(bad(format!(
                    "albedo of shape {}, expected [1, 3, {dh}, {dw}]",
                    fmt_shape(&s)
                )));
            }
        }
        let (dh, dw) = (usize::try_from(dh).unwrap_or(0), usize::try_from(dw).unwrap_or(0));
        if data.len() != dh * dw {
            return Err(bad(format!("{} depth values for a {dw}x{dh} map", data.len())));
        }
        Ok((dw, dh, data.to_vec()))
    }
}

/// Bilinear sample of plane `src` (sw × sh) at destination pixel (x, y) of a dw × dh
/// image, with pixel centres aligned (half-pixel mapping, edges clamped).
fn bilinear(src: &[f32], sw: usize, sh: usize, dw: usize, dh: usize, x: usize, y: usize) -> f32 {
    let coord = |d: usize, dn: usize, sn: usize| -> (usize, usize, f32) {
        let s = ((d as f32 + 0.5) * sn as f32 / dn as f32 - 0.5).clamp(0.0, (sn - 1) as f32);
        let i0 = s.floor() as usize;
        (i0, (i0 + 1).min(sn - 1), s - i0 as f32)
    };
    let (x0, x1, fx) = coord(x, dw, sw);
    let (y0, y1, fy) = coord(y, dh, sh);
    let at = |xx: usize, yy: usize| src[yy * sw + xx];
    let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fx;
    let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fx;
    top + (bottom - top) * fy
}

/// The frame as an NCHW float tensor in [0, 1] at h × w (bilinear per channel).
fn to_nchw(frame: &RgbFrame, h: usize, w: usize) -> Vec<f32> {
    let (fw, fh) = (frame.width, frame.height);
    let mut out = vec![0.0f32; 3 * h * w];
    for c in 0..3 {
        let plane: Vec<f32> =
            frame.data.iter().skip(c).step_by(3).map(|&v| f32::from(v) / 255.0).collect();
        let dst = &mut out[c * h * w..(c + 1) * h * w];
        if (fw, fh) == (w, h) {
            dst.copy_from_slice(&plane);
            continue;
        }
        for y in 0..h {
            for x in 0..w {
                dst[y * w + x] = bilinear(&plane, fw, fh, w, h, x, y);
            }
        }
    }
    out
}

impl DepthEstimator for OnnxDepth {
    fn name(&self) -> String {
        let file = self
            .path
            .file_name()
            .map_or_else(|| self.path.display().to_string(), |f| f.to_string_lossy().into_owned());
        format!("{file} ({})", backend())
    }

    fn estimate(
        &mut self,
        frame: &RgbFrame,
        camera: &Camera,
        fov: &FovMask,
    ) -> Result<DepthMap, DepthError> {
        depth::check_sizes(frame, camera, fov)?;
        let (w, h) = (frame.width, frame.height);
        let (mh, mw) = self.size;
        let (dw, dh, raw) = self.run(to_nchw(frame, mh, mw))?;
        let mut z = vec![f32::NAN; w * h];
        for y in 0..h {
            for x in fov.xs(y).take_while(|&x| x < w) {
                z[y * w + x] = if (dw, dh) == (w, h) {
                    raw[y * w + x]
                } else {
                    bilinear(&raw, dw, dh, w, h, x, y)
                };
            }
        }
        let map = DepthMap { width: w, height: h, z };
        depth::validate(&map, fov).map_err(|e| match e {
            DepthError::BadOutput { what } => {
                DepthError::BadOutput { what: format!("{what} ({})", self.path.display()) }
            }
            other => other,
        })?;
        Ok(map)
    }
}
