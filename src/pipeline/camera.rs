//! Camera models: pinhole and Kannala-Brandt "kb4" (paper §3.3, METHOD step 2).
//!
//! Camera frame: x right, y down, z forward (OpenCV). A pixel (u, v) has its
//! centre at integer coordinates.

use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

/// The unit ray of every pixel of a camera, row by row (see [`Camera::rays`]).
pub type Rays = Arc<[Option<[f64; 3]>]>;

/// Intrinsics and lens model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub model: LensModel,
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// The lens model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum LensModel {
    /// u = fx·x/z + cx.
    Pinhole,
    /// θ_d = θ + k1θ³ + k2θ⁵ + k3θ⁷ + k4θ⁹, u = fx·θ_d·x/r + cx with r = √(x²+y²), θ = atan2(r, z).
    KannalaBrandt { k: [f64; 4] },
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error(
        "the video is {video_w}x{video_h} but the calibration is for {calib_w}x{calib_h}, which is not a uniform rescale (same aspect ratio)"
    )]
    SizeMismatch { video_w: usize, video_h: usize, calib_w: usize, calib_h: usize },
}

/// The narrowest half-angle a bronchoscope's view may have at its edge. Flexible
/// and rigid scopes see 90–140° across; a calibration whose edge is a few
/// degrees off the axis is a typo (a focal length or distortion term off by
/// orders of magnitude), and would turn the whole frame into a sliver of wall.
pub const MIN_HALF_FOV_DEG: f64 = 5.0;

/// Why a camera's projection cannot describe its field of view.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProjectionError {
    #[error(
        "the Kannala-Brandt projection is not monotonic over the field of view: θ_d stops increasing at θ = {theta_deg:.1}°, before the view's edge (θ_d = {edge:.4})"
    )]
    NotMonotonic { theta_deg: f64, edge: f64 },
    #[error(
        "no ray reaches the view's edge: θ_d = {edge:.4} is beyond the lens's range up to 180°"
    )]
    EdgeUnreachable { edge: f64 },
    #[error(
        "the view's edge is only {half_deg:.3}° off the optical axis; a bronchoscope sees at least ±{MIN_HALF_FOV_DEG}°"
    )]
    TooNarrow { half_deg: f64 },
}

impl Camera {
    /// The normalised (distorted) radius of the farthest point of the view: the
    /// FOV circle (cx, cy, r) in pixels when given, else the image's corners.
    fn edge_radius(&self, circle: Option<[f64; 3]>) -> f64 {
        let norm = |u: f64, v: f64| ((u - self.cx) / self.fx).hypot((v - self.cy) / self.fy);
        match circle {
            Some([cx, cy, r]) => (0..360)
                .map(|i| f64::from(i).to_radians())
                .map(|a| norm(cx + r * a.cos(), cy + r * a.sin()))
                .fold(0.0, f64::max),
            None => {
                let (w, h) = (self.width as f64 - 1.0, self.height as f64 - 1.0);
                [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
                    .iter()
                    .map(|&(u, v)| norm(u, v))
                    .fold(0.0, f64::max)
            }
        }
    }

    /// Checks that every pixel of the view has exactly one ray: the projection
    /// θ ↦ θ_d = θ + k1θ³ + k2θ⁵ + k3θ⁷ + k4θ⁹ must increase strictly from the
    /// axis to the view's edge (else two angles share a pixel and unprojection
    /// picks one at random), the edge must be reached before θ = 180°, and the
    /// edge must lie at least [`MIN_HALF_FOV_DEG`] off the axis.
    ///
    /// # Arguments
    /// * `circle` - the FOV circle (cx, cy, r) in pixels; `None` checks the whole image.
    ///
    /// # Returns
    /// The half-angle at the view's edge, radians.
    ///
    /// # Errors
    /// [`ProjectionError`] saying which condition fails.
    pub fn check_projection(&self, circle: Option<[f64; 3]>) -> Result<f64, ProjectionError> {
        let edge = self.edge_radius(circle);
        let half = match self.model {
            LensModel::Pinhole => edge.atan(),
            LensModel::KannalaBrandt { k } => {
                // Steps of 0.05°: θ_d' is a polynomial, so its sign between
                // steps changes only where it is already near zero.
                let steps: u32 = 3600;
                let mut found = None;
                for i in 0..=steps {
                    let theta = std::f64::consts::PI * f64::from(i) / f64::from(steps);
                    if theta_distorted(theta, &k) >= edge {
                        // θ_d increases on the last step: bisect it for the edge's angle.
                        let mut lo = std::f64::consts::PI * f64::from(i.saturating_sub(1))
                            / f64::from(steps);
                        let mut hi = theta;
                        for _ in 0..50 {
                            let mid = 0.5 * (lo + hi);
                            if theta_distorted(mid, &k) >= edge { hi = mid } else { lo = mid }
                        }
                        found = Some(hi);
                        break;
                    }
                    if theta_distorted_slope(theta, &k) <= 0.0 {
                        return Err(ProjectionError::NotMonotonic {
                            theta_deg: theta.to_degrees(),
                            edge,
                        });
                    }
                }
                found.ok_or(ProjectionError::EdgeUnreachable { edge })?
            }
        };
        if half.to_degrees() < MIN_HALF_FOV_DEG {
            return Err(ProjectionError::TooNarrow { half_deg: half.to_degrees() });
        }
        Ok(half)
    }

    /// Projects a camera-frame point to pixel coordinates; `None` behind the camera
    /// (pinhole) or beyond the lens's monotone range (fisheye).
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = p;
        match self.model {
            LensModel::Pinhole => {
                (z > 1e-12).then(|| [self.fx * x / z + self.cx, self.fy * y / z + self.cy])
            }
            LensModel::KannalaBrandt { k } => {
                let r = x.hypot(y);
                let theta = r.atan2(z);
                let td = theta_distorted(theta, &k);
                if r < 1e-15 {
                    return Some([self.cx, self.cy]);
                }
                Some([self.fx * td * x / r + self.cx, self.fy * td * y / r + self.cy])
            }
        }
    }

    /// The unit ray through pixel (u, v). For Kannala-Brandt, θ is solved from
    /// θ_d by Newton's method on f(θ) = θ + k1θ³ + … − θ_d.
    pub fn unproject(&self, uv: [f64; 2]) -> Option<[f64; 3]> {
        let mx = (uv[0] - self.cx) / self.fx;
        let my = (uv[1] - self.cy) / self.fy;
        let d = match self.model {
            LensModel::Pinhole => [mx, my, 1.0],
            LensModel::KannalaBrandt { k } => {
                let td = mx.hypot(my);
                if td < 1e-15 {
                    [0.0, 0.0, 1.0]
                } else {
                    let theta = solve_theta(td, &k)?;
                    let s = theta.sin() / td;
                    [mx * s, my * s, theta.cos()]
                }
            }
        };
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        Some([d[0] / n, d[1] / n, d[2] / n])
    }

    /// The unit ray of every pixel centre, row by row (None where a pixel has no
    /// ray). Every frame of a video needs the same rays, so the last camera's
    /// are kept and shared.
    pub fn rays(&self) -> Rays {
        static LAST: Mutex<Option<(Camera, Rays)>> = Mutex::new(None);
        let mut last = LAST.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some((c, rays)) = last.as_ref()
            && c == self
        {
            return Arc::clone(rays);
        }
        let rays: Rays = (0..self.height)
            .flat_map(|y| (0..self.width).map(move |x| self.unproject([x as f64, y as f64])))
            .collect();
        *last = Some((*self, Arc::clone(&rays)));
        rays
    }

    /// The camera-frame point at z-depth `z` through pixel (u, v).
    pub fn backproject_z(&self, uv: [f64; 2], z: f64) -> Option<[f64; 3]> {
        Self::along(self.unproject(uv)?, z)
    }

    /// The point at z-depth `z` on the unit ray `d`.
    pub fn along(d: [f64; 3], z: f64) -> Option<[f64; 3]> {
        if d[2] <= 1e-9 {
            return None;
        }
        let s = z / d[2];
        Some([d[0] * s, d[1] * s, z])
    }

    /// The intrinsics for a video of another size: a uniform rescale (same aspect
    /// ratio within half a pixel) scales fx, fy, cx, cy; anything else is an error.
    ///
    /// # Errors
    /// [`CameraError::SizeMismatch`], naming both sizes.
    pub fn for_size(&self, width: usize, height: usize) -> Result<Camera, CameraError> {
        if (width, height) == (self.width, self.height) {
            return Ok(*self);
        }
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        let err = CameraError::SizeMismatch {
            video_w: width,
            video_h: height,
            calib_w: self.width,
            calib_h: self.height,
        };
        if width == 0
            || height == 0
            || (sx * self.height as f64 - height as f64).abs() > 0.5 + 1e-9
            || (sy - sx).abs() > 0.01
        {
            return Err(err);
        }
        // Pixel centres at integers: u' + 0.5 = s (u + 0.5).
        Ok(Camera {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            ..*self
        })
    }
}

/// θ_d = θ (1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸).
pub fn theta_distorted(theta: f64, k: &[f64; 4]) -> f64 {
    let t2 = theta * theta;
    theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
}

/// dθ_d/dθ = 1 + 3k1θ² + 5k2θ⁴ + 7k3θ⁶ + 9k4θ⁸.
pub fn theta_distorted_slope(theta: f64, k: &[f64; 4]) -> f64 {
    let t2 = theta * theta;
    1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])))
}

/// Newton's method for θ with θ_d(θ) = td, starting at θ = td.
fn solve_theta(td: f64, k: &[f64; 4]) -> Option<f64> {
    let mut theta = td.min(std::f64::consts::PI);
    for _ in 0..30 {
        let f = theta_distorted(theta, k) - td;
        let df = theta_distorted_slope(theta, k);
        if df.abs() < 1e-12 {
            return None;
        }
        let step = f / df;
        theta -= step;
        if step.abs() < 1e-12 {
            break;
        }
    }
    (theta.is_finite() && (theta_distorted(theta, k) - td).abs() < 1e-8 && theta >= 0.0)
        .then_some(theta)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kb() -> Camera {
        Camera {
            model: LensModel::KannalaBrandt { k: [-0.13, 0.012, -0.002, 0.0003] },
            width: 640,
            height: 512,
            fx: 260.0,
            fy: 258.0,
            cx: 320.3,
            cy: 255.1,
        }
    }

    #[test]
    fn pinhole_round_trip() {
        let c = Camera { model: LensModel::Pinhole, ..kb() };
        for &(u, v) in &[(0.0, 0.0), (320.0, 256.0), (639.0, 511.0), (100.5, 400.25)] {
            let p = c.backproject_z([u, v], 17.0).unwrap();
            let uv = c.project(p).unwrap();
            assert!((uv[0] - u).abs() < 1e-9 && (uv[1] - v).abs() < 1e-9);
        }
    }

    #[test]
    fn kannala_brandt_round_trip_over_wide_angles() {
        let c = kb();
        for i in 0..=20 {
            for j in 0..=20 {
                let (u, v) = (i as f64 * 32.0, j as f64 * 25.6);
                let d = c.unproject([u, v]).unwrap();
                let uv = c.project(d).unwrap();
                assert!(
                    (uv[0] - u).abs() < 1e-7 && (uv[1] - v).abs() < 1e-7,
                    "({u},{v}) -> {uv:?}"
                );
            }
        }
        // A ray 60° off axis (a 120° field of view) projects and comes back.
        let th = 60f64.to_radians();
        let p = [th.sin(), 0.0, th.cos()];
        let uv = c.project(p).unwrap();
        let back = c.unproject(uv).unwrap();
        assert!((back[0] - p[0]).abs() < 1e-9 && (back[2] - p[2]).abs() < 1e-9);
    }

    #[test]
    fn uniform_rescale_scales_intrinsics_other_sizes_fail() {
        let c = kb();
        let half = c.for_size(320, 256).unwrap();
        assert!((half.fx - 130.0).abs() < 1e-9);
        // The same 3D point lands at the same relative place in both images.
        let p = [0.3, -0.2, 1.0];
        let (a, b) = (c.project(p).unwrap(), half.project(p).unwrap());
        assert!(((a[0] + 0.5) / 2.0 - (b[0] + 0.5)).abs() < 1e-9);
        let e = c.for_size(640, 480).unwrap_err().to_string();
        assert!(e.contains("640x480") && e.contains("640x512"), "{e}");
    }
}
