//! The JSON of a [`ProcedureAnalysis`]: the documented fields of the `keyframe`
//! and `analyze` commands (README), with the heavy arrays left out.

use std::path::Path;

use serde::{Serialize, Serializer};

use super::analyze::{AutoKeyframeRule, KeyframeSource, Measured, ProcedureAnalysis};
use super::measure::{Band, MeasureTimings};
use super::uncertainty::{Interval, LightReading, SpannedRange};
use crate::pipeline::fov::FovReport;
use crate::pipeline::section::Plane;
use crate::pipeline::selfcal::SelfCalibration;
use crate::pipeline::stenosis::{ChosenSection, MeasureParams, Reading};

#[derive(Serialize)]
struct Params {
    threshold: u8,
    min_area_fraction: f64,
    iou_threshold: f64,
    max_lost: u32,
}

#[derive(Serialize)]
struct Wire<'a> {
    version: &'static str,
    params: Params,
    input: &'a Path,
    frames: usize,
    fps: f64,
    width: usize,
    height: usize,
    decoder: &'static str,
    calibration: Option<&'a Path>,
    /// A DICOM input's study, series and instance (null otherwise): results link
    /// back to the archive without names.
    study_instance_uid: Option<&'a str>,
    series_instance_uid: Option<&'a str>,
    sop_instance_uid: Option<&'a str>,
    /// Only with `--include-patient`.
    #[serde(skip_serializing_if = "Option::is_none")]
    patient: Option<PatientWire<'a>>,
    tracking_start: usize,
    /// `user`, `default`, or `auto: ` and why.
    tracking_start_source: String,
    fov: FovReport,
    keyframe: Option<usize>,
    /// "paper", or where the paper's keyframe never came the fallback that
    /// gave one: "unseen", "merge" or "lost".
    auto_keyframe_rule: AutoKeyframeRule,
    #[serde(flatten)]
    measured: Option<MeasuredWire<'a>>,
}

#[derive(Serialize)]
struct PatientWire<'a> {
    name: &'a str,
    id: &'a str,
    birth_date: &'a str,
    sex: &'a str,
    study_date: &'a str,
    study_description: &'a str,
    accession_number: &'a str,
}

#[derive(Serialize)]
struct Timings {
    step1: f64,
    /// The passes measuring the band, the frame measured and its light readings.
    #[serde(skip_serializing_if = "Option::is_none")]
    step2: Option<f64>,
    /// The measured frame's own stages within it.
    #[serde(skip_serializing_if = "Option::is_none")]
    step2_stages: Option<MeasureTimings>,
    /// The light's self-calibration (before step 2's pass).
    #[serde(skip_serializing_if = "Option::is_none")]
    light_calibration: Option<f64>,
}

#[derive(Serialize)]
struct MeasuredWire<'a> {
    auto_keyframe: Option<usize>,
    keyframe_source: &'static str,
    /// The frame the measurement, its sections and 3D model are from, and why.
    measured_frame: Option<usize>,
    measured_frame_rule: String,
    depth_model: &'a str,
    /// Where the light came from: "self" (found from the procedure, with what
    /// was found) or "declared" (the calibration's).
    light_calibration: LightCalibrationWire<'a>,
    units: &'static str,
    reading: Reading,
    timings_ms: Timings,
    measurable: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    #[serde(flatten)]
    result: Option<ResultWire<'a>>,
}

#[derive(Serialize)]
struct LightCalibrationWire<'a> {
    source: &'static str,
    #[serde(flatten)]
    calibration: Option<&'a SelfCalibration>,
    /// The fit lay outside `bounds`: the light model does not explain the
    /// procedure's light, and the interval spans the whole range.
    #[serde(skip_serializing_if = "Option::is_none")]
    outside_bounds: Option<bool>,
}

#[derive(Serialize)]
struct Sections<'a> {
    stenosis: &'a ChosenSection,
    reference: &'a ChosenSection,
    complete_coverage: f64,
    incomplete: String,
    diameter_fit: &'static str,
}

#[derive(Serialize)]
struct BandWire {
    psa: [f64; 3],
    psd: [f64; 3],
    frames: [usize; 2],
    measured: usize,
    median_frame: usize,
}

#[derive(Serialize)]
struct ResultWire<'a> {
    psa: f64,
    psd: f64,
    band: Option<BandWire>,
    /// [low, high] over the band and the light sensitivity, percent.
    psa_interval: Option<[f64; 2]>,
    psd_interval: Option<[f64; 2]>,
    /// [lowest, highest] Myer-Cotton grade over the PSA interval, 1–4.
    grade_range: Option<[u8; 2]>,
    uncertainty: Option<UncertaintyWire<'a>>,
    myer_cotton: &'static str,
    stenosis_area: f64,
    reference_area: f64,
    stenosis_depth: f64,
    reference_depth: f64,
    sections: Sections<'a>,
    stenosis_plane: &'a Plane,
    area_profile: Vec<(f64, Option<f64>, f64)>,
}

#[derive(Serialize)]
struct UncertaintyWire<'a> {
    /// The grade as read: "II", or "II–III" when the interval spans a boundary.
    grade: String,
    spans_grade_boundary: bool,
    covers_band: bool,
    /// The light model's plausible range and its source, "calibration" or
    /// "uncalibrated" (README, "Uncertainty").
    ranges: Option<SpannedRange>,
    photometric: &'a [LightReading],
}

fn uncertainty_wire(i: &Interval) -> UncertaintyWire<'_> {
    UncertaintyWire {
        grade: i.grade_label(),
        spans_grade_boundary: i.spans_grade_boundary(),
        covers_band: i.covers_band,
        ranges: i.light_range,
        photometric: &i.photometric,
    }
}

fn band_wire(b: &Band) -> BandWire {
    BandWire {
        psa: b.psa,
        psd: b.psd,
        frames: b.frames,
        measured: b.measured,
        median_frame: b.median_frame,
    }
}

fn incomplete_rule(mp: &MeasureParams) -> String {
    format!(
        "sections with coverage in [{}, {}) are completed with an ellipse fitted to the visible arc (direct least squares); below {} they are excluded",
        mp.min_coverage, mp.complete_coverage, mp.min_coverage
    )
}

fn measured_wire<'a>(a: &'a ProcedureAnalysis, m: &'a Measured) -> MeasuredWire<'a> {
    let t = &a.timings;
    let timings_ms = Timings {
        step1: t.keyframe,
        step2: t.measure.and(t.pass),
        step2_stages: t.measure,
        light_calibration: t.light,
    };
    let source = m.keyframe.map_or(KeyframeSource::Auto, |k| k.1);
    let (measurable, reason, result) = match a.measurement() {
        Ok(r) => {
            let result = ResultWire {
                psa: r.psa,
                psd: r.psd,
                band: m.band.as_ref().map(band_wire),
                psa_interval: m.interval.as_ref().map(|i| i.psa),
                psd_interval: m.interval.as_ref().map(|i| i.psd),
                grade_range: m.interval.as_ref().map(|i| i.grades.map(|g| g.number())),
                uncertainty: m.interval.as_ref().map(uncertainty_wire),
                myer_cotton: r.myer_cotton.label(),
                stenosis_area: r.stenosis.area,
                reference_area: r.reference.area,
                stenosis_depth: r.stenosis.depth,
                reference_depth: r.reference.depth,
                sections: Sections {
                    stenosis: &r.stenosis,
                    reference: &r.reference,
                    complete_coverage: m.params.complete_coverage,
                    incomplete: incomplete_rule(&m.params),
                    diameter_fit: "geometric least-squares circle (Kåsa fit refined by Gauss-Newton) through the section's sector polygon",
                },
                stenosis_plane: &r.stenosis_plane,
                area_profile: r
                    .area_profile
                    .iter()
                    .map(|e| (e.depth, e.area, e.coverage))
                    .collect(),
            };
            (true, None, Some(result))
        }
        Err(reason) => (false, Some(reason), None),
    };
    MeasuredWire {
        auto_keyframe: a.auto_keyframe,
        keyframe_source: source.name(),
        measured_frame: m.measured_frame,
        measured_frame_rule: m.frame_rule(),
        depth_model: &m.depth_model,
        light_calibration: LightCalibrationWire {
            source: if m.light.is_some() { "self" } else { "declared" },
            calibration: m.light.as_ref(),
            outside_bounds: m.light.as_ref().map(SelfCalibration::outside_bounds),
        },
        units: "relative",
        reading: m.params.reading,
        timings_ms,
        measurable,
        reason,
        result,
    }
}

impl Serialize for ProcedureAnalysis {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let p = &self.params;
        let study = self.source.study.as_deref();
        Wire {
            version: env!("CARGO_PKG_VERSION"),
            params: Params {
                threshold: p.segment.threshold,
                min_area_fraction: p.segment.min_area_fraction,
                iou_threshold: p.track.iou_threshold,
                max_lost: p.track.max_lost,
            },
            input: &self.source.path,
            frames: self.source.frames,
            fps: self.source.fps,
            width: self.source.width,
            height: self.source.height,
            decoder: self.source.backend,
            calibration: self.calibration.as_ref().map(|c| c.0.as_path()),
            study_instance_uid: study.map(|s| s.study_instance_uid.as_str()),
            series_instance_uid: study.map(|s| s.series_instance_uid.as_str()),
            sop_instance_uid: study.map(|s| s.sop_instance_uid.as_str()),
            patient: study.filter(|_| self.include_patient).map(|s| PatientWire {
                name: &s.patient_name,
                id: &s.patient_id,
                birth_date: &s.patient_birth_date,
                sex: &s.patient_sex,
                study_date: &s.study_date,
                study_description: &s.study_description,
                accession_number: &s.accession_number,
            }),
            tracking_start: self.tracking_start,
            tracking_start_source: self.tracking_start_source.describe(),
            fov: self.fov.report(),
            keyframe: self.keyframe(),
            auto_keyframe_rule: self.auto_keyframe_rule,
            measured: self.measured.as_ref().map(|m| measured_wire(self, m)),
        }
        .serialize(s)
    }
}
