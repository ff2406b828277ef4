//! Minimal NumPy `.npy` (version 1.0) for 2D float32 arrays: depth maps.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    #[error("{path}: cannot read or write: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a 2D little-endian float32 .npy file: {reason}")]
    Format { path: PathBuf, reason: String },
}

/// Writes a row-major `height × width` float32 array.
///
/// # Errors
/// [`NpyError::Io`] naming the file.
pub fn write_f32(path: &Path, width: usize, height: usize, data: &[f32]) -> Result<(), NpyError> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, out).map_err(|e| NpyError::Io { path: path.to_path_buf(), source: e })
}

/// Reads a 2D float32 array written by [`write_f32`] (or NumPy): (width, height, data).
///
/// # Errors
/// [`NpyError`] naming the file.
pub fn read_f32(path: &Path) -> Result<(usize, usize, Vec<f32>), NpyError> {
    let bytes =
        std::fs::read(path).map_err(|e| NpyError::Io { path: path.to_path_buf(), source: e })?;
    let bad = |r: &str| NpyError::Format { path: path.to_path_buf(), reason: r.to_string() };
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" || bytes[6] != 1 {
        return Err(bad("missing NUMPY v1 magic"));
    }
    let hlen = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let header = std::str::from_utf8(bytes.get(10..10 + hlen).ok_or_else(|| bad("short header"))?)
        .map_err(|_| bad("header"))?;
    if !header.contains("'<f4'") || header.contains("'fortran_order': True") {
        return Err(bad("expected '<f4' in C order"));
    }
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("no shape"))?;
    let dims: Vec<usize> = shape.split(',').filter_map(|s| s.trim().parse().ok()).collect();
    let [h, w] = dims.as_slice() else { return Err(bad("expected a 2D shape")) };
    let body = &bytes[10 + hlen..];
    // Checked: a shape such as (1, 2^62) would wrap to 0 bytes and pass for an empty body.
    let want = w.checked_mul(*h).and_then(|n| n.checked_mul(4));
    if want != Some(body.len()) {
        return Err(bad("data length does not match the shape"));
    }
    let data = body.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Ok((*w, *h, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_inf_and_shape() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npy");
        let data = vec![1.5f32, f32::INFINITY, 3.0, 4.25, 5.0, 6.0];
        write_f32(&p, 3, 2, &data).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!((10 + usize::from(u16::from_le_bytes([bytes[8], bytes[9]]))) % 64, 0);
        assert_eq!(read_f32(&p).unwrap(), (3, 2, data));
    }

    #[test]
    fn a_shape_whose_size_overflows_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npy");
        let header =
            "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 4611686018427387904), }\n";
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
        bytes.extend_from_slice(header.as_bytes());
        std::fs::write(&p, bytes).unwrap();
        let e = read_f32(&p).unwrap_err().to_string();
        assert!(e.contains("d.npy") && e.contains("does not match the shape"), "{e}");
    }
}
