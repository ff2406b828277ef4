//! The uncertainty of a measurement: an interval for PSA and PSD that covers
//! the repeatability band (the keyframe and the frames before it) and the sensitivity
//! to the photometric calibration, and the range of Myer-Cotton grades it spans.
//!
//! # The photometric range
//!
//! A user's calibration rarely matches the scope's light: most have only the
//! intrinsics, with the default light values, so every light parameter is
//! unknown at once. The keyframe is therefore measured again at each corner of
//! the range the parameters plausibly take on a real bronchoscope (each
//! parameter at one end of its own range), and the interval spans every
//! reading. The range is fixed from physics and the literature, not fitted to
//! any phantom:
//!
//! * **response γ 1.8–2.6.** Video chains encode with a power law between the
//!   Rec. 709 / sRGB family (≈ 1/2.2–1/2.4) and the older 1.8 of some
//!   processors; a declared 2.2 may be off by ±0.4.
//! * **spot μ ±40 %.** The fall-off exp(−μ(1 − cos ψ)) of the EndoMapper
//!   calibration (μ = 2.767 in its example) depends on the light guide and its
//!   ageing; fibre bundles of one model differ by tens of percent.
//! * **lens fall-off up to 35 % at the view's edge.** Uncalibrated optics dim
//!   the periphery (cos⁴-law vignetting and the relay's losses); it is modelled
//!   as the cos(α)^k vignetting of the light model, with the extra k that dims
//!   the edge of the view by 35 %.
//!
//! The three are independent properties of the scope (the processor's
//! encoding, the light guide, the lens), and PSA moves with each in one
//! direction (a dimmer edge makes the near wall, and so the reference, wider),
//! so the extremes over the whole range lie at its corners: 2 × 2 × 2 = 8
//! re-measurements of the one decoded frame (each ≈ the depth step of one
//! measurement). Measured on the mismatch suite's working seeds over five
//! values of each: PSA falls steadily with the fall-off on every case, and
//! moves with γ in one direction on the stenoses to within 1.5 points; on a
//! healthy airway the reading can jump between 0 and a false narrowing inside
//! the range (0 at γ 2.2, 33–61 at the others on one case), which the corners
//! need not catch. The ends of one parameter at a time, the earlier rule, cover
//! only a scope that is off in one respect; with all three off together the
//! truth lay outside that interval in 29 % of the mismatch suite's working
//! cases. The re-measurements are made in step 2's one pass
//! ([`super::measure::measure_around`]) with [`estimators`] and read by
//! [`readings`].
//!
//! # A self-calibrated light
//!
//! Where μ was fitted on the procedure ([`crate::pipeline::selfcal`]), the
//! range of μ is what the fit leaves unknown, not the prior's ±40 % again,
//! and the corners are ([`self_calibrated_perturbations`]):
//!
//! * γ at each end of the range, each with the μ refitted on the same
//!   window with that γ: a scope encoding with another γ shows the same
//!   rings as a different μ;
//! * μ at the lowest and highest that a part of the window gives alone (one
//!   frame, or the inner or the outer half of the rings), as factors of the
//!   fit: the fit assumes one μ for all of them;
//! * the lens as declared, or with the extra fall-off taking over the share
//!   of μ it accounts for over the rays fitted: within the rings the two are
//!   one radial profile, and outside them they differ.
//!
//! A fit outside the range's bounds says the light model does not explain
//! the procedure's light, and keeps the whole range around the light found.
//! This interval covers the light only: on the mismatch suite (README) it
//! misses cases whose PSA reads low for reasons outside
//! the light model (sub-surface blur, texture, inter-reflection, H.264).
//!
//! That range ([`LightRange::UNCALIBRATED`]) is for a scope whose light was
//! never measured. A photometric calibration knows its light better and can
//! say by how much (`calib.json`, `light.range`); the corners are then that
//! range's ([`SpannedRange`] records which was used).

use serde::Serialize;

use super::measure::Band;
use crate::pipeline::camera::Camera;
use crate::pipeline::depth::{DepthEstimator, Photometric};
use crate::pipeline::fov::FovMask;
use crate::pipeline::grade::MyerCotton;
use crate::pipeline::light::{LightParams, LightRange};
use crate::pipeline::selfcal::SelfCalibration;
use crate::pipeline::stenosis::{MeasureError, MeasureParams, Measurement, SectionOverride};

/// One light model to re-measure with.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Perturbation {
    /// What was changed, e.g. "gamma 1.8".
    pub what: String,
    #[serde(skip)]
    pub light: LightParams,
}

/// The light range an interval spans, and where it came from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SpannedRange {
    #[serde(flatten)]
    pub range: LightRange,
    /// Whether the calibration stated the range (`light.range`); else it is
    /// [`LightRange::UNCALIBRATED`].
    pub source: RangeSource,
}

/// Where the light range of an interval came from; "uncalibrated" or
/// "calibration" in the JSON and the CSV.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RangeSource {
    /// The range of a scope whose light was never measured.
    Uncalibrated,
    /// The calibration's own `light.range`.
    Calibration,
    /// What the self-calibration left unknown within the calibration's range
    /// (or the uncalibrated one): its γ, the spread of the frames' own μ, its lens.
    #[serde(rename = "self")]
    SelfCalibration,
}

impl SpannedRange {
    /// The calibration's range, else the uncalibrated one.
    pub fn of(stated: Option<LightRange>) -> Self {
        match stated {
            Some(range) => Self { range, source: RangeSource::Calibration },
            None => Self { range: LightRange::UNCALIBRATED, source: RangeSource::Uncalibrated },
        }
    }

    /// The range [`self_calibrated_perturbations`] spans within this one
    /// after `found`: μ's factors are the frames' own (unless the fit lay
    /// outside the bounds, when this range stays as it is).
    pub fn self_calibrated(self, found: &SelfCalibration) -> Self {
        match found.mu_factors() {
            Some(spot_mu_factors) => Self {
                range: LightRange { spot_mu_factors, ..self.range },
                source: RangeSource::SelfCalibration,
            },
            None => self,
        }
    }
}

/// The light models at the corners of `range` around `declared`: every
/// combination of each parameter at one end of its range (γ at its low or high
/// end, μ at its low or high factor, the lens with or without the extra
/// fall-off), eight in all with [`LightRange::UNCALIBRATED`]. An end that
/// equals the other counts once, the lens has no fall-off to add when the
/// range has none or the view's edge gives none (an angle that is not a
/// number), and a corner that is the declared model itself is left out.
/// `edge_half_angle` is the angle of the view's edge off the optical axis, radians.
pub fn perturbations(
    declared: LightParams,
    range: &LightRange,
    edge_half_angle: f64,
) -> Vec<Perturbation> {
    let at: Vec<(f64, f64)> =
        ends(range.gamma).into_iter().map(|g| (g, declared.spot_mu)).collect();
    corners(declared, &at, range.spot_mu_factors, &lenses(declared, range, edge_half_angle, 0.0))
}

/// The light models at the corners of `spanned`, the range
/// [`SpannedRange::self_calibrated`] gave after `found` (see the module doc,
/// "A self-calibrated light"): γ at each end of the range with μ refitted at
/// that γ, μ at the range's factors of the fit, and the lens as declared or
/// with the range's extra fall-off in place of the share of μ it accounts
/// for over the rays fitted. A range that is not the self-calibration's (the
/// fit lay outside the bounds: the light model does not explain the light)
/// has its own corners around `light`, as [`perturbations`].
pub fn self_calibrated_perturbations(
    light: LightParams,
    found: &SelfCalibration,
    spanned: &SpannedRange,
    edge_half_angle: f64,
) -> Vec<Perturbation> {
    let range = &spanned.range;
    if spanned.source != RangeSource::SelfCalibration {
        return perturbations(light, range, edge_half_angle);
    }
    // Each end of γ's range with its μ: the fit itself at the declared γ, the
    // refit at another (an end whose refit failed has no corner).
    let at: Vec<(f64, f64)> = ends(range.gamma)
        .into_iter()
        .filter_map(|g| {
            if g == light.gamma {
                return Some((g, light.spot_mu));
            }
            found.at_gamma.iter().find(|f| f.gamma == g).map(|f| (g, f.spot_mu))
        })
        .collect();
    let lenses = lenses(light, range, edge_half_angle, found.lens_mu);
    corners(light, &at, range.spot_mu_factors, &lenses)
}

/// The two ends of a range, once when they are equal.
fn ends([lo, hi]: [f64; 2]) -> Vec<f64> {
    if lo == hi { vec![lo] } else { vec![lo, hi] }
}

/// A lens to re-measure with: its vignetting exponent, what it takes off
/// μ, and its words.
struct Lens {
    k: f64,
    mu_less: f64,
    what: String,
}

/// The lens as declared and, where the edge gives one, with `range`'s extra
/// fall-off added, taking `mu_less` off μ.
fn lenses(
    declared: LightParams,
    range: &LightRange,
    edge_half_angle: f64,
    mu_less: f64,
) -> Vec<Lens> {
    let k_extra = range.edge_vignetting_k(edge_half_angle);
    let mut out = vec![Lens {
        k: declared.vignetting_k,
        mu_less: 0.0,
        what: "no extra lens fall-off".into(),
    }];
    if k_extra.is_finite() && k_extra > 0.0 {
        let instead =
            if mu_less > 0.0 { format!(" in place of {mu_less:.2} of μ") } else { String::new() };
        out.push(Lens {
            k: declared.vignetting_k + k_extra,
            mu_less,
            what: format!(
                "lens fall-off {:.0} % at the view's edge{instead}",
                range.edge_falloff * 100.0
            ),
        });
    }
    out
}

/// Every (γ, μ) of `at` with μ at each end of `factors` and each lens; a
/// corner that is `declared` itself is left out.
fn corners(
    declared: LightParams,
    at: &[(f64, f64)],
    factors: [f64; 2],
    lenses: &[Lens],
) -> Vec<Perturbation> {
    let mut out = Vec::new();
    for &(g, mu_g) in at {
        for f in ends(factors) {
            for lens in lenses {
                let mu = (mu_g * f - lens.mu_less).max(0.0);
                let light = LightParams { gamma: g, spot_mu: mu, vignetting_k: lens.k };
                if light == declared {
                    continue;
                }
                out.push(Perturbation {
                    what: format!(
                        "gamma {g}, spot mu {mu:.3} ({:+.0} %), {}",
                        (f - 1.0) * 100.0,
                        lens.what
                    ),
                    light,
                });
            }
        }
    }
    out
}

/// A reading with a perturbed light model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LightReading {
    pub what: String,
    /// `None` when the frame was not measurable with this light model.
    pub psa: Option<f64>,
    pub psd: Option<f64>,
}

/// The interval of a measurement and what it covers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Interval {
    /// [low, high], percent.
    pub psa: [f64; 2],
    pub psd: [f64; 2],
    /// [lowest, highest] Myer-Cotton grade over the PSA interval.
    pub grades: [MyerCotton; 2],
    /// The readings with the light perturbed (empty for a learned depth model).
    pub photometric: Vec<LightReading>,
    /// Whether the band's readings are inside.
    pub covers_band: bool,
    /// The light range the photometric readings span (`None` for a learned
    /// depth model, or with the light readings off).
    pub light_range: Option<SpannedRange>,
}

impl Interval {
    /// The interval over the point estimate, the band's extremes and the
    /// photometric readings.
    pub fn new(psa: f64, psd: f64, band: Option<&Band>, photometric: Vec<LightReading>) -> Self {
        let mut a = [psa, psa];
        let mut d = [psd, psd];
        let widen = |r: &mut [f64; 2], v: f64| {
            r[0] = r[0].min(v);
            r[1] = r[1].max(v);
        };
        if let Some(b) = band {
            for v in [b.psa[0], b.psa[2]] {
                widen(&mut a, v);
            }
            for v in [b.psd[0], b.psd[2]] {
                widen(&mut d, v);
            }
        }
        for r in &photometric {
            if let (Some(p), Some(q)) = (r.psa, r.psd) {
                widen(&mut a, p);
                widen(&mut d, q);
            }
        }
        let grades = [MyerCotton::from_psa(a[0], true), MyerCotton::from_psa(a[1], true)];
        Self { psa: a, psd: d, grades, photometric, covers_band: band.is_some(), light_range: None }
    }

    /// The grade as a clinician reads it: "II", or "II–III" when the interval
    /// spans a Myer-Cotton boundary.
    pub fn grade_label(&self) -> String {
        let [lo, hi] = self.grades;
        if lo == hi { lo.label().to_string() } else { format!("{}–{}", lo.label(), hi.label()) }
    }

    /// What the interval covers, in words.
    pub fn covers(&self) -> String {
        let light = match self.light_range.map(|r| r.source) {
            Some(RangeSource::Calibration) => "light-model sensitivity (calibrated range)",
            Some(RangeSource::SelfCalibration) => "light-model sensitivity (self-calibrated)",
            _ => "light-model sensitivity",
        };
        match (self.covers_band, self.photometric.is_empty()) {
            (true, false) => format!("repeatability band and {light}"),
            (true, true) => "repeatability band".into(),
            (false, false) => light.into(),
            (false, true) => "the point estimate only".into(),
        }
    }

    /// True when the interval spans a Myer-Cotton boundary.
    pub fn spans_grade_boundary(&self) -> bool {
        self.grades[0] != self.grades[1]
    }
}

/// The angle off the optical axis of the view's edge: the farthest midpoint of
/// the FOV's bounding box's sides (the circle's radius for a circular view).
pub fn edge_half_angle(camera: &Camera, fov: &FovMask) -> f64 {
    let b = fov.bbox();
    let (x0, y0, w, h) = (b.x as f64, b.y as f64, b.w as f64, b.h as f64);
    let mids =
        [(x0, y0 + h / 2.0), (x0 + w, y0 + h / 2.0), (x0 + w / 2.0, y0), (x0 + w / 2.0, y0 + h)];
    mids.iter()
        .filter_map(|&(u, v)| camera.unproject([u, v]))
        .map(|r| r[2].clamp(-1.0, 1.0).acos())
        .fold(0.0, f64::max)
}

/// The estimators of the light readings: the photometric estimator under
/// each light model of `perturbations`, sharing one set of camera terms.
pub fn estimators(perturbations: &[Perturbation], camera: &Camera) -> Vec<Box<dyn DepthEstimator>> {
    let Some(first) = perturbations.first() else {
        return Vec::new();
    };
    let base = Photometric::for_camera(first.light, camera);
    perturbations
        .iter()
        .map(|p| Box::new(base.with_light(p.light)) as Box<dyn DepthEstimator>)
        .collect()
}

/// The light readings: the keyframe's measurement under each light model of
/// `perturbations` (in the same order), with the clinician's `sections`
/// applied as to the point estimate.
pub fn readings(
    perturbations: &[Perturbation],
    measured: Vec<Result<Measurement, MeasureError>>,
    sections: &SectionOverride,
    params: &MeasureParams,
) -> Vec<LightReading> {
    perturbations
        .iter()
        .zip(measured)
        .map(|(p, m)| {
            let m = sections.apply(m, params).ok();
            LightReading {
                what: p.what.clone(),
                psa: m.as_ref().map(|m| m.psa),
                psd: m.map(|m| m.psd),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_range_is_the_documented_one() {
        let declared = LightParams::default();
        let p = perturbations(declared, &LightRange::UNCALIBRATED, 55f64.to_radians());
        let whats: Vec<&str> = p.iter().map(|p| p.what.as_str()).collect();
        assert_eq!(p.len(), 8, "{whats:?}");
        // Every corner once: each parameter at one end of its range.
        let mut corners: Vec<(u64, u64, bool)> = p
            .iter()
            .map(|p| {
                (p.light.gamma.to_bits(), p.light.spot_mu.to_bits(), p.light.vignetting_k > 0.0)
            })
            .collect();
        corners.sort_unstable();
        corners.dedup();
        assert_eq!(corners.len(), 8, "{whats:?}");
        for p in &p {
            assert!(p.light.gamma == 1.8 || p.light.gamma == 2.6, "{}", p.what);
            let f = p.light.spot_mu / declared.spot_mu;
            assert!((f - 0.6).abs() < 1e-12 || (f - 1.4).abs() < 1e-12, "{}", p.what);
            // The extra vignetting, where there is one, dims the edge by 35 %.
            let edge = p.light.vignetting(55f64.to_radians().cos());
            let want = if p.light.vignetting_k > 0.0 { 0.65 } else { 1.0 };
            assert!((edge - want).abs() < 1e-9, "{}: {edge}", p.what);
        }
        // Without a known edge there is no fall-off to add.
        assert_eq!(perturbations(declared, &LightRange::UNCALIBRATED, f64::NAN).len(), 4);
    }

    #[test]
    fn a_stated_range_gives_its_own_corners() {
        let declared = LightParams::default();
        let edge = 55f64.to_radians();
        let narrow =
            LightRange { gamma: [2.1, 2.3], spot_mu_factors: [0.9, 1.1], edge_falloff: 0.05 };
        let p = perturbations(declared, &narrow, edge);
        assert_eq!(p.len(), 8);
        for p in &p {
            assert!(p.light.gamma == 2.1 || p.light.gamma == 2.3, "{}", p.what);
            let edge_gain = p.light.vignetting(edge.cos());
            assert!(
                (edge_gain - 1.0).abs() < 1e-9 || (edge_gain - 0.95).abs() < 1e-9,
                "{}",
                p.what
            );
        }
        // An end that equals the other counts once; no fall-off, no lens option;
        // the declared model itself is not re-measured.
        let gamma_only =
            LightRange { gamma: [2.0, 2.2], spot_mu_factors: [1.0, 1.0], edge_falloff: 0.0 };
        let p = perturbations(declared, &gamma_only, edge);
        let whats: Vec<&str> = p.iter().map(|p| p.what.as_str()).collect();
        assert_eq!(whats, ["gamma 2, spot mu 2.767 (+0 %), no extra lens fall-off"]);
        let none = LightRange { gamma: [2.2, 2.2], spot_mu_factors: [1.0, 1.0], edge_falloff: 0.0 };
        assert!(perturbations(declared, &none, edge).is_empty());
    }

    /// A fit of μ 3.0 whose frames and ring halves gave 2.7–3.3, refitted
    /// as 2.6 at γ 1.8 and 3.5 at γ 2.6; a lens could take 0.5 of it.
    fn found(fitted: f64) -> SelfCalibration {
        use crate::pipeline::selfcal::GammaFit;
        SelfCalibration {
            spot_mu: fitted,
            fitted_spot_mu: fitted,
            declared_spot_mu: 2.767,
            bounds: [1.66, 5.0],
            frames: [20, 34],
            spread: 0.1,
            mu_range: [2.7, 3.3],
            at_gamma: vec![
                GammaFit { gamma: 1.8, spot_mu: 2.6 },
                GammaFit { gamma: 2.6, spot_mu: 3.5 },
            ],
            lens_mu: 0.5,
        }
    }

    #[test]
    fn a_self_calibrated_light_spans_what_its_fit_leaves_unknown() {
        let sc = found(3.0);
        let light = sc.light(LightParams::default());
        let edge = 55f64.to_radians();
        let spanned = SpannedRange::of(None).self_calibrated(&sc);
        let p = self_calibrated_perturbations(light, &sc, &spanned, edge);
        let whats: Vec<&str> = p.iter().map(|p| p.what.as_str()).collect();
        assert_eq!(p.len(), 8, "{whats:?}");
        for p in &p {
            // μ refitted at each γ end, at the window's factors 0.9 and 1.1,
            // less the lens's share where the lens takes the fall-off.
            let mu_g = if p.light.gamma == 1.8 { 2.6 } else { 3.5 };
            assert!(p.light.gamma == 1.8 || p.light.gamma == 2.6, "{}", p.what);
            let lens = p.light.vignetting_k > 0.0;
            let f = (p.light.spot_mu + if lens { 0.5 } else { 0.0 }) / mu_g;
            assert!((f - 0.9).abs() < 1e-9 || (f - 1.1).abs() < 1e-9, "{}: ×{f}", p.what);
            let gain = p.light.vignetting(edge.cos());
            assert!((gain - if lens { 0.65 } else { 1.0 }).abs() < 1e-9, "{}", p.what);
        }
        assert_eq!(spanned.source, RangeSource::SelfCalibration);
        let [lo, hi] = spanned.range.spot_mu_factors;
        assert!((lo - 0.9).abs() < 1e-12 && (hi - 1.1).abs() < 1e-12, "{lo} {hi}");
        // A fit outside the range's bounds keeps the whole range, around itself.
        let outside = found(9.0);
        let light = outside.light(LightParams::default());
        assert_eq!(light.spot_mu, 9.0);
        let range = LightRange::UNCALIBRATED;
        let spanned = SpannedRange::of(None).self_calibrated(&outside);
        assert_eq!(spanned, SpannedRange::of(None));
        assert_eq!(
            self_calibrated_perturbations(light, &outside, &spanned, edge),
            perturbations(light, &range, edge)
        );
    }

    #[test]
    fn a_declared_gamma_at_an_end_of_the_range_keeps_its_corners() {
        // A calibration stating γ 2.0–2.2 with 2.2 declared: the fit is
        // refitted only at 2.0, and the 2.2 end re-measures the fit itself.
        let mut sc = found(3.0);
        sc.at_gamma.retain(|f| f.gamma == 1.8);
        sc.at_gamma[0].gamma = 2.0;
        let light = sc.light(LightParams::default());
        let stated =
            LightRange { gamma: [2.0, 2.2], spot_mu_factors: [0.9, 1.1], edge_falloff: 0.0 };
        let spanned = SpannedRange::of(Some(stated)).self_calibrated(&sc);
        let p = self_calibrated_perturbations(light, &sc, &spanned, 55f64.to_radians());
        let mut at: Vec<(f64, f64)> = p.iter().map(|p| (p.light.gamma, p.light.spot_mu)).collect();
        at.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        let want = [(2.0, 2.6 * 0.9), (2.0, 2.6 * 1.1), (2.2, 3.0 * 0.9), (2.2, 3.0 * 1.1)];
        assert_eq!(at.len(), want.len(), "{at:?}");
        for ((g, mu), (wg, wmu)) in at.iter().zip(want) {
            assert!(*g == wg && (mu - wmu).abs() < 1e-9, "{at:?}");
        }
    }

    #[test]
    fn the_interval_covers_band_and_readings_and_names_the_grades() {
        let band = Band {
            psa: [60.0, 66.0, 69.0],
            psd: [37.0, 42.0, 44.0],
            frames: [10, 30],
            measured: 21,
            median_frame: 22,
        };
        let readings = vec![
            LightReading { what: "gamma 1.8".into(), psa: Some(73.5), psd: Some(48.0) },
            LightReading { what: "gamma 2.6".into(), psa: None, psd: None },
        ];
        let i = Interval::new(66.5, 42.1, Some(&band), readings.clone());
        assert_eq!(i.covers(), "repeatability band and light-model sensitivity");
        let stated =
            LightRange { gamma: [2.1, 2.3], spot_mu_factors: [0.9, 1.1], edge_falloff: 0.0 };
        let mut calibrated = Interval::new(66.5, 42.1, Some(&band), readings);
        calibrated.light_range = Some(SpannedRange::of(Some(stated)));
        assert_eq!(
            calibrated.covers(),
            "repeatability band and light-model sensitivity (calibrated range)"
        );
        assert_eq!(i.psa, [60.0, 73.5]);
        assert_eq!(i.psd, [37.0, 48.0]);
        assert_eq!(i.grades, [MyerCotton::II, MyerCotton::III]);
        assert!(i.spans_grade_boundary());
        assert_eq!(i.grade_label(), "II–III");
        let alone = Interval::new(30.0, 16.0, None, Vec::new());
        assert_eq!((alone.psa, alone.grade_label().as_str()), ([30.0, 30.0], "I"));
    }
}
