//! Bit reading of H.264 RBSPs: Exp-Golomb codes, the SPS fields that say whether
//! openh264 can decode a stream and what picture size it codes, and the colour
//! description of its VUI.

/// Reads the bits of an RBSP (emulation-prevention bytes removed).
pub(crate) struct Bits {
    data: Vec<u8>,
    pos: usize,
}

impl Bits {
    pub(crate) fn new(nal: &[u8]) -> Self {
        let mut data = Vec::with_capacity(nal.len());
        let mut zeros = 0;
        for &b in nal {
            if zeros >= 2 && b == 3 {
                zeros = 0;
                continue;
            }
            zeros = if b == 0 { zeros + 1 } else { 0 };
            data.push(b);
        }
        Self { data, pos: 0 }
    }

    pub(crate) fn bit(&mut self) -> Option<u32> {
        let byte = *self.data.get(self.pos / 8)?;
        let b = (byte >> (7 - self.pos % 8)) & 1;
        self.pos += 1;
        Some(u32::from(b))
    }

    pub(crate) fn bits(&mut self, n: u32) -> Option<u32> {
        (0..n).try_fold(0u32, |v, _| Some((v << 1) | self.bit()?))
    }

    /// Exp-Golomb ue(v).
    pub(crate) fn ue(&mut self) -> Option<u32> {
        let mut zeros = 0;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        Some((1u32 << zeros) - 1 + self.bits(zeros)?)
    }

    /// Exp-Golomb se(v); only its length matters here, so it saturates.
    pub(crate) fn se(&mut self) -> Option<i64> {
        let k = i64::from(self.ue()?);
        Some(if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) })
    }

    /// Skips `n` bits.
    fn skip(&mut self, n: usize) -> Option<()> {
        self.pos += n;
        (self.pos <= self.data.len() * 8).then_some(())
    }
}

/// What an SPS's VUI says about colour (H.264 §E.1.1): each field is `None`
/// when the stream does not signal it (no VUI, no video_signal_type, no
/// colour_description).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct VuiColour {
    /// matrix_coefficients (Table E-5): 1 BT.709, 5/6 BT.601, 9 BT.2020, …
    pub matrix: Option<u8>,
    /// video_full_range_flag.
    pub full_range: Option<bool>,
}

/// The colour description of an SPS NAL unit (header byte included). An SPS
/// cut short before its VUI reads as "not signalled".
///
/// H.264 §7.3.2.1.1 up to vui_parameters_present_flag, then §E.1.1 up to
/// matrix_coefficients: aspect_ratio_info, overscan_info, video_signal_type.
pub(crate) fn vui_colour(sps: &[u8]) -> VuiColour {
    parse_vui_colour(sps).unwrap_or_default()
}

/// The picture size an SPS NAL unit (header byte included) codes, after its
/// cropping window, as a decoder outputs it; `None` for an SPS cut short,
/// one whose size no level allows or that crops the picture to nothing, and
/// for field pictures (frame_mbs_only_flag 0), whose size the decoder decides.
pub(crate) fn picture_size(sps: &[u8]) -> Option<(usize, usize)> {
    seq_head(&mut Bits::new(sps.get(1..)?))?
}

/// Reads an SPS's RBSP up to vui_parameters_present_flag (H.264 §7.3.2.1.1)
/// and returns the cropped picture size (§7.4.2.1.1: CropUnitX and CropUnitY
/// from chroma_format_idc), `None` inside for field pictures.
fn seq_head(b: &mut Bits) -> Option<Option<(usize, usize)>> {
    let profile = b.bits(8)?;
    b.bits(16)?;
    b.ue()?;
    // chroma_format_idc, and whether the planes are coded apart (as monochrome).
    let (mut chroma, mut separate) = (1, false);
    if matches!(profile, 100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135) {
        chroma = b.ue()?;
        if chroma == 3 {
            separate = b.bit()? == 1;
        }
        b.ue()?;
        b.ue()?;
        b.bit()?; // qpprime_y_zero_transform_bypass_flag
        if b.bit()? == 1 {
            // seq_scaling_list_present_flag[i], then scaling_list() (§7.3.2.1.1.1).
            for i in 0..if chroma == 3 { 12 } else { 8 } {
                if b.bit()? == 1 {
                    let size = if i < 6 { 16 } else { 64 };
                    let (mut last, mut next) = (8i64, 8i64);
                    for _ in 0..size {
                        if next != 0 {
                            next = (last + b.se()? + 256).rem_euclid(256);
                        }
                        if next != 0 {
                            last = next;
                        }
                    }
                }
            }
        }
    }
    b.ue()?; // log2_max_frame_num_minus4
    match b.ue()? {
        0 => {
            b.ue()?;
        }
        1 => {
            b.bit()?;
            b.se()?;
            b.se()?;
            for _ in 0..b.ue()? {
                b.se()?;
            }
        }
        _ => {}
    }
    b.ue()?; // max_num_ref_frames
    b.bit()?; // gaps_in_frame_num_value_allowed_flag
    let mbs_wide = u64::from(b.ue()?) + 1;
    let map_units_high = u64::from(b.ue()?) + 1;
    let frames_only = b.bit()? == 1;
    if !frames_only {
        b.bit()?; // mb_adaptive_frame_field_flag
    }
    b.bit()?; // direct_8x8_inference_flag
    let mut crop = [0u64; 4];
    if b.bit()? == 1 {
        for c in &mut crop {
            *c = u64::from(b.ue()?);
        }
    }
    if !frames_only {
        return Some(None);
    }
    // (SubWidthC, SubHeightC); monochrome counts in luma samples.
    let (unit_x, unit_y) = match (chroma, separate) {
        (1, _) => (2, 2),
        (2, _) => (2, 1),
        _ => (1, 1),
    };
    // Beyond the largest frame any level allows (MaxFS of level 6.2, Table
    // A-1), or cropped to nothing, the SPS is damaged: the decoder then says.
    if mbs_wide * map_units_high > 139_264 {
        return None;
    }
    let width = (mbs_wide * 16).checked_sub(unit_x * (crop[0] + crop[1]))?;
    let height = (map_units_high * 16).checked_sub(unit_y * (crop[2] + crop[3]))?;
    if width == 0 || height == 0 {
        return None;
    }
    Some(Some((usize::try_from(width).ok()?, usize::try_from(height).ok()?)))
}

fn parse_vui_colour(sps: &[u8]) -> Option<VuiColour> {
    let mut b = Bits::new(sps.get(1..)?);
    seq_head(&mut b)?;
    let mut colour = VuiColour::default();
    if b.bit()? == 0 {
        return Some(colour);
    }
    if b.bit()? == 1 && b.bits(8)? == 255 {
        b.skip(32)?; // sar_width, sar_height
    }
    if b.bit()? == 1 {
        b.bit()?; // overscan_appropriate_flag
    }
    if b.bit()? == 1 {
        b.bits(3)?; // video_format
        colour.full_range = Some(b.bit()? == 1);
        if b.bit()? == 1 {
            b.bits(16)?; // colour_primaries, transfer_characteristics
            colour.matrix = Some(b.bits(8)? as u8);
        }
    }
    Some(colour)
}

/// The format of an SPS that openh264 cannot decode ("4:2:2 10-bit",
/// "interlaced 4:2:0 8-bit"), or `None` for progressive 8-bit 4:2:0 (or an SPS
/// too short to tell: the decoder then says). openh264 decodes frames only:
/// field pictures and MBAFF (frame_mbs_only_flag 0, as recorders of
/// interlaced video write) it stops at with an error on the first picture.
pub(crate) fn unsupported_format(sps: &[u8]) -> Option<String> {
    let interlaced = seq_head(&mut Bits::new(sps.get(1..)?)) == Some(None);
    match (sampling(sps), interlaced) {
        (None, false) => None,
        (None, true) => Some("interlaced 4:2:0 8-bit".into()),
        (Some(f), false) => Some(f),
        (Some(f), true) => Some(format!("interlaced {f}")),
    }
}

/// The sampling and bit depth of an SPS other than 8-bit 4:2:0 ("4:2:2
/// 10-bit"), or `None` for 8-bit 4:2:0 (or an SPS too short to tell: the decoder then says).
/// H.264 §7.3.2.1.1: profile_idc, constraint flags, level_idc, seq_parameter_set_id,
/// then for the high profiles chroma_format_idc and the luma and chroma bit depths.
fn sampling(sps: &[u8]) -> Option<String> {
    let mut b = Bits::new(sps.get(1..)?);
    let profile = b.bits(8)?;
    b.bits(16)?;
    b.ue()?;
    if !matches!(profile, 100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135)
    {
        return None;
    }
    let chroma = b.ue()?;
    if chroma == 3 {
        b.bit()?;
    }
    // ue(v) reaches 2^32 − 2: saturate rather than wrap.
    let (luma_bits, chroma_bits) = (b.ue()?.saturating_add(8), b.ue()?.saturating_add(8));
    if chroma == 1 && luma_bits == 8 && chroma_bits == 8 {
        return None;
    }
    let sampling = match chroma {
        0 => "monochrome 4:0:0",
        1 => "4:2:0",
        2 => "4:2:2",
        _ => "4:4:4",
    };
    Some(format!("{sampling} {luma_bits}-bit"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
    }

    #[test]
    fn reads_the_colour_description_as_ffprobe_does() {
        let vui = |matrix, full_range| VuiColour { matrix, full_range };
        for (sps, want) in [
            // x264, High profile, no video_signal_type (tests/data/bframes_high.mp4).
            ("6764000bacd942846c0440000003004000000c83c50a6580", vui(None, None)),
            // The same through h264_metadata: BT.709 full range; full range alone;
            // BT.2020 after an extended sample aspect ratio (aspect_ratio_idc 255).
            ("6764000bacd942846c05b808080a000003000200000300641e28532c", vui(Some(1), Some(true))),
            ("6764000bacd942846c05b2000003000200000300641e28532c", vui(None, Some(true))),
            (
                "6764000bacd942846ffc03fc0401a848084a000003000200000300641e28532c",
                vui(Some(9), Some(false)),
            ),
            // x264 with scaling matrices (cqm=jvt), BT.709 full range.
            ("6764000aacd9447b016e040402800000030080000019078912cb", vui(Some(1), Some(true))),
            // Cut short before the VUI: nothing signalled.
            ("6764000bacd9", vui(None, None)),
        ] {
            assert_eq!(vui_colour(&hex(sps)), want, "{sps}");
        }
    }

    #[test]
    fn reads_the_cropped_picture_size_as_ffprobe_does() {
        for (sps, want) in [
            // tests/data/bframes_high.mp4: whole macroblocks, no cropping.
            ("6764000bacd942846c0440000003004000000c83c50a6580", Some((160, 128))),
            // x264 at sizes that crop the last macroblocks: 4:2:0 crops in
            // pairs of samples, 4:4:4 in single ones (High 4:4:4, profile 244).
            ("6764000bacd9428de693011000000300100000030320f1429960", Some((150, 90))),
            ("67640028acd940780227e5c044000003000400000300c83c60c658", Some((1920, 1080))),
            ("6764000aacd9457e2223011000000300100000030320f1225960", Some((66, 34))),
            ("67f4000b919b2851bc5cf808800000030080000019078a14cb", Some((150, 90))),
            // Interlaced (field pictures): the decoder decides.
            ("67640015acd9429bf5808800000300080000030190f8a14cb0", None),
            // Cut short before the size.
            ("6764000bacd9", None),
            // A fuzzed SPS (tests/fuzz_parsers.rs) that crops all 160 columns.
            ("6764000aacff4426c0440000000000000000000000000058", None),
        ] {
            assert_eq!(picture_size(&hex(sps)), want, "{sps}");
        }
    }
}
