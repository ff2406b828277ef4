//! The measurement as a Comprehensive SR (PS3.3 A.35.3, SOP class
//! 1.2.840.10008.5.1.4.1.1.88.33) following TID 1500 "Measurement Report".
//!
//! The content tree:
//!
//! ```text
//! CONTAINER (126000, DCM, "Imaging Measurement Report")        TID 1500
//! ├ HAS CONCEPT MOD  CODE Language of Content Item and Descendants = en
//! ├ HAS OBS CONTEXT  CODE Observer Type = Device                  TID 1002/1004
//! ├ HAS OBS CONTEXT  UIDREF Device Observer UID, TEXT name, manufacturer, model
//! ├ HAS CONCEPT MOD  CODE Procedure reported = (18744-3, LN, "Bronchoscopy study")
//! ├ CONTAINS CONTAINER Image Library (source DICOM only)          TID 1600
//! │  └ CONTAINER Image Library Group └ IMAGE the source, frame = measured frame + 1
//! └ CONTAINS CONTAINER Imaging Measurements (126010, DCM)
//!    └ CONTAINER Measurement Group (125007, DCM)                  TID 1501
//!       ├ HAS OBS CONTEXT TEXT Tracking Identifier, UIDREF Tracking Unique Identifier
//!       ├ HAS CONCEPT MOD TEXT Algorithm Name, Version, Parameters TID 4019
//!       └ CONTAINS NUM PSA (%), PSD (%), Myer-Cotton grade ({grade}) TID 300
//!            └ INFERRED FROM IMAGE Source of Measurement (source DICOM only)
//! ```
//!
//! The procedure code is LOINC's "Bronchoscopy study" (18744-3), the study
//! the measurement is made from. PSA, PSD and the grade have no standard
//! code: they use the private scheme [`SCHEME`] (see [`super`]).

use std::path::Path;

use dicom_core::VR;
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;

use super::content::{
    Code, Rel, code_item, container, decimal, image_item, num_item, text_item, uid_item,
    with_children,
};
use super::{DicomError, Filing, new_uid, object, sequence, text};
use crate::workflow::ProcedureAnalysis;

/// The private coding scheme of the measurements.
pub const SCHEME: &str = "99STENO";
/// Its UID (fixed), written in the Coding Scheme Identification Sequence.
pub const SCHEME_UID: &str = "2.25.150949070396499142417663704753910241513";
/// The Device Observer UID: the software (fixed).
pub const DEVICE_OBSERVER_UID: &str = "2.25.78163595150568714438936233516812764324";
/// The series number of the SR's new series.
pub const SERIES_NUMBER: u32 = 9002;

/// Percentage of stenosis by area, (1 − A_sten/A_ref)·100 (paper §3.3, Eq. 3).
pub const PSA: Code = Code::new("PSA", SCHEME, "Percentage of stenosis by area");
/// Percentage of stenosis by diameter, (1 − d_sten/d_ref)·100.
pub const PSD: Code = Code::new("PSD", SCHEME, "Percentage of stenosis by diameter");
/// The Myer-Cotton grade, 1–4.
pub const GRADE: Code = Code::new("MCGRADE", SCHEME, "Myer-Cotton grade");

const REPORT: Code = Code::new("126000", "DCM", "Imaging Measurement Report");
const LANGUAGE: Code = Code::new("121049", "DCM", "Language of Content Item and Descendants");
const ENGLISH: Code = Code::new("en", "RFC5646", "English");
const OBSERVER_TYPE: Code = Code::new("121005", "DCM", "Observer Type");
const DEVICE: Code = Code::new("121007", "DCM", "Device");
const DEVICE_UID: Code = Code::new("121012", "DCM", "Device Observer UID");
const DEVICE_NAME: Code = Code::new("121013", "DCM", "Device Observer Name");
const DEVICE_MANUFACTURER: Code = Code::new("121014", "DCM", "Device Observer Manufacturer");
const DEVICE_MODEL: Code = Code::new("121015", "DCM", "Device Observer Model Name");
const PROCEDURE_REPORTED: Code = Code::new("121058", "DCM", "Procedure reported");
const BRONCHOSCOPY: Code = Code::new("18744-3", "LN", "Bronchoscopy study");
const IMAGE_LIBRARY: Code = Code::new("111028", "DCM", "Image Library");
const IMAGE_LIBRARY_GROUP: Code = Code::new("126200", "DCM", "Image Library Group");
const MEASUREMENTS: Code = Code::new("126010", "DCM", "Imaging Measurements");
const GROUP: Code = Code::new("125007", "DCM", "Measurement Group");
const TRACKING_ID: Code = Code::new("112039", "DCM", "Tracking Identifier");
const TRACKING_UID: Code = Code::new("112040", "DCM", "Tracking Unique Identifier");
const ALGORITHM_NAME: Code = Code::new("111001", "DCM", "Algorithm Name");
const ALGORITHM_VERSION: Code = Code::new("111003", "DCM", "Algorithm Version");
const ALGORITHM_PARAMETERS: Code = Code::new("111002", "DCM", "Algorithm Parameters");
const SOURCE_OF_MEASUREMENT: Code = Code::new("121112", "DCM", "Source of Measurement");
const PERCENT: Code = Code::new("%", "UCUM", "percent");
const GRADE_UNITS: Code = Code::new("{grade}", "UCUM", "grade");

/// What the report says: the numbers at the frame measured and how they were made.
#[derive(Clone, Debug, PartialEq)]
pub struct Findings {
    pub psa_pct: f64,
    pub psd_pct: f64,
    /// The Myer-Cotton grade, 1–4.
    pub grade: u8,
    /// The measured frame, 0-based.
    pub frame: usize,
    /// The method's settings, as text (depth model, reading).
    pub parameters: String,
}

impl Findings {
    /// The findings of an analysis, for the SR meant for `path`.
    ///
    /// # Errors
    /// [`DicomError::NotMeasured`] naming `path` and why nothing was measured.
    pub fn of(a: &ProcedureAnalysis, path: &Path) -> Result<Self, DicomError> {
        let refuse = |reason: String| DicomError::NotMeasured { path: path.to_path_buf(), reason };
        let m = a.measurement().map_err(refuse)?;
        let (Some(measured), Some(frame)) = (a.measured.as_ref(), a.measured_frame()) else {
            return Err(refuse("no keyframe was measured".into()));
        };
        if !(m.psa.is_finite() && m.psd.is_finite()) {
            return Err(refuse(format!("PSA {} and PSD {} are not numbers", m.psa, m.psd)));
        }
        let reading = match m.reading {
            crate::pipeline::stenosis::Reading::Profile => "profile",
            crate::pipeline::stenosis::Reading::Paper => "paper",
        };
        Ok(Self {
            psa_pct: m.psa,
            psd_pct: m.psd,
            grade: m.myer_cotton.number(),
            frame,
            parameters: format!("depth={}; reading={reading}", measured.depth_model),
        })
    }
}

/// The source's series and instance, when the SR can reference them.
fn source_of(f: &Filing) -> Option<(&str, &str, &str)> {
    let series = f.study.series_instance_uid.as_str();
    f.source_instance().filter(|_| !series.is_empty()).map(|(c, i)| (series, c, i))
}

/// The content tree's items under the root container.
fn content(f: &Filing, x: &Findings) -> Vec<InMemDicomObject> {
    let source = source_of(f);
    let frame = x.frame + 1;
    let mut items = vec![
        code_item(Rel::HasConceptMod, &LANGUAGE, &ENGLISH),
        code_item(Rel::HasObsContext, &OBSERVER_TYPE, &DEVICE),
        uid_item(Rel::HasObsContext, &DEVICE_UID, DEVICE_OBSERVER_UID),
        text_item(Rel::HasObsContext, &DEVICE_NAME, super::MANUFACTURER),
        text_item(Rel::HasObsContext, &DEVICE_MANUFACTURER, super::MANUFACTURER),
        text_item(Rel::HasObsContext, &DEVICE_MODEL, super::MANUFACTURER),
        code_item(Rel::HasConceptMod, &PROCEDURE_REPORTED, &BRONCHOSCOPY),
    ];
    let source_image = |rel, concept| {
        source.map(|(_, class, instance)| image_item(rel, concept, class, instance, Some(frame)))
    };
    if let Some(image) = source_image(Rel::Contains, None) {
        let group = container(Rel::Contains, &IMAGE_LIBRARY_GROUP, vec![image]);
        items.push(container(Rel::Contains, &IMAGE_LIBRARY, vec![group]));
    }
    let inferred =
        || source_image(Rel::InferredFrom, Some(&SOURCE_OF_MEASUREMENT)).into_iter().collect();
    let group = container(
        Rel::Contains,
        &GROUP,
        vec![
            text_item(Rel::HasObsContext, &TRACKING_ID, "Subglottic stenosis"),
            uid_item(Rel::HasObsContext, &TRACKING_UID, &new_uid()),
            text_item(Rel::HasConceptMod, &ALGORITHM_NAME, "Stenoscope monocular 3D measurement"),
            text_item(Rel::HasConceptMod, &ALGORITHM_VERSION, super::VERSION),
            text_item(Rel::HasConceptMod, &ALGORITHM_PARAMETERS, &x.parameters),
            num_item(Rel::Contains, &PSA, &decimal(x.psa_pct, 2), &PERCENT, inferred()),
            num_item(Rel::Contains, &PSD, &decimal(x.psd_pct, 2), &PERCENT, inferred()),
            num_item(Rel::Contains, &GRADE, &x.grade.to_string(), &GRADE_UNITS, inferred()),
        ],
    );
    items.push(container(Rel::Contains, &MEASUREMENTS, vec![group]));
    items
}

/// The SR of `x` filed as `f` says, and its SOP Instance UID.
pub fn measurement_report(f: &Filing, x: &Findings) -> (InMemDicomObject, String) {
    let mut obj = InMemDicomObject::new_empty();
    let uid = super::put_sop_common_and_equipment(&mut obj, f, uids::COMPREHENSIVE_SR_STORAGE);
    super::put_patient_and_study(&mut obj, f);
    super::put_series(&mut obj, f, "SR", SERIES_NUMBER, "Stenoscope measurements");
    super::put_instance_and_content_time(&mut obj, f);
    for e in [
        sequence(tags::REFERENCED_PERFORMED_PROCEDURE_STEP_SEQUENCE, vec![]),
        text(tags::COMPLETION_FLAG, VR::CS, "COMPLETE"),
        text(tags::VERIFICATION_FLAG, VR::CS, "UNVERIFIED"),
        sequence(tags::PERFORMED_PROCEDURE_CODE_SEQUENCE, vec![]),
        sequence(
            tags::CODING_SCHEME_IDENTIFICATION_SEQUENCE,
            vec![object([
                text(tags::CODING_SCHEME_DESIGNATOR, VR::SH, SCHEME),
                text(tags::CODING_SCHEME_UID, VR::UI, SCHEME_UID),
                text(tags::CODING_SCHEME_NAME, VR::ST, "Stenoscope measurements"),
                text(tags::CODING_SCHEME_RESPONSIBLE_ORGANIZATION, VR::ST, "Stenoscope"),
            ])],
        ),
        // The root content item (C.17.3).
        text(tags::VALUE_TYPE, VR::CS, "CONTAINER"),
        REPORT.sequence(tags::CONCEPT_NAME_CODE_SEQUENCE),
        text(tags::CONTINUITY_OF_CONTENT, VR::CS, "SEPARATE"),
        sequence(
            tags::CONTENT_TEMPLATE_SEQUENCE,
            vec![object([
                text(tags::MAPPING_RESOURCE, VR::CS, "DCMR"),
                text(tags::TEMPLATE_IDENTIFIER, VR::CS, "1500"),
            ])],
        ),
    ] {
        obj.put(e);
    }
    if let Some((series, class, instance)) = source_of(f) {
        let sop = object([
            text(tags::REFERENCED_SOP_CLASS_UID, VR::UI, class),
            text(tags::REFERENCED_SOP_INSTANCE_UID, VR::UI, instance),
        ]);
        let series = object([
            text(tags::SERIES_INSTANCE_UID, VR::UI, series),
            sequence(tags::REFERENCED_SOP_SEQUENCE, vec![sop]),
        ]);
        obj.put(sequence(
            tags::CURRENT_REQUESTED_PROCEDURE_EVIDENCE_SEQUENCE,
            vec![object([
                text(tags::STUDY_INSTANCE_UID, VR::UI, &f.study.study_instance_uid),
                sequence(tags::REFERENCED_SERIES_SEQUENCE, vec![series]),
            ])],
        ));
    }
    (with_children(obj, content(f, x)), uid)
}

/// Writes the SR of `x` to `path`, atomically; returns its SOP Instance UID.
///
/// # Errors
/// The errors of encoding and writing, each naming `path`.
pub fn write(path: &Path, f: &Filing, x: &Findings) -> Result<String, DicomError> {
    let (obj, uid) = measurement_report(f, x);
    super::write(obj, path)?;
    Ok(uid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::dicom::StudyInfo;

    fn findings() -> Findings {
        Findings { psa_pct: 61.234, psd_pct: 38.5, grade: 2, frame: 41, parameters: "x".into() }
    }

    #[test]
    fn a_dicom_source_is_referenced_at_the_frame_measured() {
        let src = StudyInfo {
            study_instance_uid: "1.2.3".into(),
            series_instance_uid: "1.2.3.4".into(),
            sop_class_uid: "1.2.840.10008.5.1.4.1.1.77.1.1.1".into(),
            sop_instance_uid: "1.2.3.4.5".into(),
            ..StudyInfo::default()
        };
        let f = Filing::new(Some(&src), None).unwrap();
        let (obj, _) = measurement_report(&f, &findings());
        let ev = obj.element(tags::CURRENT_REQUESTED_PROCEDURE_EVIDENCE_SEQUENCE).unwrap();
        assert_eq!(ev.items().unwrap().len(), 1);
        let bytes = super::super::encode(obj, Path::new("sr.dcm")).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("1.2.3.4.5") && text.contains("42"), "the frame is 1-based");
        assert!(text.contains("61.23") && text.contains(SCHEME));
    }

    #[test]
    fn a_new_study_references_nothing() {
        let f = Filing::new(None, None).unwrap();
        let (obj, _) = measurement_report(&f, &findings());
        assert!(obj.element(tags::CURRENT_REQUESTED_PROCEDURE_EVIDENCE_SEQUENCE).is_err());
        assert_eq!(obj.element(tags::MODALITY).unwrap().to_str().unwrap(), "SR");
    }
}
