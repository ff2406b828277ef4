//! The 5×5 median of a map with holes (NaN), by a sorting network run on eight
//! pixels at once: the window's values with holes as +∞ are sorted, and the
//! median of the n finite ones is the (n/2)-th. The result is the one a
//! selection over the finite values gives, without a branch per comparison.

/// Values in a window.
const WINDOW: usize = 25;
/// Pixels filtered side by side (one AVX register of f32).
const LANES: usize = 8;

/// Batcher's odd–even merge sort on 32 inputs, pruned to the first 25: with the
/// other seven fixed at +∞ they stay at the top, so their comparators never swap.
const NETWORK: ([(u8, u8); 200], usize) = batcher(32, WINDOW);

const fn batcher(n: usize, keep: usize) -> ([(u8, u8); 200], usize) {
    let mut out = [(0u8, 0u8); 200];
    let mut len = 0;
    let mut p = 1;
    while p < n {
        let mut k = p;
        while k > 0 {
            let mut j = k % p;
            while j + k < n {
                let mut i = 0;
                while i < k && i + j + k < n {
                    let (a, b) = (i + j, i + j + k);
                    if a / (2 * p) == b / (2 * p) && b < keep {
                        out[len] = (a as u8, b as u8);
                        len += 1;
                    }
                    i += 1;
                }
                j += 2 * k;
            }
            k /= 2;
        }
        p *= 2;
    }
    (out, len)
}

/// Replaces every finite value of the `w`×`h` map by the median of the finite
/// values in its 5×5 window (clipped at the edges); holes stay holes.
pub fn median5(w: usize, h: usize, v: &mut [f32]) {
    let src = v.to_vec();
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { median5_avx2(w, h, &src, v) };
        return;
    }
    median5_rows(w, h, &src, v, sort_lanes);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn median5_avx2(w: usize, h: usize, src: &[f32], dst: &mut [f32]) {
    median5_rows(w, h, src, dst, |win| sort_avx2(win));
}

/// The network on eight windows side by side, lane by lane.
fn sort_lanes(win: &mut [[f32; LANES]; WINDOW]) {
    let (pairs, len) = NETWORK;
    for &(a, b) in &pairs[..len] {
        let (p, q) = (win[usize::from(a)], win[usize::from(b)]);
        for l in 0..LANES {
            // No NaN here (holes are +∞), so these are min and max.
            win[usize::from(a)][l] = if p[l] < q[l] { p[l] } else { q[l] };
            win[usize::from(b)][l] = if p[l] < q[l] { q[l] } else { p[l] };
        }
    }
}

/// The network with one min and one max instruction per comparator, written
/// out comparator by comparator so that the 25 vectors live in registers (and
/// the compiler's spills) rather than in an array indexed at run time. With
/// intrinsics because, left to itself, the compiler turns the lane loop into
/// masked stores, which the next comparator's loads cannot forward from (that
/// stall was a third of a measurement).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sort_avx2(win: &mut [[f32; LANES]; WINDOW]) {
    use std::arch::x86_64::{
        __m256, _mm256_loadu_ps, _mm256_max_ps, _mm256_min_ps, _mm256_storeu_ps,
    };
    const _: () = assert!(NETWORK.1 == 140, "the list below names every comparator");
    macro_rules! comparators {
        ($r:ident; $($k:literal)*) => {$({
            const A: usize = NETWORK.0[$k].0 as usize;
            const B: usize = NETWORK.0[$k].1 as usize;
            let (p, q) = ($r[A], $r[B]);
            $r[A] = _mm256_min_ps(p, q);
            $r[B] = _mm256_max_ps(p, q);
        })*};
    }
    // SAFETY: every pointer is to one whole row of eight f32 of `win`.
    unsafe {
        let mut r: [__m256; WINDOW] = std::array::from_fn(|i| _mm256_loadu_ps(win[i].as_ptr()));
        comparators!(r;
            0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19
            20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39
            40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59
            60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79
            80 81 82 83 84 85 86 87 88 89 90 91 92 93 94 95 96 97 98 99
            100 101 102 103 104 105 106 107 108 109 110 111 112 113 114 115 116 117 118 119
            120 121 122 123 124 125 126 127 128 129 130 131 132 133 134 135 136 137 138 139
        );
        for (row, v) in win.iter_mut().zip(&r) {
            _mm256_storeu_ps(row.as_mut_ptr(), *v);
        }
    }
}

#[inline(always)]
fn median5_rows(
    w: usize,
    h: usize,
    src: &[f32],
    dst: &mut [f32],
    sort: impl Fn(&mut [[f32; LANES]; WINDOW]),
) {
    // The map with holes as +∞, inside a margin of +∞ two pixels deep (and wide
    // enough for the last block of lanes): every window is then eight
    // contiguous loads, one per row of it and offset.
    let pw = w.div_ceil(LANES) * LANES + 4;
    let mut padded = vec![f32::INFINITY; pw * (h + 4)];
    for y in 0..h {
        for (p, &s) in padded[(y + 2) * pw + 2..][..w].iter_mut().zip(&src[y * w..(y + 1) * w]) {
            *p = if s.is_finite() { s } else { f32::INFINITY };
        }
    }
    let mut win = [[f32::INFINITY; LANES]; WINDOW];
    for y in 0..h {
        for x0 in (0..w).step_by(LANES) {
            let lanes = LANES.min(w - x0);
            if src[y * w + x0..][..lanes].iter().all(|v| !v.is_finite()) {
                continue;
            }
            let mut count = [0u32; LANES];
            for (slot, cell) in win.iter_mut().enumerate() {
                let (dy, dx) = (slot / 5, slot % 5);
                let row = &padded[(y + dy) * pw + x0 + dx..][..LANES];
                cell.copy_from_slice(row);
                for (c, &v) in count.iter_mut().zip(row) {
                    *c += u32::from(v < f32::INFINITY);
                }
            }
            sort(&mut win);
            for l in 0..lanes {
                let i = y * w + x0 + l;
                if src[i].is_finite() {
                    dst[i] = win[(count[l] / 2) as usize][l];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The selection the network replaces.
    fn reference(w: usize, h: usize, v: &mut [f32]) {
        let src = v.to_vec();
        let mut win: Vec<f32> = Vec::with_capacity(WINDOW);
        for y in 0..h {
            for x in 0..w {
                if !src[y * w + x].is_finite() {
                    continue;
                }
                win.clear();
                for yy in y.saturating_sub(2)..(y + 3).min(h) {
                    for xx in x.saturating_sub(2)..(x + 3).min(w) {
                        let s = src[yy * w + xx];
                        if s.is_finite() {
                            win.push(s);
                        }
                    }
                }
                let k = win.len() / 2;
                win.select_nth_unstable_by(k, f32::total_cmp);
                v[y * w + x] = win[k];
            }
        }
    }

    #[test]
    fn the_network_sorts_every_zero_one_input() {
        // The 0–1 principle: a network that sorts all 2^25 binary inputs sorts
        // everything. Bit t of word i is input i of case base + t: 64 cases a pass.
        let (pairs, len) = NETWORK;
        for base in (0u64..1 << WINDOW).step_by(64) {
            let mut v = [0u64; WINDOW];
            for t in 0..64 {
                for (i, word) in v.iter_mut().enumerate() {
                    *word |= (((base + t) >> i) & 1) << t;
                }
            }
            for &(a, b) in &pairs[..len] {
                let (a, b) = (usize::from(a), usize::from(b));
                (v[a], v[b]) = (v[a] & v[b], v[a] | v[b]);
            }
            // Sorted: once a case has a 1, every later input of it is 1.
            assert!(v.windows(2).all(|p| p[0] & !p[1] == 0), "cases from {base:#x}");
        }
    }

    #[test]
    fn equals_the_selection_on_maps_with_holes() {
        let mut state = 0x9e37_79b9_u32;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state
        };
        for (w, h) in [(37usize, 23usize), (8, 8), (3, 5), (1, 1), (64, 2)] {
            let mut v: Vec<f32> = (0..w * h)
                .map(|_| {
                    let r = next();
                    // A quarter holes, ties from a coarse grid of values, both signs.
                    if r % 4 == 0 { f32::NAN } else { ((r >> 8) % 97) as f32 * 0.25 - 10.0 }
                })
                .collect();
            let mut want = v.clone();
            reference(w, h, &mut want);
            // The plain network as well as the dispatched (AVX2) one.
            let mut plain = v.clone();
            median5_rows(w, h, &v, &mut plain, sort_lanes);
            median5(w, h, &mut v);
            for got in [&v, &plain] {
                for (i, (a, b)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        a.to_bits() == b.to_bits() || (a == b),
                        "pixel {i} of {w}x{h}: {a} vs {b}"
                    );
                }
            }
        }
    }
}
