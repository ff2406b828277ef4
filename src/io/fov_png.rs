//! Field-of-view masks given by hand as PNG (`--fov mask:PNG`).

use std::path::{Path, PathBuf};

use crate::pipeline::fov::{FovKind, FovMask};

#[derive(Debug, thiserror::Error)]
pub enum FovPngError {
    #[error("cannot read the field-of-view mask {}: {reason}", path.display())]
    Read { path: PathBuf, reason: String },
    #[error(
        "the field-of-view mask {} is {got_w}x{got_h}, but the video's frames are {want_w}x{want_h}",
        path.display()
    )]
    Size { path: PathBuf, got_w: usize, got_h: usize, want_w: usize, want_h: usize },
    #[error("the field-of-view mask {} has no pixel inside (brighter than mid-gray)", path.display())]
    Empty { path: PathBuf },
}

/// Reads a mask image of the video's size: pixels whose luma is above 127 are inside.
///
/// # Errors
/// The file cannot be read or decoded, its size differs from the frames', or it is empty.
pub fn read(path: &Path, width: usize, height: usize) -> Result<FovMask, FovPngError> {
    let img = image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| FovPngError::Read { path: path.to_path_buf(), reason: e.to_string() })?
        .decode()
        .map_err(|e| FovPngError::Read { path: path.to_path_buf(), reason: e.to_string() })?
        .into_luma8();
    let (got_w, got_h) = (img.width() as usize, img.height() as usize);
    if (got_w, got_h) != (width, height) {
        return Err(FovPngError::Size {
            path: path.to_path_buf(),
            got_w,
            got_h,
            want_w: width,
            want_h: height,
        });
    }
    let inside: Vec<bool> = img.as_raw().iter().map(|&v| v > 127).collect();
    let mask = FovMask::from_bitmap(FovKind::Mask, width, height, &inside);
    if mask.area_px() == 0 {
        return Err(FovPngError::Empty { path: path.to_path_buf() });
    }
    Ok(mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_mask_and_names_the_file_in_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.png");
        let img =
            image::GrayImage::from_fn(6, 4, |x, _| image::Luma([if x < 3 { 255 } else { 0 }]));
        img.save(&p).unwrap();
        let m = read(&p, 6, 4).unwrap();
        assert_eq!((m.kind, m.area_px()), (FovKind::Mask, 12));
        assert!(m.contains(2, 3) && !m.contains(3, 3));
        let e = read(&p, 8, 4).unwrap_err().to_string();
        assert!(e.contains("m.png") && e.contains("6x4") && e.contains("8x4"), "{e}");
        let e = read(&dir.path().join("none.png"), 6, 4).unwrap_err().to_string();
        assert!(e.contains("none.png"), "{e}");
        std::fs::write(&p, b"not a png").unwrap();
        assert!(read(&p, 6, 4).unwrap_err().to_string().contains("m.png"));
        image::GrayImage::new(6, 4).save(&p).unwrap();
        assert!(matches!(read(&p, 6, 4), Err(FovPngError::Empty { .. })));
    }
}
