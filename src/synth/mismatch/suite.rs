//! The mismatch suite's committed grid: which geometry meets which
//! perturbation. The grid is fixed; a [`SeedSet`] only picks the seeds of
//! noise, tremor and texture, so the working and the unseen set are the same
//! cases drawn again.

use super::super::airway::Stenosis;
use super::super::{Lens, SynthParams};
use super::perturbation::{BASE_SHININESS, DECLARED_GAMMA, DECLARED_SPOT_MU, Perturbation};

/// Which seeds the suite's cases use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SeedSet {
    /// The seeds looked at while the estimator is developed.
    Working,
    /// The same grid with seeds not looked at while working: the figures that count.
    Unseen,
    /// The same grid drawn again from a base of the user's choice (`synth --mismatch-suite
    /// --seed-base N`), to check a result on phantoms nobody has looked at.
    Drawn(u64),
}

impl SeedSet {
    /// The seed of case `index`.
    pub fn seed(&self, index: usize) -> u64 {
        let i = index as u64;
        match self {
            SeedSet::Working => 100 + i,
            SeedSet::Unseen => 90_011 + 7919 * i,
            SeedSet::Drawn(base) => base.wrapping_add(7919 * i),
        }
    }

    pub fn name(&self) -> String {
        match self {
            SeedSet::Working => "working".into(),
            SeedSet::Unseen => "unseen".into(),
            SeedSet::Drawn(base) => format!("drawn-{base}"),
        }
    }
}

/// One case of the suite: a name, the phantom and its photometric truth.
#[derive(Clone, Debug, PartialEq)]
pub struct SuiteCase {
    pub name: String,
    pub params: SynthParams,
    pub perturbation: Perturbation,
}

/// The geometry of a case.
#[derive(Clone, Copy)]
enum Shape {
    /// Relative semi-axes, centre offset and length of the stenosis.
    Sten(f64, f64, f64, f64, f64),
    Healthy,
}

/// The lens and border of a case.
#[derive(Clone, Copy)]
enum View {
    Pinhole,
    /// Pinhole with a 100° field of view.
    Narrow,
    Fisheye,
    FisheyeBorder,
    PinholeBorder,
}

const MILD: Shape = Shape::Sten(0.85, 0.85, 0.0, 0.0, 5.5);
const MILD2: Shape = Shape::Sten(0.75, 0.8, 0.0, 0.0, 5.5);
const MODERATE: Shape = Shape::Sten(0.6, 0.6, 0.0, 0.0, 5.5);
const MEDIUM: Shape = Shape::Sten(0.5, 0.55, 0.0, 0.0, 5.5);
const SEVERE: Shape = Shape::Sten(0.35, 0.4, 0.0, 0.05, 5.5);
const SEVEREST: Shape = Shape::Sten(0.3, 0.3, 0.1, 0.0, 5.5);
const ECCENTRIC: Shape = Shape::Sten(0.45, 0.5, 0.3, -0.2, 5.5);
const LONG: Shape = Shape::Sten(0.5, 0.5, 0.0, 0.0, 14.0);
const SHORT: Shape = Shape::Sten(0.5, 0.5, 0.0, 0.0, 3.0);

/// Low-bitrate H.264: QP up to 46 (the test phantoms use 30).
const LOW_BITRATE_QP: u8 = 46;

fn p() -> Perturbation {
    Perturbation::default()
}

/// The grid: (name, geometry, view, perturbation), in a fixed order.
fn grid() -> Vec<(&'static str, Shape, View, Perturbation)> {
    let mu = |f: f64| DECLARED_SPOT_MU * f;
    vec![
        // Controls: nothing perturbed, only the shading code differs.
        ("control_pinhole", MEDIUM, View::Pinhole, p()),
        ("control_fisheye_border", MODERATE, View::FisheyeBorder, p()),
        // Single perturbations.
        ("falloff_r2", MODERATE, View::Pinhole, Perturbation { falloff: [0.35, 0.0], ..p() }),
        (
            "falloff_r4_border",
            MEDIUM,
            View::FisheyeBorder,
            Perturbation { falloff: [0.1, 0.25], ..p() },
        ),
        ("mu_low", MILD, View::Pinhole, Perturbation { spot_mu: mu(0.6), ..p() }),
        ("mu_high", SEVERE, View::Fisheye, Perturbation { spot_mu: mu(1.4), ..p() }),
        ("gamma_1.8", SEVEREST, View::Fisheye, Perturbation { gamma: 1.8, ..p() }),
        ("gamma_2.6", MILD2, View::Pinhole, Perturbation { gamma: 2.6, ..p() }),
        ("specular_off", MODERATE, View::Narrow, Perturbation { specular_scale: 0.0, ..p() }),
        (
            "specular_x3_broad",
            MEDIUM,
            View::Pinhole,
            Perturbation { specular_scale: 3.0, shininess: 10.0, ..p() },
        ),
        (
            "specular_x3_sharp",
            SHORT,
            View::Pinhole,
            Perturbation { specular_scale: 3.0, shininess: 120.0, ..p() },
        ),
        ("interreflection", LONG, View::Pinhole, Perturbation { interreflection: 1.0, ..p() }),
        ("subsurface", ECCENTRIC, View::Pinhole, Perturbation { subsurface_px: 1.0, ..p() }),
        ("texture", MODERATE, View::Fisheye, Perturbation { texture_scale: 2.5, ..p() }),
        (
            "h264_low",
            MEDIUM,
            View::PinholeBorder,
            Perturbation { h264_max_qp: LOW_BITRATE_QP, ..p() },
        ),
        // Healthy airways.
        ("healthy_gamma", Shape::Healthy, View::Pinhole, Perturbation { gamma: 2.6, ..p() }),
        (
            "healthy_bounce_falloff_border",
            Shape::Healthy,
            View::FisheyeBorder,
            Perturbation { interreflection: 1.0, falloff: [0.25, 0.1], ..p() },
        ),
        (
            "healthy_all",
            Shape::Healthy,
            View::Narrow,
            Perturbation {
                spot_mu: mu(0.6),
                falloff: [0.2, 0.1],
                gamma: 2.0,
                specular_scale: 2.0,
                shininess: 10.0,
                interreflection: 1.0,
                subsurface_px: 0.8,
                texture_scale: 2.0,
                h264_max_qp: LOW_BITRATE_QP,
            },
        ),
        // Combinations.
        (
            "combo_light",
            MEDIUM,
            View::Pinhole,
            Perturbation { spot_mu: mu(1.4), falloff: [0.25, 0.1], gamma: 2.0, ..p() },
        ),
        (
            "combo_surface",
            MODERATE,
            View::Fisheye,
            Perturbation {
                specular_scale: 2.0,
                shininess: 120.0,
                texture_scale: 2.0,
                subsurface_px: 0.8,
                ..p()
            },
        ),
        (
            "combo_scene_severe",
            SEVERE,
            View::Pinhole,
            Perturbation { interreflection: 1.0, gamma: 2.4, h264_max_qp: LOW_BITRATE_QP, ..p() },
        ),
        (
            "combo_all_eccentric",
            ECCENTRIC,
            View::FisheyeBorder,
            Perturbation {
                spot_mu: mu(1.25),
                falloff: [0.2, 0.1],
                gamma: 2.5,
                specular_scale: 2.0,
                shininess: 60.0,
                interreflection: 1.0,
                subsurface_px: 0.8,
                texture_scale: 2.0,
                h264_max_qp: LOW_BITRATE_QP,
            },
        ),
        (
            "combo_all_severest",
            SEVEREST,
            View::PinholeBorder,
            Perturbation {
                spot_mu: mu(0.7),
                falloff: [0.3, 0.05],
                gamma: 1.9,
                specular_scale: 0.5,
                shininess: BASE_SHININESS,
                interreflection: 1.0,
                subsurface_px: 1.0,
                texture_scale: 2.5,
                h264_max_qp: LOW_BITRATE_QP,
            },
        ),
        (
            "combo_mild_codec_texture",
            MILD,
            View::Fisheye,
            Perturbation { texture_scale: 2.5, h264_max_qp: LOW_BITRATE_QP, ..p() },
        ),
        (
            "combo_long_mu_specular",
            LONG,
            View::Narrow,
            Perturbation { spot_mu: mu(0.6), specular_scale: 3.0, shininess: 10.0, ..p() },
        ),
        (
            "combo_short_bounce_falloff",
            SHORT,
            View::Fisheye,
            Perturbation {
                interreflection: 1.0,
                falloff: [0.3, 0.05],
                gamma: DECLARED_GAMMA + 0.3,
                ..p()
            },
        ),
    ]
}

/// The mismatch suite with the seeds of `seeds`: 26 phantoms at 160×128 and
/// 120 frames like the test phantoms, each single perturbation at least once,
/// combinations, stenoses from mild (0.85) to severe (0.3), eccentric, long and
/// short, 3 healthy airways, pinhole and fisheye, with and without a FOV border.
pub fn suite(seeds: SeedSet) -> Vec<SuiteCase> {
    grid()
        .into_iter()
        .enumerate()
        .map(|(i, (name, shape, view, perturbation))| {
            let stenosis = match shape {
                Shape::Sten(ax, ay, ox, oy, length_mm) => {
                    Some(Stenosis { ax, ay, ox, oy, length_mm })
                }
                Shape::Healthy => None,
            };
            let (lens, fov_deg, fov_border) = match view {
                View::Pinhole => (Lens::Pinhole, 110.0, false),
                View::Narrow => (Lens::Pinhole, 100.0, false),
                View::Fisheye => (Lens::Fisheye, 120.0, false),
                View::FisheyeBorder => (Lens::Fisheye, 120.0, true),
                View::PinholeBorder => (Lens::Pinhole, 110.0, true),
            };
            let params = SynthParams {
                frames: 120,
                width: 160,
                height: 128,
                lens,
                fov_deg,
                fov_border,
                stenosis,
                seed: seeds.seed(i),
                ..SynthParams::default()
            };
            SuiteCase { name: name.to_string(), params, perturbation }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::perturbation::Kind;
    use super::*;

    #[test]
    fn the_grid_covers_what_the_issue_asks() {
        let s = suite(SeedSet::Working);
        assert!(s.len() >= 24);
        assert!(s.iter().filter(|c| c.params.stenosis.is_none()).count() >= 3);
        for k in Kind::ALL {
            assert!(
                s.iter().any(|c| c.perturbation.kinds() == vec![k]),
                "{} never alone",
                k.name()
            );
        }
        assert!(s.iter().filter(|c| c.perturbation.kinds().len() >= 2).count() >= 5);
        assert!(s.iter().any(|c| c.params.lens == Lens::Fisheye));
        assert!(s.iter().any(|c| c.params.lens == Lens::Pinhole));
        assert!(s.iter().any(|c| c.params.fov_border) && s.iter().any(|c| !c.params.fov_border));
        for c in &s {
            assert!(crate::synth::Phantom::plan(&c.params).is_ok(), "{}", c.name);
        }
    }

    #[test]
    fn the_seed_sets_share_the_grid_and_no_seed() {
        let (w, u) = (suite(SeedSet::Working), suite(SeedSet::Unseen));
        assert_eq!(w.len(), u.len());
        for (a, b) in w.iter().zip(&u) {
            assert_eq!((&a.name, a.perturbation), (&b.name, b.perturbation));
            assert_eq!(a.params.stenosis, b.params.stenosis);
        }
        let ws: std::collections::HashSet<u64> = w.iter().map(|c| c.params.seed).collect();
        assert!(u.iter().all(|c| !ws.contains(&c.params.seed)));
        let d = suite(SeedSet::Drawn(2027));
        assert_eq!(d.len(), w.len());
        for (a, b) in w.iter().zip(&d) {
            assert_eq!((&a.name, a.perturbation), (&b.name, b.perturbation));
            assert!(a.params.seed != b.params.seed);
            assert!(u.iter().all(|c| c.params.seed != b.params.seed));
        }
        let again: Vec<u64> = suite(SeedSet::Drawn(90_011)).iter().map(|c| c.params.seed).collect();
        assert_eq!(again, u.iter().map(|c| c.params.seed).collect::<Vec<_>>());
    }
}
