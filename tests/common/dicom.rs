//! DICOM test inputs written by another implementation: pydicom, through
//! tests/dicom/wrap.py (CI installs python3 with pydicom, and ffmpeg).

use std::path::Path;
use std::process::Command;

/// Runs the pydicom helper.
pub fn wrap(args: &[&str]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/dicom/wrap.py");
    let o = Command::new("python3").arg(script).args(args).output().unwrap_or_else(|e| {
        panic!("python3 must be installed with pydicom for this test (see .ci/run): {e}")
    });
    assert!(
        o.status.success(),
        "wrap.py {args:?} failed (python3 with pydicom and ffmpeg are needed, see .ci/run): {}",
        String::from_utf8_lossy(&o.stderr)
    );
}
