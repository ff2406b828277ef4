//! The paper's single-track IoU tracker (paper §3.2, METHOD step 1.6–1.7), a
//! modified motrackers `IOUTracker`, and the keyframe selector over it with
//! three fallbacks for a keyframe the paper's rule never gives (the unseen
//! rule, the paper's rule over a second, merge-following tracker, and the
//! frame where the track would have been deleted without the repetition).

use serde::Serialize;

use super::frame::BoxXywh;

/// Tracker parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TrackParams {
    /// A detection continues a track only when IoU is strictly greater than this (paper: 0.5).
    pub iou_threshold: f64,
    /// A track is deleted when its consecutive misses exceed this (paper: 25, so on the 26th miss).
    pub max_lost: u32,
}

impl Default for TrackParams {
    fn default() -> Self {
        Self { iou_threshold: 0.5, max_lost: 25 }
    }
}

/// One live track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    pub id: u64,
    /// The last matched box.
    pub bbox: BoxXywh,
    /// Consecutive frames without a match.
    pub lost: u32,
    /// Consecutive frames in which a detection other than the IoU match held
    /// the whole box (counted by a merge-following tracker only,
    /// [`IouTracker::following_merges`]).
    pub held: u32,
}

/// Frames in a row a larger dark region must hold a track's box before a
/// merge-following tracker moves the track to it: a single frame's dark
/// region (an under-exposed frame, a passing shadow) does not.
pub const MERGE_FRAMES: u32 = 3;

/// What happened to the first track in one frame, for per-frame output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackOutcome {
    /// The first live track after the update, if any.
    pub track: Option<Track>,
    /// IoU of the first track's best candidate detection this frame (0 without one).
    pub iou: f64,
}

/// The tracker state.
#[derive(Clone, Debug, Default)]
pub struct IouTracker {
    params: TrackParams,
    tracks: Vec<Track>,
    next_id: u64,
    /// See [`IouTracker::following_merges`].
    follow_merges: bool,
}

impl IouTracker {
    pub fn new(params: TrackParams) -> Self {
        Self { params, tracks: Vec::new(), next_id: 0, follow_merges: false }
    }

    /// The same tracker, except that a track follows the largest detection
    /// whose box holds the track's box whole, before any IoU match, once a
    /// detection other than the IoU match has held it [`MERGE_FRAMES`] frames
    /// in a row: the tracked dark region has merged into a larger one, or an
    /// opening nearer the scope has darkened around it. As the scope nears the cords, the
    /// opening between them darkens around the lumen seen through them, as a
    /// component of its own or merged with it at once (the box then grows by
    /// more than IoU 0.5 allows in one frame). The paper's tracker stays on
    /// the lumen, or keeps the stale small box that the lumen beyond takes
    /// over once the cords are passed, and its track lives on. Not the
    /// paper's rule: used only where the paper's keyframe never comes
    /// ([`KeyframeSelector::merge_keyframe`]).
    pub fn following_merges(params: TrackParams) -> Self {
        Self { follow_merges: true, ..Self::new(params) }
    }

    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Feeds one frame's detections.
    ///
    /// Each track, in creation order, takes the remaining detection of highest IoU
    /// against its last matched box; IoU > threshold updates it and resets `lost`,
    /// otherwise `lost += 1`, and `lost > max_lost` deletes it. Only when no track
    /// existed at the start of the frame does every unmatched detection start a track.
    /// A merge-following tracker first tries the largest detection holding
    /// the box ([`IouTracker::following_merges`]).
    pub fn update(&mut self, detections: &[BoxXywh]) -> TrackOutcome {
        let had_tracks = !self.tracks.is_empty();
        let mut remaining: Vec<BoxXywh> = detections.to_vec();
        let mut first_iou = None;
        let max_lost = self.params.max_lost;
        for track in &mut self.tracks {
            let best = remaining.iter().enumerate().map(|(i, d)| (i, track.bbox.iou(d))).fold(
                None,
                |acc: Option<(usize, f64)>, (i, v)| match acc {
                    Some((_, bv)) if bv >= v => acc, // first maximum wins ties
                    _ => Some((i, v)),
                },
            );
            let iou = best.map_or(0.0, |b| b.1);
            first_iou.get_or_insert(iou);
            let merged = || {
                // The largest detection that holds the whole tracked box: the
                // nearest opening, which holds the lumen seen through it.
                remaining
                    .iter()
                    .enumerate()
                    .filter(|(_, d)| d.holds_box(&track.bbox))
                    .max_by_key(|(_, d)| d.w * d.h)
                    .map(|(i, _)| i)
            };
            let by_iou = best.filter(|&(_, v)| v > self.params.iou_threshold).map(|(i, _)| i);
            // A region other than the IoU match (the lumen itself, grown)
            // that holds the box: the opening darkening around the lumen.
            let holding = self.follow_merges.then(merged).flatten().filter(|&i| Some(i) != by_iou);
            track.held = if holding.is_some() { track.held + 1 } else { 0 };
            let matched = holding.filter(|_| track.held >= MERGE_FRAMES).or(by_iou);
            match matched {
                Some(i) => {
                    track.bbox = remaining.remove(i);
                    track.lost = 0;
                }
                None => track.lost += 1,
            }
        }
        self.tracks.retain(|t| t.lost <= max_lost);
        if !had_tracks {
            for d in remaining {
                self.tracks.push(Track { id: self.next_id, bbox: d, lost: 0, held: 0 });
                self.next_id += 1;
            }
        }
        TrackOutcome { track: self.tracks.first().copied(), iou: first_iou.unwrap_or(0.0) }
    }
}

/// Keyframe selection over a sequence (METHOD step 1.6–1.8): feeds each frame's
/// detections to the tracker, repeating the previous frame's detections when a
/// frame has none (the paper's code does so), and reports the first frame at
/// which no track remains after one has existed. Where that never comes, three
/// fallbacks: [`KeyframeSelector::unseen_keyframe`],
/// [`KeyframeSelector::merge_keyframe`] and [`KeyframeSelector::lost_keyframe`].
#[derive(Clone, Debug)]
pub struct KeyframeSelector {
    tracker: IouTracker,
    last_detections: Vec<BoxXywh>,
    ever_tracked: bool,
    keyframe: Option<usize>,
    /// Frames since a live track last matched a detection of the frame's own
    /// (not one repeated from an earlier frame).
    unseen: u32,
    /// See [`KeyframeSelector::unseen_keyframe`].
    unseen_keyframe: Option<usize>,
    /// See [`KeyframeSelector::lost_keyframe`].
    lost_keyframe: Option<usize>,
    /// The tracker of [`KeyframeSelector::merge_keyframe`], fed the same detections.
    merging: IouTracker,
    merging_ever_tracked: bool,
    merge_keyframe: Option<usize>,
}

/// One frame's record from [`KeyframeSelector::push`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameStep {
    pub outcome: TrackOutcome,
    /// True when this frame had no qualifying component and reused the previous detections.
    pub reused_previous: bool,
    /// True when this frame is the keyframe.
    pub is_keyframe: bool,
}

impl KeyframeSelector {
    pub fn new(params: TrackParams) -> Self {
        Self {
            tracker: IouTracker::new(params),
            last_detections: Vec::new(),
            ever_tracked: false,
            keyframe: None,
            unseen: 0,
            unseen_keyframe: None,
            lost_keyframe: None,
            merging: IouTracker::following_merges(params),
            merging_ever_tracked: false,
            merge_keyframe: None,
        }
    }

    /// Feeds frame `index` with its own detections.
    pub fn push(&mut self, index: usize, detections: &[BoxXywh]) -> FrameStep {
        let reused_previous = detections.is_empty() && !self.last_detections.is_empty();
        if !detections.is_empty() {
            self.last_detections = detections.to_vec();
        }
        let outcome = self.tracker.update(&self.last_detections);
        if !self.tracker.tracks().is_empty() {
            self.ever_tracked = true;
        }
        let is_keyframe =
            self.keyframe.is_none() && self.ever_tracked && self.tracker.tracks().is_empty();
        if is_keyframe {
            self.keyframe = Some(index);
        }
        if self.merge_keyframe.is_none() {
            self.merging.update(&self.last_detections);
            let live = !self.merging.tracks().is_empty();
            if self.merging_ever_tracked && !live {
                self.merge_keyframe = Some(index);
            }
            self.merging_ever_tracked |= live;
        }
        let seen = !reused_previous && outcome.track.is_some_and(|t| t.lost == 0);
        if self.unseen > self.tracker.params.max_lost {
            // Unseen for long enough: the next frame with a lumen of its own.
            if !detections.is_empty() && self.unseen_keyframe.is_none() {
                self.unseen_keyframe = Some(index);
            }
        } else if self.tracker.tracks().is_empty() || seen {
            self.unseen = 0;
        } else {
            self.unseen += 1;
            if self.unseen > self.tracker.params.max_lost && self.lost_keyframe.is_none() {
                self.lost_keyframe = Some(index);
            }
        }
        FrameStep { outcome, reused_previous, is_keyframe }
    }

    /// The keyframe, once found.
    pub fn keyframe(&self) -> Option<usize> {
        self.keyframe
    }

    /// Once a live track has gone `max_lost` + 1 frames without matching a
    /// detection of the frame's own, the first frame from there with a
    /// qualifying component of its own. Without the paper's repetition of
    /// the previous detections (which keeps a track alive for as long as
    /// nothing qualifies) the tracker would have deleted the track there,
    /// and a keyframe needs a lumen to measure. A fallback for a procedure
    /// whose keyframe never comes because its lumen stops qualifying after
    /// the cords and qualifies again only late.
    pub fn unseen_keyframe(&self) -> Option<usize> {
        self.unseen_keyframe
    }

    /// The frame at which a live track has gone `max_lost` + 1 frames without
    /// matching a detection of the frame's own: where the tracker, without
    /// the paper's repetition of the previous detections, would have deleted
    /// it, and the paper's rule would have given the keyframe. The last
    /// fallback, for a procedure whose lumen stops qualifying and never
    /// qualifies again (a healthy airway under a steep response, whose lumen
    /// is never dark enough): it has no [`Self::unseen_keyframe`]. The frame
    /// has no qualifying component, and step 2 measures it on the component
    /// that holds the darkest pixel.
    pub fn lost_keyframe(&self) -> Option<usize> {
        self.lost_keyframe
    }

    /// The paper's rule over a tracker that follows merges
    /// ([`IouTracker::following_merges`]): the first frame at which no such
    /// track remains. A fallback for a procedure whose paper track is taken
    /// over by the lumen beyond the cords and lives to the end.
    pub fn merge_keyframe(&self) -> Option<usize> {
        self.merge_keyframe
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: BoxXywh = BoxXywh::new(100, 100, 50, 50);

    fn shifted(dx: i64) -> BoxXywh {
        BoxXywh::new(A.x + dx, A.y, A.w, A.h)
    }

    #[test]
    fn iou_must_be_strictly_greater_than_threshold() {
        // A 10×10 box and a 10×15 box with the same origin: IoU = 100/150 = 0.666…
        // Threshold at exactly that value must not match.
        let a = BoxXywh::new(0, 0, 10, 10);
        let b = BoxXywh::new(0, 0, 10, 15);
        let iou = a.iou(&b);
        let mut t = IouTracker::new(TrackParams { iou_threshold: iou, max_lost: 25 });
        t.update(&[a]);
        t.update(&[b]);
        assert_eq!(t.tracks()[0].lost, 1);
        assert_eq!(t.tracks()[0].bbox, a);
        // With the paper's 0.5, IoU exactly 0.5 misses: 10×10 vs 10×20 → 100/200.
        let mut t = IouTracker::new(TrackParams::default());
        t.update(&[a]);
        t.update(&[BoxXywh::new(0, 0, 10, 20)]);
        assert_eq!(t.tracks()[0].lost, 1);
        t.update(&[BoxXywh::new(0, 0, 10, 19)]); // 100/190 > 0.5
        assert_eq!(t.tracks()[0].lost, 0);
    }

    #[test]
    fn track_is_deleted_on_the_26th_miss() {
        let mut t = IouTracker::new(TrackParams::default());
        t.update(&[A]);
        let far = BoxXywh::new(0, 0, 5, 5);
        for miss in 1..=25 {
            t.update(&[far]);
            assert_eq!(t.tracks().len(), 1, "alive after miss {miss}");
        }
        t.update(&[far]);
        assert!(t.tracks().is_empty(), "deleted on the 26th miss");
    }

    #[test]
    fn new_tracks_only_when_none_existed_at_frame_start() {
        let mut t = IouTracker::new(TrackParams::default());
        // First frame: every detection starts a track.
        t.update(&[A, BoxXywh::new(400, 400, 20, 20)]);
        assert_eq!(t.tracks().len(), 2);
        // Later, an unmatched detection starts nothing while tracks live.
        t.update(&[A, BoxXywh::new(0, 0, 30, 30)]);
        assert_eq!(t.tracks().len(), 2);
        assert_eq!(t.tracks()[0].lost, 0);
        assert_eq!(t.tracks()[1].lost, 1);
        // After the last track dies, the next frame starts a new one.
        let mut t = IouTracker::new(TrackParams { iou_threshold: 0.5, max_lost: 0 });
        t.update(&[A]);
        let out = t.update(&[BoxXywh::new(0, 0, 30, 30)]); // miss: lost 1 > 0 → deleted, and no new track this frame
        assert!(out.track.is_none());
        let out = t.update(&[BoxXywh::new(0, 0, 30, 30)]);
        assert_eq!(out.track.map(|tr| tr.id), Some(1));
    }

    #[test]
    fn tracks_pick_best_remaining_detection_in_creation_order() {
        let mut t = IouTracker::new(TrackParams::default());
        t.update(&[A, shifted(300)]);
        // Detection order reversed: each track still takes its own box.
        let out = t.update(&[shifted(305), shifted(4)]);
        assert_eq!(t.tracks()[0].bbox, shifted(4));
        assert_eq!(t.tracks()[1].bbox, shifted(305));
        assert!(out.iou > 0.8);
    }

    #[test]
    fn empty_detections_count_as_misses() {
        let mut t = IouTracker::new(TrackParams::default());
        t.update(&[A]);
        let out = t.update(&[]);
        assert_eq!(out.track.map(|tr| tr.lost), Some(1));
        assert_eq!(out.iou, 0.0);
    }

    #[test]
    fn frame_without_detections_repeats_previous_outcome() {
        // Matched, then two frames without qualifying components: both reuse A and match.
        let mut k = KeyframeSelector::new(TrackParams::default());
        k.push(0, &[A]);
        let s = k.push(1, &[]);
        assert!(s.reused_previous);
        assert_eq!(s.outcome.track.map(|t| t.lost), Some(0));
        // A missing detection, then empty frames: each repeats the miss.
        let mut k = KeyframeSelector::new(TrackParams::default());
        k.push(0, &[A]);
        k.push(1, &[shifted(40)]); // IoU 10/90: miss, lost 1
        let s = k.push(2, &[]);
        assert!(s.reused_previous);
        assert_eq!(s.outcome.track.map(|t| t.lost), Some(2));
    }

    #[test]
    fn keyframe_is_first_frame_without_track_after_one_existed() {
        let mut k = KeyframeSelector::new(TrackParams::default());
        // Frames 0–2: nothing at all; no track yet, so no keyframe.
        for i in 0..3 {
            assert!(!k.push(i, &[]).is_keyframe);
        }
        // Frames 3–9: the lumen is tracked.
        for i in 3..10 {
            k.push(i, &[shifted(i as i64)]);
        }
        // From frame 10 the box jumps away (the stenosis fills the view): 26 misses.
        let mut kf = None;
        for i in 10..60 {
            if k.push(i, &[BoxXywh::new(0, 0, 400, 300)]).is_keyframe {
                kf = Some(i);
            }
        }
        assert_eq!(kf, Some(35), "26 frames after the last match at frame 9");
        assert_eq!(k.keyframe(), Some(35));
    }

    /// A track kept alive only by repeated detections: no keyframe by the
    /// paper's rule, and as the fallback the first frame with a lumen of its
    /// own once it has gone 26 frames without one; a track that keeps
    /// matching its own detections has none.
    #[test]
    fn a_track_living_on_repeated_detections_gives_the_unseen_keyframe() {
        let mut k = KeyframeSelector::new(TrackParams::default());
        for i in 0..10 {
            k.push(i, &[shifted(i as i64)]);
        }
        // Nothing qualifies from frame 10 to 79: frame 9's box is repeated.
        for i in 10..80 {
            assert!(k.push(i, &[]).reused_previous);
        }
        assert_eq!((k.keyframe(), k.unseen_keyframe()), (None, None), "no lumen of its own");
        assert_eq!(k.lost_keyframe(), Some(35), "dropped 26 frames after the match at 9");
        // A lumen of its own again at 80, elsewhere: the paper's track lives on.
        k.push(80, &[BoxXywh::new(0, 0, 20, 20)]);
        assert_eq!((k.keyframe(), k.unseen_keyframe()), (None, Some(80)));
        // A miss of its own resets nothing, a match of its own does.
        let mut k = KeyframeSelector::new(TrackParams::default());
        k.push(0, &[A]);
        for i in 1..20 {
            k.push(i, &[]);
        }
        k.push(20, &[A]);
        for i in 21..46 {
            k.push(i, &[]);
        }
        k.push(46, &[A]);
        assert_eq!(k.unseen_keyframe(), None, "matched 26 frames after the match at 20");
        assert_eq!(k.lost_keyframe(), None);
        for i in 47..73 {
            k.push(i, &[]);
        }
        k.push(73, &[A]);
        assert_eq!((k.unseen_keyframe(), k.lost_keyframe()), (Some(73), Some(72)));
        // Tracked to the end: neither.
        let mut k = KeyframeSelector::new(TrackParams::default());
        for i in 0..100 {
            k.push(i, &[A]);
        }
        assert_eq!((k.keyframe(), k.unseen_keyframe(), k.merge_keyframe()), (None, None, None));
        assert_eq!(k.lost_keyframe(), None);
    }

    /// The lumen beyond the cords is tracked from the start, the opening
    /// between the cords darkens around it and is passed: the paper's track
    /// follows the lumen to the end, the merge-following one moves to the
    /// opening and is deleted on the 26th frame after the opening has gone.
    #[test]
    fn a_track_taken_over_by_the_lumen_beyond_gives_the_merge_keyframe() {
        let opening = BoxXywh::new(80, 80, 100, 100); // holds A
        assert!(opening.holds_box(&A) && !A.holds_box(&opening));
        // The opening as a component of its own beside the lumen inside it.
        let mut k = KeyframeSelector::new(TrackParams::default());
        for i in 0..100 {
            let dets = if (10..20).contains(&i) { vec![opening, A] } else { vec![A] };
            k.push(i, &dets);
        }
        assert_eq!((k.keyframe(), k.unseen_keyframe()), (None, None));
        assert_eq!(k.merge_keyframe(), Some(45), "missed from 20, deleted on the 26th miss");
        // The lumen merged into the opening (one component), then alone again
        // within max_lost frames: the paper's stale box is taken over.
        let mut k = KeyframeSelector::new(TrackParams::default());
        for i in 0..100 {
            k.push(i, &[if (3..22).contains(&i) { opening } else { A }]);
        }
        assert_eq!(k.keyframe(), None, "re-found at 22 after 19 misses");
        assert_eq!(k.merge_keyframe(), Some(47));
        // One frame whose dark region holds the lumen (under-exposed) moves nothing.
        let mut k = KeyframeSelector::new(TrackParams::default());
        for i in 0..100 {
            k.push(i, &[if i == 30 { opening } else { A }]);
        }
        assert_eq!((k.keyframe(), k.merge_keyframe()), (None, None));
        // A lumen that grows steadily stays one track in both.
        let mut k = KeyframeSelector::new(TrackParams::default());
        for i in 0..60_i64 {
            k.push(i as usize, &[BoxXywh::new(100 - i, 100 - i, 50 + 2 * i, 50 + 2 * i)]);
        }
        assert_eq!((k.keyframe(), k.merge_keyframe()), (None, None));
    }

    #[test]
    fn sequence_that_never_tracks_has_no_keyframe() {
        let mut k = KeyframeSelector::new(TrackParams::default());
        for i in 0..100 {
            k.push(i, &[]);
        }
        assert_eq!(k.keyframe(), None);
    }
}
