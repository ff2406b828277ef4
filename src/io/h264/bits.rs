//! Bit reading of H.264 RBSPs: Exp-Golomb codes and the SPS fields that say whether openh264 can decode a stream.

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
}

/// The format of an SPS that openh264 cannot decode ("High 4:2:2 10-bit"), or
/// `None` for 8-bit 4:2:0 (or an SPS too short to tell: the decoder then says).
/// H.264 §7.3.2.1.1: profile_idc, constraint flags, level_idc, seq_parameter_set_id,
/// then for the high profiles chroma_format_idc and the luma and chroma bit depths.
pub(crate) fn unsupported_format(sps: &[u8]) -> Option<String> {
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
