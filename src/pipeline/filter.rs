//! Filters over f32 maps whose holes are NaN: the box blur of the finite
//! values, and the fill of marked holes from their neighbours. The depth
//! estimator blurs the chromaticity with the one and fills specular
//! highlights with the other.

/// Box blur of radius r over finite values (NaN stays NaN), separable.
pub fn box_blur(w: usize, h: usize, v: &[f32], r: usize) -> Vec<f32> {
    // Each output sums its window's finite values in increasing position;
    // adding 0 for a hole leaves the sum as it is, so the sums need no branch.
    let finite = |x: f32| if x.is_finite() { (x, 1.0f32) } else { (0.0, 0.0) };
    let mut across = vec![f32::NAN; w * h];
    // Where the whole window lies in the row, the same sums in the same order
    // are taken a window offset at a time over the row, so that they vectorise.
    let inner = if r > 0 && 2 * r < w { r..w - r } else { 0..0 };
    let (mut a, mut b) = (vec![0f32; w], vec![0f32; w]);
    let (mut s, mut n) = (vec![0f32; inner.len()], vec![0f32; inner.len()]);
    let taps = if inner.is_empty() { 0 } else { 2 * r + 1 };
    for (src, out) in v.chunks_exact(w).zip(across.chunks_exact_mut(w)) {
        for ((a, b), &x) in a.iter_mut().zip(&mut b).zip(src) {
            (*a, *b) = finite(x);
        }
        s.fill(0.0);
        n.fill(0.0);
        for from in (0..taps).map(|off| inner.start - r + off) {
            let (a, b) = (&a[from..from + inner.len()], &b[from..from + inner.len()]);
            for ((s, n), (&a, &b)) in s.iter_mut().zip(&mut n).zip(a.iter().zip(b)) {
                *s += a;
                *n += b;
            }
        }
        for (x, (&s, &n)) in inner.clone().zip(s.iter().zip(&n)) {
            if src[x].is_finite() {
                out[x] = s / n;
            }
        }
        // Near the row's ends (or everywhere, for a row narrower than a window).
        for x in (0..inner.start).chain(inner.end..w) {
            if src[x].is_finite() {
                let (mut s, mut n) = (0.0f32, 0.0f32);
                for k in x.saturating_sub(r)..(x + r + 1).min(w) {
                    s += a[k];
                    n += b[k];
                }
                out[x] = s / n;
            }
        }
    }
    // Down the columns, a row at a time.
    let mut out = vec![f32::NAN; w * h];
    let (mut s, mut n) = (vec![0f32; w], vec![0f32; w]);
    for y in 0..h {
        s.fill(0.0);
        n.fill(0.0);
        for k in y.saturating_sub(r)..(y + r + 1).min(h) {
            for ((s, n), &val) in s.iter_mut().zip(&mut n).zip(&across[k * w..(k + 1) * w]) {
                let (a, b) = finite(val);
                *s += a;
                *n += b;
            }
        }
        for (x, o) in out[y * w..(y + 1) * w].iter_mut().enumerate() {
            if across[y * w + x].is_finite() {
                *o = s[x] / n[x];
            }
        }
    }
    out
}

/// Fills NaN holes marked in `fill` from their finite neighbours (repeated dilation).
pub fn fill_holes(w: usize, h: usize, v: &mut [f32], fill: &[bool]) {
    for _ in 0..32 {
        let src = v.to_vec();
        let mut left = false;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if !fill[i] || src[i].is_finite() {
                    continue;
                }
                let (mut s, mut n) = (0.0f32, 0.0f32);
                for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                        let q = src[ny as usize * w + nx as usize];
                        if q.is_finite() {
                            s += q;
                            n += 1.0;
                        }
                    }
                }
                if n > 0.0 {
                    v[i] = s / n;
                } else {
                    left = true;
                }
            }
        }
        if !left {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_blur_is_the_windowed_mean_of_the_finite_values_bit_for_bit() {
        // Each output, from its window's finite values summed in increasing
        // position, pixel by pixel.
        fn reference(w: usize, h: usize, v: &[f32], r: usize) -> Vec<f32> {
            let mean = |vals: &mut dyn Iterator<Item = f32>| {
                let (mut s, mut n) = (0f32, 0f32);
                for x in vals.filter(|x| x.is_finite()) {
                    s += x;
                    n += 1.0;
                }
                s / n
            };
            let mut across = vec![f32::NAN; w * h];
            for y in 0..h {
                for x in (0..w).filter(|&x| v[y * w + x].is_finite()) {
                    let xs = x.saturating_sub(r)..(x + r + 1).min(w);
                    across[y * w + x] = mean(&mut xs.map(|k| v[y * w + k]));
                }
            }
            let mut out = vec![f32::NAN; w * h];
            for y in 0..h {
                for x in (0..w).filter(|&x| across[y * w + x].is_finite()) {
                    let ys = y.saturating_sub(r)..(y + r + 1).min(h);
                    out[y * w + x] = mean(&mut ys.map(|k| across[k * w + x]));
                }
            }
            out
        }
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        for (w, h, r) in
            [(1, 1, 2), (3, 4, 2), (5, 5, 2), (6, 3, 2), (37, 9, 2), (64, 16, 1), (20, 7, 0)]
        {
            let v: Vec<f32> =
                (0..w * h).map(|_| if next() < 0.2 { f32::NAN } else { next() * 3.0 }).collect();
            let (got, want) = (box_blur(w, h, &v, r), reference(w, h, &v, r));
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "{w}x{h}, radius {r}");
        }
    }
}
