//! From the 3D model and the dark region to PSA, PSD and the sections used
//! (paper §3.3, Eq. for PSA and PSD; METHOD "Pitfalls").
//!
//! **Profile reading** (default). The dark region says where the lumen is: its
//! centroid's ray gives each plane's centre and its contour's depth bounds the
//! search. Planes perpendicular to the camera axis (constant depth, paper §3.3)
//! cut the model into the area profile A(z), each section with its angular
//! coverage. The stenosis is the narrowest complete section before the dark
//! region; the reference is the widest complete (or completed) section between
//! the camera and the stenosis. This avoids the literal reading's failure when
//! the dark contour lies on the trachea behind a mild stenosis.
//!
//! **Paper reading** (`--reading paper`). A plane fitted to the 3D contour of the
//! dark region cuts the model: that section is A_stenosis; the reference is the
//! widest constant-depth section in front of it.
//!
//! PSA = (1 − A_stenosis / A_reference)·100, PSD = (1 − d_stenosis / d_reference)·100,
//! with d from least-squares circle fits.

use serde::Serialize;

use super::camera::Camera;
use super::cloud::Cloud;
use super::grade::MyerCotton;
use super::label::Run;
use super::section::{self, Plane, SectionStats};

/// Which reading of the measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Reading {
    #[default]
    Profile,
    Paper,
}

/// Measurement parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MeasureParams {
    pub reading: Reading,
    /// Number of constant-depth planes in the profile.
    pub planes: usize,
    /// Coverage at or above which a section is complete.
    pub complete_coverage: f64,
    /// Coverage at or above which an incomplete section is completed with an ellipse.
    pub min_coverage: f64,
    /// A stenosis narrower than this share of the reference is no detectable lumen (grade IV).
    pub closed_fraction: f64,
}

impl Default for MeasureParams {
    fn default() -> Self {
        Self {
            reading: Reading::Profile,
            planes: 160,
            complete_coverage: 0.9,
            min_coverage: 0.6,
            closed_fraction: 0.02,
        }
    }
}

/// The dark region at the keyframe (step 1's qualifying components).
#[derive(Clone, Debug)]
pub struct DarkRegion {
    pub runs: Vec<Run>,
}

/// One entry of the area profile.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ProfileEntry {
    pub depth: f64,
    pub area: Option<f64>,
    pub coverage: f64,
    pub completed: bool,
    /// Circle-fit diameter of the section.
    pub diameter: Option<f64>,
}

/// A chosen section and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChosenSection {
    pub depth: f64,
    pub area: f64,
    pub coverage: f64,
    pub diameter: f64,
    pub completed: bool,
    pub rule: String,
}

/// The clinician's choice of the stenosis and reference sections, by depth in the
/// model's units; `None` keeps the automatic choice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct SectionOverride {
    pub stenosis_depth: Option<f64>,
    pub reference_depth: Option<f64>,
}

impl SectionOverride {
    pub fn is_empty(&self) -> bool {
        self.stenosis_depth.is_none() && self.reference_depth.is_none()
    }

    /// `m` with these sections chosen ([`with_overrides`]); `m` as it is when
    /// none is given or it did not measure.
    ///
    /// # Errors
    /// As [`with_overrides`].
    pub fn apply(
        &self,
        m: Result<Measurement, MeasureError>,
        p: &MeasureParams,
    ) -> Result<Measurement, MeasureError> {
        match m {
            Ok(m) if !self.is_empty() => {
                with_overrides(&m, self.stenosis_depth, self.reference_depth, p)
            }
            m => m,
        }
    }
}

/// The measurement.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Measurement {
    pub reading: Reading,
    pub psa: f64,
    pub psd: f64,
    pub myer_cotton: MyerCotton,
    pub stenosis: ChosenSection,
    pub reference: ChosenSection,
    pub stenosis_plane: Plane,
    pub area_profile: Vec<ProfileEntry>,
}

#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum MeasureError {
    #[error("no dark region (lumen) at the keyframe")]
    NoDarkRegion,
    #[error("the dark region has no depth around it")]
    NoDepthAroundDarkRegion,
    #[error("no complete cross-section before the dark region: the airway ring is not in view")]
    NoCompleteSection,
    #[error("no reference section between the camera and the stenosis")]
    NoReference,
    #[error("the plane fitted to the dark region's contour does not cut the model into a section")]
    PaperPlane,
}

/// Beyond the dark region's contour, a section must be this much narrower than the
/// narrowest one before it to be taken as the stenosis.
const FAR_DIP: f64 = 0.75;

/// A narrowing counts when the airway widens again behind it by this factor...
const REWIDEN: f64 = 1.1;
/// ...or, when nothing wider is seen behind it, when it keeps at most this share
/// of the reference area (PSA ≥ 50). Shape from shading compresses depth where
/// the tracheal rings are seen at grazing angles (about −7 % at 35–40 mm on the
/// phantoms, measured against exact depth), so the far tail of a healthy airway
/// narrows slowly and steadily towards the dark lumen and never widens again; a
/// real grade I stenosis leaves the airway behind it in view, which does.
const TERMINAL_MAX: f64 = 0.5;

/// The model's depths are f32: their order statistics are taken in f32 (half
/// the memory of a pass over every point) and widened after.
fn percentile(v: &mut [f32], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    Some(f64::from(*x))
}

/// Depths of model points next to the dark region's contour (ring of 1–3 px outside it).
fn contour_points(cloud: &Cloud, dark: &DarkRegion) -> Vec<[f64; 3]> {
    /// How far outside, along a row or a column.
    const RING: usize = 3;
    let (w, h) = (cloud.width, cloud.height);
    // The region, and the pixels within RING of it along a row or a column,
    // marked run by run: the pixels on a run's row from RING before it to
    // RING after it, and those under it on the RING rows above and below.
    let (mut inside, mut near) = (vec![false; w * h], vec![false; w * h]);
    for r in &dark.runs {
        let (y, x0, x1) = (r.y as usize, (r.x0 as usize).min(w), (r.x1 as usize).min(w));
        if y >= h || x0 >= x1 {
            continue;
        }
        inside[y * w + x0..y * w + x1].fill(true);
        near[y * w + x0.saturating_sub(RING)..y * w + (x1 + RING).min(w)].fill(true);
        for row in y.saturating_sub(RING)..=(y + RING).min(h - 1) {
            near[row * w + x0..row * w + x1].fill(true);
        }
    }
    let mut out = Vec::new();
    for (i, p) in cloud.points.iter().enumerate().take(w * h) {
        if near[i] && !inside[i] && p[2].is_finite() {
            out.push([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]);
        }
    }
    out
}

/// The dark region's centroid pixel and its ray.
fn dark_ray(dark: &DarkRegion, camera: &Camera) -> Option<[f64; 3]> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for r in &dark.runs {
        let len = f64::from(r.x1 - r.x0);
        sx += (f64::from(r.x0) + f64::from(r.x1 - 1)) * 0.5 * len;
        sy += f64::from(r.y) * len;
        n += len;
    }
    if n == 0.0 {
        return None;
    }
    camera.unproject([sx / n, sy / n])
}

fn chosen(depth: f64, s: &SectionStats, rule: &str) -> ChosenSection {
    ChosenSection {
        depth,
        area: s.area,
        coverage: s.coverage,
        diameter: s.circle_diameter,
        completed: s.completed,
        rule: rule.to_string(),
    }
}

/// The constant-depth area profile from `z0` to `z1`.
fn profile(
    cloud: &Cloud,
    ray: [f64; 3],
    z0: f64,
    z1: f64,
    p: &MeasureParams,
) -> Vec<(f64, Option<SectionStats>)> {
    let n = p.planes.max(2);
    let depths: Vec<f64> = (0..n).map(|k| z0 + (z1 - z0) * k as f64 / (n - 1) as f64).collect();
    let cuts = section::cut_at_depths(cloud, &depths);
    depths.iter().zip(&cuts).map(|(&z, pts)| (z, section_at(pts, ray, z, p))).collect()
}

/// The section of the cut points `pts` of the plane at depth `z`, centred
/// where the dark region's ray crosses it.
fn section_at(pts: &[[f64; 2]], ray: [f64; 3], z: f64, p: &MeasureParams) -> Option<SectionStats> {
    let hint = [ray[0] / ray[2] * z, ray[1] / ray[2] * z];
    section::measure(pts, hint, p.complete_coverage, p.min_coverage)
}

/// Planes [`refine_to_rim`] cuts between two of the profile's.
const RIM_PLANES: usize = 16;

/// Where the profile's plane after the stenosis section `k` no longer holds
/// a complete section, the airway runs out of view between the two: most
/// often the stenosis' rim hides the airway behind it (else the end of what
/// is seen, or the FOV border cuts it). At a rim the narrowest part lies there,
/// and the area falls fastest there (by 6–10 % from one of the 160 planes to
/// the next on the phantoms, measured with their exact depth). This cuts
/// [`RIM_PLANES`] planes between the two and returns the narrowest complete
/// section before the first that is not, when it is narrower than section `k`.
fn refine_to_rim(
    cloud: &Cloud,
    ray: [f64; 3],
    prof: &[(f64, Option<SectionStats>)],
    k: usize,
    p: &MeasureParams,
) -> Option<(f64, SectionStats)> {
    let (z0, s0) = (prof[k].0, prof[k].1?);
    let (z1, next) = *prof.get(k + 1)?;
    if next.is_some_and(|s| !s.completed) {
        return None; // the section behind is complete: the minimum is sampled
    }
    let depths: Vec<f64> =
        (1..=RIM_PLANES).map(|i| z0 + (z1 - z0) * i as f64 / (RIM_PLANES + 1) as f64).collect();
    let cuts = section::cut_at_depths(cloud, &depths);
    let mut best = (z0, s0);
    for (&z, pts) in depths.iter().zip(&cuts) {
        match section_at(pts, ray, z, p) {
            Some(s) if !s.completed => {
                if s.area < best.1.area {
                    best = (z, s);
                }
            }
            _ => break,
        }
    }
    (best.0 > z0).then_some(best)
}

fn finish(
    reading: Reading,
    sten: ChosenSection,
    reference: ChosenSection,
    plane: Plane,
    prof: &[(f64, Option<SectionStats>)],
    p: &MeasureParams,
) -> Measurement {
    let ratio = (sten.area / reference.area).clamp(0.0, f64::INFINITY);
    let lumen = ratio > p.closed_fraction;
    let (psa, psd) = if lumen {
        ((1.0 - ratio) * 100.0, (1.0 - sten.diameter / reference.diameter) * 100.0)
    } else {
        (100.0, 100.0)
    };
    Measurement {
        reading,
        psa,
        psd,
        myer_cotton: MyerCotton::from_psa(psa, lumen),
        stenosis: sten,
        reference,
        stenosis_plane: plane,
        area_profile: prof
            .iter()
            .map(|(z, s)| ProfileEntry {
                depth: *z,
                area: s.map(|s| s.area),
                coverage: s.map_or(0.0, |s| s.coverage),
                completed: s.is_some_and(|s| s.completed),
                diameter: s.map(|s| s.circle_diameter),
            })
            .collect(),
    }
}

/// Measures the stenosis on the 3D model.
///
/// # Errors
/// [`MeasureError`] saying why the keyframe is not measurable.
pub fn measure(
    cloud: &Cloud,
    dark: &DarkRegion,
    camera: &Camera,
    p: &MeasureParams,
) -> Result<Measurement, MeasureError> {
    let ray = dark_ray(dark, camera).ok_or(MeasureError::NoDarkRegion)?;
    let contour = contour_points(cloud, dark);
    // Widened from f32, so narrowed back exactly.
    let mut cz: Vec<f32> = contour.iter().map(|q| q[2] as f32).collect();
    let z_dark = percentile(&mut cz, 0.5).ok_or(MeasureError::NoDepthAroundDarkRegion)?;
    let mut all: Vec<f32> = cloud.points.iter().map(|q| q[2]).filter(|z| z.is_finite()).collect();
    let z_near = percentile(&mut all, 0.01).ok_or(MeasureError::NoDepthAroundDarkRegion)?;
    // The throat of a long or severe stenosis is itself dark: search up to the
    // depths inside the dark region too, not only to its contour.
    let mut inner: Vec<f32> = dark
        .runs
        .iter()
        .flat_map(|r| (r.x0..r.x1).map(move |x| (x as usize, r.y as usize)))
        .filter_map(|(x, y)| cloud.point(x, y).map(|q| q[2]))
        .collect();
    let z_far = percentile(&mut inner, 0.95).map_or(z_dark, |z| z.max(z_dark)) * 1.05;
    if z_far <= z_near {
        return Err(MeasureError::NoCompleteSection);
    }
    let prof = profile(cloud, ray, z_near, z_far, p);
    match p.reading {
        Reading::Profile => {
            // Each complete section is a candidate stenosis, paired with the widest
            // section in front of it; the candidate with the largest narrowing wins.
            // Up to the dark region's contour any candidate counts; beyond it (a long
            // or severe stenosis whose throat is itself dark) only one clearly narrower
            // than the narrowest before the contour, so that the noisy far tail of a
            // healthy airway does not.
            let split = prof.partition_point(|(z, _)| *z <= z_dark * 1.05);
            let near_min = prof[..split]
                .iter()
                .filter_map(|(_, s)| s.filter(|s| !s.completed))
                .map(|s| s.area)
                .fold(f64::INFINITY, f64::min);
            let mut best: Option<(f64, usize, usize)> = None; // (ratio A_s/A_r, sten, ref)
            let mut widest: Option<usize> = None;
            // The narrowest candidate left out because nothing widens behind it.
            let mut unwidened: Option<f64> = None;
            let mut widest_candidate: Option<usize> = None;
            for k in 0..prof.len() {
                if let Some(s) = prof[k].1 {
                    let eligible = !s.completed && (k < split || s.area < FAR_DIP * near_min);
                    if eligible {
                        let r = widest
                            .filter(|&r| prof[r].1.is_some_and(|w| w.area > s.area))
                            .unwrap_or(k);
                        let ratio = prof[r].1.map_or(1.0, |w| s.area / w.area);
                        let rewidens = prof[k + 1..]
                            .iter()
                            .any(|(_, b)| b.is_some_and(|b| b.area >= REWIDEN * s.area));
                        let narrowing = ratio >= 1.0 || rewidens || ratio <= TERMINAL_MAX;
                        if narrowing && best.is_none_or(|b| ratio < b.0) {
                            best = Some((ratio, k, r));
                        }
                        if !narrowing && unwidened.is_none_or(|u| ratio < u) {
                            unwidened = Some(ratio);
                        }
                        if widest_candidate.and_then(|w| prof[w].1).is_none_or(|w| s.area > w.area)
                        {
                            widest_candidate = Some(k);
                        }
                    }
                    if widest.and_then(|w| prof[w].1).is_none_or(|w| s.area > w.area) {
                        widest = Some(k);
                    }
                }
            }
            // Every narrowing left out: the airway does not narrow, measured at the
            // widest candidate against itself.
            let best = best.or_else(|| widest_candidate.map(|k| (1.0, k, k)));
            let (_, ks, kr) = best.ok_or(MeasureError::NoCompleteSection)?;
            let rim = (kr != ks).then(|| refine_to_rim(cloud, ray, &prof, ks, p)).flatten();
            let (zs, ss) = match rim {
                Some(found) => found,
                None => (prof[ks].0, prof[ks].1.ok_or(MeasureError::NoCompleteSection)?),
            };
            let (zr, sr) = (prof[kr].0, prof[kr].1.ok_or(MeasureError::NoReference)?);
            let mut rule = "complete section (coverage ≥ threshold) before the dark region with the largest narrowing relative to the widest section in front of it".to_string();
            // Against the narrowing reported (refined towards the rim or not).
            let reported = ss.area / sr.area;
            if let Some(u) = unwidened.filter(|&u| u < reported) {
                rule += &format!(
                    "; a narrowing to {:.0} % of the reference towards the dark lumen was not counted: the airway does not widen again behind it and it keeps over {:.0} % (the far tail's depth compression looks like this)",
                    100.0 * u,
                    100.0 * TERMINAL_MAX
                );
            }
            if rim.is_some() {
                rule += "; refined towards the rim, where the lumen runs out of view, between two of the profile's planes";
            }
            let sten = chosen(zs, &ss, &rule);
            let mut rule = if kr == ks {
                "no wider section in front of the stenosis: the airway does not narrow"
            } else if sr.completed {
                "widest section between the camera and the stenosis, completed with an ellipse fitted to its visible arc"
            } else {
                "widest complete section between the camera and the stenosis"
            }
            .to_string();
            // A late keyframe: the healthy airway above may lie out of view.
            if kr != ks && prof.iter().position(|(_, s)| s.is_some()) == Some(kr) {
                rule += "; it is the nearest section in view, so the airway may narrow from before it and PSA may be underestimated";
            }
            let reference = chosen(zr, &sr, &rule);
            Ok(finish(Reading::Profile, sten, reference, Plane::at_depth(zs), &prof, p))
        }
        Reading::Paper => {
            let plane = fit_plane(&contour).ok_or(MeasureError::PaperPlane)?;
            let pts3 = section::cut(cloud, &plane);
            let pts: Vec<[f64; 2]> = pts3.iter().map(|&q| plane.to_2d(q)).collect();
            let along = section::dot(ray, plane.normal).abs().max(1e-9);
            let t = section::dot(plane.point, plane.normal)
                / (along * section::dot(ray, plane.normal).signum());
            let hint = plane.to_2d([ray[0] * t, ray[1] * t, ray[2] * t]);
            let ss = section::measure(&pts, hint, p.complete_coverage, p.min_coverage)
                .ok_or(MeasureError::PaperPlane)?;
            let zs = plane.point[2];
            let sten =
                chosen(zs, &ss, "plane fitted to the 3D contour of the dark region (paper §3.3)");
            let reference = prof
                .iter()
                .filter(|(z, _)| *z < zs)
                .filter_map(|(z, s)| s.map(|s| (*z, s)))
                .max_by(|a, b| a.1.area.total_cmp(&b.1.area))
                .map(|(z, s)| {
                    chosen(
                        z,
                        &s,
                        "widest constant-depth section in front of the contour plane (paper §3.3)",
                    )
                })
                .ok_or(MeasureError::NoReference)?;
            Ok(finish(Reading::Paper, sten, reference, plane, &prof, p))
        }
    }
}

/// Re-measures with the clinician's choice of sections: each override picks the
/// profile section nearest that depth (the other section stays as measured).
///
/// # Errors
/// [`MeasureError::NoCompleteSection`] when no measured section lies near an override.
pub fn with_overrides(
    m: &Measurement,
    stenosis_depth: Option<f64>,
    reference_depth: Option<f64>,
    p: &MeasureParams,
) -> Result<Measurement, MeasureError> {
    let pick = |d: f64, rule: &str| -> Result<ChosenSection, MeasureError> {
        let e = m
            .area_profile
            .iter()
            .filter(|e| e.area.is_some())
            .min_by(|a, b| (a.depth - d).abs().total_cmp(&(b.depth - d).abs()))
            .ok_or(MeasureError::NoCompleteSection)?;
        Ok(ChosenSection {
            depth: e.depth,
            area: e.area.unwrap_or(0.0),
            coverage: e.coverage,
            diameter: e.diameter.unwrap_or(0.0),
            completed: e.completed,
            rule: rule.to_string(),
        })
    };
    let sten = match stenosis_depth {
        Some(d) => pick(d, "chosen by the clinician on the area profile")?,
        None => m.stenosis.clone(),
    };
    let reference = match reference_depth {
        Some(d) => pick(d, "chosen by the clinician on the area profile")?,
        None => m.reference.clone(),
    };
    let plane =
        if stenosis_depth.is_some() { Plane::at_depth(sten.depth) } else { m.stenosis_plane };
    let prof: Vec<(f64, Option<SectionStats>)> = Vec::new();
    let mut out = finish(m.reading, sten, reference, plane, &prof, p);
    out.area_profile = m.area_profile.clone();
    Ok(out)
}

/// Least-squares plane through points: centroid and the covariance's smallest eigenvector.
pub fn fit_plane(pts: &[[f64; 3]]) -> Option<Plane> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let c = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).sum::<f64>() / n);
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in pts {
        let d = nalgebra::Vector3::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (k, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(k);
    let mut normal = [v[0], v[1], v[2]];
    if normal[2] < 0.0 {
        normal = [-normal[0], -normal[1], -normal[2]];
    }
    Some(Plane { normal, point: c })
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::pipeline::camera::LensModel;
    use crate::pipeline::depth::DepthMap;

    /// A camera on the axis of a surface of revolution r(t) (t along the axis),
    /// rendered as exact z-depth; rays that reach t = 12 unhit see the dark lumen.
    fn revolution(r: impl Fn(f64) -> f64) -> (Cloud, DarkRegion, Camera) {
        let n = 240;
        let cam = Camera {
            model: LensModel::Pinhole,
            width: n,
            height: n,
            fx: 100.0,
            fy: 100.0,
            cx: 119.5,
            cy: 119.5,
        };
        let mut z = vec![f32::NAN; n * n];
        let mut runs = Vec::new();
        for y in 0..n {
            for x in 0..n {
                let ray = cam.unproject([x as f64, y as f64]).unwrap();
                let slope = ray[0].hypot(ray[1]) / ray[2];
                // The first t with slope·t ≥ r(t): the first step of 0.01 that
                // reaches the wall, then bisection within it.
                let Some(step) =
                    (1..=1200).find(|&i| slope * f64::from(i) * 0.01 >= r(f64::from(i) * 0.01))
                else {
                    runs.push(Run { y: y as u32, x0: x as u32, x1: x as u32 + 1 });
                    continue;
                };
                let (mut lo, mut hi) = (f64::from(step - 1) * 0.01, f64::from(step) * 0.01);
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    if slope * mid < r(mid) { lo = mid } else { hi = mid }
                }
                z[y * n + x] = hi as f32;
            }
        }
        (Cloud::from_depth(&DepthMap { width: n, height: n, z }, &cam), DarkRegion { runs }, cam)
    }

    #[test]
    fn a_narrowing_that_widens_again_is_the_stenosis() {
        // Radius 1, halved at t = 5 (a Gaussian of σ 1), radius 1 again behind it.
        let (cloud, dark, cam) = revolution(|t| 1.0 - 0.5 * (-0.5 * (t - 5.0f64).powi(2)).exp());
        let m = measure(&cloud, &dark, &cam, &MeasureParams::default()).unwrap();
        // Area 0.25 of the reference at the throat: PSA 75.
        assert!((m.psa - 75.0).abs() < 1.5, "PSA {}", m.psa);
        assert!((m.stenosis.depth - 5.0).abs() < 0.6, "at {}", m.stenosis.depth);
        assert!(!m.stenosis.rule.contains("not counted"), "{}", m.stenosis.rule);
    }

    /// A lip whose back faces away from the scope: a steep cone from radius
    /// 1 at t = 4.8 to 0.5 at t = 5, and radius 1 again at once behind it.
    /// The sections end at the rim, where the area falls fastest: the last of
    /// the profile's planes before it (0.065 apart) reads PSA 66, the rim 75.
    #[test]
    fn a_lip_that_hides_the_airway_behind_it_is_read_at_its_rim() {
        let (cloud, dark, cam) = revolution(|t| match t {
            t if t < 4.8 => 1.0,
            t if t <= 5.0 => 1.0 - 2.5 * (t - 4.8),
            _ => 1.0,
        });
        let p = MeasureParams::default();
        let m = measure(&cloud, &dark, &cam, &p).unwrap();
        assert!((m.psa - 75.0).abs() < 1.5, "PSA {}", m.psa);
        assert!(m.stenosis.rule.contains("towards the rim"), "{}", m.stenosis.rule);
        // The profile's own planes: the last complete one lies in front of the rim.
        let last = m
            .area_profile
            .iter()
            .filter(|e| e.depth < 5.0 && e.area.is_some() && !e.completed)
            .map(|e| e.depth)
            .fold(0.0, f64::max);
        assert!(
            m.stenosis.depth > last && m.stenosis.depth <= 5.0,
            "{} vs {last}",
            m.stenosis.depth
        );
    }

    #[test]
    fn a_slow_narrowing_into_the_dark_lumen_is_not_a_stenosis() {
        // Radius 1 up to t = 3, then falling steadily to 0.75 at t = 12 with nothing
        // wider behind: the far tail of a healthy airway in estimated depth.
        let (cloud, dark, cam) =
            revolution(|t| if t < 3.0 { 1.0 } else { 1.0 - 0.25 * (t - 3.0) / 9.0 });
        let m = measure(&cloud, &dark, &cam, &MeasureParams::default()).unwrap();
        assert!(m.psa.abs() < 1.0, "PSA {}", m.psa);
        assert!(m.stenosis.rule.contains("not counted"), "{}", m.stenosis.rule);
    }

    #[test]
    fn plane_fit_recovers_a_tilted_plane() {
        let pts: Vec<[f64; 3]> = (0..50)
            .map(|i| {
                let a = i as f64 * 0.4;
                let (x, y) = (3.0 * a.cos(), 3.0 * a.sin());
                [x, y, 20.0 + 0.5 * x]
            })
            .collect();
        let p = fit_plane(&pts).unwrap();
        let expect = section::normalize([-0.5, 0.0, 1.0]);
        assert!(section::dot(p.normal, expect) > 0.9999, "{:?}", p.normal);
        assert!((p.point[2] - 20.0).abs() < 0.1);
    }

    #[test]
    fn the_contour_ring_is_every_point_within_three_pixels_of_the_region_along_a_row_or_column() {
        // A region of two blobs (one touching the image's edge) on a 23×17
        // cloud with a few points missing, against the ring taken pixel by
        // pixel: outside the region, with a region pixel 1–3 px away along
        // its row or its column.
        let (w, h) = (23usize, 17usize);
        let inside = |x: i64, y: i64| {
            ((x - 8).pow(2) + (y - 7).pow(2) <= 9) || (x >= 19 && (11..=14).contains(&y))
        };
        let mut runs = Vec::new();
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                if inside(x, y) {
                    runs.push(Run { y: y as u32, x0: x as u32, x1: x as u32 + 1 });
                }
            }
        }
        let points: Vec<[f32; 3]> = (0..w * h)
            .map(|i| if i % 7 == 3 { [f32::NAN; 3] } else { [i as f32, 0.5, 10.0 + i as f32] })
            .collect();
        let cloud = Cloud { width: w, height: h, points };
        let mut want = Vec::new();
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let within = |dx: i64, dy: i64| {
                    let (nx, ny) = (x + dx, y + dy);
                    nx >= 0 && ny >= 0 && nx < w as i64 && ny < h as i64 && inside(nx, ny)
                };
                let near =
                    (1..=3).any(|d| within(d, 0) || within(-d, 0) || within(0, d) || within(0, -d));
                if near
                    && !inside(x, y)
                    && let Some(p) = cloud.point(x as usize, y as usize)
                {
                    want.push([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]);
                }
            }
        }
        assert!(want.len() > 40);
        assert_eq!(contour_points(&cloud, &DarkRegion { runs }), want);
    }
}
