//! Frames as real scopes and video processors draw them, for the field-of-view
//! tests: circular, octagonal (cut corners of any size), rounded-rectangle views,
//! circles cut by the frame's edge, views that fill the frame but the corners;
//! black or dark gray borders with noise, soft edges, text, scale bars, icons and
//! timestamps (some touching the view), thin frame lines; a vignetted periphery
//! and a dark lumen that may touch the view's edge.
//!
//! This drawing code is the tests' own: it shares nothing with the detector.

use stenoscope::pipeline::fov::{FovKind, FovMask};
use stenoscope::pipeline::frame::RgbFrame;

/// The project's SplitMix64 (`synth::noise::Rng`) with a seeding of this file's own.
pub struct Rng(stenoscope::synth::noise::Rng);

impl Rng {
    pub fn new(seed: u64) -> Self {
        let state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
        Self(stenoscope::synth::noise::Rng::from_state(state))
    }
    pub fn next(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    /// A standard normal sample (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.range(1e-12, 1.0);
        let v = self.range(0.0, 1.0);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// The view's outline.
#[derive(Clone, Copy, Debug)]
pub enum Shape {
    Circle {
        cx: f64,
        cy: f64,
        r: f64,
    },
    /// |dx| ≤ a, |dy| ≤ b with 45° corners cut by `cut` pixels along each side.
    Octagon {
        cx: f64,
        cy: f64,
        a: f64,
        b: f64,
        cut: f64,
    },
    RoundedRect {
        cx: f64,
        cy: f64,
        a: f64,
        b: f64,
        rho: f64,
    },
}

impl Shape {
    /// Signed distance in pixels, negative inside.
    pub fn sd(&self, x: f64, y: f64) -> f64 {
        match *self {
            Shape::Circle { cx, cy, r } => (x - cx).hypot(y - cy) - r,
            Shape::Octagon { cx, cy, a, b, cut } => {
                let (dx, dy) = ((x - cx).abs(), (y - cy).abs());
                (dx - a).max(dy - b).max((dx + dy - (a + b - cut)) / std::f64::consts::SQRT_2)
            }
            Shape::RoundedRect { cx, cy, a, b, rho } => {
                let (qx, qy) = ((x - cx).abs() - (a - rho), (y - cy).abs() - (b - rho));
                qx.max(0.0).hypot(qy.max(0.0)) + qx.max(qy).min(0.0) - rho
            }
        }
    }
    pub fn centre(&self) -> (f64, f64) {
        match *self {
            Shape::Circle { cx, cy, .. }
            | Shape::Octagon { cx, cy, .. }
            | Shape::RoundedRect { cx, cy, .. } => (cx, cy),
        }
    }
    /// The boundary point in direction `angle` from the centre (bisection on sd).
    pub fn boundary(&self, angle: f64) -> (f64, f64) {
        let (cx, cy) = self.centre();
        let (dx, dy) = (angle.cos(), angle.sin());
        let (mut lo, mut hi) = (0.0, 4000.0);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if self.sd(cx + mid * dx, cy + mid * dy) <= 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (cx + lo * dx, cy + lo * dy)
    }
}

/// Something drawn on the border.
#[derive(Clone, Copy, Debug)]
pub enum Overlay {
    /// A line of `chars` glyphs of 7×11 px with its top-left at (x, y).
    Text { x: f64, y: f64, chars: usize, rgb: [u8; 3] },
    /// A scale bar `len` px long and `thick` px thick, with ticks.
    ScaleBar { x: f64, y: f64, len: f64, thick: f64 },
    /// A filled square icon of side `size`, centred at (x, y).
    Icon { x: f64, y: f64, size: f64, rgb: [u8; 3] },
}

/// One drawn frame's recipe.
#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub width: usize,
    pub height: usize,
    /// `None`: no border at all (the view fills the frame).
    pub shape: Option<Shape>,
    pub border: f64,
    pub noise: f64,
    /// Width of the soft edge, px (0: hard).
    pub ramp: f64,
    pub tissue: f64,
    /// Relative darkening of the periphery (0: none).
    pub vignette: f64,
    /// The view never falls below the border plus this (its edge stays a step).
    pub min_step: f64,
    /// Lumen ellipse: centre, radii, and core level.
    pub lumen: Option<(f64, f64, f64, f64, f64)>,
    pub overlays: Vec<Overlay>,
    /// A thin frame line: inset from the frame's edge and level.
    pub frame_line: Option<(usize, u8)>,
    pub seed: u64,
}

/// A glyph's strokes on its 7×11 cell: a few segments chosen by `code`.
fn glyph_hit(code: u64, gx: f64, gy: f64) -> bool {
    let segs = [
        (0.0, 0.0, 6.0, 0.0),
        (0.0, 5.0, 6.0, 5.0),
        (0.0, 10.0, 6.0, 10.0),
        (0.0, 0.0, 0.0, 10.0),
        (6.0, 0.0, 6.0, 10.0),
        (0.0, 0.0, 6.0, 10.0),
        (3.0, 0.0, 3.0, 10.0),
    ];
    segs.iter().enumerate().any(|(i, &(x0, y0, x1, y1))| {
        if code >> i & 1 == 0 {
            return false;
        }
        let (dx, dy): (f64, f64) = (x1 - x0, y1 - y0);
        let t = (((gx - x0) * dx + (gy - y0) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        (gx - x0 - t * dx).hypot(gy - y0 - t * dy) <= 0.7
    })
}

impl Scene {
    /// The drawn view: pixels whose centre is inside the outline.
    pub fn truth(&self) -> FovMask {
        self.inside_by(0.0)
    }

    /// The pixels that hold some of the view's light: the view and the outer
    /// half of its soft edge. Beyond them is pure border.
    pub fn lit(&self) -> FovMask {
        self.inside_by(0.5 * self.ramp)
    }

    fn inside_by(&self, d: f64) -> FovMask {
        let (w, h) = (self.width, self.height);
        let inside: Vec<bool> = (0..w * h)
            .map(|i| self.shape.is_none_or(|s| s.sd((i % w) as f64, (i / w) as f64) < d + 1e-9))
            .collect();
        FovMask::from_bitmap(FovKind::Mask, w, h, &inside)
    }

    fn overlay_at(&self, x: f64, y: f64) -> Option<[u8; 3]> {
        if let Some((inset, level)) = self.frame_line {
            let (xi, yi) = (x as usize, y as usize);
            let on = |v: usize, max: usize| v == inset || v + inset + 1 == max;
            let (xin, yin) =
                (xi >= inset && xi + inset < self.width, yi >= inset && yi + inset < self.height);
            if (on(xi, self.width) && yin) || (on(yi, self.height) && xin) {
                return Some([level; 3]);
            }
        }
        for o in &self.overlays {
            match *o {
                Overlay::Text { x: tx, y: ty, chars, rgb } => {
                    let (gx, gy) = (x - tx, y - ty);
                    if (0.0..=10.5).contains(&gy) && (0.0..chars as f64 * 9.0).contains(&gx) {
                        let k = (gx / 9.0) as u64;
                        let code = (k.wrapping_mul(2_654_435_761) ^ self.seed) % 127 + 1;
                        if glyph_hit(code, gx - k as f64 * 9.0, gy) {
                            return Some(rgb);
                        }
                    }
                }
                Overlay::ScaleBar { x: bx, y: by, len, thick } => {
                    let (dx, dy) = (x - bx, y - by);
                    let bar = (0.0..len).contains(&dx) && (0.0..thick).contains(&dy);
                    let tick = (0.0..len + 1.0).contains(&dx)
                        && (dx % (len / 5.0)) < 1.0
                        && (-6.0..thick).contains(&dy);
                    if bar || tick {
                        return Some([240, 240, 240]);
                    }
                }
                Overlay::Icon { x: ix, y: iy, size, rgb } => {
                    if (x - ix).abs() <= size / 2.0 && (y - iy).abs() <= size / 2.0 {
                        return Some(rgb);
                    }
                }
            }
        }
        None
    }

    fn tissue_at(&self, x: f64, y: f64) -> f64 {
        let (w, h) = (self.width as f64, self.height as f64);
        let (cx, cy) = self.shape.map_or((w / 2.0, h / 2.0), |s| s.centre());
        let rr = ((x - cx) / (0.5 * w)).powi(2) + ((y - cy) / (0.5 * h)).powi(2);
        let tex = 14.0 * ((x * 0.045 + self.seed as f64).sin() * (y * 0.031).cos())
            + 6.0 * ((x * 0.21).sin() + (y * 0.17 + 1.3).sin());
        let vessel = ((x * 0.02 + 2.5 * (y * 0.013 + self.seed as f64 * 0.1).sin()).sin()).abs();
        let mut v = self.tissue * (1.0 - self.vignette * rr.min(1.3)) + tex;
        if vessel < 0.04 {
            v -= 25.0;
        }
        // The periphery may be dark, but the view's edge stays a visible step.
        v = v.max(self.border + self.min_step);
        if let Some((lx, ly, rx, ry, core)) = self.lumen {
            let d = ((x - lx) / rx).hypot((y - ly) / ry);
            if d < 1.0 {
                v = core + (v - core) * d.powi(3);
            }
        }
        v
    }

    /// Draws the frame.
    pub fn draw(&self) -> RgbFrame {
        let (w, h) = (self.width, self.height);
        let mut rng = Rng::new(self.seed);
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                let sd = self.shape.map_or(-1e9, |s| s.sd(xf, yf));
                let alpha = if self.ramp > 0.0 {
                    (0.5 - sd / self.ramp).clamp(0.0, 1.0)
                } else if sd <= 0.0 {
                    1.0
                } else {
                    0.0
                };
                let border = self.border + self.noise * rng.normal();
                let rgb = if sd > 0.5
                    && let Some(c) = self.overlay_at(xf, yf)
                {
                    c.map(f64::from)
                } else if alpha > 0.0 {
                    let g = self.tissue_at(xf, yf);
                    let spec = ((xf - 0.4 * w as f64).hypot(yf - 0.35 * h as f64) < 6.0) as u8;
                    let t =
                        [g * 1.18, g * 0.78, g * 0.68].map(|c| if spec > 0 { 252.0 } else { c });
                    t.map(|c| alpha * c + (1.0 - alpha) * border)
                } else {
                    [border; 3]
                };
                let i = (y * w + x) * 3;
                for k in 0..3 {
                    data[i + k] = rgb[k].round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        RgbFrame { width: w, height: h, data }
    }
}

/// `n` bordered scenes that cycle through the shapes and the hard cases, and the
/// border-free ones; every parameter drawn from `seed`.
pub fn scenes(n: usize, seed: u64) -> Vec<Scene> {
    let mut out = Vec::new();
    let mut rng = Rng::new(seed);
    for i in 0..n {
        let (w, h) = [(640, 512), (720, 576), (640, 480), (576, 480)][i % 4];
        let (wf, hf) = (w as f64, h as f64);
        let (cx, cy) = (wf / 2.0 + rng.range(-20.0, 20.0), hf / 2.0 + rng.range(-10.0, 10.0));
        let (shape, what) = match i % 6 {
            0 => (Shape::Circle { cx, cy, r: rng.range(0.36, 0.46) * hf }, "circle"),
            1 => (Shape::Circle { cx, cy: hf / 2.0, r: rng.range(0.53, 0.62) * hf }, "cut circle"),
            2 => {
                let (a, b) = (rng.range(0.34, 0.44) * wf, rng.range(0.38, 0.46) * hf);
                let cut = [8.0, 40.0, 0.55 * a.min(b), 0.9 * a.min(b)][i / 6 % 4];
                (Shape::Octagon { cx, cy, a, b, cut }, "octagon")
            }
            3 => {
                let (a, b) = (rng.range(0.36, 0.47) * wf, rng.range(0.38, 0.47) * hf);
                let rho = rng.range(0.1, 0.35) * a.min(b);
                (Shape::RoundedRect { cx, cy, a, b, rho }, "rounded rectangle")
            }
            4 => {
                // Fills the frame but the corners.
                let cut = rng.range(18.0, 70.0);
                let s = Shape::Octagon {
                    cx: wf / 2.0 - 0.5,
                    cy: hf / 2.0 - 0.5,
                    a: wf / 2.0 + 2.0,
                    b: hf / 2.0 + 2.0,
                    cut: cut + 4.0,
                };
                (s, "full but corners")
            }
            _ => {
                let (a, b) = (rng.range(0.42, 0.5) * wf, 0.5 * hf + 2.0);
                let rho = rng.range(0.15, 0.3) * b;
                (Shape::RoundedRect { cx, cy: hf / 2.0 - 0.5, a, b, rho }, "rounded, frame height")
            }
        };
        let border = [0.0, 3.0, 12.0, 25.0, 38.0, 45.0][(i + i / 6) % 6];
        let ramp = [0.0, 3.0, 5.0, 8.0][i / 2 % 4];
        let vignette = [0.0, 0.35, 0.55][i % 3];
        let mut overlays = Vec::new();
        let text = [[255, 255, 255], [250, 230, 60], [80, 230, 250]][i % 3];
        overlays.push(Overlay::Text { x: 6.0, y: 8.0, chars: 10, rgb: text });
        overlays.push(Overlay::Text { x: 6.0, y: 24.0, chars: 7, rgb: text });
        overlays.push(Overlay::Text { x: wf - 90.0, y: hf - 20.0, chars: 8, rgb: text });
        let features = if i % 2 == 0 {
            // Overlays that touch the view's edge.
            let a = rng.range(0.0, std::f64::consts::TAU);
            let (bx, by) = shape.boundary(a);
            let size = rng.range(10.0, 24.0);
            let (ix, iy) = (bx + a.cos() * (size / 2.0 - 2.0), by + a.sin() * (size / 2.0 - 2.0));
            overlays.push(Overlay::Icon { x: ix, y: iy, size, rgb: [250, 250, 250] });
            let a2 = a + rng.range(1.5, 4.5);
            let (tx, ty) = shape.boundary(a2);
            overlays.push(Overlay::Text { x: tx - 4.0, y: ty - 5.0, chars: 6, rgb: text });
            let (sx, sy) = shape.boundary(a2 + 1.2);
            overlays.push(Overlay::ScaleBar { x: sx - 2.0, y: sy - 2.0, len: 50.0, thick: 4.0 });
            "overlays touching the edge"
        } else {
            overlays.push(Overlay::ScaleBar { x: 12.0, y: hf - 16.0, len: 60.0, thick: 5.0 });
            "overlays in the border"
        };
        // A dark lumen: central, off-centre, or cut by the view's edge where the
        // view has one (not where it runs into the frame's edge).
        let (mut a, mut tries) = (rng.range(0.0, std::f64::consts::TAU), 0);
        let off_frame = |(x, y): (f64, f64)| x > 40.0 && y > 40.0 && x < wf - 40.0 && y < hf - 40.0;
        while !off_frame(shape.boundary(a)) && tries < 64 {
            a = rng.range(0.0, std::f64::consts::TAU);
            tries += 1;
        }
        let (bx, by) = shape.boundary(a);
        let (lx, ly, touch) = match i % 3 {
            0 => (cx + rng.range(-30.0, 30.0), cy + rng.range(-30.0, 30.0), false),
            1 => (0.6 * cx + 0.4 * bx, 0.6 * cy + 0.4 * by, false),
            _ => (bx - 10.0 * a.cos(), by - 10.0 * a.sin(), true),
        };
        let (rx, ry) = (rng.range(35.0, 70.0), rng.range(35.0, 70.0));
        out.push(Scene {
            name: format!(
                "{i:02} {what}, border {border}, ramp {ramp}, vignette {vignette}, {features}{}",
                if touch { ", lumen at the edge" } else { "" }
            ),
            width: w,
            height: h,
            shape: Some(shape),
            border,
            noise: rng.range(0.8, 3.0),
            ramp,
            tissue: rng.range(110.0, 170.0),
            vignette,
            min_step: 22.0,
            // The lumen is the darkest region (METHOD step 1): below the periphery.
            lumen: Some((lx, ly, rx, ry, rng.range(2.0, 20.0).min(border + 10.0))),
            overlays,
            frame_line: (i % 4 == 1).then(|| (2 + i % 5, 170)),
            seed: seed ^ (i as u64 + 1),
        });
    }
    out
}

/// Border-free frames: the view fills the frame (vignetted, a lumen at a corner).
pub fn border_free(seed: u64) -> Vec<Scene> {
    let mut rng = Rng::new(seed);
    (0..4)
        .map(|i| {
            let (w, h) = (640, 512);
            let corner = [(20.0, 20.0), (620.0, 490.0), (320.0, 256.0), (40.0, 480.0)][i];
            Scene {
                name: format!("border-free {i}"),
                width: w,
                height: h,
                shape: None,
                border: 0.0,
                noise: 0.0,
                ramp: 0.0,
                tissue: rng.range(110.0, 160.0),
                vignette: [0.0, 0.5, 0.7, 0.4][i],
                min_step: 0.0,
                lumen: Some((corner.0, corner.1, 70.0, 60.0, 4.0)),
                overlays: Vec::new(),
                frame_line: None,
                seed: seed ^ (100 + i as u64),
            }
        })
        .collect()
}
