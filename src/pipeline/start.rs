//! The automatic tracking start: the frame from which the scope faces the
//! glottis, in place of the paper's pedal press (paper §3.2: the clinician
//! starts tracking "just before entering the vocal cords").
//!
//! Real recordings begin outside the patient and pass the mouth and the
//! pharynx first. There the darkest region wanders over the image as the scope
//! swings, leaves it when the scope turns to the wall, and bubbles and specular
//! highlights flicker; the paper's tracker, started at frame 0, follows such a
//! region and ends its track there, which gives a keyframe in the pharynx.
//! In front of the glottis the clinician holds the scope on the lumen and
//! advances: from then on the darkest region stays near the middle of the view
//! and moves only with the hand's tremor, through the cords and down to where
//! the stenosis takes the lumen from the tracker.
//!
//! # Rule
//! 1. The darkest pixel of every frame (METHOD step 1.2, already found by the
//!    segmentation) is smoothed by a running median over
//!    ±[`StartParams::median_half`] frames (a bubble or a highlight moves it
//!    for a frame or two).
//! 2. A frame is *steady* when the smoothed pixel lies within
//!    [`StartParams::central_fraction`] of the FOV's smaller side from the
//!    FOV's centre and moved at most [`StartParams::max_step_fraction`] of the
//!    FOV's diagonal since the previous frame.
//! 3. Runs of steady frames, bridging up to [`StartParams::max_gap_s`] of
//!    unsteady ones, at least [`StartParams::min_run_s`] long, are the
//!    candidates, in time order.
//! 4. In each candidate run the paper's tracker is replayed over the frames'
//!    detections (no second decode) from the run's first frame. Its track is
//!    the final approach when it ends (the keyframe) while the view is still
//!    steady, the stenosis taking the lumen from the tracker in the middle of
//!    the view, and when it held the lumen for at least
//!    [`StartParams::min_life_s`]; the start is then the frame where that
//!    track was born (from the run's start to there nothing qualified, so
//!    the keyframe is the same). Only frames where the track matched a box of
//!    the frame's own count, not boxes fed again by the paper's quirk. A
//!    shorter life (a dark patch that qualified for a moment on the way in,
//!    then fed again) is passed over and the tracker replayed from
//!    where it ended; a track that outlives the run (the scope turned away
//!    first) rules the run out.
//! 5. Without such a track the start is frame 0 (the paper's behaviour), and
//!    the reason says so.
//!
//! On a procedure that begins in front of the cords the first run starts at
//! frame 0 and lasts to the end of the track, so the keyframe is the paper's.
//!
//! # Assumption and failure case
//! The clinician does not hold the scope steady on a dark region of the
//! pharynx, with the region central, for the whole life of a track that then
//! ends before the glottis: a long steady pause on the hypopharynx that ends in
//! a slow drift off the lumen (no turn) would be taken for the final approach,
//! and the keyframe would fall in the pharynx, as with the paper's start. A
//! lumen held far off-centre all the way down (beyond the central fraction)
//! gives no run and falls back to frame 0. A first track that holds the lumen
//! with fewer than [`StartParams::min_life_s`] of its own detections (the
//! lumen qualifying only now and then, the paper's quirk feeding the last box
//! again in between) is taken for a passing patch: the start moves past it and
//! the keyframe is lost. Measured: on 2 of the 25 mismatch-suite phantoms
//! (working seeds; `combo_all_eccentric`, `combo_scene_severe`, 12 frames of
//! own detections) auto finds no keyframe where frame 0 finds one, which is
//! why frame 0 stays the default. The constants are stated in the units of
//! the view (fractions of the FOV, seconds), not of any one phantom.

use serde::{Deserialize, Serialize};

use super::frame::BoxXywh;
use super::track::{KeyframeSelector, TrackParams};

/// The rule's constants (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StartParams {
    /// Half-width of the running median of the darkest pixel, frames.
    pub median_half: usize,
    /// The smoothed darkest pixel is central when within this fraction of the
    /// FOV's smaller side from the FOV's centre (0.3: the middle 60 %).
    pub central_fraction: f64,
    /// Largest move of the smoothed darkest pixel between frames, as a fraction
    /// of the FOV's diagonal (0.03 at 25 fps: about 1.5 s to cross the view).
    pub max_step_fraction: f64,
    /// Unsteady frames bridged inside a run, seconds.
    pub max_gap_s: f64,
    /// The shortest run that counts, seconds.
    pub min_run_s: f64,
    /// The shortest track life (birth to last match) that counts, seconds.
    pub min_life_s: f64,
}

impl Default for StartParams {
    fn default() -> Self {
        Self {
            median_half: 2,
            central_fraction: 0.3,
            max_step_fraction: 0.03,
            max_gap_s: 0.2,
            min_run_s: 1.0,
            min_life_s: 0.6,
        }
    }
}

/// Why the start was chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartReason {
    /// The view was steady and central from `steady_from`; the lumen was
    /// tracked from `from` (the start) to its last match at `until`, and the
    /// track ended at `keyframe` (`None`: it lasted to the end).
    Tracked { steady_from: usize, from: usize, until: usize, keyframe: Option<usize> },
    /// No steady view held a track's life: frame 0, as the paper.
    NoSteadyView,
}

impl StartReason {
    /// The reason as a sentence fragment for the JSON and the timeline.
    pub fn describe(&self) -> String {
        match self {
            Self::Tracked { steady_from, from, until, keyframe } => format!(
                "lumen central and steady from frame {steady_from}, tracked from frame {from} to frame {until}{}",
                keyframe.map_or(", to the end".to_string(), |k| format!(
                    ", track ended at frame {k} in a steady view"
                ))
            ),
            Self::NoSteadyView => {
                "no steady central view of the lumen held a track; frame 0 (the paper's start)"
                    .into()
            }
        }
    }
}

/// The automatic start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AutoStart {
    pub start: usize,
    pub reason: StartReason,
}

/// Per-frame inputs of the rule, frames from 0.
#[derive(Clone, Copy, Debug)]
pub struct FrameCue<'a> {
    /// The darkest pixel inside the FOV (x, y).
    pub darkest: Option<(i64, i64)>,
    /// The frame's qualifying boxes (the tracker's detections).
    pub detections: &'a [BoxXywh],
}

fn median(v: &mut [i64]) -> Option<i64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    v.get(v.len() / 2).copied()
}

/// The running median of the darkest pixel, per frame.
fn smoothed(cues: &[FrameCue<'_>], half: usize) -> Vec<Option<(f64, f64)>> {
    (0..cues.len())
        .map(|f| {
            let lo = f.saturating_sub(half);
            let hi = (f + half + 1).min(cues.len());
            let pts: Vec<(i64, i64)> = cues.get(lo..hi)?.iter().filter_map(|c| c.darkest).collect();
            let mut xs: Vec<i64> = pts.iter().map(|p| p.0).collect();
            let mut ys: Vec<i64> = pts.iter().map(|p| p.1).collect();
            Some((median(&mut xs)? as f64, median(&mut ys)? as f64))
        })
        .collect()
}

/// Steady frames (rule steps 1–2); `None` where the frame has no darkest pixel
/// (it could not be decoded), which neither extends nor breaks a run.
fn steady(cues: &[FrameCue<'_>], region: BoxXywh, p: &StartParams) -> Vec<Option<bool>> {
    let (cx, cy) =
        (region.x as f64 + region.w as f64 / 2.0, region.y as f64 + region.h as f64 / 2.0);
    let radius = p.central_fraction * region.w.min(region.h) as f64;
    let step = p.max_step_fraction * (region.w as f64).hypot(region.h as f64);
    let pos = smoothed(cues, p.median_half);
    let mut prev: Option<(f64, f64)> = None;
    cues.iter()
        .zip(&pos)
        .map(|(c, q)| {
            let (x, y) = match (c.darkest, q) {
                (Some(_), Some(q)) => *q,
                _ => return None,
            };
            let ok = (x - cx).hypot(y - cy) <= radius
                && prev.is_none_or(|(px, py)| (x - px).hypot(y - py) <= step);
            prev = Some((x, y));
            Some(ok)
        })
        .collect()
}

/// Runs [first, last] of steady frames with up to `gap` unsteady frames
/// bridged; frames without a cue (`None`) are bridged whatever their number.
fn runs(steady: &[Option<bool>], gap: usize) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    let mut unsteady = 0;
    for (f, s) in steady.iter().enumerate() {
        match s {
            Some(true) => {
                match out.last_mut() {
                    Some(r) if unsteady <= gap => r.1 = f,
                    _ => out.push((f, f)),
                }
                unsteady = 0;
            }
            Some(false) => unsteady += 1,
            None => {}
        }
    }
    out
}

/// One life of the paper's tracker replayed from a start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Life {
    /// The first frame with a track.
    pub birth: usize,
    /// The last frame at which the track matched.
    pub last_match: usize,
    /// The first frame without a track after it (the keyframe), if any.
    pub keyframe: Option<usize>,
    /// Frames at which the track matched a detection of the frame's own (not
    /// one fed again by the paper's quirk).
    pub own_matches: usize,
}

/// The paper's tracker replayed from `start` over the frames' detections, up to
/// its keyframe: `None` when no track forms.
pub fn replay(cues: &[FrameCue<'_>], start: usize, track: TrackParams) -> Option<Life> {
    let mut selector = KeyframeSelector::new(track);
    let mut life: Option<Life> = None;
    for (f, c) in cues.iter().enumerate().skip(start) {
        let step = selector.push(f, c.detections);
        if step.is_keyframe {
            return life.map(|l| Life { keyframe: Some(f), ..l });
        }
        if step.outcome.track.is_some_and(|t| t.lost == 0) {
            let own = usize::from(!step.reused_previous);
            match life.as_mut() {
                Some(l) => {
                    l.last_match = f;
                    l.own_matches += own;
                }
                None => {
                    life = Some(Life { birth: f, last_match: f, keyframe: None, own_matches: own });
                }
            }
        }
    }
    life
}

/// Finds the tracking start (see the module doc).
///
/// # Arguments
/// * `cues` - every frame's darkest pixel and detections, from frame 0.
/// * `region` - the FOV's bounding box, in pixels.
/// * `fps` - frames per second (the rule's durations are in seconds).
/// * `track` - the paper's tracker parameters.
///
/// # Returns
/// The start and why; frame 0 when no steady run holds a track.
pub fn auto_start(
    cues: &[FrameCue<'_>],
    region: BoxXywh,
    fps: f64,
    track: TrackParams,
    params: &StartParams,
) -> AutoStart {
    let fps = if fps.is_finite() && fps > 0.0 { fps } else { 25.0 };
    let frames = |s: f64| (s * fps).round() as usize;
    let (gap, min_len, min_life) = (
        frames(params.max_gap_s),
        frames(params.min_run_s).max(1),
        frames(params.min_life_s).max(1),
    );
    let fallback = AutoStart { start: 0, reason: StartReason::NoSteadyView };
    if region.w <= 0 || region.h <= 0 {
        return fallback;
    }
    for (a, b) in runs(&steady(cues, region, params), gap) {
        if b + 1 - a < min_len {
            continue;
        }
        let mut s = a;
        while let Some(life) = replay(cues, s, track) {
            if life.birth > b || life.keyframe.is_some_and(|k| k > b + gap) || life.last_match > b {
                // The view changed before the track ended: not the final approach.
                break;
            }
            let reason = StartReason::Tracked {
                steady_from: a,
                from: life.birth,
                until: life.last_match,
                keyframe: life.keyframe,
            };
            match life.keyframe {
                Some(k) if life.own_matches < min_life => s = k,
                _ => return AutoStart { start: life.birth, reason },
            }
        }
    }
    fallback
}

#[cfg(test)]
mod tests {
    use super::*;

    const REGION: BoxXywh = BoxXywh::new(0, 0, 200, 160);

    /// A lumen box centred on (x, y), 40 px wide.
    fn lumen(x: i64, y: i64) -> Vec<BoxXywh> {
        vec![BoxXywh::new(x - 20, y - 20, 40, 40)]
    }

    /// A frame's darkest pixel and detections.
    type Frame = (Option<(i64, i64)>, Vec<BoxXywh>);

    fn cues(frames: &[Frame]) -> Vec<FrameCue<'_>> {
        frames.iter().map(|(d, b)| FrameCue { darkest: *d, detections: b }).collect()
    }

    #[test]
    fn a_procedure_that_begins_in_front_of_the_cords_starts_at_frame_0() {
        // Steady central lumen for 60 frames, then the stenosis fills the view.
        let mut f: Vec<_> =
            (0..60).map(|i| (Some((100 + i % 3, 80)), lumen(100 + i % 3, 80))).collect();
        f.extend((60..120).map(|_| (Some((100, 80)), vec![BoxXywh::new(90, 70, 8, 8)])));
        let c = cues(&f);
        let s = auto_start(&c, REGION, 25.0, TrackParams::default(), &StartParams::default());
        assert_eq!(s.start, 0);
        assert_eq!(
            s.reason,
            StartReason::Tracked { steady_from: 0, from: 0, until: 59, keyframe: Some(85) }
        );
    }

    #[test]
    fn a_wandering_region_and_a_turn_away_are_skipped() {
        // 0–39: the dark region swings over the view (tracked with IoU > 0.5 at times);
        // 40–69: turned to the wall, the darkest pixel at the edge;
        // 70–: steady and central, the lumen tracked to frame 129.
        let mut f = Vec::new();
        for i in 0..40i64 {
            let x = 100 + (70.0 * (i as f64 * 0.25).sin()) as i64;
            f.push((Some((x, 80)), lumen(x, 80)));
        }
        for _ in 40..70 {
            f.push((Some((5, 3)), vec![BoxXywh::new(0, 0, 60, 30)]));
        }
        for _ in 70..130 {
            f.push((Some((101, 79)), lumen(100, 80)));
        }
        for _ in 130..190 {
            f.push((Some((100, 80)), vec![BoxXywh::new(96, 76, 6, 6)]));
        }
        let c = cues(&f);
        let s = auto_start(&c, REGION, 25.0, TrackParams::default(), &StartParams::default());
        assert!((70..=73).contains(&s.start), "{:?}", s.reason);
        assert!(matches!(s.reason, StartReason::Tracked { until: 129, .. }), "{:?}", s.reason);
    }

    #[test]
    fn a_transient_dark_patch_on_the_way_in_is_passed_over() {
        // Steady from 0; a patch qualifies at 10–14 only; the lumen from 50 to 99.
        let mut f: Vec<_> = (0..50).map(|_| (Some((100, 80)), vec![])).collect();
        for frame in f.iter_mut().take(15).skip(10) {
            frame.1 = vec![BoxXywh::new(140, 20, 30, 30)];
        }
        f.extend((50..100).map(|_| (Some((100, 80)), lumen(100, 80))));
        f.extend((100..160).map(|_| (Some((100, 80)), vec![BoxXywh::new(96, 76, 6, 6)])));
        let c = cues(&f);
        let s = auto_start(&c, REGION, 25.0, TrackParams::default(), &StartParams::default());
        // From 15 the patch's box is fed again (the paper's quirk) and matches
        // until 49, but only 5 frames held it: the tracker is replayed from its end.
        assert_eq!(s.start, 75, "{:?}", s.reason);
        assert!(matches!(s.reason, StartReason::Tracked { until: 99, .. }), "{:?}", s.reason);
    }

    #[test]
    fn no_steady_view_falls_back_to_frame_0() {
        let f: Vec<_> =
            (0..100i64).map(|i| (Some(((i * 37) % 200, (i * 53) % 160)), vec![])).collect();
        let c = cues(&f);
        let s = auto_start(&c, REGION, 25.0, TrackParams::default(), &StartParams::default());
        assert_eq!(s, AutoStart { start: 0, reason: StartReason::NoSteadyView });
        assert!(s.reason.describe().contains("frame 0"));
    }

    #[test]
    fn runs_bridge_short_gaps_only() {
        let s = [true, true, false, true, false, false, false, true].map(Some);
        assert_eq!(runs(&s, 1), vec![(0, 3), (7, 7)]);
        assert_eq!(runs(&s, 3), vec![(0, 7)]);
        // Undecodable frames (no cue) do not break a run, however many.
        let s = [Some(true), None, None, None, None, Some(true), Some(false), Some(true)];
        assert_eq!(runs(&s, 0), vec![(0, 5), (7, 7)]);
    }
}
