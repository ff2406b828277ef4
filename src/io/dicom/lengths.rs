//! A walk over a DICOM file's element and item headers before dicom-rs parses
//! it: a damaged length that claims more bytes than the file holds is refused
//! here, instead of being allocated (up to 4 GiB) by the parser.
//!
//! The walk is linear (the elements of a sequence's items are walked as if at
//! the top level) and stops at the first Pixel Data element, whose value
//! [`super::pixel`] checks.

use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// VRs with a 2-byte length (PS3.5 §7.1.2); every other VR, an unknown one
/// included (as the parser reads it), has a 4-byte length after two reserved bytes.
const SHORT: [&[u8; 2]; 21] = [
    b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"PN",
    b"SH", b"SL", b"SS", b"ST", b"TM", b"UI", b"UL", b"US",
];
const UNDEFINED: u32 = u32::MAX;

/// Checks every defined length of `file` (`len` bytes) up to its pixel data.
///
/// # Errors
/// A sentence naming the element and the byte where its length runs out of the file.
pub(crate) fn check(path: &Path, len: u64) -> Result<(), String> {
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut r = BufReader::new(file);
    r.seek(SeekFrom::Start(132)).map_err(|e| format!("cannot read: {e}"))?;
    let mut at = 132u64;
    // The file meta group is explicit VR little endian; the data set's syntax
    // is read from it: implicit VR for 1.2.840.10008.1.2, else explicit.
    let mut implicit = false;
    let mut in_meta = true;
    let mut head = [0u8; 8];
    while at + 8 <= len {
        r.read_exact(&mut head).map_err(|e| format!("cannot read: {e}"))?;
        let group = u16::from_le_bytes([head[0], head[1]]);
        let element = u16::from_le_bytes([head[2], head[3]]);
        if in_meta && group != 0x0002 {
            in_meta = false;
        }
        if group == 0x7fe0 && element == 0x0010 {
            return Ok(());
        }
        // Items and delimiters, and implicit-VR elements: a 32-bit length.
        let (header, value_len) = if group == 0xfffe || (implicit && !in_meta) {
            (8u64, u32::from_le_bytes([head[4], head[5], head[6], head[7]]))
        } else if SHORT.iter().any(|v| v[..] == head[4..6]) {
            (8, u32::from(u16::from_le_bytes([head[6], head[7]])))
        } else {
            let mut l = [0u8; 4];
            r.read_exact(&mut l).map_err(|_| truncated(group, element, at, len))?;
            (12, u32::from_le_bytes(l))
        };
        let is_item = group == 0xfffe && element == 0xe000;
        // Undefined lengths (sequences, items) and items: their content is walked next.
        let skip = if value_len == UNDEFINED || is_item { 0 } else { u64::from(value_len) };
        if value_len != UNDEFINED && at + header + u64::from(value_len) > len {
            return Err(format!(
                "the element ({group:04X},{element:04X}) at byte {at} claims {value_len} bytes, past the end of the {len}-byte file (truncated or damaged)"
            ));
        }
        if in_meta && element == 0x0010 && skip > 0 && skip < 256 {
            let mut uid = vec![0u8; skip as usize];
            r.read_exact(&mut uid).map_err(|_| truncated(group, element, at, len))?;
            implicit = uid.strip_suffix(b"\0").unwrap_or(&uid) == b"1.2.840.10008.1.2";
        } else if skip > 0 {
            r.seek_relative(skip as i64).map_err(|e| format!("cannot read: {e}"))?;
        }
        at += header + skip;
    }
    Ok(())
}

fn truncated(group: u16, element: u16, at: u64, len: u64) -> String {
    format!(
        "the element ({group:04X},{element:04X}) at byte {at} is cut off by the end of the {len}-byte file"
    )
}
