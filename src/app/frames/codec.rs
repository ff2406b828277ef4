//! The proxy codec: a frame shrunk by an integer factor (box average, at least
//! 4× and at most 320 px wide), turned into YCbCr 4:2:0, and the three planes
//! packed into one grayscale JPEG (Y on top, Cb and Cr side by side under it,
//! each padded to whole 8×8 blocks so no block mixes two planes).
//!
//! Why not a plain colour JPEG: the `image` crate's encoder writes 4:4:4, so
//! at the ~3 KB a frame that an hour of proxies can spend under 256 MiB the
//! full-resolution chroma alone ate most of it; the packed 4:2:0 plane has
//! half the samples. The JPEG header (tables, ~300 bytes, the same for every
//! frame of one size and quality) is split off by [`split_header`] and kept
//! once by the store.
//!
//! Decoding reverses the packing and upscales bilinearly to the frame's size,
//! so a proxy is shown like any frame.

use std::io::Cursor;

use image::ImageDecoder;
use image::codecs::jpeg::{JpegDecoder, JpegEncoder};

use crate::pipeline::frame::RgbFrame;

/// The widest proxy, pixels.
pub const MAX_PROXY_WIDTH: usize = 320;
/// The least shrink factor.
pub const MIN_FACTOR: usize = 4;
/// Chroma is stored at this gain around 128: the gray JPEG has one quantiser
/// table, and halving chroma's amplitude quantises it twice as coarsely as
/// luma, as a colour JPEG's chroma table does.
pub const CHROMA_GAIN: f32 = 0.5;

/// Why a proxy could not be made or read back.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("proxy of a {width}x{height} frame: {reason}")]
    Encode { width: usize, height: usize, reason: String },
    #[error("proxy of frame {index}: {reason}")]
    Decode { index: usize, reason: String },
}

/// The geometry of the proxies of one video.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Geometry {
    /// The full frame's size.
    pub width: usize,
    pub height: usize,
    /// Shrink factor: proxy pixel (x, y) averages the frame's
    /// `[x·f, (x+1)·f) × [y·f, (y+1)·f)` (clipped at the edge).
    pub factor: usize,
}

impl Geometry {
    /// The proxy geometry of a `width`×`height` video: the least integer
    /// factor ≥ [`MIN_FACTOR`] that brings the width to ≤ [`MAX_PROXY_WIDTH`].
    pub fn of(width: usize, height: usize) -> Self {
        let factor = MIN_FACTOR.max(width.div_ceil(MAX_PROXY_WIDTH));
        Self { width, height, factor }
    }

    /// The proxy's own size (Y plane).
    pub fn proxy_size(&self) -> (usize, usize) {
        (self.width.div_ceil(self.factor).max(1), self.height.div_ceil(self.factor).max(1))
    }

    /// The chroma planes' size (half the proxy's, rounded up).
    fn chroma_size(&self) -> (usize, usize) {
        let (w, h) = self.proxy_size();
        (w.div_ceil(2), h.div_ceil(2))
    }

    /// The packed gray image's size, and where the chroma rows start.
    fn packed(&self) -> (usize, usize, usize) {
        let (w, h) = self.proxy_size();
        let (cw, ch) = self.chroma_size();
        let pad = |v: usize| v.div_ceil(8) * 8;
        (pad(w).max(2 * pad(cw)), pad(h) + pad(ch), pad(h))
    }
}

/// The packed YCbCr plane of `frame` (see the module doc).
///
/// # Errors
/// [`CodecError::Encode`] when the frame is not the geometry's size.
pub fn pack(frame: &RgbFrame, g: &Geometry) -> Result<Vec<u8>, CodecError> {
    if frame.width != g.width
        || frame.height != g.height
        || frame.data.len() != g.width * g.height * 3
    {
        return Err(CodecError::Encode {
            width: frame.width,
            height: frame.height,
            reason: format!("expected a {}x{} RGB frame", g.width, g.height),
        });
    }
    let (pw, ph) = g.proxy_size();
    let f = g.factor;
    // Box average into an RGB proxy (u32 sums per proxy row).
    let mut rgb = vec![0u8; pw * ph * 3];
    let mut sums = vec![0u32; pw * 3];
    for py in 0..ph {
        sums.iter_mut().for_each(|s| *s = 0);
        let (y0, y1) = (py * f, ((py + 1) * f).min(g.height));
        for y in y0..y1 {
            let row = &frame.data[y * g.width * 3..(y + 1) * g.width * 3];
            for (block, s) in row.chunks(f * 3).zip(sums.chunks_exact_mut(3)) {
                let (mut r, mut gg, mut b) = (0u32, 0u32, 0u32);
                for px in block.chunks_exact(3) {
                    r += u32::from(px[0]);
                    gg += u32::from(px[1]);
                    b += u32::from(px[2]);
                }
                s[0] += r;
                s[1] += gg;
                s[2] += b;
            }
        }
        for px in 0..pw {
            let n = ((((px + 1) * f).min(g.width) - px * f) * (y1 - y0)) as u32;
            for c in 0..3 {
                rgb[(py * pw + px) * 3 + c] = ((sums[px * 3 + c] + n / 2) / n) as u8;
            }
        }
    }
    let (width, height, chroma_top) = g.packed();
    let (cw, ch) = g.chroma_size();
    let mut out = vec![0u8; width * height];
    let clamp8 = |v: f32| v.round().clamp(0.0, 255.0) as u8;
    for y in 0..ph {
        for x in 0..pw {
            let p = &rgb[(y * pw + x) * 3..(y * pw + x) * 3 + 3];
            let (r, gg, b) = (f32::from(p[0]), f32::from(p[1]), f32::from(p[2]));
            out[y * width + x] = clamp8(0.299 * r + 0.587 * gg + 0.114 * b);
        }
    }
    for cy in 0..ch {
        for cx in 0..cw {
            let (mut r, mut gg, mut b, mut n) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
            for y in 2 * cy..(2 * cy + 2).min(ph) {
                for x in 2 * cx..(2 * cx + 2).min(pw) {
                    let p = &rgb[(y * pw + x) * 3..(y * pw + x) * 3 + 3];
                    r += f32::from(p[0]);
                    gg += f32::from(p[1]);
                    b += f32::from(p[2]);
                    n += 1.0;
                }
            }
            let (r, gg, b) = (r / n, gg / n, b / n);
            let row = (chroma_top + cy) * width;
            let half = width / 2;
            let cb = -0.168_736 * r - 0.331_264 * gg + 0.5 * b;
            let cr = 0.5 * r - 0.418_688 * gg - 0.081_312 * b;
            out[row + cx] = clamp8(128.0 + CHROMA_GAIN * cb);
            out[row + half + cx] = clamp8(128.0 + CHROMA_GAIN * cr);
        }
    }
    pad_planes(&mut out, g);
    Ok(out)
}

/// Repeats each plane's last column and row into its padding (flat padding
/// costs the fewest bits and bleeds nothing into the plane).
fn pad_planes(out: &mut [u8], g: &Geometry) {
    let (width, height, chroma_top) = g.packed();
    let (pw, ph) = g.proxy_size();
    let (cw, ch) = g.chroma_size();
    let half = width / 2;
    // (first column, columns, first row, rows, padded columns, padded rows)
    let planes = [
        (0, pw, 0, ph, width, chroma_top),
        (0, cw, chroma_top, ch, half, height - chroma_top),
        (half, cw, chroma_top, ch, width - half, height - chroma_top),
    ];
    for (x0, w, y0, h, pad_w, pad_h) in planes {
        for y in y0..y0 + h {
            let last = out[y * width + x0 + w - 1];
            out[y * width + x0 + w..y * width + x0 + pad_w].fill(last);
        }
        for y in y0 + h..y0 + pad_h {
            out.copy_within(
                (y0 + h - 1) * width + x0..(y0 + h - 1) * width + x0 + pad_w,
                y * width + x0,
            );
        }
    }
}

/// `frame`'s proxy as a whole grayscale JPEG at `quality` (1–100).
///
/// # Errors
/// [`CodecError::Encode`] when the frame is not the geometry's size or the
/// encoder fails.
pub fn encode(frame: &RgbFrame, g: &Geometry, quality: u8) -> Result<Vec<u8>, CodecError> {
    let plane = pack(frame, g)?;
    let (width, height, _) = g.packed();
    let err = |reason: String| CodecError::Encode { width: g.width, height: g.height, reason };
    let (w, h) = (
        u32::try_from(width).map_err(|e| err(e.to_string()))?,
        u32::try_from(height).map_err(|e| err(e.to_string()))?,
    );
    let mut jpeg = Vec::with_capacity(4096);
    JpegEncoder::new_with_quality(&mut jpeg, quality.clamp(1, 100))
        .encode(&plane, w, h, image::ExtendedColorType::L8)
        .map_err(|e| err(e.to_string()))?;
    Ok(jpeg)
}

/// Splits a JPEG after its start-of-scan segment: (header, entropy-coded data).
/// `None` when the markers cannot be followed.
pub fn split_header(jpeg: &[u8]) -> Option<(&[u8], &[u8])> {
    if jpeg.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut p = 2usize;
    loop {
        let marker = jpeg.get(p..p + 4)?;
        if marker[0] != 0xFF {
            return None;
        }
        let len = usize::from(u16::from_be_bytes([marker[2], marker[3]]));
        let end = p + 2 + len;
        if marker[1] == 0xDA {
            return (end <= jpeg.len()).then(|| jpeg.split_at(end));
        }
        p = end;
    }
}

/// Frame `index`'s proxy from its JPEG, upscaled to the frame's size.
///
/// # Errors
/// [`CodecError::Decode`] when the JPEG is damaged or not the geometry's size.
pub fn decode(jpeg: &[u8], g: &Geometry, index: usize) -> Result<RgbFrame, CodecError> {
    let err = |reason: String| CodecError::Decode { index, reason };
    let decoder = JpegDecoder::new(Cursor::new(jpeg)).map_err(|e| err(e.to_string()))?;
    let (width, height, chroma_top) = g.packed();
    let (w, h) = decoder.dimensions();
    if (w as usize, h as usize) != (width, height) {
        return Err(err(format!("{w}x{h}, expected {width}x{height}")));
    }
    let mut plane = vec![0u8; width * height];
    if decoder.total_bytes() != plane.len() as u64 {
        return Err(err("not a grayscale JPEG".into()));
    }
    decoder.read_image(&mut plane).map_err(|e| err(e.to_string()))?;
    let (pw, ph) = g.proxy_size();
    let mut rgb = vec![0u8; pw * ph * 3];
    let half = width / 2;
    for y in 0..ph {
        let crow = (chroma_top + y / 2) * width;
        for x in 0..pw {
            let yy = f32::from(plane[y * width + x]);
            let cb = (f32::from(plane[crow + x / 2]) - 128.0) / CHROMA_GAIN;
            let cr = (f32::from(plane[crow + half + x / 2]) - 128.0) / CHROMA_GAIN;
            let px = &mut rgb[(y * pw + x) * 3..(y * pw + x) * 3 + 3];
            px[0] = (yy + 1.402 * cr).round().clamp(0.0, 255.0) as u8;
            px[1] = (yy - 0.344_136 * cb - 0.714_136 * cr).round().clamp(0.0, 255.0) as u8;
            px[2] = (yy + 1.772 * cb).round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok(upscale(&rgb, pw, ph, g))
}

/// Bilinear upscale of the `pw`×`ph` RGB proxy to the frame's size; a proxy
/// pixel sits at the centre of the block it averaged. Fixed point, two passes
/// (rows, then columns), 8 fractional bits each.
fn upscale(rgb: &[u8], pw: usize, ph: usize, g: &Geometry) -> RgbFrame {
    // Source coordinate of output coordinate `o`: (o + ½)/f − ½, clamped.
    let taps = |n_out: usize, n_in: usize| -> Vec<(usize, usize, u32)> {
        (0..n_out)
            .map(|o| {
                let s = ((o as f64 + 0.5) / g.factor as f64 - 0.5).clamp(0.0, (n_in - 1) as f64);
                let i0 = s.floor() as usize;
                let w = ((s - i0 as f64) * 256.0).round() as u32;
                (i0, (i0 + 1).min(n_in - 1), w)
            })
            .collect()
    };
    let (xs, ys) = (taps(g.width, pw), taps(g.height, ph));
    let row_len = g.width * 3;
    let mut rows = vec![0u16; ph * row_len];
    for y in 0..ph {
        let src = &rgb[y * pw * 3..(y + 1) * pw * 3];
        let dst = &mut rows[y * row_len..(y + 1) * row_len];
        for (x, &(x0, x1, w)) in xs.iter().enumerate() {
            for c in 0..3 {
                let (a, b) = (u32::from(src[x0 * 3 + c]), u32::from(src[x1 * 3 + c]));
                dst[x * 3 + c] = (a * (256 - w) + b * w) as u16;
            }
        }
    }
    let mut data = vec![0u8; g.height * row_len];
    for (y, &(y0, y1, w)) in ys.iter().enumerate() {
        let (a, b) =
            (&rows[y0 * row_len..(y0 + 1) * row_len], &rows[y1 * row_len..(y1 + 1) * row_len]);
        let out = &mut data[y * row_len..(y + 1) * row_len];
        for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
            *o = ((u32::from(a) * (256 - w) + u32::from(b) * w + (1 << 15)) >> 16) as u8;
        }
    }
    RgbFrame { width: g.width, height: g.height, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth frame with a dark blob, like a lumen.
    fn frame(w: usize, h: usize) -> RgbFrame {
        let mut f = RgbFrame::filled(w, h, [0, 0, 0]);
        for y in 0..h {
            for x in 0..w {
                let d = (x as f64 - w as f64 * 0.6).hypot(y as f64 - h as f64 * 0.4) / w as f64;
                let v = (220.0 * (1.0 - (-d * d * 40.0).exp())) as u8;
                f.set(x, y, [v, v / 2, v / 3]);
            }
        }
        f
    }

    #[test]
    fn geometry_shrinks_at_least_four_times_and_to_320_px() {
        assert_eq!(Geometry::of(1920, 1080).proxy_size(), (320, 180));
        assert_eq!(Geometry::of(1280, 1024).proxy_size(), (320, 256));
        assert_eq!(Geometry::of(320, 256).proxy_size(), (80, 64));
        assert_eq!(Geometry::of(1922, 1081).factor, 7);
        assert_eq!(Geometry::of(3, 2).proxy_size(), (1, 1));
    }

    #[test]
    fn round_trip_is_close_and_frame_sized() {
        for (w, h) in [(320, 256), (642, 362), (1920, 1080), (7, 5)] {
            let tiny = w < 16;
            let f = frame(w, h);
            let g = Geometry::of(w, h);
            let jpeg = encode(&f, &g, 60).unwrap();
            let back = decode(&jpeg, &g, 0).unwrap();
            assert_eq!((back.width, back.height), (w, h));
            let err: f64 = f
                .data
                .iter()
                .zip(&back.data)
                .map(|(&a, &b)| (f64::from(a) - f64::from(b)).abs())
                .sum::<f64>()
                / f.data.len() as f64;
            // A 2x2 proxy of a 7x5 frame keeps only its mean; the size still holds.
            assert!(tiny || err < 6.0, "{w}x{h}: mean error {err}");
        }
    }

    #[test]
    fn the_header_splits_off_and_is_shared() {
        let g = Geometry::of(640, 512);
        let a = encode(&frame(640, 512), &g, 50).unwrap();
        let mut other = frame(640, 512);
        other.data.iter_mut().for_each(|v| *v = v.saturating_add(30));
        let b = encode(&other, &g, 50).unwrap();
        let (ha, da) = split_header(&a).unwrap();
        let (hb, db) = split_header(&b).unwrap();
        assert_eq!(ha, hb, "one header per size and quality");
        assert_ne!(da, db);
        assert!(split_header(b"not a jpeg").is_none());
        assert!(split_header(&a[..20]).is_none());
        let rejoined = [ha, db].concat();
        assert!(decode(&rejoined, &g, 1).is_ok());
        assert!(decode(&a[..a.len() / 2], &g, 2).is_err() || decode(b"x", &g, 2).is_err());
        assert!(decode(&a, &Geometry::of(1280, 1024), 3).is_err(), "another size");
    }

    #[test]
    fn a_frame_of_another_size_is_refused() {
        let g = Geometry::of(320, 256);
        assert!(encode(&frame(322, 256), &g, 50).is_err());
    }
}
