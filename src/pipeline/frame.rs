//! Frame types shared by every stage: an RGB frame, a grayscale plane and boxes.
//!
//! The pipeline owns its image types so that no stage depends on a codec crate.

use serde::{Deserialize, Serialize};

/// An 8-bit RGB frame, row-major, 3 bytes per pixel, no padding.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RgbFrame {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl RgbFrame {
    /// The frame turned clockwise by `quarter_turns` × 90° (as a player shows a
    /// video whose container says it is rotated).
    pub fn rotated_cw(&self, quarter_turns: u32) -> RgbFrame {
        let (w, h) = (self.width, self.height);
        let turns = quarter_turns % 4;
        if turns == 0 {
            return self.clone();
        }
        let (ow, oh) = if turns == 2 { (w, h) } else { (h, w) };
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let (ox, oy) = match turns {
                    1 => (h - 1 - y, x),
                    2 => (w - 1 - x, h - 1 - y),
                    _ => (y, w - 1 - x),
                };
                let (src, dst) = ((y * w + x) * 3, (oy * ow + ox) * 3);
                if let (Some(s), Some(d)) =
                    (self.data.get(src..src + 3), data.get_mut(dst..dst + 3))
                {
                    d.copy_from_slice(s);
                }
            }
        }
        RgbFrame { width: ow, height: oh, data }
    }

    /// A frame of the given size filled with one colour.
    pub fn filled(width: usize, height: usize, rgb: [u8; 3]) -> Self {
        let mut data = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            data.extend_from_slice(&rgb);
        }
        Self { width, height, data }
    }

    /// Wraps raw RGB bytes, or `None` when the length does not match the size.
    pub fn from_raw(width: usize, height: usize, data: Vec<u8>) -> Option<Self> {
        (data.len() == width * height * 3).then_some(Self { width, height, data })
    }

    /// The pixel at (x, y), or `None` outside the frame.
    pub fn get(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y * self.width + x) * 3;
        let p = self.data.get(i..i + 3)?;
        Some([p[0], p[1], p[2]])
    }

    /// Sets the pixel at (x, y); ignored outside the frame.
    pub fn set(&mut self, x: usize, y: usize, rgb: [u8; 3]) {
        if x < self.width && y < self.height {
            let i = (y * self.width + x) * 3;
            if let Some(p) = self.data.get_mut(i..i + 3) {
                p.copy_from_slice(&rgb);
            }
        }
    }
}

/// An 8-bit single-channel plane, row-major.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GrayPlane {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

/// An axis-aligned box in pixels, OpenCV-style: (x, y) is the top-left pixel and
/// `w`, `h` count pixels, so the last pixel column is `x + w - 1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "[i64; 4]", from = "[i64; 4]")]
pub struct BoxXywh {
    pub x: i64,
    pub y: i64,
    pub w: i64,
    pub h: i64,
}

impl BoxXywh {
    pub const fn new(x: i64, y: i64, w: i64, h: i64) -> Self {
        Self { x, y, w, h }
    }

    /// The paper's containment test for the darkest pixel: x ≤ px ≤ x+w and
    /// y ≤ py ≤ y+h, inclusive at the far edge (METHOD step 1.5).
    pub fn holds_point(&self, px: i64, py: i64) -> bool {
        self.x <= px && px <= self.x + self.w && self.y <= py && py <= self.y + self.h
    }

    /// Whether `inner` lies wholly inside this box (edges may touch).
    pub fn holds_box(&self, inner: &BoxXywh) -> bool {
        self.x <= inner.x
            && self.y <= inner.y
            && inner.x + inner.w <= self.x + self.w
            && inner.y + inner.h <= self.y + self.h
    }

    /// Intersection over union of the boxes as (x0, y0, x0+w, y0+h) corners,
    /// 0 when they do not overlap (motrackers' convention, METHOD step 1.7).
    pub fn iou(&self, other: &BoxXywh) -> f64 {
        let (ax1, ay1) = (self.x + self.w, self.y + self.h);
        let (bx1, by1) = (other.x + other.w, other.y + other.h);
        let left = self.x.max(other.x);
        let top = self.y.max(other.y);
        let right = ax1.min(bx1);
        let bottom = ay1.min(by1);
        if right < left || bottom < top {
            return 0.0;
        }
        let inter = ((right - left) * (bottom - top)) as f64;
        let union = (self.w * self.h + other.w * other.h) as f64 - inter;
        if union <= 0.0 { 0.0 } else { inter / union }
    }
}

impl From<BoxXywh> for [i64; 4] {
    fn from(b: BoxXywh) -> Self {
        [b.x, b.y, b.w, b.h]
    }
}

impl From<[i64; 4]> for BoxXywh {
    fn from(a: [i64; 4]) -> Self {
        Self::new(a[0], a[1], a[2], a[3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_identical_boxes_is_one() {
        let b = BoxXywh::new(3, 4, 10, 20);
        assert!((b.iou(&b) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn iou_uses_corner_convention_without_plus_one() {
        // Two 10x10 boxes shifted by 5 px: intersection 5*10 = 50, union 150.
        let a = BoxXywh::new(0, 0, 10, 10);
        let b = BoxXywh::new(5, 0, 10, 10);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-12);
        // Touching boxes share an edge of zero area.
        let c = BoxXywh::new(10, 0, 10, 10);
        assert_eq!(a.iou(&c), 0.0);
        let far = BoxXywh::new(50, 50, 2, 2);
        assert_eq!(a.iou(&far), 0.0);
    }

    #[test]
    fn darkest_pixel_box_rule_is_inclusive_at_far_edge() {
        let b = BoxXywh::new(10, 20, 5, 5);
        assert!(b.holds_point(10, 20));
        assert!(b.holds_point(15, 25)); // x + w, y + h: one past the last pixel, still inside
        assert!(!b.holds_point(16, 25));
        assert!(!b.holds_point(9, 22));
    }

    #[test]
    fn rgb_frame_rejects_wrong_length() {
        assert!(RgbFrame::from_raw(2, 2, vec![0; 11]).is_none());
        assert!(RgbFrame::from_raw(2, 2, vec![0; 12]).is_some());
    }
}
