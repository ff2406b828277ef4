//! The demo procedure embedded in the binary, written out once for the app to open.

use std::path::PathBuf;

/// The demo procedure, embedded in the binary.
const DEMO_VIDEO: &[u8] = include_bytes!("../../assets/demo/video.mp4");
const DEMO_CALIB: &[u8] = include_bytes!("../../assets/demo/calib.json");
const DEMO_GT: &[u8] = include_bytes!("../../assets/demo/gt.json");

/// Writes the embedded demo procedure to a temporary folder (each file
/// atomically, so two windows never see half a file) and returns its video.
///
/// # Errors
/// An I/O error naming the file.
pub fn procedure() -> Result<PathBuf, String> {
    let dir = std::env::temp_dir().join(format!("stenoscope-demo-{}", env!("CARGO_PKG_VERSION")));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for (name, bytes) in
        [("video.mp4", DEMO_VIDEO), ("calib.json", DEMO_CALIB), ("gt.json", DEMO_GT)]
    {
        let p = dir.join(name);
        if std::fs::read(&p).ok().as_deref() != Some(bytes) {
            crate::io::atomic::write(&p, bytes).map_err(|e| format!("{}: {e}", p.display()))?;
        }
    }
    Ok(dir.join("video.mp4"))
}
