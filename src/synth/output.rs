//! Writes a phantom procedure: `frames/%06d.png`, `video.mp4`, `calib.json`,
//! `gt.json` and `depth/%06d.npy` for frames inside the keyframe interval.

use std::path::{Path, PathBuf};

use serde_json::json;

use super::{Phantom, SynthError, SynthParams, render};
use crate::io::calib::{self, Calibration};
use crate::io::mp4_writer::{Mp4Encoder, WriteError};
use crate::io::npy::{self, NpyError};

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(transparent)]
    Synth(#[from] SynthError),
    #[error("{path}: cannot write: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error(transparent)]
    Video(#[from] WriteError),
    #[error(transparent)]
    Npy(#[from] NpyError),
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Io { path: path.to_path_buf(), reason: e.to_string() }
}

/// What was written.
#[derive(Clone, Debug)]
pub struct Written {
    pub dir: PathBuf,
    pub frames: usize,
    pub interval: Option<(usize, usize)>,
    pub psa: f64,
}

/// Frames inside the interval whose depth is written: first, quarter, middle, last.
pub fn depth_frames(interval: Option<(usize, usize)>) -> Vec<usize> {
    let Some((a, b)) = interval else { return Vec::new() };
    let mut v = vec![a, a + (b - a) / 4, a + (b - a) / 2, b];
    v.dedup();
    v
}

/// Renders and writes a phantom to `out`. `progress(done, total)` is called per frame.
///
/// # Errors
/// [`OutputError`] naming the file that could not be written.
pub fn write(
    out: &Path,
    params: &SynthParams,
    max_qp: u8,
    progress: &dyn Fn(usize, usize),
) -> Result<Written, OutputError> {
    let ph = Phantom::plan(params)?;
    let rays = render::rays(&ph.camera);
    write_frames(out, &ph, max_qp, &|i| ph.render(i, &rays), None, progress)
}

/// Writes a planned phantom whose frames come from `frame(i)`: the one writing
/// loop of every renderer (the frame source is the only difference).
///
/// `calib.json` declares the plan's camera, field of view and light model,
/// whatever `frame` rendered with; `gt_extra`, when given, is added to
/// `gt.json` under its name (e.g. the photometric truth of a mismatch phantom).
///
/// # Errors
/// [`OutputError`] naming the file that could not be written.
pub fn write_frames(
    out: &Path,
    ph: &Phantom,
    max_qp: u8,
    frame: &dyn Fn(usize) -> render::Rendered,
    gt_extra: Option<(&str, serde_json::Value)>,
    progress: &dyn Fn(usize, usize),
) -> Result<Written, OutputError> {
    let params = &ph.params;
    let frames_dir = out.join("frames");
    let depth_dir = out.join("depth");
    for d in [out, &frames_dir, &depth_dir] {
        std::fs::create_dir_all(d).map_err(|e| io_err(d, e))?;
    }
    let video = out.join("video.mp4");
    let mut enc = Mp4Encoder::create(&video, params.width, params.height, params.fps, max_qp, 25)?;
    let with_depth = depth_frames(ph.interval);
    for i in 0..params.frames {
        let r = frame(i);
        let png = frames_dir.join(format!("{i:06}.png"));
        image::RgbImage::from_raw(
            r.frame.width as u32,
            r.frame.height as u32,
            r.frame.data.clone(),
        )
        .ok_or_else(|| io_err(&png, "bad frame buffer"))?
        .save(&png)
        .map_err(|e| io_err(&png, e))?;
        enc.push(&r.frame)?;
        if with_depth.contains(&i) {
            npy::write_f32(
                &depth_dir.join(format!("{i:06}.npy")),
                params.width,
                params.height,
                &r.depth,
            )?;
        }
        progress(i + 1, params.frames);
    }
    enc.finish()?;
    let cal = Calibration {
        camera: ph.camera,
        light: ph.optics.light,
        light_range: None,
        fov_circle: ph.optics.fov_circle,
    };
    let calib_path = out.join("calib.json");
    let text =
        serde_json::to_string_pretty(&calib::to_json(&cal)).map_err(|e| io_err(&calib_path, e))?;
    std::fs::write(&calib_path, text + "\n").map_err(|e| io_err(&calib_path, e))?;
    let gt_path = out.join("gt.json");
    let mut gt = gt_json(ph, &with_depth);
    if let Some((name, value)) = gt_extra {
        gt[name] = value;
    }
    let text = serde_json::to_string_pretty(&gt).map_err(|e| io_err(&gt_path, e))?;
    std::fs::write(&gt_path, text + "\n").map_err(|e| io_err(&gt_path, e))?;
    Ok(Written {
        dir: out.to_path_buf(),
        frames: params.frames,
        interval: ph.interval,
        psa: ph.psa(),
    })
}

/// The ground truth as `gt.json`.
pub fn gt_json(ph: &Phantom, depth_frames: &[usize]) -> serde_json::Value {
    let a = &ph.airway;
    let sten = a.stenosis_area().unwrap_or_else(|| a.reference_area());
    let mut gt = json!({
        "keyframe_interval": ph.interval.map(|(x, y)| [x, y]),
        "psa": ph.psa(),
        "psd": ph.psd(),
        "stenosis_area_mm2": sten,
        "reference_area_mm2": a.reference_area(),
        "healthy": a.stenosis.is_none(),
        "stenosis": a.stenosis.map(|s| json!({"ax": s.ax, "ay": s.ay, "ox": s.ox, "oy": s.oy, "length_mm": s.length_mm})),
        "geometry_mm": {
            "cords_z": a.cords_z,
            "narrowing_begin_z": a.narrowing_begin_z,
            "stenosis_z": a.stenosis_z(),
            "length_scale": a.sigma(),
            "subglottis_radius": a.subglottis_r,
            "airway_axis": [0.0, 0.0, 1.0],
        },
        "depth_frames": depth_frames,
        "camera_from_world": ph.poses.iter().map(render::Pose::camera_from_world).collect::<Vec<_>>(),
        "generator": format!("stenoscope synth {}", env!("CARGO_PKG_VERSION")),
    });
    if let Some(p) = &ph.params.patient {
        gt["patient"] = json!(p);
    }
    if ph.params.approach_frames > 0 {
        gt["tracking_start_interval"] = json!(ph.tracking_start_interval.map(|(x, y)| [x, y]));
        gt["approach"] = json!({
            "frames": ph.params.approach_frames,
            "facing_deg": super::approach_path::FACING_DEG,
            "cords_margin_mm": super::approach_path::CORDS_MARGIN_MM,
            "epiglottis_tip_z": ph.airway.pharynx.as_ref().map(super::approach::Pharynx::epiglottis_tip_z),
        });
    }
    gt
}

/// The phantom dataset mirroring the paper's (Table 1): 16 sequences from 11
/// patients A–K, with patients B (sequences 2–4), D (6–8) and E (9–10)
/// repeated on different trajectories and noise, and G, H, I healthy.
pub fn dataset_plan(base: &SynthParams) -> Vec<(String, SynthParams)> {
    use super::Lens;
    use super::airway::Stenosis;
    let st = |ax, ay, ox, oy, length_mm| Some(Stenosis { ax, ay, ox, oy, length_mm });
    let patients: [(&str, Option<Stenosis>, Lens); 11] = [
        ("A", st(0.5, 0.55, 0.0, 0.0, 5.5), Lens::Pinhole),
        ("B", st(0.6, 0.6, 0.1, 0.0, 6.0), Lens::Fisheye),
        ("C", st(0.35, 0.4, 0.0, 0.05, 5.0), Lens::Pinhole),
        ("D", st(0.45, 0.5, 0.0, -0.1, 7.0), Lens::Fisheye),
        ("E", st(0.7, 0.75, 0.05, 0.0, 5.5), Lens::Pinhole),
        ("F", st(0.55, 0.5, 0.0, 0.0, 9.0), Lens::Pinhole),
        ("G", None, Lens::Pinhole),
        ("H", None, Lens::Pinhole),
        ("I", None, Lens::Pinhole),
        ("J", st(0.4, 0.45, -0.1, 0.0, 6.0), Lens::Fisheye),
        ("K", st(0.65, 0.6, 0.0, 0.1, 5.0), Lens::Pinhole),
    ];
    let sequences =
        ["A", "B", "B", "B", "C", "D", "D", "D", "E", "E", "F", "G", "H", "I", "J", "K"];
    sequences
        .iter()
        .enumerate()
        .filter_map(|(i, &pid)| {
            let (_, stenosis, lens) = patients.iter().find(|p| p.0 == pid)?;
            let n = i as u64 + 1;
            let params = SynthParams {
                stenosis: *stenosis,
                lens: *lens,
                fov_deg: match (*lens, pid) {
                    (Lens::Fisheye, _) => 120.0,
                    (_, "H") => 100.0,
                    _ => base.fov_deg,
                },
                seed: base.seed.wrapping_mul(1000).wrapping_add(n),
                noise: base.noise + 0.5 * (i % 3) as f64,
                patient: Some(pid.to_string()),
                ..base.clone()
            };
            Some((format!("seq{n:02}"), params))
        })
        .collect()
}
