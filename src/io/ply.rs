//! Writes the 3D model as a binary PLY mesh coloured by the image (MeshLab opens it).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::pipeline::cloud::Cloud;
use crate::pipeline::frame::RgbFrame;

#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("{path}: cannot write mesh: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: the 3D model has no points to write")]
    Empty { path: PathBuf },
}

/// Writes vertices (x, y, z, red, green, blue) and triangles (`vertex_indices`).
///
/// # Errors
/// [`PlyError`] naming the file.
pub fn write(path: &Path, cloud: &Cloud, frame: &RgbFrame) -> Result<(), PlyError> {
    let io = |e| PlyError::Io { path: path.to_path_buf(), source: e };
    let mut index = vec![u32::MAX; cloud.points.len()];
    let mut verts = Vec::new();
    for (i, p) in cloud.points.iter().enumerate() {
        if p[2].is_finite() {
            index[i] = verts.len() as u32;
            verts.push(i);
        }
    }
    if verts.is_empty() {
        return Err(PlyError::Empty { path: path.to_path_buf() });
    }
    let tris = cloud.triangles();
    let mut out = Vec::with_capacity(verts.len() * 15 + tris.len() * 13 + 256);
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment stenoscope 3D model, camera frame, relative units\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        verts.len(),
        tris.len()
    )
    .map_err(io)?;
    for &i in &verts {
        let p = cloud.points[i];
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let c = frame.data.get(i * 3..i * 3 + 3).unwrap_or(&[128, 128, 128]);
        out.extend_from_slice(c);
    }
    for t in &tris {
        out.push(3);
        for &v in t {
            out.extend_from_slice(&(index[v as usize] as i32).to_le_bytes());
        }
    }
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(&out).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::camera::{Camera, LensModel};
    use crate::pipeline::depth::DepthMap;

    #[test]
    fn header_counts_match_the_body() {
        let cam = Camera {
            model: LensModel::Pinhole,
            width: 4,
            height: 3,
            fx: 5.0,
            fy: 5.0,
            cx: 1.5,
            cy: 1.0,
        };
        let mut z = vec![10.0f32; 12];
        z[5] = f32::NAN;
        let cloud = Cloud::from_depth(&DepthMap { width: 4, height: 3, z }, &cam);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.ply");
        write(&p, &cloud, &RgbFrame::filled(4, 3, [200, 100, 50])).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        let header_end = text.find("end_header\n").unwrap() + "end_header\n".len();
        assert!(text.contains("element vertex 11\n"));
        let faces: usize = text
            .split("element face ")
            .nth(1)
            .unwrap()
            .split('\n')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(bytes.len() - header_end, 11 * 15 + faces * 13);
        assert!(faces > 0);
    }
}
