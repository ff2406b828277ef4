//! The clinical report: a one-page PDF a clinician can file (krilla, embedded
//! DejaVu Sans), with the keyframe and its overlay, the 3D model with both
//! sections, the area profile, the results and the research-use notices.
//!
//! Privacy: nothing here names the video file; the label and operator appear
//! only as the user typed them, and a DICOM input's patient ID and study date
//! only when the user asks ([`ReportMeta::include_patient`]).

pub mod dicom;
pub mod overlay;
pub mod pdf;
pub mod scene;

use crate::io::calib::Calibration;
use crate::pipeline::camera::LensModel;
use crate::workflow::ProcedureAnalysis;
use crate::workflow::analyze::{AutoKeyframeRule, KeyframeSource};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Pdf(#[from] pdf::PdfError),
    #[error("cannot encode an image for the report: {0}")]
    Image(String),
    #[error("no keyframe to report: the track never ended; pass --keyframe N")]
    NoKeyframe,
}

/// What the user types for the report.
pub struct ReportMeta<'a> {
    pub label: &'a str,
    pub operator: &'a str,
    /// Print a DICOM input's patient ID and study date.
    pub include_patient: bool,
}

/// The patient line of a report: a DICOM study's patient ID and study date.
pub fn patient_line(study: &crate::io::dicom::StudyInfo) -> String {
    let or_none = |v: &str| if v.is_empty() { "none given".to_string() } else { v.to_string() };
    format!(
        "Patient ID: {}    Study date: {}",
        or_none(&study.patient_id),
        or_none(&crate::io::dicom::format_date(&study.study_date))
    )
}

/// A one-line description of the calibration (no file name: it may name the patient).
pub fn calibration_summary(c: &Calibration) -> String {
    let cam = &c.camera;
    let model = match cam.model {
        LensModel::Pinhole => "pinhole".to_string(),
        LensModel::KannalaBrandt { k } => {
            format!("Kannala-Brandt k = [{:.4}, {:.4}, {:.4}, {:.4}]", k[0], k[1], k[2], k[3])
        }
    };
    let l = &c.light;
    let range = c.light_range.map_or_else(
        || "no light range stated".to_string(),
        |r| {
            format!(
                "light range gamma {}–{}, spot mu ×{}–{}, edge fall-off up to {:.0} %",
                r.gamma[0],
                r.gamma[1],
                r.spot_mu_factors[0],
                r.spot_mu_factors[1],
                r.edge_falloff * 100.0
            )
        },
    );
    format!(
        "{model}, {}x{}, fx {:.1}, fy {:.1}, cx {:.1}, cy {:.1}; light gamma {}, spot mu {:.3}, vignetting k {}; {range}",
        cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, l.gamma, l.spot_mu, l.vignetting_k
    )
}

fn png(img: image::DynamicImage) -> Result<Vec<u8>, ReportError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| ReportError::Image(e.to_string()))?;
    Ok(out.into_inner())
}

/// Builds the PDF report of an analysis: overlay, 3D view (offscreen wgpu),
/// profile, results and notices, all drawn from what the analysis holds.
/// Returns the PDF bytes and the date printed.
///
/// # Errors
/// [`ReportError`] when nothing was measured, or an image or the PDF cannot be
/// produced; a 3D view that cannot be rendered is reported on the page instead.
pub fn build(
    a: &ProcedureAnalysis,
    meta: &ReportMeta<'_>,
) -> Result<(Vec<u8>, String), ReportError> {
    let measured = a.measured.as_ref().ok_or(ReportError::NoKeyframe)?;
    let (Some(fa), Some((keyframe, source))) = (measured.frame.as_ref(), measured.keyframe) else {
        return Err(ReportError::NoKeyframe);
    };
    let seg = &fa.segmentation;
    let drawn = overlay::draw(
        &fa.frame,
        &overlay::Overlay {
            lumen: &seg.lumen_runs,
            detection: seg.detections.first().copied(),
            track: None,
            darkest: seg.darkest,
            fov: Some(&a.fov),
        },
    );
    let rgb = image::RgbImage::from_raw(drawn.width as u32, drawn.height as u32, drawn.data)
        .ok_or_else(|| ReportError::Image("bad frame buffer".into()))?;
    let keyframe_png = png(image::DynamicImage::ImageRgb8(rgb))?;
    let m = fa.measurement.as_ref().ok();
    let calibration = a.calibration.as_ref().map(|c| &c.1);
    let sc = scene::build(&fa.cloud, &fa.frame, m, false, calibration.map(|c| &c.camera));
    let model_png = match crate::render::offscreen::render(&sc, 640, 480) {
        Ok(rgba) => {
            let img = image::RgbaImage::from_raw(640, 480, rgba)
                .ok_or_else(|| ReportError::Image("bad render buffer".into()))?;
            Ok(png(image::DynamicImage::ImageRgba8(img))?)
        }
        Err(e) => Err(e.to_string()),
    };
    let date = pdf::today();
    let content = pdf::ReportContent {
        label: meta.label.to_string(),
        operator: meta.operator.to_string(),
        patient: a.source.study.as_deref().filter(|_| meta.include_patient).map(patient_line),
        date: date.clone(),
        version: env!("CARGO_PKG_VERSION").to_string(),
        calibration: calibration.map_or_else(|| "none".to_string(), calibration_summary),
        keyframe: Some(keyframe),
        keyframe_source: match (source, a.auto_keyframe_rule) {
            (KeyframeSource::Auto, rule) if rule != AutoKeyframeRule::Paper => {
                format!("auto; the track never ended ({} rule)", rule.name())
            }
            _ => source.name().to_string(),
        },
        measured_at: measured.frame_off_keyframe().map(|f| (f, measured.frame_rule())),
        depth_model: measured.depth_model.clone(),
        fov: format!(
            "{}{}",
            a.fov.summary(),
            if a.fov.is_low_confidence() { " (uncertain: check the white outline)" } else { "" }
        ),
        result: fa
            .measurement
            .as_ref()
            .map(|m| (m.psa, m.psd, m.myer_cotton.label().to_string()))
            .map_err(|e| e.to_string()),
        band: measured
            .band
            .as_ref()
            .map(|b| (b.psa[0], b.psa[1], b.psa[2], b.frames[0], b.frames[1])),
        interval: measured.interval.as_ref().map(|i| (i.psa, i.psd, i.grade_label(), i.covers())),
        profile: m.map(|m| m.area_profile.clone()).unwrap_or_default(),
        stenosis_depth: m.map(|m| m.stenosis.depth),
        reference_depth: m.map(|m| m.reference.depth),
        keyframe_png,
        model_png,
    };
    Ok((pdf::render(&content)?, date))
}
