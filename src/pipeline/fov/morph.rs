//! Morphology for the field-of-view detector: a gray opening with a square, and a
//! binary opening with a disc through exact Euclidean distance transforms.
//!
//! The gray opening (erosion then dilation, each a running min/max over rows,
//! then columns) removes bright details thinner than its square: text strokes,
//! thin frame lines and compression speckle in the border. On a monotone edge
//! ramp it is exact, so soft edges keep their place. The binary opening removes
//! parts of the lit region narrower than the disc (icons and scale bars touching
//! the view's edge) and only rounds the view's corners to the disc's radius.
//!
//! # References
//! P. Felzenszwalb, D. Huttenlocher, "Distance transforms of sampled functions",
//! Theory of Computing 8 (2012): the lower envelope of parabolas, O(n) per line.

/// Elementwise minimum (`max == false`) or maximum of `b` into `a`.
fn combine(a: &mut [u8], b: &[u8], max: bool) {
    if max {
        a.iter_mut().zip(b).for_each(|(x, &y)| *x = (*x).max(y));
    } else {
        a.iter_mut().zip(b).for_each(|(x, &y)| *x = (*x).min(y));
    }
}

/// Running minimum or maximum over a `(2·r + 1)²` square (clipped at the
/// frame's edge): along rows, then along columns, each as elementwise
/// operations on whole rows, which the compiler vectorises.
fn running_2d(src: &[u8], w: usize, h: usize, r: usize, max: bool) -> Vec<u8> {
    let mut rows = src.to_vec();
    for (s, d) in src.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        for k in 1..=r.min(w - 1) {
            combine(&mut d[..w - k], &s[k..], max);
            combine(&mut d[k..], &s[..w - k], max);
        }
    }
    let mut out = vec![0u8; w * h];
    for (y, d) in out.chunks_exact_mut(w).enumerate() {
        let (lo, hi) = (y.saturating_sub(r), (y + r).min(h - 1));
        d.copy_from_slice(&rows[lo * w..(lo + 1) * w]);
        for yy in lo + 1..=hi {
            combine(d, &rows[yy * w..(yy + 1) * w], max);
        }
    }
    out
}

/// Gray opening of a `w`×`h` plane with a `(2·r + 1)²` square.
pub(super) fn open_gray(data: &[u8], w: usize, h: usize, r: usize) -> Vec<u8> {
    if w == 0 || h == 0 || data.len() != w * h {
        return data.to_vec();
    }
    running_2d(&running_2d(data, w, h, r, false), w, h, r, true)
}

/// One line of the squared distance transform: `f` holds 0 at targets and a
/// large value elsewhere on input, the squared distance to the nearest target on output.
fn edt_line(f: &mut [f32], v: &mut [usize], z: &mut [f32]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f32::NEG_INFINITY;
    z[1] = f32::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f32) - (f[p] + (p * p) as f32)) / (2.0 * (q - p) as f32);
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f32::INFINITY;
                break;
            }
        }
    }
    let g: Vec<f32> = f.to_vec();
    k = 0;
    for (q, out) in f.iter_mut().enumerate() {
        while z[k + 1] < q as f32 {
            k += 1;
        }
        let d = q as f32 - v[k] as f32;
        *out = d * d + g[v[k]];
    }
}

/// Squared Euclidean distance from every pixel to the nearest pixel where
/// `target` holds (a large value when there is none). Pixels beyond the frame
/// are never targets.
pub(super) fn sq_distance(target: &[bool], w: usize, h: usize) -> Vec<f32> {
    const FAR: f32 = 1e12;
    let mut d: Vec<f32> = target.iter().map(|&t| if t { 0.0 } else { FAR }).collect();
    let n = w.max(h);
    let (mut v, mut z, mut line) = (vec![0usize; n], vec![0f32; n + 1], vec![0f32; n]);
    for x in 0..w {
        for y in 0..h {
            line[y] = d[y * w + x];
        }
        edt_line(&mut line[..h], &mut v, &mut z);
        for y in 0..h {
            d[y * w + x] = line[y];
        }
    }
    for row in d.chunks_exact_mut(w.max(1)) {
        edt_line(row, &mut v, &mut z);
    }
    d
}

/// Binary opening of `set` with a disc of radius `r`: the union of all discs
/// that fit inside it. The frame's edge does not erode (pixels beyond it count as inside).
pub(super) fn open_disc(set: &[bool], w: usize, h: usize, r: f32) -> Vec<bool> {
    let outside: Vec<bool> = set.iter().map(|&s| !s).collect();
    let to_outside = sq_distance(&outside, w, h);
    let eroded: Vec<bool> = to_outside.iter().map(|&d| d > r * r).collect();
    let to_eroded = sq_distance(&eroded, w, h);
    to_eroded.iter().zip(set).map(|(&d, &s)| s && d <= r * r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_transform_is_exact() {
        let (w, h) = (9, 7);
        let mut t = vec![false; w * h];
        t[3 * w + 4] = true;
        t[6 * w] = true;
        let d = sq_distance(&t, w, h);
        for y in 0..h {
            for x in 0..w {
                let a = ((x as f32 - 4.0).powi(2) + (y as f32 - 3.0).powi(2))
                    .min((x as f32).powi(2) + (y as f32 - 6.0).powi(2));
                assert_eq!(d[y * w + x], a, "({x},{y})");
            }
        }
    }

    #[test]
    fn gray_opening_removes_thin_lines_and_keeps_ramps() {
        let (w, h) = (30, 20);
        // A one-pixel bright line at row 3, and a ramp rising from x = 10 to 20 below row 8.
        let data: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if y == 3 {
                    255
                } else if y >= 8 {
                    (x.clamp(10, 20) - 10) as u8 * 20
                } else {
                    0
                }
            })
            .collect();
        let o = open_gray(&data, w, h, 2);
        assert!(o[3 * w..4 * w].iter().all(|&v| v == 0));
        for x in 0..w {
            assert_eq!(o[14 * w + x], data[14 * w + x], "ramp at x {x}");
        }
    }

    #[test]
    fn disc_opening_removes_narrow_protrusions() {
        let (w, h) = (60, 60);
        let set: Vec<bool> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                (x - 30.0).hypot(y - 30.0) <= 20.0
                    || ((49.0..58.0).contains(&x) && (y - 30.0).abs() < 3.0)
            })
            .collect();
        let o = open_disc(&set, w, h, 5.0);
        assert!(!o[30 * w + 55], "the bar sticking out is removed");
        assert!(o[30 * w + 30] && o[30 * w + 12], "the disc stays");
    }
}
