//! Renders one phantom frame: rays through the lens, the first wall hit, the
//! METHOD light model (co-located spotlight, Lambertian plus a specular lobe,
//! vignetting, auto-exposure, gamma) and sensor noise.

use nalgebra::{Matrix3, Vector3};

use super::airway::Airway;
use super::noise::Rng;
use crate::pipeline::camera::Camera;
use crate::pipeline::frame::RgbFrame;
use crate::pipeline::light::LightParams;

/// A camera pose: camera centre and rotation in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub world_from_camera: Matrix3<f64>,
    pub centre: Vector3<f64>,
}

impl Pose {
    /// The 4×4 camera_from_world matrix, row-major.
    pub fn camera_from_world(&self) -> [[f64; 4]; 4] {
        let r = self.world_from_camera.transpose();
        let t = -(r * self.centre);
        let mut m = [[0.0; 4]; 4];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = r[(i, j)];
            }
            m[i][3] = t[i];
        }
        m[3][3] = 1.0;
        m
    }
}

/// How the image is formed, besides geometry.
#[derive(Clone, Copy, Debug)]
pub struct Optics {
    pub light: LightParams,
    /// Specular lobe strength and exponent.
    pub specular: f64,
    pub shininess: f64,
    /// Sensor noise, standard deviation in 8-bit levels.
    pub noise: f64,
    /// Black outside this circle (cx, cy, r), if any, with a text-like overlay in the border.
    pub fov_circle: Option<[f64; 3]>,
}

/// Unit rays through every pixel centre, camera frame; `None` outside the lens's range.
pub fn rays(camera: &Camera) -> Vec<Option<[f64; 3]>> {
    let mut out = Vec::with_capacity(camera.width * camera.height);
    for v in 0..camera.height {
        for u in 0..camera.width {
            out.push(camera.unproject([u as f64, v as f64]));
        }
    }
    out
}

/// The rendered frame and its camera-frame z-depth (mm, `inf` where nothing was hit).
pub struct Rendered {
    pub frame: RgbFrame,
    pub depth: Vec<f32>,
}

/// Renders the frame seen from `pose` with the glottis opened by `open`.
pub fn render(
    airway: &Airway,
    camera: &Camera,
    rays: &[Option<[f64; 3]>],
    pose: &Pose,
    open: f64,
    optics: &Optics,
    seed: u64,
) -> Rendered {
    let (w, h) = (camera.width, camera.height);
    let mut linear = vec![[0f32; 3]; w * h];
    let mut depth = vec![f32::INFINITY; w * h];
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).max(1);
    let rows_per = h.div_ceil(threads);
    std::thread::scope(|s| {
        for (chunk, (lin, dep)) in
            linear.chunks_mut(rows_per * w).zip(depth.chunks_mut(rows_per * w)).enumerate()
        {
            s.spawn(move || {
                for (k, (l, d)) in lin.iter_mut().zip(dep.iter_mut()).enumerate() {
                    let i = chunk * rows_per * w + k;
                    let (u, v) = ((i % w) as f64, (i / w) as f64);
                    if let Some([cx, cy, r]) = optics.fov_circle
                        && (u - cx).hypot(v - cy) > r
                    {
                        continue;
                    }
                    let Some(ray) = rays.get(i).copied().flatten() else { continue };
                    let dir = pose.world_from_camera * Vector3::new(ray[0], ray[1], ray[2]);
                    let o = [pose.centre.x, pose.centre.y, pose.centre.z];
                    let dw = [dir.x, dir.y, dir.z];
                    let Some(t) = airway.intersect(o, dw, open) else { continue };
                    let p = [o[0] + t * dw[0], o[1] + t * dw[1], o[2] + t * dw[2]];
                    *d = (t * ray[2]) as f32;
                    let n = airway.normal(p, open);
                    // Outward normal n; the light sits at the camera, so n·ωi = n·d.
                    let n_dot_l = (n[0] * dw[0] + n[1] * dw[1] + n[2] * dw[2]).max(0.0);
                    let cos_psi = ray[2];
                    let e = optics.light.linear(t.max(0.5), cos_psi, 1.0);
                    let alb = airway.albedo(p, open);
                    let spec =
                        optics.specular * n_dot_l.powf(optics.shininess) * e * std::f64::consts::PI;
                    for c in 0..3 {
                        l[c] = (alb[c] * n_dot_l * e + spec) as f32;
                    }
                }
            });
        }
    });
    // Auto-exposure: the 98th percentile of the brightest channel maps to 0.85 before gamma.
    let mut peaks: Vec<f32> =
        linear.iter().map(|l| l[0].max(l[1]).max(l[2])).filter(|&v| v > 0.0).collect();
    let gain = if peaks.is_empty() {
        1.0
    } else {
        let k = ((peaks.len() as f64 * 0.98) as usize).min(peaks.len() - 1);
        let (_, p98, _) = peaks.select_nth_unstable_by(k, f32::total_cmp);
        0.85 / f64::from(*p98).max(1e-12)
    };
    let mut rng = Rng::new(seed);
    let mut frame = RgbFrame::filled(w, h, [0, 0, 0]);
    for (i, l) in linear.iter().enumerate() {
        let mut px = [0u8; 3];
        for c in 0..3 {
            let y =
                optics.light.response(f64::from(l[c]) * gain) * 255.0 + optics.noise * rng.normal();
            px[c] = y.round().clamp(0.0, 255.0) as u8;
        }
        frame.data[i * 3..i * 3 + 3].copy_from_slice(&px);
    }
    if let Some([cx, cy, r]) = optics.fov_circle {
        overlay_text(&mut frame, cx, cy, r);
    }
    Rendered { frame, depth }
}

/// Draws bright bars in the top-left corner outside the FOV, like a recorder's text overlay.
fn overlay_text(frame: &mut RgbFrame, cx: f64, cy: f64, r: f64) {
    let (w, h) = (frame.width, frame.height);
    for y in (h / 40).max(1)..(h / 40).max(1) + (h / 30).max(3) {
        for x in (w / 60).max(1)..w / 4 {
            let outside = (x as f64 - cx).hypot(y as f64 - cy) > r + 3.0;
            if outside && (x / 3) % 3 != 2 {
                frame.set(x, y, [235, 235, 235]);
            }
        }
    }
}
