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
//! 4. The start is the first frame of the first candidate run that lasts until
//!    the paper's tracker, started there, last matches its track: the scope
//!    faced the lumen for the whole life of the track that gives the keyframe.
//!    The tracker is the paper's, replayed over the frames' detections (no
//!    second decode).
//! 5. Without such a run the start is frame 0 (the paper's behaviour), and the
//!    reason says so.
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
//! gives no run and falls back to frame 0. The constants are stated in the
//! units of the view (fractions of the FOV, seconds), not of any one phantom.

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
}

impl Default for StartParams {
    fn default() -> Self {
        Self {
            median_half: 2,
            central_fraction: 0.3,
            max_step_fraction: 0.03,
            max_gap_s: 0.2,
            min_run_s: 1.0,
        }
    }
}

/// Why the start was chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartReason {
    /// The lumen was steady and central from `from` until the track's last match at `until`.
    Steady { from: usize, until: usize },
    /// No steady view lasted a track's life: frame 0, as the paper.
    NoSteadyView,
}

impl StartReason {
    /// The reason as a sentence fragment for the JSON and the timeline.
    pub fn describe(&self) -> String {
        match self {
            Self::Steady { from, until } => format!(
                "the dark lumen stayed central and steady from frame {from} until the track's last match at frame {until}"
            ),
            Self::NoSteadyView => {
                "no steady central view of the lumen lasted a track's life; frame 0 (the paper's start)"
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

/// Steady frames (rule steps 1–2).
fn steady(cues: &[FrameCue<'_>], region: BoxXywh, p: &StartParams) -> Vec<bool> {
    let (cx, cy) = (region.x as f64 + region.w as f64 / 2.0, region.y as f64 + region.h as f64 / 2.0);
    let radius = p.central_fraction * region.w.min(region.h) as f64;
    let step = p.max_step_fraction * (region.w as f64).hypot(region.h as f64);
    let pos = smoothed(cues, p.median_half);
    let mut prev: Option<(f64, f64)> = None;
    pos.iter()
        .map(|q| {
            let ok = q.is_some_and(|(x, y)| {
                (x - cx).hypot(y - cy) <= radius
                    && prev.is_none_or(|(px, py)| (x - px).hypot(y - py) <= step)
            });
            prev = *q;
            ok
        })
        .collect()
}

/// Runs [first, last] of steady frames with gaps of at most `gap` frames bridged.
fn runs(steady: &[bool], gap: usize) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (f, _) in steady.iter().enumerate().filter(|(_, s)| **s) {
        match out.last_mut() {
            Some(r) if f - r.1 <= gap + 1 => r.1 = f,
            _ => out.push((f, f)),
        }
    }
    out
}

/// The last frame at which the paper's tracker, started at `start`, matched its
/// track before the keyframe (or before the end): `None` when no track formed.
pub fn last_match(cues: &[FrameCue<'_>], start: usize, track: TrackParams) -> Option<usize> {
    let mut selector = KeyframeSelector::new(track);
    let mut last = None;
    for (f, c) in cues.iter().enumerate().skip(start) {
        let step = selector.push(f, c.detections);
        if step.is_keyframe {
            break;
        }
        if step.outcome.track.is_some_and(|t| t.lost == 0) {
            last = Some(f);
        }
    }
    last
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
/// The start and why; frame 0 when no steady run qualifies.
pub fn auto_start(
    cues: &[FrameCue<'_>],
    region: BoxXywh,
    fps: f64,
    track: TrackParams,
    params: &StartParams,
) -> AutoStart {
    let fps = if fps.is_finite() && fps > 0.0 { fps } else { 25.0 };
    let gap = (params.max_gap_s * fps).round() as usize;
    let min_len = ((params.min_run_s * fps).round() as usize).max(1);
    let fallback = AutoStart { start: 0, reason: StartReason::NoSteadyView };
    if region.w <= 0 || region.h <= 0 {
        return fallback;
    }
    for (a, b) in runs(&steady(cues, region, params), gap) {
        if b + 1 - a < min_len {
            continue;
        }
        if let Some(m) = last_match(cues, a, track)
            && m <= b
        {
            return AutoStart { start: a, reason: StartReason::Steady { from: a, until: m } };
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

    fn cues(frames: &[(Option<(i64, i64)>, Vec<BoxXywh>)]) -> Vec<FrameCue<'_>> {
        frames.iter().map(|(d, b)| FrameCue { darkest: *d, detections: b }).collect()
    }

    #[test]
    fn a_procedure_that_begins_in_front_of_the_cords_starts_at_frame_0() {
        // Steady central lumen for 60 frames, then the stenosis fills the view.
        let mut f: Vec<_> = (0..60).map(|i| (Some((100 + i % 3, 80)), lumen(100 + i % 3, 80))).collect();
        f.extend((60..120).map(|_| (Some((100, 80)), vec![BoxXywh::new(90, 70, 8, 8)])));
        let c = cues(&f);
        let s = auto_start(&c, REGION, 25.0, TrackParams::default(), &StartParams::default());
        assert_eq!(s.start, 0);
        assert_eq!(s.reason, StartReason::Steady { from: 0, until: 59 });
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
        assert!((70..75).contains(&s.start), "start {}", s.start);
        assert!(matches!(s.reason, StartReason::Steady { until: 129, .. }), "{:?}", s.reason);
    }

    #[test]
    fn no_steady_view_falls_back_to_frame_0() {
        let f: Vec<_> = (0..100i64).map(|i| (Some(((i * 37) % 200, (i * 53) % 160)), vec![])).collect();
        let c = cues(&f);
        let s = auto_start(&c, REGION, 25.0, TrackParams::default(), &StartParams::default());
        assert_eq!(s, AutoStart { start: 0, reason: StartReason::NoSteadyView });
        assert!(s.reason.describe().contains("frame 0"));
    }

    #[test]
    fn runs_bridge_short_gaps_only() {
        let s = [true, true, false, true, false, false, false, true];
        assert_eq!(runs(&s, 1), vec![(0, 3), (7, 7)]);
        assert_eq!(runs(&s, 3), vec![(0, 7)]);
    }
}
