//! The mismatch shading of one frame, written apart from the estimator's light
//! model.
//!
//! The light is a point at the camera centre, its principal direction the
//! optical axis. For the wall point p hit by the pixel's unit ray r (camera
//! frame) at distance t, with ψ the angle between r and the axis (cos ψ = r_z)
//! and n_in the wall's normal into the lumen:
//!
//! * irradiance E = S(ψ) / t², with S(ψ) = exp(−μ_true (1 − cos ψ)) for cos ψ > 0, else 0;
//! * cos θ = n_in · (−r): the light and the viewer coincide, so the half vector is −r too;
//! * radiance L = ρ/π · E cos θ + k_s · (cos θ)^n · E + ρ/π · E_bounce, with
//!   ρ the albedo (its variation about the mucosa's mean scaled by
//!   `texture_scale`), k_s = 0.12 · `specular_scale`, n = `shininess`, and
//!   E_bounce the one-bounce irradiance of [`super::bounce`];
//! * sub-surface scattering: L is blurred by a Gaussian of σ = `subsurface_px`
//!   pixels, normalised over the pixels that see a wall;
//! * lens fall-off V(r̂) = max(1 − a r̂² − b r̂⁴, 0.05), r̂ the distance to the
//!   principal point over the visible image's radius (the FOV circle's, or
//!   the half diagonal);
//! * auto-exposure g: the 98th percentile of the brightest channel of L·V maps to 0.85;
//! * response I = 255 · (g L V)^(1/γ_true) plus Gaussian sensor noise, rounded to 8 bits.

use super::super::Phantom;
use super::super::noise::Rng;
use super::super::render::{self, Pose, Rendered};
use super::bounce;
use super::perturbation::{BASE_SPECULAR, Perturbation};
use crate::pipeline::frame::RgbFrame;

/// Renders one frame of `ph` seen from `pose` (glottis opened by `open`) with
/// the mismatch light model of `pert`, and its exact z-depth.
pub fn frame(
    ph: &Phantom,
    pert: &Perturbation,
    rays: &[Option<[f64; 3]>],
    pose: &Pose,
    open: f64,
    seed: u64,
) -> Rendered {
    let cam = &ph.camera;
    let (w, h) = (cam.width, cam.height);
    let fov = ph.optics.fov_circle;
    let sources = if pert.interreflection > 0.0 {
        bounce::sources(&ph.airway, pert, pose, open)
    } else {
        Vec::new()
    };
    let k_s = BASE_SPECULAR * pert.specular_scale;
    let shaded = render::per_pixel(w, h, ([0f32; 3], f32::INFINITY), |i| {
        let hit = render::hit(&ph.airway, rays, pose, open, fov, w, i)?;
        let t = hit.t_mm.max(0.5);
        let irradiance = pert.spot(hit.ray[2]) / (t * t);
        // The outward normal n: n_in·(−d) = n·d for the world ray d.
        let cos_theta =
            (hit.normal[0] * hit.dir[0] + hit.normal[1] * hit.dir[1] + hit.normal[2] * hit.dir[2])
                .max(0.0);
        let rho = pert.albedo(&ph.airway, hit.point, open);
        let e_bounce = bounce::irradiance(&sources, &hit);
        let glint = k_s * cos_theta.powf(pert.shininess) * irradiance;
        let mut l = [0f32; 3];
        for ((o, r), b) in l.iter_mut().zip(rho).zip(e_bounce) {
            *o = (r / std::f64::consts::PI * (irradiance * cos_theta + pert.interreflection * b)
                + glint) as f32;
        }
        Some((l, hit.z_mm as f32))
    });
    let (mut linear, depth): (Vec<[f32; 3]>, Vec<f32>) = shaded.into_iter().unzip();
    if pert.subsurface_px > 0.0 {
        let seen: Vec<bool> = depth.iter().map(|z| z.is_finite()).collect();
        linear = blur(&linear, &seen, w, h, pert.subsurface_px);
    }
    let (cx, cy) = (cam.cx, cam.cy);
    let r_edge = fov.map_or(cx.hypot(cy), |c| c[2]).max(1.0);
    for (i, l) in linear.iter_mut().enumerate() {
        let r = ((i % w) as f64 - cx).hypot((i / w) as f64 - cy) / r_edge;
        let v = pert.lens_falloff(r) as f32;
        *l = l.map(|c| c * v);
    }
    let gain = exposure(&linear);
    let mut rng = Rng::new(seed);
    let mut frame = RgbFrame::filled(w, h, [0, 0, 0]);
    let inv_gamma = 1.0 / pert.gamma;
    let sigma = ph.params.noise;
    for (px, l) in frame.data.chunks_exact_mut(3).zip(&linear) {
        for (out, c) in px.iter_mut().zip(l) {
            let x = (f64::from(*c) * gain).clamp(0.0, 1.0);
            *out =
                (255.0 * x.powf(inv_gamma) + sigma * rng.normal()).round().clamp(0.0, 255.0) as u8;
        }
    }
    if let Some([cx, cy, r]) = fov {
        render::overlay_text(&mut frame, cx, cy, r);
    }
    Rendered { frame, depth }
}

/// The camera's auto-exposure: g such that the 98th percentile of the
/// brightest channel over lit pixels becomes 0.85 (1 on a black frame).
fn exposure(linear: &[[f32; 3]]) -> f64 {
    let mut brightest: Vec<f32> =
        linear.iter().map(|c| c.iter().copied().fold(0.0, f32::max)).filter(|v| *v > 0.0).collect();
    brightest.sort_unstable_by(f32::total_cmp);
    let at = (0.98 * brightest.len() as f64) as usize;
    match brightest.get(at.min(brightest.len().saturating_sub(1))) {
        Some(&p) if p > 0.0 => 0.85 / f64::from(p),
        _ => 1.0,
    }
}

/// A Gaussian blur of σ `sigma_px` over the pixels marked `seen`, normalised by
/// the blurred mask so that the black outside the walls does not bleed in:
/// out = G∗(L·m) / G∗m on seen pixels, 0 elsewhere. Separable, radius 3σ.
pub fn blur(
    linear: &[[f32; 3]],
    seen: &[bool],
    w: usize,
    h: usize,
    sigma_px: f64,
) -> Vec<[f32; 3]> {
    let radius = (3.0 * sigma_px).ceil().max(1.0) as isize;
    let kernel: Vec<f32> = (-radius..=radius)
        .map(|d| (-(d * d) as f64 / (2.0 * sigma_px * sigma_px)).exp() as f32)
        .collect();
    // Channels 0..3 carry L·m, channel 3 carries m.
    let mut cur: Vec<[f32; 4]> = linear
        .iter()
        .zip(seen)
        .map(|(l, &s)| if s { [l[0], l[1], l[2], 1.0] } else { [0.0; 4] })
        .collect();
    for (dx, dy) in [(1isize, 0isize), (0, 1)] {
        let mut next = vec![[0f32; 4]; w * h];
        for (i, out) in next.iter_mut().enumerate() {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for (j, kw) in kernel.iter().enumerate() {
                let d = j as isize - radius;
                let (xs, ys) = (x + d * dx, y + d * dy);
                if xs < 0 || ys < 0 || xs >= w as isize || ys >= h as isize {
                    continue;
                }
                if let Some(v) = cur.get(ys as usize * w + xs as usize) {
                    for (o, c) in out.iter_mut().zip(v) {
                        *o += kw * c;
                    }
                }
            }
        }
        cur = next;
    }
    cur.iter()
        .zip(seen)
        .map(
            |(v, &s)| {
                if s && v[3] > 0.0 { [v[0] / v[3], v[1] / v[3], v[2] / v[3]] } else { [0.0; 3] }
            },
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_keeps_a_constant_field_and_leaves_unseen_pixels_black() {
        let (w, h) = (9, 7);
        let lin = vec![[0.5f32, 0.25, 0.125]; w * h];
        let mut seen = vec![true; w * h];
        seen[0] = false;
        let out = blur(&lin, &seen, w, h, 1.2);
        assert_eq!(out[0], [0.0; 3]);
        for v in &out[1..] {
            assert!((v[0] - 0.5).abs() < 1e-5 && (v[2] - 0.125).abs() < 1e-5, "{v:?}");
        }
    }
}
