//! The report filed as DICOM: the Encapsulated PDF and the TID 1500
//! Comprehensive SR, for a DICOM source (a hand-made `StudyInfo` on a phantom's
//! analysis) and, through `stenoscope report --dicom … --dicom-sr …`, for a
//! video with and without `--patient-id`. Every object must pass dicom3tools'
//! `dciodvfy` with no error and be read by dcmtk's `dcmdump` (and the SR by
//! `dsr2xml`); the PDF inside must come back byte for byte. The tools are
//! installed by `.ci/run`; without them the checks fail under CI and are
//! skipped, with a message, elsewhere.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use dicom_dictionary_std::tags;
use stenoscope::io::dicom::StudyInfo;
use stenoscope::report::dicom::{self, Filing, pdf, sr};
use stenoscope::workflow::{ProcedureAnalysis, Request};

/// True when the validators are installed; under CI their absence fails.
fn tools() -> bool {
    let missing: Vec<&str> = ["dciodvfy", "dcmdump", "dsr2xml"]
        .into_iter()
        .filter(|t| {
            Command::new("sh")
                .args(["-c", &format!("command -v {t}")])
                .output()
                .is_ok_and(|o| !o.status.success())
        })
        .collect();
    if missing.is_empty() {
        return true;
    }
    let msg = format!(
        "{} not installed (apt-get install dicom3tools dcmtk; .ci/run does)",
        missing.join(", ")
    );
    assert!(std::env::var_os("CI").is_none(), "{msg}");
    eprintln!("skipping the DICOM validators: {msg}");
    false
}

/// dciodvfy's findings: the error lines and the warning lines.
fn dciodvfy(path: &Path) -> (Vec<String>, Vec<String>) {
    let out = Command::new("dciodvfy").arg(path).output().unwrap();
    let all =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let pick = |p: &str| all.lines().filter(|l| l.starts_with(p)).map(str::to_string).collect();
    (pick("Error"), pick("Warning"))
}

/// Checks `path` with every validator: no dciodvfy error, dcmdump (and, for
/// an SR, dsr2xml) read it. Returns the warnings.
fn validate(path: &Path, is_sr: bool) -> Vec<String> {
    if !tools() {
        return Vec::new();
    }
    let (errors, warnings) = dciodvfy(path);
    assert!(errors.is_empty(), "{}: dciodvfy errors:\n{}", path.display(), errors.join("\n"));
    let dump = Command::new("dcmdump").arg(path).output().unwrap();
    assert!(dump.status.success(), "dcmdump: {}", String::from_utf8_lossy(&dump.stderr));
    if is_sr {
        let xml = Command::new("dsr2xml").arg(path).output().unwrap();
        assert!(xml.status.success(), "dsr2xml: {}", String::from_utf8_lossy(&xml.stderr));
        let xml = String::from_utf8_lossy(&xml.stdout);
        assert!(xml.contains("Imaging Measurement Report"), "{xml}");
    }
    for w in &warnings {
        eprintln!("{}: {w}", path.display());
    }
    warnings
}

fn open(path: &Path) -> dicom_object::DefaultDicomObject {
    dicom_object::open_file(path).unwrap()
}

fn string(obj: &dicom_object::DefaultDicomObject, tag: dicom_core::Tag) -> String {
    obj.element(tag).unwrap().to_str().unwrap().trim_end_matches(['\0', ' ']).to_string()
}

/// The PDF inside an Encapsulated PDF, cut to its recorded length.
fn pdf_inside(path: &Path) -> Vec<u8> {
    let obj = open(path);
    let len = obj.element(tags::ENCAPSULATED_DOCUMENT_LENGTH).unwrap().to_int::<u32>().unwrap();
    let bytes = obj.element(tags::ENCAPSULATED_DOCUMENT).unwrap().to_bytes().unwrap();
    assert_eq!(bytes.len() % 2, 0, "the value is padded to even length");
    bytes[..len as usize].to_vec()
}

/// A small stenosed phantom, cached.
/// The "pinhole" test case, rendered once for every test binary that uses it.
fn phantom() -> PathBuf {
    let (name, params) = common::cases().into_iter().next().unwrap();
    common::phantom(name, &params).join("video.mp4")
}

fn analyse(video: &Path, measure: bool) -> ProcedureAnalysis {
    let req = Request { measure, band: 0, ..Request::new(video) };
    stenoscope::workflow::analyze(&req, &|_, _, _| {}, &AtomicBool::new(false)).unwrap()
}

/// The study of a DICOM recording, as the reader gives it: UTF-8 names included.
fn source_study() -> StudyInfo {
    StudyInfo {
        patient_name: "Müller^Jürgen".into(),
        patient_id: "H-0042".into(),
        patient_birth_date: "19620314".into(),
        patient_sex: "M".into(),
        study_instance_uid: "1.2.826.0.1.3680043.2.1125.1.1".into(),
        study_date: "20261201".into(),
        study_time: "093000".into(),
        study_id: "S17".into(),
        accession_number: "A998".into(),
        referring_physician_name: "Smith^Anna".into(),
        study_description: "Airway endoscopy".into(),
        series_instance_uid: "1.2.826.0.1.3680043.2.1125.1.2".into(),
        series_description: "Bronchoscopy".into(),
        modality: "ES".into(),
        // Video Endoscopic Image Storage.
        sop_class_uid: "1.2.840.10008.5.1.4.1.1.77.1.1.1".into(),
        sop_instance_uid: "1.2.826.0.1.3680043.2.1125.1.3".into(),
    }
}

#[test]
fn a_dicom_sources_report_joins_its_study_and_passes_dciodvfy() {
    let mut a = analyse(&phantom(), true);
    let study = source_study();
    a.source.study = Some(Arc::new(study.clone()));
    let meta =
        stenoscope::report::ReportMeta {
            label: "Bay 3", operator: "Dr Ø", include_patient: false
        };
    let (report_pdf, _) = stenoscope::report::build(&a, &meta).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (pdf_path, sr_path) = (dir.path().join("report.dcm"), dir.path().join("sr.dcm"));
    let f = Filing::new(a.source.study.as_deref(), None).unwrap();
    let pdf_uid = pdf::write(&pdf_path, &f, &report_pdf).unwrap();
    let sr_uid = sr::write(&sr_path, &f, &sr::Findings::of(&a, &sr_path).unwrap()).unwrap();
    assert_ne!(pdf_uid, sr_uid);
    validate(&pdf_path, false);
    validate(&sr_path, true);
    // Kept for a look (dcmdump, dsrdump) after the run.
    for p in [&pdf_path, &sr_path] {
        let keep = std::env::temp_dir()
            .join(format!("stenoscope_dicom_{}", p.file_name().unwrap().to_string_lossy()));
        std::fs::copy(p, keep).ok();
    }
    assert_eq!(pdf_inside(&pdf_path), report_pdf, "the PDF comes back byte for byte");
    for path in [&pdf_path, &sr_path] {
        let obj = open(path);
        assert_eq!(string(&obj, tags::STUDY_INSTANCE_UID), study.study_instance_uid);
        assert_eq!(string(&obj, tags::PATIENT_NAME), study.patient_name, "UTF-8 names survive");
        assert_eq!(string(&obj, tags::ACCESSION_NUMBER), study.accession_number);
        assert_ne!(
            string(&obj, tags::SERIES_INSTANCE_UID),
            study.series_instance_uid,
            "a new series"
        );
        assert!(
            obj.element(tags::TIMEZONE_OFFSET_FROM_UTC).is_err(),
            "the source's offset is unknown"
        );
    }
    // The SR references the keyframe of the source, 1-based.
    let keyframe = a.keyframe().unwrap();
    if tools() {
        let xml = Command::new("dsr2xml").arg(&sr_path).output().unwrap();
        let xml = String::from_utf8_lossy(&xml.stdout);
        assert!(xml.contains(&study.sop_instance_uid), "{xml}");
        assert!(xml.contains(&format!("<frames>{}</frames>", keyframe + 1)), "{xml}");
        let psa = a.measurement().unwrap().psa;
        assert!(xml.contains(&format!("{psa:.2}")), "PSA {psa:.2} in the SR:\n{xml}");
    }
    // A --patient-id that is not the source's is refused.
    assert!(Filing::new(Some(&study), Some("other")).is_err());
}

#[test]
fn nothing_measured_is_refused_with_a_reason() {
    let a = analyse(&phantom(), false);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sr.dcm");
    let pdf_path = dir.path().join("report.dcm");
    let out = dicom::Outputs { pdf: Some(&pdf_path), sr: Some(&path), patient_id: None };
    let e = dicom::file(&a, b"%PDF-1.7", &out).unwrap_err();
    assert!(matches!(e, dicom::DicomError::NotMeasured { .. }), "{e}");
    assert!(e.to_string().contains("sr.dcm"), "{e}");
    assert!(!path.exists() && !pdf_path.exists(), "checked before anything is written");
}

/// `stenoscope report VIDEO --dicom … --dicom-sr …` with `extra` arguments:
/// the paths written and the JSON.
fn report_cli(dir: &Path, extra: &[&str]) -> (PathBuf, PathBuf, PathBuf, serde_json::Value) {
    let (pdf_path, dcm, sr_dcm, json) = (
        dir.join("report.pdf"),
        dir.join("report.dcm"),
        dir.join("report-sr.dcm"),
        dir.join("report.json"),
    );
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .arg("report")
        .arg(phantom())
        .args(["--band", "0", "--out"])
        .arg(&pdf_path)
        .arg("--dicom")
        .arg(&dcm)
        .arg("--dicom-sr")
        .arg(&sr_dcm)
        .arg("--json")
        .arg(&json)
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    (pdf_path, dcm, sr_dcm, j)
}

#[test]
fn a_videos_report_files_a_new_study_with_and_without_a_patient_id() {
    for patient in [None, Some("MRN-77")] {
        let dir = tempfile::tempdir().unwrap();
        let extra: Vec<&str> = patient.map(|p| vec!["--patient-id", p]).unwrap_or_default();
        let (pdf_path, dcm, sr_dcm, j) = report_cli(dir.path(), &extra);
        assert_eq!(j["report"]["dicom"].as_str().unwrap(), dcm.to_str().unwrap());
        assert_eq!(j["report"]["dicom_sr"].as_str().unwrap(), sr_dcm.to_str().unwrap());
        validate(&dcm, false);
        validate(&sr_dcm, true);
        assert_eq!(pdf_inside(&dcm), std::fs::read(&pdf_path).unwrap());
        let (p, s) = (open(&dcm), open(&sr_dcm));
        assert_eq!(
            string(&p, tags::STUDY_INSTANCE_UID),
            string(&s, tags::STUDY_INSTANCE_UID),
            "one new study"
        );
        assert!(string(&p, tags::STUDY_INSTANCE_UID).starts_with("2.25."));
        for o in [&p, &s] {
            assert_eq!(string(o, tags::PATIENT_ID), patient.unwrap_or_default());
            assert_eq!(string(o, tags::PATIENT_NAME), "", "type 2: present, empty");
            assert_eq!(string(o, tags::STUDY_DATE), string(o, tags::CONTENT_DATE));
        }
        assert_eq!(string(&p, tags::MODALITY), "DOC");
        assert_eq!(string(&s, tags::MODALITY), "SR");
        assert_ne!(string(&p, tags::SERIES_INSTANCE_UID), string(&s, tags::SERIES_INSTANCE_UID));
    }
}

#[test]
fn a_patient_id_without_dicom_output_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .arg("report")
        .arg(dir.path().join("never-read.mp4"))
        .args(["--patient-id", "X", "--out"])
        .arg(dir.path().join("r.pdf"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("--patient-id") && stderr.contains("--dicom"), "{stderr}");
}

#[test]
fn a_pydicom_videos_report_and_sr_join_its_study_and_reference_its_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("procedure.dcm");
    let video = phantom();
    common::dicom::wrap(&["h264", video.to_str().unwrap(), source.to_str().unwrap()]);
    std::fs::copy(video.with_file_name("calib.json"), dir.path().join("calib.json")).unwrap();
    let (pdf, sr) = (dir.path().join("report.dcm"), dir.path().join("sr.dcm"));
    let o = Command::new(env!("CARGO_BIN_EXE_stenoscope"))
        .args(["report", source.to_str().unwrap(), "--band", "0", "--out"])
        .arg(dir.path().join("report.pdf"))
        .arg("--dicom")
        .arg(&pdf)
        .arg("--dicom-sr")
        .arg(&sr)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("TEST-123"), "no patient value on stderr");
    validate(&pdf, false);
    validate(&sr, true);
    let src = open(&source);
    for out in [&pdf, &sr] {
        let obj = open(out);
        for tag in [tags::STUDY_INSTANCE_UID, tags::PATIENT_ID, tags::PATIENT_NAME] {
            assert_eq!(string(&obj, tag), string(&src, tag), "{}", out.display());
        }
        assert_ne!(
            string(&obj, tags::SERIES_INSTANCE_UID),
            string(&src, tags::SERIES_INSTANCE_UID)
        );
    }
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let keyframe = json["keyframe"].as_u64().unwrap();
    let dump = Command::new("dcmdump").arg(&sr).output().unwrap();
    let dump = String::from_utf8_lossy(&dump.stdout);
    let sop = string(&src, tags::SOP_INSTANCE_UID);
    assert!(dump.contains(&sop), "the SR references the source instance");
    assert!(
        dump.contains("ReferencedFrameNumber") && dump.contains(&format!("[{}]", keyframe + 1)),
        "{dump}"
    );
}
