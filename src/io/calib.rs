//! Calibration files: the project's `calib.json`, and EndoMapper vicalib XML.
//!
//! `calib.json`:
//! ```json
//! {"model": "pinhole"|"kannala_brandt", "width", "height", "fx", "fy", "cx", "cy",
//!  "distortion": [k1,k2,k3,k4],
//!  "light": {"gamma": 2.2, "spot_mu": 2.767, "vignetting_k": 0,
//!            "range": {"gamma": [2.1, 2.3], "spot_mu_factors": [0.9, 1.1], "edge_falloff": 0.05}},
//!  "fov": {"circle": [cx, cy, r]}}
//! ```
//! `distortion` is for kannala_brandt only; `light`, `light.range` and `fov`
//! are optional. `light.range` is how far a measured light model may be off
//! (the uncertainty interval spans it); without it the interval spans
//! [`LightRange::UNCALIBRATED`].
//!
//! vicalib XML: `<camera_model … type="calibu_fu_fv_u0_v0_kb4">` (or
//! `calibu_fu_fv_u0_v0` for pinhole) with `<width>`, `<height>` and
//! `<params>[fx; fy; cx; cy; k1; k2; k3; k4]</params>`.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::pipeline::camera::{Camera, LensModel, ProjectionError};
use crate::pipeline::fov::FovSpec;
use crate::pipeline::light::{LightParams, LightRange};

/// A camera calibration with its light model and optional FOV circle.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    pub camera: Camera,
    pub light: LightParams,
    /// How far `light` may be off, when the calibration says (`light.range`).
    pub light_range: Option<LightRange>,
    /// (cx, cy, r) in pixels at the calibrated size.
    pub fov_circle: Option<[f64; 3]>,
}

#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    #[error("{path}: cannot read: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not valid JSON: {reason}")]
    Json { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

fn invalid(path: &Path, reason: impl Into<String>) -> CalibError {
    CalibError::Invalid { path: path.to_path_buf(), reason: reason.into() }
}

/// Reads `calib.json` or a vicalib `.xml`, chosen by content.
///
/// # Errors
/// [`CalibError`] naming the file and the field at fault.
pub fn load(path: &Path) -> Result<Calibration, CalibError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CalibError::Io { path: path.to_path_buf(), source: e })?;
    if text.trim_start().starts_with('<') {
        parse_vicalib(&text, path)
    } else {
        parse_json(&text, path)
    }
}

fn number(v: &Value, key: &str, path: &Path) -> Result<f64, CalibError> {
    let x = v
        .get(key)
        .ok_or_else(|| invalid(path, format!("missing field '{key}'")))?
        .as_f64()
        .ok_or_else(|| invalid(path, format!("field '{key}' must be a number")))?;
    if !x.is_finite() {
        return Err(invalid(path, format!("field '{key}' must be finite")));
    }
    Ok(x)
}

fn positive(v: &Value, key: &str, path: &Path) -> Result<f64, CalibError> {
    let x = number(v, key, path)?;
    if x <= 0.0 {
        return Err(invalid(path, format!("field '{key}' must be positive, got {x}")));
    }
    Ok(x)
}

fn lens(model: &str, distortion: Option<Vec<f64>>, path: &Path) -> Result<LensModel, CalibError> {
    match model {
        "pinhole" => match distortion {
            Some(d) if d.iter().any(|&k| k != 0.0) => Err(invalid(
                path,
                "'distortion' is for kannala_brandt only; a pinhole model has none",
            )),
            _ => Ok(LensModel::Pinhole),
        },
        "kannala_brandt" => {
            let d = distortion.ok_or_else(|| {
                invalid(path, "kannala_brandt needs 'distortion': [k1, k2, k3, k4]")
            })?;
            let k: [f64; 4] = d.as_slice().try_into().map_err(|_| {
                invalid(
                    path,
                    format!(
                        "kannala_brandt needs 4 distortion terms [k1, k2, k3, k4], got {}",
                        d.len()
                    ),
                )
            })?;
            if k.iter().any(|x| !x.is_finite()) {
                return Err(invalid(path, "distortion terms must be finite"));
            }
            Ok(LensModel::KannalaBrandt { k })
        }
        other => Err(invalid(
            path,
            format!("unknown model '{other}': expected \"pinhole\" or \"kannala_brandt\""),
        )),
    }
}

/// Parses the project's JSON calibration.
///
/// # Errors
/// [`CalibError`] for bad JSON, missing or non-positive focal lengths or sizes,
/// an unknown model, or a wrong count of distortion terms.
pub fn parse_json(text: &str, path: &Path) -> Result<Calibration, CalibError> {
    let v: Value = serde_json::from_str(text)
        .map_err(|e| CalibError::Json { path: path.to_path_buf(), reason: e.to_string() })?;
    let model = v
        .get("model")
        .and_then(Value::as_str)
        .ok_or_else(|| invalid(path, "missing field 'model'"))?;
    let distortion = match v.get("distortion") {
        None | Some(Value::Null) => None,
        Some(Value::Array(a)) => Some(
            a.iter()
                .map(|x| {
                    x.as_f64().ok_or_else(|| invalid(path, "distortion terms must be numbers"))
                })
                .collect::<Result<Vec<f64>, _>>()?,
        ),
        Some(_) => return Err(invalid(path, "'distortion' must be an array")),
    };
    let model = lens(model, distortion, path)?;
    let width = positive(&v, "width", path)?;
    let height = positive(&v, "height", path)?;
    if width.fract() != 0.0 || height.fract() != 0.0 {
        return Err(invalid(path, "'width' and 'height' must be whole pixel counts"));
    }
    let camera = Camera {
        model,
        width: width as usize,
        height: height as usize,
        fx: positive(&v, "fx", path)?,
        fy: positive(&v, "fy", path)?,
        cx: number(&v, "cx", path)?,
        cy: number(&v, "cy", path)?,
    };
    let light = match v.get("light") {
        None | Some(Value::Null) => LightParams::default(),
        Some(l) => {
            let light: LightParams = serde_json::from_value(l.clone())
                .map_err(|e| invalid(path, format!("bad 'light': {e}")))?;
            let finite =
                [light.gamma, light.spot_mu, light.vignetting_k].iter().all(|x| x.is_finite());
            if !(finite && light.gamma > 0.0 && light.spot_mu >= 0.0 && light.vignetting_k >= 0.0) {
                return Err(invalid(
                    path,
                    "'light' needs finite values with gamma > 0, spot_mu ≥ 0 and vignetting_k ≥ 0",
                ));
            }
            light
        }
    };
    let light_range = match v.get("light").and_then(|l| l.get("range")) {
        None | Some(Value::Null) => None,
        Some(r) => {
            let range: LightRange = serde_json::from_value(r.clone()).map_err(|e| {
                invalid(
                    path,
                    format!(
                        "bad 'light.range': {e} (expected {{\"gamma\": [low, high], \"spot_mu_factors\": [low, high], \"edge_falloff\": f}})"
                    ),
                )
            })?;
            range.check(&light).map_err(|reason| invalid(path, reason))?;
            Some(range)
        }
    };
    let fov_circle = match v.get("fov").and_then(|f| f.get("circle")) {
        None | Some(Value::Null) => None,
        Some(c) => {
            let a: Vec<f64> = c
                .as_array()
                .map(|a| a.iter().filter_map(Value::as_f64).collect())
                .unwrap_or_default();
            match a.as_slice() {
                [x, y, r] if *r > 0.0 && x.is_finite() && y.is_finite() && r.is_finite() => {
                    Some([*x, *y, *r])
                }
                _ => return Err(invalid(path, "'fov.circle' must be [cx, cy, r] with r > 0")),
            }
        }
    };
    camera.check_projection(fov_circle).map_err(|e| {
        let field = match (&e, camera.model) {
            (ProjectionError::TooNarrow { .. }, LensModel::Pinhole) => "'fx'/'fy'",
            (ProjectionError::TooNarrow { .. }, _) => "'fx'/'fy' or 'distortion'",
            _ => "'distortion'",
        };
        let hint = if fov_circle.is_some() {
            String::new()
        } else {
            "; if the view is a circle inside the image, give it in calib.json as \"fov\": {\"circle\": [cx, cy, r]}".into()
        };
        let over = if fov_circle.is_some() { "the FOV circle" } else { "the whole image" };
        invalid(path, format!("{field}: over {over}, {e}{hint}"))
    })?;
    Ok(Calibration { camera, light, light_range, fov_circle })
}

/// The text between `<tag>` and `</tag>`, if present.
fn tag<'a>(text: &'a str, name: &str) -> Option<&'a str> {
    let open = format!("<{name}>");
    let close = format!("</{name}>");
    let a = text.find(&open)? + open.len();
    let b = a + text[a..].find(&close)?;
    Some(text[a..b].trim())
}

/// Parses an EndoMapper vicalib XML calibration.
///
/// # Errors
/// [`CalibError::Invalid`] naming the missing or malformed element.
pub fn parse_vicalib(text: &str, path: &Path) -> Result<Calibration, CalibError> {
    let ty = text.split("type=\"").nth(1).and_then(|s| s.split('"').next()).ok_or_else(|| {
        invalid(path, "no camera model type attribute (e.g. type=\"calibu_fu_fv_u0_v0_kb4\")")
    })?;
    let int = |name: &str| -> Result<usize, CalibError> {
        tag(text, name)
            .and_then(|s| s.parse::<usize>().ok())
            .filter(|&n| n > 0)
            .ok_or_else(|| invalid(path, format!("missing or bad <{name}>")))
    };
    let (width, height) = (int("width")?, int("height")?);
    let params: Vec<f64> = tag(text, "params")
        .ok_or_else(|| invalid(path, "missing <params>"))?
        .trim_matches(|c| c == '[' || c == ']' || char::is_whitespace(c))
        .split(';')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| invalid(path, format!("bad number '{}' in <params>", s.trim())))
        })
        .collect::<Result<_, _>>()?;
    let (model, want) = match ty {
        "calibu_fu_fv_u0_v0_kb4" => ("kannala_brandt", 8),
        "calibu_fu_fv_u0_v0" => ("pinhole", 4),
        other => return Err(invalid(path, format!("unknown camera model type '{other}'"))),
    };
    if params.len() != want {
        return Err(invalid(
            path,
            format!(
                "{ty} needs {want} params [fx; fy; cx; cy{}], got {}",
                if want == 8 { "; k1..k4" } else { "" },
                params.len()
            ),
        ));
    }
    let v = json!({
        "model": model, "width": width, "height": height,
        "fx": params[0], "fy": params[1], "cx": params[2], "cy": params[3],
        "distortion": if want == 8 { json!(params[4..8]) } else { Value::Null },
    });
    parse_json(&v.to_string(), path)
}

impl Calibration {
    /// The FOV for a video `width` pixels wide: the calibration's circle, rescaled
    /// with the intrinsics (pixel centres at integers), or auto-detection when none.
    pub fn fov_spec(&self, width: usize) -> FovSpec {
        let s = width as f64 / self.camera.width.max(1) as f64;
        self.fov_circle.map_or(FovSpec::Auto, |[cx, cy, r]| FovSpec::Circle {
            cx: (cx + 0.5) * s - 0.5,
            cy: (cy + 0.5) * s - 0.5,
            r: r * s,
        })
    }
}

/// The calibration for a procedure: `given`, else `calib.json` beside the video
/// (inside it, for a frame folder).
pub fn find_for(video: &Path, given: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = given {
        return Some(p.to_path_buf());
    }
    let dir = if video.is_dir() { video.to_path_buf() } else { video.parent()?.to_path_buf() };
    let beside = dir.join("calib.json");
    beside.is_file().then_some(beside)
}

/// The JSON form of a calibration.
pub fn to_json(c: &Calibration) -> Value {
    let (model, distortion) = match c.camera.model {
        LensModel::Pinhole => ("pinhole", Value::Null),
        LensModel::KannalaBrandt { k } => ("kannala_brandt", json!(k)),
    };
    let mut v = json!({
        "model": model,
        "width": c.camera.width, "height": c.camera.height,
        "fx": c.camera.fx, "fy": c.camera.fy, "cx": c.camera.cx, "cy": c.camera.cy,
    });
    if !distortion.is_null() {
        v["distortion"] = distortion;
    }
    v["light"] = json!(c.light);
    if let Some(range) = c.light_range {
        v["light"]["range"] = json!(range);
    }
    if let Some(circle) = c.fov_circle {
        v["fov"] = json!({ "circle": circle });
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("calib.json")
    }

    const GOOD: &str = r#"{"model": "kannala_brandt", "width": 640, "height": 512, "fx": 260, "fy": 258,
        "cx": 320, "cy": 256, "distortion": [-0.13, 0.01, 0, 0], "fov": {"circle": [320, 256, 250]}}"#;

    #[test]
    fn the_projection_is_checked_over_the_view() {
        // Without a FOV circle the whole image counts: corners reach farther.
        let no_circle = GOOD.replace(r#", "fov": {"circle": [320, 256, 250]}"#, "");
        let c = parse_json(&no_circle, p()).unwrap();
        let half_image = c.camera.check_projection(None).unwrap();
        let half_circle = c.camera.check_projection(Some([320.0, 256.0, 250.0])).unwrap();
        assert!(
            half_image > half_circle && half_circle.to_degrees() > 40.0,
            "{half_image} {half_circle}"
        );
        // A lens that folds back just beyond the circle is fine inside it only.
        let cam =
            Camera { model: LensModel::KannalaBrandt { k: [-0.2, 0.0, 0.0, 0.0] }, ..c.camera };
        // θ_d' = 1 − 0.6θ² vanishes at θ = 74.0°, where θ_d = 0.861, 222 px from the centre.
        assert!(cam.check_projection(Some([320.0, 256.0, 200.0])).is_ok());
        assert!(matches!(
            cam.check_projection(Some([320.0, 256.0, 240.0])),
            Err(ProjectionError::NotMonotonic { .. })
        ));
        // Every shipped sample passes.
        for f in ["sample_kb4.json", "sample_pinhole.json", "sample_vicalib.xml"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/calib").join(f);
            load(&path).unwrap_or_else(|e| panic!("{e}"));
        }
    }

    #[test]
    fn reads_json_with_defaults() {
        let c = parse_json(GOOD, p()).unwrap();
        assert_eq!(c.camera.model, LensModel::KannalaBrandt { k: [-0.13, 0.01, 0.0, 0.0] });
        assert_eq!(c.light, LightParams::default());
        assert_eq!(c.fov_circle, Some([320.0, 256.0, 250.0]));
        let back = parse_json(&to_json(&c).to_string(), p()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn rejects_bad_fields_with_clear_reasons() {
        let cases = [
            (GOOD.replace(r#""fx": 260, "#, ""), "missing field 'fx'"),
            (GOOD.replace(r#""fy": 258"#, r#""fy": -258"#), "'fy' must be positive"),
            (GOOD.replace("kannala_brandt", "fisheye62"), "unknown model 'fisheye62'"),
            (GOOD.replace("[-0.13, 0.01, 0, 0]", "[-0.13, 0.01]"), "4 distortion terms"),
            (GOOD.replace("kannala_brandt", "pinhole"), "kannala_brandt only"),
            ("{not json".to_string(), "not valid JSON"),
            // A distortion term off by orders of magnitude: θ_d turns back inside the view.
            (
                GOOD.replace("[-0.13, 0.01, 0, 0]", "[-1e9, 0, 0, 0]"),
                "'distortion': over the FOV circle, the Kannala-Brandt projection is not monotonic",
            ),
            (GOOD.replace("[-0.13, 0.01, 0, 0]", "[-0.9, 0, 0, 0]"), "not monotonic"),
            // ... or the whole view squeezed into a fraction of a degree.
            (GOOD.replace("[-0.13, 0.01, 0, 0]", "[1e9, 0, 0, 0]"), "only 0.0"),
            (
                GOOD.replace(r#""fx": 260, "fy": 258"#, r#""fx": 1e9, "fy": 1e9"#),
                "a bronchoscope sees at least",
            ),
            (
                GOOD.replace(r#""circle": [320, 256, 250]"#, r#""circle": [320, 256, -5]"#),
                "'fov.circle'",
            ),
            (GOOD.replace(r#""fov""#, r#""light": {"gamma": 0}, "fov""#), "finite values"),
        ];
        for (text, needle) in cases {
            let e = parse_json(&text, p()).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("calib.json"), "{e} lacks {needle}");
        }
    }

    #[test]
    fn reads_a_light_range_and_writes_it_back() {
        let text = r#"{"model": "pinhole", "width": 64, "height": 64, "fx": 30, "fy": 30, "cx": 31.5, "cy": 31.5,
            "light": {"gamma": 2.4, "spot_mu": 2.0, "vignetting_k": 0,
                      "range": {"gamma": [2.3, 2.5], "spot_mu_factors": [0.8, 1.2], "edge_falloff": 0.1}}}"#;
        let c = parse_json(text, p()).unwrap();
        assert_eq!(c.light.gamma, 2.4);
        let want = LightRange { gamma: [2.3, 2.5], spot_mu_factors: [0.8, 1.2], edge_falloff: 0.1 };
        assert_eq!(c.light_range, Some(want));
        let again = parse_json(&to_json(&c).to_string(), p()).unwrap();
        assert_eq!(again, c);
        // Without one, none is invented.
        let plain = r#"{"model": "pinhole", "width": 64, "height": 64, "fx": 30, "fy": 30, "cx": 31.5, "cy": 31.5}"#;
        assert_eq!(parse_json(plain, p()).unwrap().light_range, None);
    }

    #[test]
    fn rejects_a_bad_light_range_naming_the_field() {
        let with = |range: &str| {
            let text = format!(
                r#"{{"model": "pinhole", "width": 64, "height": 64, "fx": 30, "fy": 30, "cx": 31.5, "cy": 31.5,
                    "light": {{"gamma": 2.2, "spot_mu": 2.767, "range": {range}}}}}"#
            );
            parse_json(&text, p()).unwrap_err().to_string()
        };
        for (range, field) in [
            (
                r#"{"gamma": [2.3, 2.6], "spot_mu_factors": [0.9, 1.1], "edge_falloff": 0}"#,
                "light.range.gamma",
            ),
            (
                r#"{"gamma": [2.6, 1.8], "spot_mu_factors": [0.9, 1.1], "edge_falloff": 0}"#,
                "light.range.gamma",
            ),
            (
                r#"{"gamma": [2.0, 2.4], "spot_mu_factors": [1.1, 1.3], "edge_falloff": 0}"#,
                "light.range.spot_mu_factors",
            ),
            (
                r#"{"gamma": [2.0, 2.4], "spot_mu_factors": [0.0, 1.3], "edge_falloff": 0}"#,
                "light.range.spot_mu_factors",
            ),
            (
                r#"{"gamma": [2.0, 2.4], "spot_mu_factors": [0.9, 1.1], "edge_falloff": 1.0}"#,
                "light.range.edge_falloff",
            ),
            (r#"{"gamma": [2.0, 2.4], "spot_mu_factors": [0.9, 1.1]}"#, "light.range"),
            (
                r#"{"gamma": [2.0, 2.4], "spot_mu_factors": [0.9, 1.1], "edge_falloff": 0, "mu": 1}"#,
                "light.range",
            ),
            (r#"[1, 2]"#, "light.range"),
        ] {
            let e = with(range);
            assert!(e.contains(field) && e.contains("calib.json"), "{range}: {e}");
        }
    }

    #[test]
    fn reads_vicalib_xml() {
        let xml = r#"<rig><camera><camera_model name="" index="0" serialno="-1" type="calibu_fu_fv_u0_v0_kb4" version="9">
            <width> 1440 </width><height> 1080 </height>
            <params> [ 717.2; 717.5; 735.3; 552.7; -0.035; 0.004; -0.0003; 0.0 ] </params>
            </camera_model></camera></rig>"#;
        let c = parse_vicalib(xml, Path::new("c.xml")).unwrap();
        assert_eq!((c.camera.width, c.camera.height), (1440, 1080));
        assert_eq!(c.camera.fx, 717.2);
        assert_eq!(c.camera.model, LensModel::KannalaBrandt { k: [-0.035, 0.004, -0.0003, 0.0] });
        // Terms fitted inside a circular view fold back in the corners: with no
        // circle to say where the view ends, the whole image must be one-to-one.
        let folding = xml.replace("-0.035; 0.004; -0.0003; 0.0", "-0.13; -0.012; 0.0016; -0.0002");
        let e = parse_vicalib(&folding, Path::new("c.xml")).unwrap_err().to_string();
        assert!(
            e.contains("c.xml")
                && e.contains("'distortion'")
                && e.contains("whole image")
                && e.contains("\"circle\""),
            "{e}"
        );
        let pin = xml.replace("_kb4", "").replace("; -0.035; 0.004; -0.0003; 0.0", "");
        assert_eq!(
            parse_vicalib(&pin, Path::new("c.xml")).unwrap().camera.model,
            LensModel::Pinhole
        );
        let short = xml.replace("; 0.0 ]", " ]");
        assert!(
            parse_vicalib(&short, Path::new("c.xml"))
                .unwrap_err()
                .to_string()
                .contains("needs 8 params")
        );
    }
}
