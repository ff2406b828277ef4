//! Where a DICOM file's pixel data lies, so frames are read from the file when
//! they are needed instead of holding the whole video in memory.
//!
//! The data set before the pixel data is parsed by dicom-rs; this finds the
//! top-level Pixel Data element (7FE0,0010) by its header and checks it:
//! - encapsulated (PS3.5 §A.4): OB or OW of undefined length, then items
//!   (FFFE,E000) of defined length, the first being the Basic Offset Table,
//!   closed by a sequence delimiter (FFFE,E0DD);
//! - native: the value length is the frames' size.
//!
//! A candidate counts only if all of it lies in the file and what follows it
//! is the end of the file or an element after the pixel data (padding,
//! signatures): a Pixel Data element nested in an icon sequence is followed by
//! an item delimiter or by the real Pixel Data, and is passed over.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

/// The pixel data of a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum PixelLayout {
    /// Encapsulated: the Basic Offset Table's values and the fragments after it
    /// (file offset of the data, length).
    Fragments { offset_table: Vec<u32>, fragments: Vec<(u64, u64)> },
    /// Native: the frames one after the other from `offset`.
    Native { offset: u64, len: u64 },
}

/// The pixel data element's tag as it appears in a little-endian file.
const PIXEL_DATA: [u8; 4] = [0xe0, 0x7f, 0x10, 0x00];
const ITEM: [u8; 4] = [0xfe, 0xff, 0x00, 0xe0];
const SEQUENCE_END: [u8; 4] = [0xfe, 0xff, 0xdd, 0xe0];
/// The most fragments one file may hold (a frame each at 60 fps for three days).
const MAX_FRAGMENTS: usize = 1 << 24;

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

fn read_at(file: &mut File, at: u64, buf: &mut [u8]) -> std::io::Result<()> {
    file.seek(SeekFrom::Start(at))?;
    file.read_exact(buf)
}

/// True when `at` is the end of the file or the start of a top-level element
/// that may follow the pixel data.
fn ends_data_set(file: &mut File, at: u64, len: u64) -> bool {
    if at == len {
        return true;
    }
    let mut tag = [0u8; 4];
    if read_at(file, at, &mut tag).is_err() {
        return false;
    }
    let group = u16::from_le_bytes([tag[0], tag[1]]);
    let element = u16::from_le_bytes([tag[2], tag[3]]);
    (group > 0x7fe0 || (group == 0x7fe0 && element > 0x0010)) && group != 0xfffe
}

/// Walks the items of an encapsulated pixel data value starting at `at`.
fn walk_items(file: &mut File, mut at: u64, len: u64) -> Option<PixelLayout> {
    let mut items: Vec<(u64, u64)> = Vec::new();
    let mut head = [0u8; 8];
    loop {
        read_at(file, at, &mut head).ok()?;
        let item_len = u64::from(u32_at(&head, 4)?);
        if head[..4] == SEQUENCE_END {
            let end = at + 8;
            if items.is_empty() || !ends_data_set(file, end, len) {
                return None;
            }
            break;
        }
        if head[..4] != ITEM || item_len == u64::from(u32::MAX) || items.len() >= MAX_FRAGMENTS {
            return None;
        }
        let data = at + 8;
        if data + item_len > len {
            return None;
        }
        items.push((data, item_len));
        at = data + item_len;
    }
    let (bot_at, bot_len) = items.remove(0);
    let mut bot = vec![0u8; usize::try_from(bot_len).ok()?];
    read_at(file, bot_at, &mut bot).ok()?;
    let offset_table = bot.chunks_exact(4).filter_map(|c| u32_at(c, 0)).collect();
    Some(PixelLayout::Fragments { offset_table, fragments: items })
}

/// Checks a native pixel data element whose tag is at `at`.
fn native_at(file: &mut File, at: u64, len: u64, want: u64) -> Option<PixelLayout> {
    let mut head = [0u8; 12];
    read_at(file, at, &mut head).ok()?;
    let explicit = matches!(&head[4..8], b"OB\0\0" | b"OW\0\0");
    let (data, value_len) = if explicit {
        (at + 12, u64::from(u32_at(&head, 8)?))
    } else {
        (at + 8, u64::from(u32_at(&head, 4)?))
    };
    // A value of odd size is padded to even length.
    let fits = value_len == want || value_len == want + 1;
    (fits && data + value_len <= len && ends_data_set(file, data + value_len, len))
        .then_some(PixelLayout::Native { offset: data, len: want })
}

/// Finds the pixel data of `file` (`len` bytes). `native_len` is the size the
/// image attributes give the frames, for native pixel data.
///
/// # Errors
/// A sentence saying what is missing or damaged.
pub(crate) fn locate(
    file: &mut File,
    len: u64,
    encapsulated: bool,
    native_len: u64,
) -> Result<PixelLayout, String> {
    let mut window = vec![0u8; 1 << 20];
    let mut start = 132u64;
    let mut seen_tag = false;
    while start + 4 <= len {
        let n = (len - start).min(window.len() as u64) as usize;
        read_at(file, start, &mut window[..n]).map_err(|e| format!("cannot read: {e}"))?;
        for p in memchr_tags(&window[..n]) {
            let at = start + p as u64;
            seen_tag = true;
            let found = if encapsulated {
                let mut head = [0u8; 12];
                read_at(file, at, &mut head).ok().and_then(|()| {
                    let ok = matches!(&head[4..8], b"OB\0\0" | b"OW\0\0")
                        && u32_at(&head, 8) == Some(u32::MAX);
                    if ok { walk_items(file, at + 12, len) } else { None }
                })
            } else {
                native_at(file, at, len, native_len)
            };
            if let Some(layout) = found {
                return Ok(layout);
            }
        }
        if n < window.len() {
            break;
        }
        // Overlap so a tag across the window's edge is seen.
        start += n as u64 - 3;
    }
    Err(match (seen_tag, encapsulated) {
        (false, _) => "the file holds no pixel data".to_string(),
        (true, true) => "the encapsulated pixel data is truncated or damaged: its fragments do not run to a sequence delimiter inside the file".to_string(),
        (true, false) => format!(
            "the pixel data is truncated or does not match the image attributes ({native_len} bytes expected)"
        ),
    })
}

/// Positions of the Pixel Data tag in `bytes`.
fn memchr_tags(bytes: &[u8]) -> impl Iterator<Item = usize> + '_ {
    bytes.windows(4).enumerate().filter(|(_, w)| *w == PIXEL_DATA).map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn element(tag: [u8; 4], vr: &[u8; 2], value: &[u8]) -> Vec<u8> {
        let mut v = tag.to_vec();
        v.extend_from_slice(vr);
        v.extend_from_slice(&[0, 0]);
        v.extend_from_slice(&(value.len() as u32).to_le_bytes());
        v.extend_from_slice(value);
        v
    }

    fn encapsulated(fragments: &[&[u8]]) -> Vec<u8> {
        let mut v = PIXEL_DATA.to_vec();
        v.extend_from_slice(b"OB\0\0");
        v.extend_from_slice(&u32::MAX.to_le_bytes());
        v.extend_from_slice(&ITEM);
        v.extend_from_slice(&0u32.to_le_bytes());
        for f in fragments {
            v.extend_from_slice(&ITEM);
            v.extend_from_slice(&(f.len() as u32).to_le_bytes());
            v.extend_from_slice(f);
        }
        v.extend_from_slice(&SEQUENCE_END);
        v.extend_from_slice(&[0; 4]);
        v
    }

    fn file_of(body: &[u8]) -> (tempfile::NamedTempFile, u64) {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(&[0; 128]).unwrap();
        f.write_all(b"DICM").unwrap();
        f.write_all(body).unwrap();
        let len = f.as_file().metadata().unwrap().len();
        (f, len)
    }

    #[test]
    fn finds_fragments_past_an_icon_image() {
        // An icon's native pixel data inside a sequence item comes first.
        let mut body = vec![0x88, 0x00, 0x00, 0x02, b'S', b'Q', 0, 0, 0xff, 0xff, 0xff, 0xff];
        body.extend_from_slice(&ITEM);
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        body.extend(encapsulated(&[b"icon"]));
        body.extend_from_slice(&[0xfe, 0xff, 0x0d, 0xe0, 0, 0, 0, 0]);
        body.extend_from_slice(&[0xfe, 0xff, 0xdd, 0xe0, 0, 0, 0, 0]);
        let at = 132 + body.len() as u64;
        body.extend(encapsulated(&[b"abcd", b"ef"]));
        let (f, len) = file_of(&body);
        let layout = locate(&mut f.reopen().unwrap(), len, true, 0).unwrap();
        let first = at + 12 + 8 + 8;
        assert_eq!(
            layout,
            PixelLayout::Fragments {
                offset_table: vec![],
                fragments: vec![(first, 4), (first + 4 + 8, 2)]
            }
        );
    }

    #[test]
    fn truncated_fragments_are_refused() {
        let mut body = encapsulated(&[b"abcdefgh"]);
        body.truncate(body.len() - 14);
        let (f, len) = file_of(&body);
        let e = locate(&mut f.reopen().unwrap(), len, true, 0).unwrap_err();
        assert!(e.contains("truncated"), "{e}");
    }

    #[test]
    fn native_pixel_data_must_match_the_attributes() {
        let body = element(PIXEL_DATA, b"OB", &[7; 12]);
        let (f, len) = file_of(&body);
        assert_eq!(
            locate(&mut f.reopen().unwrap(), len, false, 12).unwrap(),
            PixelLayout::Native { offset: 132 + 12, len: 12 }
        );
        assert!(locate(&mut f.reopen().unwrap(), len, false, 16).is_err());
        let (f, len) = file_of(&element([0x10, 0, 0x10, 0], b"PN", b"ab"));
        let e = locate(&mut f.reopen().unwrap(), len, false, 12).unwrap_err();
        assert!(e.contains("no pixel data"), "{e}");
    }
}
