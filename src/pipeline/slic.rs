//! SLIC superpixels (Achanta et al., 2012) with scikit-image's defaults
//! (n_segments 100, compactness 10, 10 iterations, Lab colour, connectivity
//! enforced), for the paper's SLIC baseline (§4.2): the segment that holds the
//! darkest pixel is the lumen.

use super::fov::FovMask;
use super::frame::{BoxXywh, RgbFrame};
use super::label::{Run, components_8, runs_of};

/// SLIC parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlicParams {
    pub n_segments: usize,
    pub compactness: f64,
    pub iterations: usize,
}

impl Default for SlicParams {
    fn default() -> Self {
        Self { n_segments: 100, compactness: 10.0, iterations: 10 }
    }
}

/// sRGB (D65) to CIE Lab.
fn lab(rgb: [u8; 3]) -> [f64; 3] {
    let lin = |c: u8| {
        let c = f64::from(c) / 255.0;
        if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
    };
    let (r, g, b) = (lin(rgb[0]), lin(rgb[1]), lin(rgb[2]));
    let x = (0.412453 * r + 0.357580 * g + 0.180423 * b) / 0.950456;
    let y = 0.212671 * r + 0.715160 * g + 0.072169 * b;
    let z = (0.019334 * r + 0.119193 * g + 0.950227 * b) / 1.088754;
    let f = |t: f64| if t > 0.008856 { t.cbrt() } else { 7.787 * t + 16.0 / 116.0 };
    let (fx, fy, fz) = (f(x), f(y), f(z));
    let l = if y > 0.008856 { 116.0 * fy - 16.0 } else { 903.3 * y };
    [l, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// Labels every pixel with a superpixel id (0..n), connected segments only.
pub fn superpixels(frame: &RgbFrame, p: &SlicParams) -> Vec<usize> {
    let (w, h) = (frame.width, frame.height);
    let n = w * h;
    if n == 0 {
        return Vec::new();
    }
    let labc: Vec<[f64; 3]> = frame.data.chunks_exact(3).map(|c| lab([c[0], c[1], c[2]])).collect();
    let step = ((n as f64) / p.n_segments.max(1) as f64).sqrt().max(1.0);
    // Centres on a regular grid: (x, y, L, a, b).
    let mut centres: Vec<[f64; 5]> = Vec::new();
    let mut y = step / 2.0;
    while y < h as f64 {
        let mut x = step / 2.0;
        while x < w as f64 {
            let (xi, yi) = (x as usize, y as usize);
            let c = labc[yi * w + xi];
            centres.push([x, y, c[0], c[1], c[2]]);
            x += step;
        }
        y += step;
    }
    let spatial = (p.compactness / step).powi(2);
    let mut label = vec![0usize; n];
    let mut dist = vec![f64::INFINITY; n];
    for _ in 0..p.iterations {
        dist.iter_mut().for_each(|d| *d = f64::INFINITY);
        for (k, c) in centres.iter().enumerate() {
            let (x0, x1) = ((c[0] - step).max(0.0) as usize, ((c[0] + step) as usize).min(w - 1));
            let (y0, y1) = ((c[1] - step).max(0.0) as usize, ((c[1] + step) as usize).min(h - 1));
            for yy in y0..=y1 {
                for xx in x0..=x1 {
                    let i = yy * w + xx;
                    let q = labc[i];
                    let dc = (q[0] - c[2]).powi(2) + (q[1] - c[3]).powi(2) + (q[2] - c[4]).powi(2);
                    let ds = (xx as f64 - c[0]).powi(2) + (yy as f64 - c[1]).powi(2);
                    let d = dc + spatial * ds;
                    if d < dist[i] {
                        dist[i] = d;
                        label[i] = k;
                    }
                }
            }
        }
        let mut acc = vec![[0f64; 6]; centres.len()];
        for (i, &k) in label.iter().enumerate() {
            let q = labc[i];
            let a = &mut acc[k];
            a[0] += (i % w) as f64;
            a[1] += (i / w) as f64;
            a[2] += q[0];
            a[3] += q[1];
            a[4] += q[2];
            a[5] += 1.0;
        }
        for (c, a) in centres.iter_mut().zip(&acc) {
            if a[5] > 0.0 {
                *c = [a[0] / a[5], a[1] / a[5], a[2] / a[5], a[3] / a[5], a[4] / a[5]];
            }
        }
    }
    enforce_connectivity(w, h, &label, (0.5 * n as f64 / centres.len().max(1) as f64) as u64)
}

/// Splits labels into connected segments, then merges segments smaller than
/// `min_size` into the segment of the pixel before them in raster order.
fn enforce_connectivity(w: usize, h: usize, label: &[usize], min_size: u64) -> Vec<usize> {
    let max_label = label.iter().copied().max().unwrap_or(0);
    let mut out = vec![usize::MAX; w * h];
    let mut next = 0usize;
    for k in 0..=max_label {
        let lab = components_8(runs_of(w, h, |x, y| label[y * w + x] == k));
        for c in &lab.components {
            for &ri in &c.runs {
                let r: Run = lab.runs[ri];
                for x in r.x0..r.x1 {
                    out[r.y as usize * w + x as usize] = next;
                }
            }
            next += 1;
        }
    }
    let mut size = vec![0u64; next];
    for &l in &out {
        if l < next {
            size[l] += 1;
        }
    }
    let mut remap: Vec<usize> = (0..next).collect();
    for i in 1..w * h {
        let l = out[i];
        if l < next && size[l] < min_size && out[i - 1] != l {
            let target = remap[out[i - 1]];
            remap[l] = target;
        }
    }
    out.iter().map(|&l| if l < next { remap[l] } else { 0 }).collect()
}

/// The SLIC baseline's detection: the box of the superpixel holding the darkest
/// pixel (step 1's darkest pixel, inside the FOV), with its pixel count.
pub fn darkest_segment(
    frame: &RgbFrame,
    fov: &FovMask,
    darkest: (i64, i64),
    p: &SlicParams,
) -> Option<(BoxXywh, u64)> {
    let labels = superpixels(frame, p);
    let w = frame.width;
    let k = *labels.get(usize::try_from(darkest.1).ok()? * w + usize::try_from(darkest.0).ok()?)?;
    let (mut x0, mut y0, mut x1, mut y1, mut n) = (usize::MAX, usize::MAX, 0usize, 0usize, 0u64);
    for (i, &l) in labels.iter().enumerate() {
        let (x, y) = (i % w, i / w);
        if l == k && fov.contains(x, y) {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
            n += 1;
        }
    }
    (n > 0).then(|| {
        (BoxXywh::new(x0 as i64, y0 as i64, (x1 - x0 + 1) as i64, (y1 - y0 + 1) as i64), n)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_a_dark_disc_from_a_bright_background() {
        let (w, h) = (80, 60);
        let mut f = RgbFrame::filled(w, h, [200, 120, 110]);
        for y in 0..h {
            for x in 0..w {
                if (x as f64 - 40.0).hypot(y as f64 - 30.0) < 10.0 {
                    f.set(x, y, [10, 5, 5]);
                }
            }
        }
        let (b, n) =
            darkest_segment(&f, &FovMask::full(w, h), (40, 30), &SlicParams::default()).unwrap();
        // Superpixels are ~48 px here, so the disc (≈ 314 px) splits into a few; the
        // darkest pixel's superpixel stays inside the disc: it does not leak into the background.
        assert!(b.holds_point(40, 30));
        assert!((20..=320).contains(&n), "segment of {n} px");
        assert!(b.x >= 29 && b.y >= 19 && b.x + b.w <= 51 && b.y + b.h <= 41, "{b:?}");
        let labels = superpixels(&f, &SlicParams::default());
        let distinct: std::collections::HashSet<usize> = labels.iter().copied().collect();
        assert!(distinct.len() >= 20 && distinct.len() <= 200, "{} segments", distinct.len());
    }
}
