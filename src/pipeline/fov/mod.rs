//! The scope's field-of-view mask (METHOD step 1.2).
//!
//! Real scopes show a black or dark grey border, or dark corners, around a
//! circular, octagonal or rounded-rectangular image. Pixels outside the field
//! of view are never foreground, and the stretch and darkest pixel are taken
//! inside it only. On frames with no border the mask is the whole frame, so
//! every rule reduces exactly to the paper's.
//!
//! A mask is stored as runs of columns per row, so it may take any shape: the
//! detected ones are convex, a polygon or PNG mask given by hand need not be.

mod detect;
mod edge;
mod morph;
mod shape;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::frame::BoxXywh;

pub use detect::{DETECTOR_VERSION, detect};
pub use shape::fit_circle;

/// The shape a mask was drawn from or recognised as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FovKind {
    /// No border: the whole frame.
    Full,
    Circle,
    Octagon,
    RoundedRect,
    /// A polygon given by hand (`--fov polygon:…`).
    Polygon,
    /// A mask image given by hand (`--fov mask:PNG`).
    Mask,
}

/// A field-of-view mask: for each row, the runs of columns `[x0, x1)` inside it.
#[derive(Clone, Debug, PartialEq)]
pub struct FovMask {
    pub kind: FovKind,
    pub width: usize,
    pub height: usize,
    /// How strongly the frames support this mask, in [0, 1]; see [`FovReport::confidence`].
    pub confidence: f64,
    /// Runs of every row, rows in order, runs ascending and disjoint within a row.
    runs: Vec<(u32, u32)>,
    /// Row `y`'s runs are `runs[rows[y]..rows[y + 1]]`.
    rows: Vec<usize>,
}

/// How the user asks for the mask:
/// `--fov auto|none|circle:cx,cy,r|polygon:x1,y1,x2,y2,…|mask:PNG`.
#[derive(Clone, Debug, PartialEq)]
pub enum FovSpec {
    Auto,
    None,
    Circle {
        cx: f64,
        cy: f64,
        r: f64,
    },
    /// Vertices in pixel-centre coordinates, in order; the polygon need not be convex.
    Polygon(Vec<(f64, f64)>),
    /// A PNG of the frame's size: pixels brighter than mid-gray are inside.
    /// Reading the file is the caller's (see `workflow::keyframe::field_of_view`).
    Mask(PathBuf),
}

/// Below this confidence the mask is reported as uncertain, with the ways to give it by hand.
pub const LOW_CONFIDENCE: f64 = 0.5;

/// What to tell the user about a low-confidence mask.
pub const GIVE_BY_HAND: &str = "give the field of view by hand with --fov circle:cx,cy,r, \
--fov polygon:x1,y1,x2,y2,… or --fov mask:PNG (or --fov none for the whole frame)";

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FovError {
    #[error(
        "invalid field-of-view spec '{0}': expected auto, none, circle:cx,cy,r, \
         polygon:x1,y1,x2,y2,x3,y3[,…] or mask:FILE.png"
    )]
    BadSpec(String),
    #[error(
        "field-of-view circle (cx {cx}, cy {cy}, r {r}) does not overlap the {width}x{height} frame"
    )]
    Empty { cx: f64, cy: f64, r: f64, width: usize, height: usize },
    #[error("the field-of-view {what} covers no pixel of the {width}x{height} frame")]
    EmptyShape { what: &'static str, width: usize, height: usize },
    #[error("no frames to detect the field of view from")]
    NoFrames,
    #[error("frame of {got_w}x{got_h} does not match the field-of-view mask of {want_w}x{want_h}")]
    SizeMismatch { got_w: usize, got_h: usize, want_w: usize, want_h: usize },
    #[error("the field-of-view mask {} must be read from its file before use", .0.display())]
    MaskNotRead(PathBuf),
    #[error("the stored field-of-view mask is not valid: {0}")]
    BadStored(String),
}

/// A mask written out (the app's sidecar keeps the detected one): each row's
/// runs of columns `[x0, x1)`, rows from the top.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredMask {
    pub kind: FovKind,
    pub width: usize,
    pub height: usize,
    pub confidence: f64,
    pub rows: Vec<Vec<[u32; 2]>>,
}

fn parse_numbers(rest: &str) -> Option<Vec<f64>> {
    rest.split(',')
        .map(|t| t.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<Vec<f64>>>()
}

impl std::str::FromStr for FovSpec {
    type Err = FovError;
    fn from_str(s: &str) -> Result<Self, FovError> {
        let bad = || FovError::BadSpec(s.to_string());
        match s {
            "auto" => return Ok(Self::Auto),
            "none" | "full" => return Ok(Self::None),
            _ => {}
        }
        if let Some(rest) = s.strip_prefix("circle:") {
            return match parse_numbers(rest).ok_or_else(bad)?.as_slice() {
                [cx, cy, r] if *r > 0.0 => Ok(Self::Circle { cx: *cx, cy: *cy, r: *r }),
                _ => Err(bad()),
            };
        }
        if let Some(rest) = s.strip_prefix("polygon:") {
            let v = parse_numbers(rest).ok_or_else(bad)?;
            if v.len() < 6 || v.len() % 2 != 0 {
                return Err(bad());
            }
            return Ok(Self::Polygon(v.chunks_exact(2).map(|p| (p[0], p[1])).collect()));
        }
        match s.strip_prefix("mask:") {
            Some(path) if !path.is_empty() => Ok(Self::Mask(PathBuf::from(path))),
            _ => Err(bad()),
        }
    }
}

/// The spec as the user writes it, so that `parse(to_string(spec)) == spec`.
impl std::fmt::Display for FovSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Auto => f.write_str("auto"),
            Self::None => f.write_str("none"),
            Self::Circle { cx, cy, r } => write!(f, "circle:{cx},{cy},{r}"),
            Self::Polygon(pts) => {
                f.write_str("polygon:")?;
                for (i, (x, y)) in pts.iter().enumerate() {
                    write!(f, "{}{x},{y}", if i == 0 { "" } else { "," })?;
                }
                Ok(())
            }
            Self::Mask(path) => write!(f, "mask:{}", path.display()),
        }
    }
}

/// The JSON form of a mask: `{"kind", "bbox": [x,y,w,h], "area_px", "confidence"}`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FovReport {
    pub kind: FovKind,
    pub bbox: BoxXywh,
    pub area_px: u64,
    /// How strongly the frames support the mask, in [0, 1]. For a detected
    /// border it is the product of three scores, each 1 when the evidence is
    /// clear: the fraction of the view's edge (off the frame's edge) where a
    /// sharp step from the view down to the border is found (full from 80 %),
    /// the step's contrast (full from 24 gray levels), and how much of the
    /// outside is flat border or bright overlay rather than image (full from
    /// 95 %). For the whole frame it is 1 minus the best border candidate's
    /// score (1 when the frame's corners are not dark at all). A mask given by
    /// hand has confidence 1. Below 0.5 the mask is reported as uncertain.
    pub confidence: f64,
}

impl FovMask {
    /// Builds a mask from each row's runs.
    fn from_rows(
        kind: FovKind,
        width: usize,
        height: usize,
        mut row: impl FnMut(usize, &mut Vec<(u32, u32)>),
    ) -> Self {
        let mut runs = Vec::new();
        let mut rows = Vec::with_capacity(height + 1);
        for y in 0..height {
            rows.push(runs.len());
            row(y, &mut runs);
        }
        rows.push(runs.len());
        Self { kind, width, height, confidence: 1.0, runs, rows }
    }

    /// The mask written out.
    pub fn stored(&self) -> StoredMask {
        StoredMask {
            kind: self.kind,
            width: self.width,
            height: self.height,
            confidence: self.confidence,
            rows: (0..self.height)
                .map(|y| self.row(y).iter().map(|&(a, b)| [a, b]).collect())
                .collect(),
        }
    }

    /// The mask a [`StoredMask`] describes.
    ///
    /// # Errors
    /// [`FovError::BadStored`] when its rows do not match its height, a run is
    /// empty, out of order or past the width, the confidence is outside [0, 1],
    /// or no pixel is inside.
    pub fn from_stored(s: &StoredMask) -> Result<Self, FovError> {
        let bad = |what: String| Err(FovError::BadStored(what));
        if s.rows.len() != s.height {
            return bad(format!("{} rows for a height of {}", s.rows.len(), s.height));
        }
        if s.width == 0 || s.width > u32::MAX as usize {
            return bad(format!("width {}", s.width));
        }
        if !(0.0..=1.0).contains(&s.confidence) {
            return bad(format!("confidence {} is outside [0, 1]", s.confidence));
        }
        for (y, row) in s.rows.iter().enumerate() {
            let mut end = 0;
            for &[a, b] in row {
                if a < end || b <= a || b as usize > s.width {
                    return bad(format!(
                        "row {y}: run [{a}, {b}) is empty, out of order or past the width"
                    ));
                }
                end = b;
            }
        }
        let mut mask = Self::from_rows(s.kind, s.width, s.height, |y, out| {
            out.extend(s.rows[y].iter().map(|&[a, b]| (a, b)));
        });
        if mask.area_px() == 0 {
            return bad("no pixel is inside".into());
        }
        mask.confidence = s.confidence;
        Ok(mask)
    }

    /// A mask with one span `[x0, x1)` per row (empty when x1 ≤ x0).
    fn from_spans(kind: FovKind, width: usize, height: usize, spans: &[(u32, u32)]) -> Self {
        Self::from_rows(kind, width, height, |y, out| {
            if let Some(&(a, b)) = spans.get(y).filter(|s| s.1 > s.0) {
                out.push((a, b));
            }
        })
    }

    /// The whole frame.
    pub fn full(width: usize, height: usize) -> Self {
        Self::from_rows(FovKind::Full, width, height, |_, out| {
            if width > 0 {
                out.push((0, width as u32));
            }
        })
    }

    /// The pixels where `inside[y·width + x]` holds.
    pub fn from_bitmap(kind: FovKind, width: usize, height: usize, inside: &[bool]) -> Self {
        Self::from_rows(kind, width, height, |y, out| {
            let row = inside.get(y * width..(y + 1) * width).unwrap_or(&[]);
            let mut x = 0;
            while x < row.len() {
                if row[x] {
                    let x0 = x;
                    while x < row.len() && row[x] {
                        x += 1;
                    }
                    out.push((x0 as u32, x as u32));
                } else {
                    x += 1;
                }
            }
        })
    }

    /// A disc of centre (cx, cy) and radius r, in pixel-centre coordinates:
    /// pixel (x, y) is inside when (x − cx)² + (y − cy)² ≤ r².
    ///
    /// # Errors
    /// [`FovError::Empty`] when the disc covers no pixel of the frame.
    pub fn circle(width: usize, height: usize, cx: f64, cy: f64, r: f64) -> Result<Self, FovError> {
        let mask = Self::from_rows(FovKind::Circle, width, height, |y, out| {
            let dy = y as f64 - cy;
            let q = r * r - dy * dy;
            if q < 0.0 {
                return;
            }
            let half = q.sqrt();
            let x0 = (cx - half).ceil().max(0.0);
            let x1 = ((cx + half).floor() + 1.0).min(width as f64);
            if x1 > x0 {
                out.push((x0 as u32, x1 as u32));
            }
        });
        if mask.area_px() == 0 {
            return Err(FovError::Empty { cx, cy, r, width, height });
        }
        Ok(mask)
    }

    /// A polygon, filled by the even-odd rule at pixel centres.
    ///
    /// # Errors
    /// [`FovError::EmptyShape`] when it covers no pixel of the frame.
    pub fn polygon(width: usize, height: usize, pts: &[(f64, f64)]) -> Result<Self, FovError> {
        let mask = Self::from_rows(FovKind::Polygon, width, height, |y, out| {
            shape::polygon_row(pts, y as f64, width, out);
        });
        if mask.area_px() == 0 {
            return Err(FovError::EmptyShape { what: "polygon", width, height });
        }
        Ok(mask)
    }

    /// Builds the mask the user asked for; `Auto` needs frames, see [`detect`].
    ///
    /// # Errors
    /// Empty shapes, no frames for `Auto`, and [`FovError::MaskNotRead`] for
    /// `Mask`, whose file the caller reads and hands to [`FovMask::from_bitmap`].
    pub fn from_spec(
        spec: &FovSpec,
        width: usize,
        height: usize,
        frames: &[super::frame::GrayPlane],
    ) -> Result<Self, FovError> {
        match spec {
            FovSpec::None => Ok(Self::full(width, height)),
            FovSpec::Circle { cx, cy, r } => Self::circle(width, height, *cx, *cy, *r),
            FovSpec::Polygon(pts) => Self::polygon(width, height, pts),
            FovSpec::Mask(path) => Err(FovError::MaskNotRead(path.clone())),
            FovSpec::Auto => detect(frames),
        }
    }

    /// The runs `[x0, x1)` inside the mask on row `y` (none outside the frame).
    pub fn row(&self, y: usize) -> &[(u32, u32)] {
        match (self.rows.get(y), self.rows.get(y + 1)) {
            (Some(&a), Some(&b)) => self.runs.get(a..b).unwrap_or(&[]),
            _ => &[],
        }
    }

    /// The columns inside the mask on row `y`, ascending.
    pub fn xs(&self, y: usize) -> impl Iterator<Item = usize> + '_ {
        self.row(y).iter().flat_map(|&(a, b)| a as usize..b as usize)
    }

    /// One flag per pixel, row-major: inside the mask or not.
    pub fn to_bitmap(&self) -> Vec<bool> {
        let mut bits = vec![false; self.width * self.height];
        for y in 0..self.height {
            for x in self.xs(y) {
                bits[y * self.width + x] = true;
            }
        }
        bits
    }

    pub fn contains(&self, x: usize, y: usize) -> bool {
        self.row(y).iter().any(|&(a, b)| a as usize <= x && x < b as usize)
    }

    pub fn area_px(&self) -> u64 {
        self.runs.iter().map(|&(a, b)| u64::from(b.saturating_sub(a))).sum()
    }

    /// The smallest box that holds the mask.
    pub fn bbox(&self) -> BoxXywh {
        let filled: Vec<usize> = (0..self.height).filter(|&y| !self.row(y).is_empty()).collect();
        let (Some(&first), Some(&last)) = (filled.first(), filled.last()) else {
            return BoxXywh::new(0, 0, 0, 0);
        };
        let x0 = self.runs.iter().map(|r| r.0).min().unwrap_or(0);
        let x1 = self.runs.iter().map(|r| r.1).max().unwrap_or(0);
        BoxXywh::new(i64::from(x0), first as i64, i64::from(x1 - x0), (last - first + 1) as i64)
    }

    pub fn report(&self) -> FovReport {
        FovReport {
            kind: self.kind,
            bbox: self.bbox(),
            area_px: self.area_px(),
            confidence: (self.confidence * 1000.0).round() / 1000.0,
        }
    }

    /// The shape and confidence as shown to the user: "Circle, confidence 0.93".
    pub fn summary(&self) -> String {
        format!("{:?}, confidence {:.2}", self.kind, self.confidence)
    }

    /// True when the mask is too uncertain to use without telling the user.
    pub fn is_low_confidence(&self) -> bool {
        self.confidence < LOW_CONFIDENCE
    }

    /// Checks that a frame has the mask's size.
    pub fn check_size(&self, width: usize, height: usize) -> Result<(), FovError> {
        if width == self.width && height == self.height {
            Ok(())
        } else {
            Err(FovError::SizeMismatch {
                got_w: width,
                got_h: height,
                want_w: self.width,
                want_h: self.height,
            })
        }
    }

    /// Intersection over union with another mask (for accuracy checks).
    pub fn iou(&self, other: &FovMask) -> f64 {
        let (mut inter, mut union) = (0u64, 0u64);
        for y in 0..self.height.max(other.height) {
            let (ra, rb) = (self.row(y), other.row(y));
            let la: u64 = ra.iter().map(|r| u64::from(r.1 - r.0)).sum();
            let lb: u64 = rb.iter().map(|r| u64::from(r.1 - r.0)).sum();
            let mut li = 0u64;
            for a in ra {
                for b in rb {
                    li += u64::from(a.1.min(b.1).saturating_sub(a.0.max(b.0)));
                }
            }
            inter += li;
            union += la + lb - li;
        }
        if union == 0 { 1.0 } else { inter as f64 / union as f64 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stored_mask_reads_back_and_a_bad_one_is_refused() {
        let mut m = FovMask::polygon(30, 20, &[(2.0, 1.0), (27.0, 3.0), (15.0, 18.0)]).unwrap();
        m.confidence = 0.75;
        let s = m.stored();
        assert_eq!(FovMask::from_stored(&s).unwrap(), m);
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<StoredMask>(&json).unwrap(), s);
        let broken = |f: &dyn Fn(&mut StoredMask)| {
            let mut b = s.clone();
            f(&mut b);
            FovMask::from_stored(&b).unwrap_err().to_string()
        };
        assert!(broken(&|b| b.rows.pop().map_or((), drop)).contains("rows"));
        assert!(broken(&|b| b.rows[10] = vec![[5, 9], [8, 12]]).contains("row 10"));
        assert!(broken(&|b| b.rows[10] = vec![[25, 31]]).contains("past the width"));
        assert!(broken(&|b| b.confidence = 1.5).contains("confidence"));
        assert!(broken(&|b| b.rows.iter_mut().for_each(Vec::clear)).contains("no pixel"));
    }

    #[test]
    fn spec_parses_and_rejects() {
        assert_eq!("auto".parse::<FovSpec>().unwrap(), FovSpec::Auto);
        assert_eq!("none".parse::<FovSpec>().unwrap(), FovSpec::None);
        assert_eq!(
            "circle:10,20,30".parse::<FovSpec>().unwrap(),
            FovSpec::Circle { cx: 10.0, cy: 20.0, r: 30.0 }
        );
        assert_eq!(
            "polygon:0,0, 10,0,5,8".parse::<FovSpec>().unwrap(),
            FovSpec::Polygon(vec![(0.0, 0.0), (10.0, 0.0), (5.0, 8.0)])
        );
        assert_eq!("mask:m.png".parse::<FovSpec>().unwrap(), FovSpec::Mask("m.png".into()));
        for text in ["auto", "none", "circle:1.5,2,30", "polygon:0,0,10,0,5,8.25", "mask:a b.png"] {
            assert_eq!(text.parse::<FovSpec>().unwrap().to_string(), text);
        }
        for bad in [
            "circle:10,20",
            "circle:1,2,-3",
            "circle:1,2,nan",
            "square",
            "polygon:0,0,1,1",
            "polygon:0,0,1,1,2",
            "polygon:0,0,1,x,2,2",
            "mask:",
        ] {
            assert!(bad.parse::<FovSpec>().is_err(), "{bad}");
        }
    }

    #[test]
    fn circle_mask_area_is_close_to_pi_r_squared() {
        let m = FovMask::circle(400, 400, 199.5, 199.5, 150.0).unwrap();
        let ideal = std::f64::consts::PI * 150.0 * 150.0;
        assert!((m.area_px() as f64 - ideal).abs() / ideal < 0.005);
        assert_eq!(m.report().bbox, BoxXywh::new(50, 50, 300, 300));
        assert!(FovMask::circle(10, 10, -50.0, -50.0, 5.0).is_err());
    }

    #[test]
    fn non_convex_polygon_has_two_runs_per_row() {
        // A "U": two prongs joined at the bottom.
        let u = [(0.0, 0.0), (3.0, 0.0), (3.0, 6.0), (6.0, 6.0), (6.0, 0.0), (9.0, 0.0)];
        let u: Vec<(f64, f64)> = u.into_iter().chain([(9.0, 9.0), (0.0, 9.0)]).collect();
        let m = FovMask::polygon(12, 12, &u).unwrap();
        assert_eq!(m.kind, FovKind::Polygon);
        assert_eq!(m.row(2).len(), 2, "{:?}", m.row(2));
        assert!(m.contains(1, 2) && !m.contains(4, 2) && m.contains(7, 2));
        assert_eq!(m.row(8).len(), 1);
        assert!(m.row(11).is_empty());
        assert!(FovMask::polygon(12, 12, &[(20.0, 20.0), (30.0, 20.0), (25.0, 30.0)]).is_err());
    }

    #[test]
    fn bitmap_round_trips_and_iou_counts_runs() {
        let (w, h) = (8, 3);
        let bits: Vec<bool> = (0..w * h).map(|i| (i % w) % 3 != 1).collect();
        let m = FovMask::from_bitmap(FovKind::Mask, w, h, &bits);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(m.contains(x, y), bits[y * w + x]);
            }
            assert_eq!(m.xs(y).count(), bits[y * w..(y + 1) * w].iter().filter(|b| **b).count());
        }
        let full = FovMask::full(w, h);
        let iou = m.iou(&full);
        assert!((iou - m.area_px() as f64 / (w * h) as f64).abs() < 1e-12);
        assert_eq!(m.iou(&m), 1.0);
    }

    #[test]
    fn mask_spec_needs_its_file_read_first() {
        let e = FovMask::from_spec(&FovSpec::Mask("m.png".into()), 4, 4, &[]).unwrap_err();
        assert!(e.to_string().contains("m.png"), "{e}");
    }
}
