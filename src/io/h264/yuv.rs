//! YUV 4:2:0 → RGB24 with the arithmetic of the ffmpeg CLI's own conversion, so
//! that openh264's pictures (bit-exact YUV, like ffmpeg's h264 decoder) come out
//! as the very bytes of `ffmpeg -i FILE -f rawvideo -pix_fmt rgb24 -`, which
//! are OpenCV's frames and the paper's reference decoding.
//!
//! # The arithmetic (measured, not assumed)
//! Fitted to and then checked against Debian 12's ffmpeg 5.1 on x86-64, whose
//! auto-inserted scaler takes swscale's unscaled SIMD path for yuv420p → rgb24
//! at the same size. Every coefficient is a signed 16-bit number `k` applied as a
//! high multiply, `mulhi(a, k) = ⌊a·k / 2¹⁶⌋`, to values pre-shifted by 3 bits:
//!
//! ```text
//! Y' = mulhi(8·(Y − y_off), k_y)
//! R  = clamp(Y' + mulhi(8·(V − 128), k_vr))
//! G  = clamp(Y' + mulhi(8·(U − 128), k_ug) + mulhi(8·(V − 128), k_vg))
//! B  = clamp(Y' + mulhi(8·(U − 128), k_ub))
//! ```
//!
//! with `clamp` to 0…255, `Y − y_off` signed (Y below 16 is not raised to 16
//! first), floor rounding (never to nearest) in each product, and the chroma
//! sample of a pixel the nearest one up and to the left: pixel (x, y) takes
//! U, V at (⌊x/2⌋, ⌊y/2⌋), with no interpolation. The coefficients are
//! `k = ⌊(c·2¹³ + 2¹⁵) / 2¹⁶⌋` of swscale's 16.16 values `c`: for limited
//! range `c_y = ⌊2¹⁶·255/219⌋`, `y_off = 16` and the chroma gains of the
//! matrix, `2(1 − K_R)·255/224·2¹⁶` and so on; for full range `c_y = 2¹⁶`,
//! `y_off = 0` and the chroma gains scaled by 224/255 (truncated toward zero).
//! [`coefficients`] holds the ten resulting sets.
//!
//! All ten sets reproduce ffmpeg's output for all 2²⁴ (Y, U, V) triples
//! (a 4096×4096 lossless clip per set), and random planes of widths 1 to 1920,
//! odd widths included (the last column takes chroma column ⌊(w−1)/2⌋).
//!
//! # Speed
//! Planar passes over each row (chroma terms, luma terms, clamped sums) in
//! 16-bit lanes that the compiler turns into `pmulhw`/`paddw`/`packuswb`, then
//! one interleaving pass: 1.4 ms for a 1280×1024 picture on the 2-core build
//! machine (criterion, `benches/decode.rs`), against 0.45 ms for openh264's
//! `write_rgb8` (which rounds otherwise) and about 1.5 ms for ffmpeg's own
//! conversion (its rgb24 output against its null output, one thread). The
//! same arithmetic in 32-bit lanes took 3.6 ms, pixel pairs in one loop 2.4 ms.
//!
//! Step 1 reads only gray: [`yuv420_to_gray`] keeps R, G and B in registers
//! and sums them with pairwise multiply-adds, half the time of the RGB
//! picture and its gray (criterion, 1280×1024: 0.66 against 1.74 ms on a
//! noisy 2-core host). Its row loops are written with AVX2 intrinsics: the
//! compiler kept the chroma widening and the weighted sum scalar there.
//!
//! # Which matrix and range (ffmpeg 5.1's choice, measured)
//! The stream's VUI wins over the MP4 `colr` box, field by field: the range of
//! video_full_range_flag when video_signal_type is present, else the `colr`
//! (nclx) range, else limited; the matrix of matrix_coefficients when
//! colour_description is present (even "unspecified"), else the `colr`
//! matrix, else unspecified. Matrix 1 is BT.709, 4 FCC, 7 SMPTE 240M, 9 and 10
//! BT.2020; every other value (0 GBR, 2 unspecified, 5, 6, 8 YCgCo, 11–14)
//! converts as BT.601.
//!
//! # Where it does not match
//! - Odd heights: ffmpeg then leaves the special converter for its general
//!   scaler (interpolated chroma, other rounding; up to ±5 on smooth
//!   pictures). H.264 4:2:0 cannot have an odd height (cropping is in units
//!   of two rows), so only [`yuv420_to_rgb24`]'s own callers can ask for one;
//!   it converts them with the formula above.
//! - An ffmpeg without x86 SIMD (`-cpuflags 0`, other architectures) uses
//!   swscale's table-driven C code, which rounds differently (±2 on most
//!   pixels).
//! - A stream whose colour description changes midway, or that carries it only
//!   in band (`avc3` with no SPS in `avcC`): the first SPS's is used.

use super::bits::VuiColour;
use crate::pipeline::segment::gray_pixel;

/// Size mismatches between the planes, the picture size and the output.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum YuvError {
    /// A plane holds fewer bytes than its stride and the picture size need.
    #[error("the {plane} plane holds {got} bytes, a {width}×{height} picture needs {needed}")]
    PlaneTooShort { plane: &'static str, width: usize, height: usize, needed: usize, got: usize },
    /// A stride is narrower than the plane's row.
    #[error("the {plane} plane's stride {stride} is narrower than its row of {row} samples")]
    Stride { plane: &'static str, stride: usize, row: usize },
    /// The output is not `width·height` bytes a channel.
    #[error("the output holds {got} bytes, a {width}×{height} picture needs {needed}")]
    Output { width: usize, height: usize, needed: usize, got: usize },
}

/// The YCbCr → RGB matrices ffmpeg 5.1 tells apart.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Matrix {
    /// ITU-R BT.601 (K_R 0.299, K_B 0.114): also every unlisted or unspecified value.
    #[default]
    Bt601,
    /// ITU-R BT.709 (K_R 0.2126, K_B 0.0722).
    Bt709,
    /// US FCC 73.682 (K_R 0.30, K_B 0.11).
    Fcc,
    /// SMPTE 240M (K_R 0.212, K_B 0.087).
    Smpte240m,
    /// ITU-R BT.2020, constant or non-constant luminance alike (K_R 0.2627, K_B 0.0593).
    Bt2020,
}

impl Matrix {
    /// The matrix ffmpeg 5.1 converts with for H.264 / ISO 23091-2
    /// matrix_coefficients `mc`.
    #[must_use]
    pub fn from_coefficients(mc: u8) -> Self {
        match mc {
            1 => Self::Bt709,
            4 => Self::Fcc,
            7 => Self::Smpte240m,
            9 | 10 => Self::Bt2020,
            _ => Self::Bt601,
        }
    }
}

/// How a picture's YUV maps to RGB: the matrix and whether Y spans 0–255
/// (full, "pc", `yuvj420p`) or 16–235 (limited, "tv").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Colour {
    pub matrix: Matrix,
    pub full_range: bool,
}

/// A colour description as an MP4 `colr` box signals it (nclx; nclc has no range).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Signalled {
    /// matrix_coefficients, when signalled.
    pub matrix: Option<u16>,
    /// full_range_flag, when signalled.
    pub full_range: Option<bool>,
}

impl Colour {
    /// The conversion ffmpeg 5.1 applies to a stream whose SPS says `vui` and
    /// whose container says `container`: the stream's fields first.
    pub(crate) fn resolve(vui: VuiColour, container: Signalled) -> Self {
        let mc = vui.matrix.map(u16::from).or(container.matrix).unwrap_or(2);
        let matrix = u8::try_from(mc).map_or(Matrix::Bt601, Matrix::from_coefficients);
        let full_range = vui.full_range.or(container.full_range).unwrap_or(false);
        Self { matrix, full_range }
    }
}

/// The planes of one 8-bit 4:2:0 picture: chroma planes of ⌈w/2⌉×⌈h/2⌉ samples.
#[derive(Clone, Copy, Debug)]
pub struct Yuv420<'a> {
    pub y: &'a [u8],
    pub u: &'a [u8],
    pub v: &'a [u8],
    /// Bytes from one row to the next in the Y plane.
    pub y_stride: usize,
    /// Bytes from one row to the next in the U and V planes.
    pub uv_stride: usize,
    pub width: usize,
    pub height: usize,
}

/// The 16-bit high-multiply coefficients of one (matrix, range).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Coefficients {
    pub y: i16,
    pub y_offset: i16,
    pub v_r: i16,
    pub u_g: i16,
    pub v_g: i16,
    pub u_b: i16,
}

/// The coefficients of `colour`, as measured on ffmpeg 5.1 (module docs).
#[must_use]
pub fn coefficients(colour: Colour) -> Coefficients {
    // [v_r, u_g, v_g, u_b] for limited and full range.
    let (limited, full) = match colour.matrix {
        Matrix::Bt601 => ([13075, -3209, -6660, 16525], [11485, -2819, -5850, 14516]),
        Matrix::Bt709 => ([14686, -1747, -4366, 17305], [12901, -1534, -3835, 15201]),
        Matrix::Fcc => ([13056, -3095, -6639, 16600], [11469, -2719, -5831, 14582]),
        Matrix::Smpte240m => ([14697, -2113, -4445, 17029], [12911, -1856, -3904, 14959]),
        Matrix::Bt2020 => ([13752, -1535, -5328, 17545], [12080, -1348, -4680, 15412]),
    };
    let ([v_r, u_g, v_g, u_b], y, y_offset) =
        if colour.full_range { (full, 8192, 0) } else { (limited, 9539, 16) };
    Coefficients { y, y_offset, v_r, u_g, v_g, u_b }
}

/// `⌊a·k / 2¹⁶⌋`: the high half of a 16×16-bit product (one SIMD
/// instruction, `pmulhw`, when the compiler vectorises a loop of them).
#[inline(always)]
fn mulhi(a: i16, k: i16) -> i16 {
    ((i32::from(a) * i32::from(k)) >> 16) as i16
}

/// Converts one 8-bit 4:2:0 picture to packed RGB24 exactly as the ffmpeg 5.1
/// CLI does (module docs).
///
/// # Arguments
/// * `src` – the three planes, their strides and the picture size.
/// * `colour` – the matrix and range, e.g. from `Colour::resolve`.
/// * `dst` – `width·height·3` bytes, rows top to bottom, R, G, B per pixel.
///
/// # Errors
/// [`YuvError`] when a plane or `dst` is too small for the picture size, checked
/// before any pixel is written.
pub fn yuv420_to_rgb24(src: &Yuv420<'_>, colour: Colour, dst: &mut [u8]) -> Result<(), YuvError> {
    convert::<RgbRows>(src, colour, dst)
}

/// Converts one 8-bit 4:2:0 picture straight to OpenCV gray: byte for byte
/// [`gray_pixel`] of the RGB24 picture that
/// [`yuv420_to_rgb24`] gives, without writing the RGB picture (step 1 needs
/// only the gray plane; half the time of the two passes).
///
/// # Arguments
/// * `src` – the three planes, their strides and the picture size.
/// * `colour` – the matrix and range, e.g. from `Colour::resolve`.
/// * `dst` – `width·height` bytes, rows top to bottom.
///
/// # Errors
/// [`YuvError`] when a plane or `dst` is too small for the picture size, checked
/// before any pixel is written.
pub fn yuv420_to_gray(src: &Yuv420<'_>, colour: Colour, dst: &mut [u8]) -> Result<(), YuvError> {
    convert::<GrayRows>(src, colour, dst)
}

/// Either conversion: the sizes checked, then the rows, with AVX2 where the CPU has it.
fn convert<R: Rows>(src: &Yuv420<'_>, colour: Colour, dst: &mut [u8]) -> Result<(), YuvError> {
    check(src, R::CHANNELS, dst.len())?;
    let k = coefficients(colour);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, as checked just above.
        unsafe { rows_avx2::<R>(src, k, dst) };
        return Ok(());
    }
    rows(src, k, dst, &mut R::new(src.width), false);
    Ok(())
}

/// Checks the planes against the picture size and `got`, the output's length
/// for `channels` bytes a pixel.
fn check(src: &Yuv420<'_>, channels: usize, got: usize) -> Result<(), YuvError> {
    let (w, h) = (src.width, src.height);
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let needed = w * h * channels;
    if got != needed {
        return Err(YuvError::Output { width: w, height: h, needed, got });
    }
    if w == 0 || h == 0 {
        return Ok(());
    }
    for (plane, data, stride, row, rows) in [
        ("Y", src.y, src.y_stride, w, h),
        ("U", src.u, src.uv_stride, cw, ch),
        ("V", src.v, src.uv_stride, cw, ch),
    ] {
        if stride < row {
            return Err(YuvError::Stride { plane, stride, row });
        }
        let needed = stride * (rows - 1) + row;
        if data.len() < needed {
            return Err(YuvError::PlaneTooShort {
                plane,
                width: w,
                height: h,
                needed,
                got: data.len(),
            });
        }
    }
    Ok(())
}

/// [`rows`] compiled for AVX2: twice the lanes for every loop the compiler
/// vectorises, and the intrinsics of the widening and of the gray sum.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rows_avx2<R: Rows>(src: &Yuv420<'_>, k: Coefficients, dst: &mut [u8]) {
    rows(src, k, dst, &mut R::new(src.width), true);
}

/// What becomes of a row's luma and chroma terms. A trait, not a closure: a
/// closure's body is a function of its own, which need not be inlined into
/// the AVX2 copies and would then be compiled without AVX2.
trait Rows {
    /// Output bytes a pixel.
    const CHANNELS: usize;
    /// The writer of rows `width` pixels wide.
    fn new(width: usize) -> Self;
    /// Writes one row of `out` from its luma terms and the chroma terms;
    /// `avx2` is true only under [`rows_avx2`], called after the CPU check.
    fn row(&mut self, luma: &[i16], terms: &[Vec<i16>; 3], out: &mut [u8], avx2: bool);
}

/// Packed RGB24, through planar rows (the scratch).
struct RgbRows([Vec<u8>; 3]);

impl Rows for RgbRows {
    const CHANNELS: usize = 3;

    fn new(width: usize) -> Self {
        Self([vec![0u8; width], vec![0u8; width], vec![0u8; width]])
    }

    #[inline(always)]
    fn row(&mut self, luma: &[i16], terms: &[Vec<i16>; 3], out: &mut [u8], _: bool) {
        let w = luma.len();
        for (plane, t) in self.0.iter_mut().zip(terms) {
            add_clamped(luma, &t[..w], plane);
        }
        pack(&self.0, out);
    }
}

/// OpenCV gray of the RGB: R, G and B of a pixel stay in registers.
struct GrayRows;

impl Rows for GrayRows {
    const CHANNELS: usize = 1;

    fn new(_: usize) -> Self {
        Self
    }

    #[inline(always)]
    fn row(&mut self, luma: &[i16], [r, g, b]: &[Vec<i16>; 3], out: &mut [u8], avx2: bool) {
        let w = luma.len();
        let (out, r, g, b) = (&mut out[..w], &r[..w], &g[..w], &b[..w]);
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: `avx2` is true only under `rows_avx2`, called after the check.
            done = unsafe { gray_row_avx2(luma, r, g, b, out) };
        }
        // The rest (or all, without AVX2): the compiler's loop here stays
        // scalar, and ran slower than the RGB conversion and gray together.
        for i in done..w {
            let l = luma[i];
            out[i] = gray_pixel(clamped(l, r[i]), clamped(l, g[i]), clamped(l, b[i]));
        }
    }
}

/// [`GrayRows`] sixteen pixels at a time: R, G and B clamped in 16-bit lanes,
/// then [`gray_pixel`]'s sum as two pairwise multiply-adds, (R, G)·(4899, 9617)
/// and (B, 1)·(1868, 8192), in 32-bit lanes (exact: the sum stays below 2²³).
/// Returns how many pixels it wrote: all but the last `w mod 16`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gray_row_avx2(luma: &[i16], r: &[i16], g: &[i16], b: &[i16], out: &mut [u8]) -> usize {
    use std::arch::x86_64::{
        __m128i, __m256i, _mm_storeu_si128, _mm256_add_epi16, _mm256_add_epi32,
        _mm256_castsi256_si128, _mm256_loadu_si256, _mm256_madd_epi16, _mm256_max_epi16,
        _mm256_min_epi16, _mm256_packs_epi32, _mm256_packus_epi16, _mm256_permute4x64_epi64,
        _mm256_set1_epi16, _mm256_set1_epi32, _mm256_setzero_si256, _mm256_srai_epi32,
        _mm256_unpackhi_epi16, _mm256_unpacklo_epi16,
    };
    let w = [luma.len(), r.len(), g.len(), b.len(), out.len()].into_iter().min().unwrap_or(0);
    let (zero, top, one) = (_mm256_setzero_si256(), _mm256_set1_epi16(255), _mm256_set1_epi16(1));
    // Each 32-bit lane holds a pair of 16-bit weights, the first in the low half.
    let w_rg = _mm256_set1_epi32((9617 << 16) | 4899);
    let w_b1 = _mm256_set1_epi32((8192 << 16) | 1868);
    let mut i = 0;
    while i + 16 <= w {
        // SAFETY: i + 16 ≤ the length of every slice, so the 32-byte loads
        // and the 16-byte store stay inside them.
        let load = |s: &[i16]| unsafe { _mm256_loadu_si256(s.as_ptr().add(i).cast::<__m256i>()) };
        let l = load(luma);
        let [cr, cg, cb] = [r, g, b]
            .map(|t| _mm256_min_epi16(_mm256_max_epi16(_mm256_add_epi16(l, load(t)), zero), top));
        // The pairs interleave within each 128-bit half, and packing undoes it.
        let sum = |rg: __m256i, b1: __m256i| {
            let s = _mm256_add_epi32(_mm256_madd_epi16(rg, w_rg), _mm256_madd_epi16(b1, w_b1));
            _mm256_srai_epi32::<14>(s)
        };
        let lo = sum(_mm256_unpacklo_epi16(cr, cg), _mm256_unpacklo_epi16(cb, one));
        let hi = sum(_mm256_unpackhi_epi16(cr, cg), _mm256_unpackhi_epi16(cb, one));
        let words = _mm256_packs_epi32(lo, hi);
        // Bytes 0–7 in the low quadword of each half: gather quadwords 0 and 2.
        let bytes = _mm256_permute4x64_epi64::<0b10_00>(_mm256_packus_epi16(words, words));
        // SAFETY: as above.
        unsafe {
            _mm_storeu_si128(
                out.as_mut_ptr().add(i).cast::<__m128i>(),
                _mm256_castsi256_si128(bytes),
            )
        };
        i += 16;
    }
    i
}

/// The row loop shared by both outputs: each chroma row's R, G and B terms
/// (shared by 2×2 pixels, widened to one per pixel) and each row's luma
/// terms, handed to `out` with the row's output bytes. The loops the
/// compiler is left to vectorise are over plain slices of one length.
#[inline(always)]
fn rows<R: Rows>(src: &Yuv420<'_>, k: Coefficients, dst: &mut [u8], out: &mut R, avx2: bool) {
    let (w, cw) = (src.width, src.width.div_ceil(2));
    if w == 0 {
        return;
    }
    let mut terms = [vec![0i16; w + 1], vec![0i16; w + 1], vec![0i16; w + 1]];
    let mut half = [vec![0i16; cw], vec![0i16; cw], vec![0i16; cw]];
    let mut luma = vec![0i16; w];
    for (row, bytes) in dst.chunks_exact_mut(w * R::CHANNELS).enumerate() {
        if row % 2 == 0 {
            let c = row / 2 * src.uv_stride;
            let uv = (&src.u[c..c + cw], &src.v[c..c + cw]);
            chroma_terms(uv, k, &mut half, &mut terms, avx2);
        }
        let y = &src.y[row * src.y_stride..row * src.y_stride + w];
        luma_terms(y, k, &mut luma);
        out.row(&luma, &terms, bytes, avx2);
    }
}

/// The chroma terms of one chroma row, one per chroma sample in `half`, then
/// each written twice (pixels 2i and 2i+1) in `terms`. Two loops, each of a
/// form that vectorises (one loop writing pairs stayed scalar in some builds).
#[inline(always)]
fn chroma_terms(
    (u, v): (&[u8], &[u8]),
    k: Coefficients,
    half: &mut [Vec<i16>; 3],
    terms: &mut [Vec<i16>; 3],
    avx2: bool,
) {
    let n = u.len().min(v.len()).min(half[0].len());
    let (u, v) = (&u[..n], &v[..n]);
    let [hr, hg, hb] = half;
    let (hr, hg, hb) = (&mut hr[..n], &mut hg[..n], &mut hb[..n]);
    for i in 0..n {
        // 8·(C − 128) fits 16 bits, and so do the terms (|t| ≤ 2¹⁰·2¹⁵ / 2¹⁶ each).
        let (u, v) = ((i16::from(u[i]) - 128) * 8, (i16::from(v[i]) - 128) * 8);
        hr[i] = mulhi(v, k.v_r);
        hg[i] = mulhi(u, k.u_g) + mulhi(v, k.v_g);
        hb[i] = mulhi(u, k.u_b);
    }
    for (t, h) in terms.iter_mut().zip(half.iter()) {
        let h = &h[..n];
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: `avx2` is true only under `rows_avx2`, called after the check.
            done = unsafe { widen_avx2(h, t) };
        }
        for (i, &c) in h.iter().enumerate().skip(done) {
            if let Some(pair) = t.get_mut(2 * i..2 * i + 2) {
                pair.fill(c);
            }
        }
    }
}

/// Writes `h[i]` to `t[2i]` and `t[2i + 1]`, sixteen samples at a time;
/// returns how many samples it did (all but the last `len mod 16`, and none
/// past where `t` ends).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn widen_avx2(h: &[i16], t: &mut [i16]) -> usize {
    use std::arch::x86_64::{
        __m256i, _mm256_loadu_si256, _mm256_permute4x64_epi64, _mm256_storeu_si256,
        _mm256_unpackhi_epi16, _mm256_unpacklo_epi16,
    };
    let n = h.len().min(t.len() / 2);
    let mut i = 0;
    while i + 16 <= n {
        // SAFETY: i + 16 ≤ h.len() and 2i + 32 ≤ t.len().
        unsafe {
            let x = _mm256_loadu_si256(h.as_ptr().add(i).cast::<__m256i>());
            // Quadwords 0, 2 | 1, 3: each unpack then doubles one quadword per half.
            let x = _mm256_permute4x64_epi64::<0b11_01_10_00>(x);
            let out = t.as_mut_ptr().add(2 * i).cast::<__m256i>();
            _mm256_storeu_si256(out, _mm256_unpacklo_epi16(x, x));
            _mm256_storeu_si256(out.add(1), _mm256_unpackhi_epi16(x, x));
        }
        i += 16;
    }
    i
}

/// `mulhi(8·(Y − y_off), k_y)` for one row.
#[inline(always)]
fn luma_terms(y: &[u8], k: Coefficients, out: &mut [i16]) {
    for (o, &y) in out.iter_mut().zip(y) {
        *o = mulhi((i16::from(y) - k.y_offset) * 8, k.y);
    }
}

/// `clamp(luma + term)` to 0…255.
#[inline(always)]
fn clamped(luma: i16, term: i16) -> u8 {
    (luma + term).clamp(0, 255) as u8
}

/// [`clamped`] for one channel of one row.
#[inline(always)]
fn add_clamped(luma: &[i16], term: &[i16], out: &mut [u8]) {
    for ((o, &l), &t) in out.iter_mut().zip(luma).zip(term) {
        *o = clamped(l, t);
    }
}

/// Interleaves planar R, G and B rows into packed RGB24.
#[inline(always)]
fn pack(planar: &[Vec<u8>; 3], out: &mut [u8]) {
    let [r, g, b] = planar;
    for (((o, &r), &g), &b) in out.chunks_exact_mut(3).zip(r).zip(g).zip(b) {
        o[0] = r;
        o[1] = g;
        o[2] = b;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The formula of the module docs, pixel by pixel, in 64-bit arithmetic.
    fn reference(p: &Yuv420<'_>, colour: Colour) -> Vec<u8> {
        let k = coefficients(colour);
        let hi = |a: i64, c: i16| (a * i64::from(c)).div_euclid(65536);
        let mut out = Vec::new();
        for y in 0..p.height {
            for x in 0..p.width {
                let l = hi((i64::from(p.y[y * p.y_stride + x]) - i64::from(k.y_offset)) * 8, k.y);
                let c = y / 2 * p.uv_stride + x / 2;
                let (u, v) = ((i64::from(p.u[c]) - 128) * 8, (i64::from(p.v[c]) - 128) * 8);
                for t in [hi(v, k.v_r), hi(u, k.u_g) + hi(v, k.v_g), hi(u, k.u_b)] {
                    out.push((l + t).clamp(0, 255) as u8);
                }
            }
        }
        out
    }

    fn planes(w: usize, h: usize, pad: usize, seed: u64) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
        let mut s = seed;
        let mut next = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 56) as u8
        };
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let y = (0..(w + pad) * h).map(|_| next()).collect();
        let u = (0..(cw + pad) * ch).map(|_| next()).collect();
        let v = (0..(cw + pad) * ch).map(|_| next()).collect();
        (y, u, v)
    }

    #[test]
    fn matches_the_formula_at_every_size_and_colour() {
        let colours =
            [Matrix::Bt601, Matrix::Bt709, Matrix::Fcc, Matrix::Smpte240m, Matrix::Bt2020]
                .into_iter()
                .flat_map(|matrix| [false, true].map(|full_range| Colour { matrix, full_range }));
        for (i, colour) in colours.enumerate() {
            for (w, h) in
                [(1, 1), (2, 2), (3, 2), (16, 8), (17, 5), (33, 32), (47, 6), (64, 4), (160, 128)]
            {
                let pad = i % 3 * 7;
                let (y, u, v) = planes(w, h, pad, i as u64 * 100 + w as u64);
                let p = Yuv420 {
                    y: &y,
                    u: &u,
                    v: &v,
                    y_stride: w + pad,
                    uv_stride: w.div_ceil(2) + pad,
                    width: w,
                    height: h,
                };
                let mut out = vec![0; w * h * 3];
                yuv420_to_rgb24(&p, colour, &mut out).unwrap();
                let rgb_want = reference(&p, colour);
                assert!(out == rgb_want, "{w}×{h} {colour:?}");
                // The fused gray is the gray of those RGB bytes.
                let mut gray = vec![0; w * h];
                yuv420_to_gray(&p, colour, &mut gray).unwrap();
                let want: Vec<u8> = rgb_want
                    .as_chunks::<3>()
                    .0
                    .iter()
                    .map(|&[r, g, b]| gray_pixel(r, g, b))
                    .collect();
                assert!(gray == want, "gray {w}×{h} {colour:?}");
                // The paths without AVX2 give the same bytes.
                rows(&p, coefficients(colour), &mut out, &mut RgbRows::new(w), false);
                assert!(out == rgb_want, "scalar {w}×{h} {colour:?}");
                rows(&p, coefficients(colour), &mut gray, &mut GrayRows::new(w), false);
                assert!(gray == want, "scalar gray {w}×{h} {colour:?}");
            }
        }
    }

    #[test]
    fn grey_is_grey_and_limited_range_spans_0_to_255() {
        let (y, u, v) = ([16u8, 235], [128u8], [128u8]);
        let p = Yuv420 { y: &y, u: &u, v: &v, y_stride: 2, uv_stride: 1, width: 2, height: 1 };
        let mut out = [0u8; 6];
        yuv420_to_rgb24(&p, Colour::default(), &mut out).unwrap();
        assert_eq!(out, [0, 0, 0, 255, 255, 255]);
    }

    #[test]
    fn sizes_are_checked_before_writing() {
        let (y, u, v) = ([0u8; 16], [0u8; 4], [0u8; 3]);
        let p = Yuv420 { y: &y, u: &u, v: &v, y_stride: 4, uv_stride: 2, width: 4, height: 4 };
        let mut out = vec![7u8; 48];
        let e = yuv420_to_rgb24(&p, Colour::default(), &mut out).unwrap_err();
        assert!(matches!(e, YuvError::PlaneTooShort { plane: "V", .. }), "{e}");
        assert!(out.iter().all(|&b| b == 7));
        let e = yuv420_to_rgb24(&p, Colour::default(), &mut out[..47]).unwrap_err();
        assert!(matches!(e, YuvError::Output { needed: 48, .. }), "{e}");
        let e = yuv420_to_gray(&p, Colour::default(), &mut out[..17]).unwrap_err();
        assert!(matches!(e, YuvError::Output { needed: 16, .. }), "{e}");
        let narrow = Yuv420 { y_stride: 3, ..p };
        assert!(matches!(
            yuv420_to_rgb24(&narrow, Colour::default(), &mut out),
            Err(YuvError::Stride { .. })
        ));
    }

    #[test]
    fn the_stream_outranks_the_container_field_by_field() {
        let vui = |matrix, full_range| VuiColour { matrix, full_range };
        let colr = |matrix, full_range| Signalled { matrix, full_range };
        let c = |matrix, full_range| Colour { matrix, full_range };
        assert_eq!(Colour::resolve(vui(None, None), colr(None, None)), c(Matrix::Bt601, false));
        assert_eq!(
            Colour::resolve(vui(Some(1), Some(false)), colr(Some(5), Some(true))),
            c(Matrix::Bt709, false)
        );
        assert_eq!(
            Colour::resolve(vui(None, Some(true)), colr(Some(1), None)),
            c(Matrix::Bt709, true)
        );
        // "Unspecified" in the stream still hides the container's matrix.
        assert_eq!(
            Colour::resolve(vui(Some(2), None), colr(Some(1), Some(true))),
            c(Matrix::Bt601, true)
        );
        for (mc, m) in [
            (0, Matrix::Bt601),
            (4, Matrix::Fcc),
            (7, Matrix::Smpte240m),
            (8, Matrix::Bt601),
            (10, Matrix::Bt2020),
            (14, Matrix::Bt601),
        ] {
            assert_eq!(Matrix::from_coefficients(mc), m, "{mc}");
        }
    }
}
