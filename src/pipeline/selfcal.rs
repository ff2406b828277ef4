//! Self-calibration of the spot's μ from the procedure (issue 12): the near
//! wall's rings, one frame at a time, on a steady window of frames.
//!
//! For a camera on the axis of a straight airway of radius R, the wall seen at
//! angle ψ from the axis lies at R / sin ψ and is seen at incidence sin ψ, so
//! its linear radiance is ρ F(α) sin³ψ / R² · g, with F the radial light (the
//! spot times the lens, α the ray's angle to the optical axis) and g the
//! frame's exposure. Within one frame, then,
//!
//! ln L − 3 ln sin ψ − k ln cos α = −μ (1 − cos α) + c + ln ρ,
//!
//! with k the declared vignetting. Two things would spoil it, and each is
//! taken out:
//!
//! * **The albedo and the scope's lateral offset.** They vary around the
//!   axis, and the offset only as a first harmonic. So each ring of ψ
//!   (2.5° wide, 35–60°, off the dark region) takes the mean, over eight
//!   azimuth sectors, of each sector's median.
//! * **Highlights.** L is read off R − G, each channel linearised with the
//!   declared γ. A highlight has the light's colour (white), so it cancels;
//!   the mucosa's diffuse red does not.
//!
//! **Which frames.** A frame's slope μ_t is the light's μ only where the wall
//! in view is a straight stretch. Geometry moves it:
//!
//! * the cords' passage makes it chaotic;
//! * a narrowing ahead raises it, since its wall faces the camera and
//!   brightens the small-ψ rings well before the radius changes.
//!
//! The light, by contrast, is the same in every frame. So the fit takes a
//! window of [`RingParams::window`] consecutive frames up to the keyframe
//! where μ_t is steady, the least-sloped of those as steady as the steadiest
//! ([`steady_window`]), and fits one μ there, with one constant per frame.
//!
//! **The prior.** The calibration's range (its `light.range`, else the
//! uncalibrated one) says where the spot's μ plausibly lies: its μ factors,
//! plus what the range's lens fall-off at the view's edge adds over the rays
//! fitted. The fit measures more than the spot, though: the effective slope
//! of the light reaching the sensor over the rays fitted, with what the light
//! model leaves out (inter-reflection inside the tube raises it, since it
//! lights the far, small-ψ rings more than the near ones). The inversion
//! needs that effective slope, so the μ found is used as found (held at 0 at
//! least, a flat spot); a fit outside the range only says that the light
//! model does not explain the procedure's light, and the interval then spans
//! the whole range around it (`workflow::uncertainty`). Clamping it to the
//! range instead made the inversion disagree with the rings it was fitted
//! on: a healthy airway with a polynomial lens fall-off, inter-reflection and
//! a FOV border (fitted 5.79, range up to 5.39) read PSA 11.4, and 4.5 with
//! the fit as found (unseen seeds; 9.3 and 8.5 on a third draw).
//!
//! Measured on the mismatch suite (README, "Self-calibration of the light"):
//! on a straight stretch it finds the truth's effective μ within about 0.2.
//! It is off where the only frames before the keyframe look at a narrowing:
//! the camera stopped in front of it, or a long stenosis.

use super::camera::Camera;
use super::fov::FovMask;
use super::frame::RgbFrame;
use super::label::Run;
use super::light::{LightParams, LightRange};
use super::section::{cross, dot, normalize};

/// Frames wider than twice this are sampled on a grid this many pixels across.
const SAMPLE_WIDTH: usize = 320;

/// The ring fit's constants (the geometry's, not fitted to any suite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RingParams {
    /// The rings span ψ from this (degrees from the lumen's axis)...
    pub psi_min_deg: f64,
    /// ...to this: the near wall, off the far lumen and inside most views.
    pub psi_max_deg: f64,
    pub ring_deg: f64,
    pub sectors: usize,
    /// Pixels a sector needs for its median.
    pub min_pixels: usize,
    /// Sectors a ring needs: most of the way round, so that a first harmonic cancels.
    pub min_sectors: usize,
    /// Rings a frame needs for its slope.
    pub min_rings: usize,
    /// Frames in the window the fit is made on (half a second at 30 fps).
    pub window: usize,
    /// The ratio of two windows' spreads (standard deviations of their
    /// frames' slopes) within which they count as equally steady: the factor
    /// a one-sided F test at 5 % allows between two independent full windows
    /// of 15 frames (14 and 14 degrees of freedom, F = 2.48, √2.48 = 1.57).
    /// It goes with `window`; a window missing frames is held to the same
    /// factor.
    pub equally_steady: f64,
    /// Pixels kept off the view's edge (the edge is blurred and often labelled).
    pub edge_px: usize,
}

impl Default for RingParams {
    fn default() -> Self {
        Self {
            psi_min_deg: 35.0,
            psi_max_deg: 60.0,
            ring_deg: 2.5,
            sectors: 8,
            min_pixels: 5,
            min_sectors: 6,
            min_rings: 4,
            window: 15,
            equally_steady: 1.57,
            edge_px: 3,
        }
    }
}

/// One ring of a frame: its mean 1 − cos α and its mean value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ring {
    pub u: f64,
    pub value: f64,
}

/// What the self-calibration found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SelfCalibration {
    /// The spot's μ used: the fit, held at 0 at least.
    pub spot_mu: f64,
    /// The fit itself.
    pub fitted_spot_mu: f64,
    /// The declared μ it replaces.
    pub declared_spot_mu: f64,
    /// The range the calibration allows for μ; a fit outside it widens the
    /// interval to the whole range ([`Self::outside_bounds`]).
    pub bounds: [f64; 2],
    /// The frames fitted, first and last (inclusive).
    pub frames: [usize; 2],
    /// The standard deviation of the frames' own slopes in that window.
    pub spread: f64,
    /// The lowest and highest μ that a part of the window gives alone: any
    /// one of its frames, or the inner or the outer half of its rings (in
    /// 1 − cos α). The fit assumes one μ over all of them; where they
    /// disagree, the light is known no better than their spread.
    pub mu_range: [f64; 2],
    /// The μ fitted on the same window with the response's γ taken as each
    /// of the others asked for (the range's ends), held at 0 at least.
    pub at_gamma: Vec<GammaFit>,
    /// What the range's lens fall-off would add to μ over the rays fitted
    /// ([`lens_slope`]): the share of μ a lens could account for instead.
    pub lens_mu: f64,
}

/// The spot's μ fitted with the response's γ taken as `gamma`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GammaFit {
    pub gamma: f64,
    pub spot_mu: f64,
}

impl SelfCalibration {
    /// `declared` with the spot's μ found.
    pub fn light(&self, declared: LightParams) -> LightParams {
        LightParams { spot_mu: self.spot_mu, ..declared }
    }

    /// `mu_range` as factors of the fit (the low one ≤ 1 ≤ the high one);
    /// `None` when the fit lay outside its bounds: the light model does not
    /// explain the procedure's light, and the fit's own spread says too little.
    pub fn mu_factors(&self) -> Option<[f64; 2]> {
        let fit = self.fitted_spot_mu;
        if self.outside_bounds() || fit <= 0.0 {
            return None;
        }
        let [lo, hi] = self.mu_range.map(|m| m / fit);
        Some([lo.min(1.0), hi.max(1.0)])
    }

    /// Whether the fit lay outside `bounds`.
    pub fn outside_bounds(&self) -> bool {
        self.fitted_spot_mu < self.bounds[0] || self.fitted_spot_mu > self.bounds[1]
    }

    /// One line for the depth model's name and the report.
    pub fn describe(&self) -> String {
        let outside = if !self.outside_bounds() {
            String::new()
        } else {
            format!(", outside the plausible range {:.2}–{:.2}", self.bounds[0], self.bounds[1])
        };
        format!(
            "light self-calibrated: spot μ {:.2} (declared {:.2}{outside}) from frames {}–{}",
            self.spot_mu, self.declared_spot_mu, self.frames[0], self.frames[1]
        )
    }
}

/// The rings of one frame (see the module doc), read with the light's γ
/// replaced by each of `gammas` in turn: one set of rings per γ, over the same
/// pixels (those the light's own γ admits). `dark` is the dark region (step
/// 1's component of the darkest pixel), whose mean ray is the lumen's axis.
/// A set is empty when the frame has no dark region or no ring qualifies.
pub fn rings(
    frame: &RgbFrame,
    camera: &Camera,
    fov: &FovMask,
    dark: &[Run],
    light: &LightParams,
    gammas: &[f64],
    p: &RingParams,
) -> Vec<Vec<Ring>> {
    let (w, h) = (frame.width, frame.height);
    let rays = camera.rays();
    let none = || vec![Vec::new(); gammas.len()];
    if rays.len() != w * h || fov.check_size(w, h).is_err() {
        return none();
    }
    let mut is_dark = vec![false; w * h];
    let mut axis = [0.0; 3];
    for r in dark {
        for x in r.x0..r.x1 {
            let i = r.y as usize * w + x as usize;
            if i >= w * h {
                continue;
            }
            is_dark[i] = true;
            if let Some(d) = rays[i] {
                (0..3).for_each(|k| axis[k] += d[k]);
            }
        }
    }
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    if n == 0.0 {
        return none();
    }
    let axis = axis.map(|a| a / n);
    // Two directions across the axis, for the azimuth.
    let e1 = normalize(cross(axis, [0.0, 1.0, 0.0]));
    let e2 = cross(axis, e1);
    // Each code value's linear radiance under the light's γ, and under each of `gammas`.
    let table = |gamma: f64| -> Vec<f64> {
        let l = LightParams { gamma, ..*light };
        (0..256).map(|v| l.inverse_response(v as f64 / 255.0)).collect()
    };
    let linear = table(light.gamma);
    let linear_at: Vec<Vec<f64>> = gammas.iter().map(|&g| table(g)).collect();
    let ng = gammas.len();
    let (psi0, psi1, step) =
        (p.psi_min_deg.to_radians(), p.psi_max_deg.to_radians(), p.ring_deg.to_radians());
    let n_rings = ((psi1 - psi0) / step).ceil() as usize;
    // Each cell holds, per pixel, 1 − cos α and then its value under each γ.
    let mut cells: Vec<Vec<f64>> = vec![Vec::new(); n_rings * p.sectors];
    let e = p.edge_px;
    let inside = |x: usize, y: usize| {
        x >= e && y >= e && x + e < w && y + e < h && {
            fov.contains(x - e, y)
                && fov.contains(x + e, y)
                && fov.contains(x, y - e)
                && fov.contains(x, y + e)
        }
    };
    // A frame at least twice the working width is read on every s-th pixel
    // of every s-th row: the rings' medians need hundreds of pixels, not all.
    let stride = (w / SAMPLE_WIDTH).max(1);
    let (cos0, cos1) = (psi0.cos(), psi1.cos());
    for y in (0..h).step_by(stride) {
        for x in fov.xs(y).filter(|x| x % stride == 0) {
            let i = y * w + x;
            let Some(ray) = rays[i] else { continue };
            let cos_psi = dot(ray, axis);
            if cos_psi >= cos0 || cos_psi <= cos1 || is_dark[i] || !inside(x, y) {
                continue;
            }
            let [r, g, b] = frame.get(x, y).unwrap_or([0, 0, 0]);
            let gray = super::segment::gray_pixel(r, g, b);
            let diff = linear[r as usize] - linear[g as usize];
            if !(13..235).contains(&gray) || diff <= 1e-4 {
                continue;
            }
            let psi = cos_psi.acos();
            let ring = ((psi - psi0) / step) as usize;
            let phi = dot(ray, e2).atan2(dot(ray, e1));
            let sector = (((phi + std::f64::consts::PI) / std::f64::consts::TAU * p.sectors as f64)
                as usize)
                % p.sectors;
            // ln(diff / sin³ψ), less the declared vignetting k ln cos α.
            let mut less = 1.5 * (1.0 - cos_psi * cos_psi).max(1e-12).ln();
            if light.vignetting_k != 0.0 {
                less += light.vignetting_k * ray[2].max(1e-6).ln();
            }
            if let Some(c) = cells.get_mut(ring * p.sectors + sector) {
                c.push(1.0 - ray[2]);
                c.extend(
                    linear_at.iter().map(|l| {
                        (l[r as usize] - l[g as usize]).max(f64::MIN_POSITIVE).ln() - less
                    }),
                );
            }
        }
    }
    // Per ring, per column (u, then each γ's value): the mean over the
    // sectors seen of each sector's median.
    let mut out = none();
    for sectors in cells.chunks_mut(p.sectors) {
        let seen: Vec<&Vec<f64>> =
            sectors.iter().filter(|c| c.len() / (ng + 1) >= p.min_pixels).collect();
        if seen.len() < p.min_sectors {
            continue;
        }
        let k = seen.len() as f64;
        let mean_of = |col: usize| {
            seen.iter()
                .map(|c| {
                    let mut v: Vec<f64> = c.iter().skip(col).step_by(ng + 1).copied().collect();
                    median(&mut v)
                })
                .sum::<f64>()
                / k
        };
        let u = mean_of(0);
        for (j, set) in out.iter_mut().enumerate() {
            set.push(Ring { u, value: mean_of(j + 1) });
        }
    }
    out
}

/// A frame's own μ: minus the least-squares slope of its rings' values on u.
pub fn frame_slope(rings: &[Ring], p: &RingParams) -> Option<f64> {
    if rings.len() < p.min_rings {
        return None;
    }
    slope(&[rings]).map(|s| -s)
}

/// The window of `p.window` consecutive frames (indices into `slopes`) the
/// light is fitted on, among those missing at most a third; with its spread.
///
/// Of the windows as steady as the steadiest ([`RingParams::equally_steady`]), the one
/// whose slopes are least on average. The light's μ is the same in every
/// frame; what moves a frame's slope is the wall in view, and on a steady
/// stretch it raises it: a narrowing ahead faces the camera and brightens the
/// small-ψ rings for many frames before the radius changes, slowly enough to
/// look steady (measured on a severe stenosis: 3.3–3.6 over frames 25–43, then
/// a rise to a plateau of 4.8–4.9 over frames 58–72, the steadiest). A
/// widening ahead would lower it, and would be taken.
pub fn steady_window(slopes: &[Option<f64>], p: &RingParams) -> Option<(usize, f64)> {
    let n = p.window.max(2);
    if slopes.len() < n {
        return None;
    }
    // (first frame, spread, mean) of each window with enough slopes.
    let windows: Vec<(usize, f64, f64)> = (0..=slopes.len() - n)
        .filter_map(|a| {
            let v: Vec<f64> = slopes[a..a + n].iter().flatten().copied().collect();
            if v.len() < n - n / 3 {
                return None;
            }
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
            Some((a, sd, mean))
        })
        .collect();
    let steadiest = windows.iter().map(|w| w.1).fold(f64::INFINITY, f64::min);
    windows
        .iter()
        .filter(|w| w.1 <= steadiest * p.equally_steady)
        .min_by(|x, y| x.2.total_cmp(&y.2))
        .map(|w| (w.0, w.1))
}

/// The least-squares slope of value on u with one intercept per frame.
fn slope<R: AsRef<[Ring]>>(frames: &[R]) -> Option<f64> {
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for rings in frames {
        let rings = rings.as_ref();
        if rings.len() < 2 {
            continue;
        }
        let k = rings.len() as f64;
        let mu = rings.iter().map(|r| r.u).sum::<f64>() / k;
        let mv = rings.iter().map(|r| r.value).sum::<f64>() / k;
        for r in rings {
            sxy += (r.u - mu) * (r.value - mv);
            sxx += (r.u - mu) * (r.u - mu);
        }
    }
    (sxx > 0.0).then_some(sxy / sxx)
}

/// The slope on u = 1 − cos α that the lens fall-off of `range` (cos(α)^k
/// dimming the view's edge, at half-angle `edge_half_angle`, by
/// `range.edge_falloff`) gives over rays with u in `[u0, u1]`: what a fit of
/// the spot's μ there takes up of such a lens.
pub fn lens_slope(range: &LightRange, edge_half_angle: f64, [u0, u1]: [f64; 2]) -> f64 {
    let k = range.edge_vignetting_k(edge_half_angle).max(0.0);
    // −k ln(1 − u) against u over [u0, u1], sampled evenly.
    let samples: Vec<Ring> = (0..=32)
        .map(|i| {
            let u = u0 + (u1 - u0) * i as f64 / 32.0;
            Ring { u, value: k * (1.0 - u).max(1e-6).ln() }
        })
        .collect();
    slope(&[samples]).map_or(0.0, |s| -s).max(0.0)
}

/// The range of μ that `range` allows around `declared`, over rays with
/// 1 − cos α in `[u0, u1]`: its μ factors, the upper end raised by what the
/// range's lens fall-off adds to the slope there ([`lens_slope`]).
pub fn bounds(
    declared: &LightParams,
    range: &LightRange,
    edge_half_angle: f64,
    u: [f64; 2],
) -> [f64; 2] {
    bounds_with_lens(declared, range, lens_slope(range, edge_half_angle, u))
}

/// [`bounds`], given the lens's slope over the rays.
fn bounds_with_lens(declared: &LightParams, range: &LightRange, lens: f64) -> [f64; 2] {
    let [f0, f1] = range.spot_mu_factors;
    [declared.spot_mu * f0, declared.spot_mu * f1 + lens]
}

/// The self-calibration from the rings of consecutive frames `first..`
/// (`frames[i]` is frame `first + i`; `frames[i][j]` its rings read with γ =
/// `gammas[j]`, the first of which is the declared γ): the steady window
/// of the declared γ's rings, one μ fitted there (`bounds` only say whether
/// it is plausible), and
/// the μ each other γ gives on that window. `None` when no window has
/// enough rings.
pub fn calibrate(
    frames: &[Vec<Vec<Ring>>],
    gammas: &[f64],
    first: usize,
    declared: &LightParams,
    range: &LightRange,
    edge_half_angle: f64,
    p: &RingParams,
) -> Option<SelfCalibration> {
    let at = |j: usize| frames.iter().map(move |f| f.get(j).map_or(&[][..], Vec::as_slice));
    // A frame whose rings equal the frame before's is a repeated picture (the
    // scope's freeze button, or a frame-rate conversion) and counts as
    // missing: a frozen stretch would otherwise be the steadiest by far, and
    // no other window as steady.
    let declared_rings: Vec<&[Ring]> = at(0).collect();
    let slopes: Vec<Option<f64>> = declared_rings
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let repeated = i > 0 && !r.is_empty() && *r == declared_rings[i - 1];
            if repeated { None } else { frame_slope(r, p) }
        })
        .collect();
    let (a, spread) = steady_window(&slopes, p)?;
    // The window's rings read with γ = gammas[j].
    let window = |j: usize| at(j).skip(a).take(p.window);
    let fit = |j: usize| slope(&window(j).collect::<Vec<_>>()).map(|s| -s);
    let fitted = fit(0)?;
    let us = window(0).flatten().map(|r| r.u);
    let u0 = us.clone().fold(f64::INFINITY, f64::min);
    let u1 = us.fold(f64::NEG_INFINITY, f64::max);
    let lens_mu = lens_slope(range, edge_half_angle, [u0, u1]);
    let b = bounds_with_lens(declared, range, lens_mu);
    // What the window tells less than all of it: each frame's own slope, and
    // the fit on either half of the rings (split at the middle of u).
    let mid = (u0 + u1) / 2.0;
    let half = |keep: &dyn Fn(f64) -> bool| {
        let rings: Vec<Vec<Ring>> =
            window(0).map(|r| r.iter().filter(|x| keep(x.u)).copied().collect()).collect();
        slope(&rings).map(|s| -s)
    };
    let parts: Vec<f64> = slopes[a..a + p.window]
        .iter()
        .flatten()
        .copied()
        .chain(half(&|u| u < mid))
        .chain(half(&|u| u >= mid))
        .collect();
    let mu_range = [
        parts.iter().copied().fold(fitted, f64::min),
        parts.iter().copied().fold(fitted, f64::max),
    ];
    let at_gamma = (1..gammas.len())
        .filter_map(|j| fit(j).map(|mu| GammaFit { gamma: gammas[j], spot_mu: mu.max(0.0) }))
        .collect();
    Some(SelfCalibration {
        spot_mu: fitted.max(0.0),
        fitted_spot_mu: fitted,
        declared_spot_mu: declared.spot_mu,
        bounds: b,
        frames: [first + a, first + a + p.window - 1],
        spread,
        mu_range,
        at_gamma,
        lens_mu,
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::camera::LensModel;

    /// A 160×128 pinhole camera seeing 126° across its diagonal.
    fn camera() -> Camera {
        Camera {
            model: LensModel::Pinhole,
            width: 160,
            height: 128,
            fx: 52.0,
            fy: 52.0,
            cx: 79.5,
            cy: 63.5,
        }
    }

    /// A straight airway seen from its axis, shaded here and not by
    /// `pipeline::light`: a spot exp(−μ (1 − cos α)), Lambert on a
    /// reddish mucosa with a ±10 % albedo pattern, a white highlight
    /// lobe (cos θ)^10 of strength `glint`, the response (·)^(1/γ). The lumen
    /// is the disk within 12° of the axis.
    fn tube(mu: f64, gamma: f64, glint: f64) -> (RgbFrame, Vec<Run>) {
        let cam = camera();
        let rays = cam.rays();
        let mut frame = RgbFrame::filled(cam.width, cam.height, [0, 0, 0]);
        let mut dark = Vec::new();
        for y in 0..cam.height {
            let mut run: Option<(u32, u32)> = None;
            for x in 0..cam.width {
                let Some(r) = rays[y * cam.width + x] else { continue };
                let psi = r[2].acos();
                if psi < 12f64.to_radians() {
                    // A run is [x0, x1).
                    run = Some(run.map_or((x as u32, x as u32 + 1), |(a, _)| (a, x as u32 + 1)));
                    continue;
                }
                let (s, cos_t) = (psi.sin(), psi.sin());
                let e = (-mu * (1.0 - r[2])).exp() * s * s; // spot / d², R = 1
                let pattern = 1.0 + 0.1 * ((x as f64 * 0.9).sin() * (y as f64 * 0.7).cos());
                let px = [0.66, 0.34, 0.31].map(|rho: f64| {
                    let l = 0.9 * (rho * pattern * e * cos_t + glint * cos_t.powi(10) * e);
                    (255.0 * l.clamp(0.0, 1.0).powf(1.0 / gamma)).round() as u8
                });
                frame.set(x, y, px);
            }
            if let Some((x0, x1)) = run {
                dark.push(Run { y: y as u32, x0, x1 });
            }
        }
        (frame, dark)
    }

    fn slope_of(mu: f64, gamma: f64, glint: f64) -> f64 {
        let (frame, dark) = tube(mu, gamma, glint);
        let cam = camera();
        let fov = FovMask::full(cam.width, cam.height);
        let light = LightParams { gamma, ..LightParams::default() };
        let p = RingParams::default();
        let rings = rings(&frame, &cam, &fov, &dark, &light, &[gamma], &p).remove(0);
        assert!(rings.len() >= 8, "{} rings", rings.len());
        frame_slope(&rings, &p).expect("a slope")
    }

    #[test]
    fn the_rings_of_a_straight_airway_give_its_spot() {
        for mu in [1.7, 2.77, 3.9] {
            let got = slope_of(mu, 2.2, 0.0);
            assert!((got - mu).abs() < 0.15, "mu {mu}: fitted {got:.3}");
        }
    }

    #[test]
    fn the_rings_read_with_the_true_gamma_give_the_true_spot() {
        // A scope encoding with γ 1.8 and a calibration declaring 2.2: the
        // rings read with 1.8, over the pixels the declared γ admits, give
        // the spot; with the declared γ they do not.
        let (mu, gamma) = (2.77, 1.8);
        let (frame, dark) = tube(mu, gamma, 0.0);
        let cam = camera();
        let fov = FovMask::full(cam.width, cam.height);
        let declared = LightParams::default();
        let p = RingParams::default();
        let sets = rings(&frame, &cam, &fov, &dark, &declared, &[declared.gamma, gamma, 2.6], &p);
        let [at_declared, at_true, at_high] =
            [0, 1, 2].map(|j| frame_slope(&sets[j], &p).expect("a slope"));
        assert!((at_true - mu).abs() < 0.15, "read with γ {gamma}: {at_true:.3}");
        // The further the γ read with from the truth's, the further the μ.
        let off = |m: f64| (m - mu).abs();
        assert!(off(at_declared) > 0.15, "read with γ 2.2: {at_declared:.3}");
        assert!(off(at_high) > off(at_declared) + 0.1, "read with γ 2.6: {at_high:.3}");
        // Every set has the same rings at the same angles.
        assert!(sets.iter().all(|s| s.len() == sets[0].len()));
        assert!(sets[1].iter().zip(&sets[0]).all(|(a, b)| a.u == b.u));
    }

    #[test]
    fn a_white_highlight_cancels_in_the_red_less_green() {
        // A broad lobe three times the default strength: smooth in ψ, as the
        // light is, so a gray reading would take it for a weaker spot.
        let got = slope_of(2.77, 2.2, 0.36);
        assert!((got - 2.77).abs() < 0.15, "fitted {got:.3}");
    }

    #[test]
    fn the_steady_window_is_the_straight_stretch() {
        // Chaos at the cords, a plateau, then the rise towards a narrowing.
        let mut slopes: Vec<Option<f64>> =
            [8.0, -1.0, 5.0, 1.0, 4.5].iter().map(|&v| Some(v)).collect();
        slopes.extend((0..20).map(|i| Some(3.0 + 0.02 * (i % 3) as f64)));
        slopes.extend((0..20).map(|i| Some(3.2 + 0.15 * i as f64)));
        slopes[12] = None;
        let p = RingParams::default();
        let (a, spread) = steady_window(&slopes, &p).expect("a window");
        assert!((5..=10).contains(&a), "window at {a}");
        assert!(spread < 0.05, "spread {spread}");
        // A window may miss a third of its frames, not more.
        let sparse: Vec<Option<f64>> = (0..20).map(|i| (i % 2 == 0).then_some(3.0)).collect();
        assert_eq!(steady_window(&sparse, &p), None);
    }

    #[test]
    fn of_two_equally_steady_stretches_the_one_of_lesser_slope_is_taken() {
        // A stretch at 3.0, then the plateau in front of a narrowing at 4.8,
        // a little steadier: the narrowing's is the one geometry raised.
        let mut slopes: Vec<Option<f64>> =
            (0..20).map(|i| Some(3.0 + 0.03 * (i % 3) as f64)).collect();
        slopes.extend((0..10).map(|i| Some(3.0 + 0.18 * i as f64)));
        slopes.extend((0..20).map(|i| Some(4.8 + 0.02 * (i % 3) as f64)));
        let p = RingParams::default();
        let (a, spread) = steady_window(&slopes, &p).expect("a window");
        // The stretch's frames, and the ramp's first, which is the stretch's
        // value too; with the spread of that window, not the plateau's (0.016).
        assert!(a + p.window <= 21, "window at {a}, spread {spread}");
        assert!(spread > 0.02, "spread {spread}");
        // The same airway the other way round: the stretch after the plateau.
        let mut mirrored: Vec<Option<f64>> =
            (0..20).map(|i| Some(4.8 + 0.02 * (i % 3) as f64)).collect();
        mirrored.extend((0..10).map(|i| Some(4.8 - 0.18 * i as f64)));
        mirrored.extend((0..20).map(|i| Some(3.0 + 0.03 * (i % 3) as f64)));
        let (a, _) = steady_window(&mirrored, &p).expect("a window");
        assert!(a >= 29, "window at {a}");
        // Chaos of a lower mean is not as steady, and is not taken.
        let mut chaos: Vec<Option<f64>> =
            [8.0, -4.0, 5.0, -3.0, 4.5, -2.0, 6.0, -1.0, 3.0, 0.0, 2.0, -2.0, 1.0, 0.5, 2.0, 1.0]
                .iter()
                .map(|&v| Some(v))
                .collect();
        chaos.extend((0..20).map(|i| Some(4.8 + 0.02 * (i % 3) as f64)));
        let (a, _) = steady_window(&chaos, &p).expect("a window");
        assert!(a >= 16, "window at {a}");
    }

    #[test]
    fn equally_steady_is_the_f_tests_factor() {
        // A lower stretch whose spread is 1.5 or 1.7 times the plateau's (0.016).
        let airway = |c: f64| {
            let mut s: Vec<Option<f64>> = (0..20).map(|i| Some(3.0 + c * (i % 3) as f64)).collect();
            s.extend((0..10).map(|i| Some(3.0 + 0.18 * i as f64)));
            s.extend((0..20).map(|i| Some(4.8 + 0.02 * (i % 3) as f64)));
            s
        };
        let p = RingParams::default();
        let (a, _) = steady_window(&airway(0.030), &p).expect("a window");
        assert!(a + p.window <= 21, "1.5 times: window at {a}");
        let (a, _) = steady_window(&airway(0.034), &p).expect("a window");
        assert!(a >= 30, "1.7 times: window at {a}");
    }

    #[test]
    fn a_frozen_picture_is_not_the_window_fitted() {
        // Frames 0–19 a straight stretch of μ 3.0–3.02, then the picture
        // frozen in front of the narrowing (μ 4.8): the same rings frame after frame.
        let frame = |mu: f64, t: usize| -> Vec<Vec<Ring>> {
            let rings = (0..8).map(|i| {
                let u = 0.2 + 0.04 * i as f64;
                Ring { u, value: t as f64 * 0.01 - mu * u }
            });
            vec![rings.collect()]
        };
        let mut frames: Vec<Vec<Vec<Ring>>> =
            (0..20).map(|t| frame(3.0 + 0.02 * ((t * 7) % 5) as f64 / 4.0, t)).collect();
        frames.extend((0..20).map(|_| frame(4.8, 20)));
        let declared = LightParams::default();
        let range = LightRange::UNCALIBRATED;
        let p = RingParams::default();
        let sc =
            calibrate(&frames, &[declared.gamma], 0, &declared, &range, 1.0, &p).expect("a fit");
        assert!(sc.frames[1] < 20, "frames {:?}", sc.frames);
        assert!((sc.spot_mu - 3.01).abs() < 0.02, "μ {}", sc.spot_mu);
    }

    #[test]
    fn a_fit_outside_the_calibrations_range_is_used_as_found_and_says_so() {
        let declared = LightParams::default();
        let p = RingParams::default();
        let range = LightRange::UNCALIBRATED;
        let [lo, hi] = bounds(&declared, &range, 60f64.to_radians(), [0.18, 0.5]);
        assert!((lo - 0.6 * declared.spot_mu).abs() < 1e-12);
        // The lens fall-off raises the upper end beyond μ × 1.4.
        assert!(hi > 1.4 * declared.spot_mu + 0.3, "upper {hi}");
        let none = LightRange { edge_falloff: 0.0, ..range };
        let [_, hi0] = bounds(&declared, &none, 60f64.to_radians(), [0.18, 0.5]);
        assert!((hi0 - 1.4 * declared.spot_mu).abs() < 1e-9);
        // Frames of a very dim edge: the fit is used as found, and says it lies
        // outside the range; its own spread then gives no factors.
        let rings: Vec<Vec<Vec<Ring>>> = (0..15)
            .map(|t| {
                let frame = (0..8).map(|i| {
                    let u = 0.2 + 0.04 * i as f64;
                    Ring { u, value: t as f64 * 0.01 - 20.0 * u }
                });
                vec![frame.collect()]
            })
            .collect();
        let sc =
            calibrate(&rings, &[declared.gamma], 30, &declared, &none, 1.0, &p).expect("a fit");
        assert!((sc.fitted_spot_mu - 20.0).abs() < 1e-9);
        assert_eq!(sc.spot_mu, sc.fitted_spot_mu);
        assert!(sc.outside_bounds() && sc.mu_factors().is_none());
        assert_eq!(sc.frames, [30, 44]);
        assert!(sc.describe().contains("outside the plausible range"), "{}", sc.describe());
        // A fit inside the range is no different.
        let inside: Vec<Vec<Vec<Ring>>> = rings
            .iter()
            .map(|f| vec![f[0].iter().map(|r| Ring { value: r.value * 0.15, ..*r }).collect()])
            .collect();
        let sc =
            calibrate(&inside, &[declared.gamma], 30, &declared, &none, 1.0, &p).expect("a fit");
        assert!((sc.spot_mu - 3.0).abs() < 1e-9 && !sc.outside_bounds(), "μ {}", sc.spot_mu);
        assert!(!sc.describe().contains("outside"), "{}", sc.describe());
        // A light brighter at the edge than at the centre is held flat.
        let rising: Vec<Vec<Vec<Ring>>> = rings
            .iter()
            .map(|f| vec![f[0].iter().map(|r| Ring { value: -r.value, ..*r }).collect()])
            .collect();
        let sc =
            calibrate(&rising, &[declared.gamma], 30, &declared, &none, 1.0, &p).expect("a fit");
        assert_eq!((sc.spot_mu, sc.outside_bounds()), (0.0, true));
    }
}
