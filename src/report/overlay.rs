//! The keyframe with the lumen overlay: the lumen mask tinted, the detection
//! box, the darkest pixel and the field-of-view border.

use crate::pipeline::fov::FovMask;
use crate::pipeline::frame::{BoxXywh, RgbFrame};
use crate::pipeline::label::Run;

/// What to draw over a frame.
pub struct Overlay<'a> {
    pub lumen: &'a [Run],
    pub detection: Option<BoxXywh>,
    /// The tracker's box (magenta).
    pub track: Option<BoxXywh>,
    pub darkest: Option<(i64, i64)>,
    pub fov: Option<&'a FovMask>,
}

fn blend(p: [u8; 3], c: [u8; 3], a: f32) -> [u8; 3] {
    [0, 1, 2].map(|k| (f32::from(p[k]) * (1.0 - a) + f32::from(c[k]) * a).round() as u8)
}

/// Draws a box outline.
fn outline(f: &mut RgbFrame, b: BoxXywh, c: [u8; 3]) {
    let (x0, y0) = (b.x.max(0) as usize, b.y.max(0) as usize);
    let (x1, y1) = ((b.x + b.w - 1).max(0) as usize, (b.y + b.h - 1).max(0) as usize);
    for x in x0..=x1 {
        f.set(x, y0, c);
        f.set(x, y1, c);
    }
    for y in y0..=y1 {
        f.set(x0, y, c);
        f.set(x1, y, c);
    }
}

/// Draws the overlay on a copy of `frame`.
pub fn draw(frame: &RgbFrame, o: &Overlay<'_>) -> RgbFrame {
    let mut f = frame.clone();
    for r in o.lumen {
        for x in r.x0..r.x1 {
            let (x, y) = (x as usize, r.y as usize);
            if let Some(p) = f.get(x, y) {
                f.set(x, y, blend(p, [0, 200, 255], 0.45));
            }
        }
    }
    if let Some(fov) = o.fov {
        for y in 0..f.height {
            for &(a, b) in fov.row(y) {
                f.set(a as usize, y, [255, 255, 255]);
                f.set(b as usize - 1, y, [255, 255, 255]);
            }
        }
    }
    for (b, c) in [(o.track, [255, 0, 255]), (o.detection, [255, 220, 0])] {
        if let Some(b) = b {
            outline(&mut f, b, c);
        }
    }
    if let Some((dx, dy)) = o.darkest {
        for d in -4i64..=4 {
            for (x, y) in [(dx + d, dy), (dx, dy + d)] {
                if x >= 0 && y >= 0 {
                    f.set(x as usize, y as usize, [255, 40, 40]);
                }
            }
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_each_layer() {
        let f = RgbFrame::filled(40, 30, [100, 100, 100]);
        let runs = [Run { y: 10, x0: 5, x1: 15 }];
        let out = draw(
            &f,
            &Overlay {
                lumen: &runs,
                detection: Some(BoxXywh::new(20, 5, 10, 10)),
                track: None,
                darkest: Some((30, 20)),
                fov: None,
            },
        );
        assert_ne!(out.get(7, 10), f.get(7, 10), "lumen tinted");
        assert_eq!(out.get(20, 5), Some([255, 220, 0]), "box corner");
        assert_eq!(out.get(30, 20), Some([255, 40, 40]), "darkest marker");
        assert_eq!(out.get(2, 2), f.get(2, 2), "elsewhere untouched");
    }
}
