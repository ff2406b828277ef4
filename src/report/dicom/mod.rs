//! DICOM out: the report filed back into the hospital's archive, as an
//! Encapsulated PDF ([`pdf`]) and as a TID 1500 measurement report in a
//! Comprehensive SR ([`sr`]).
//!
//! Both objects go into the source's study when the source is DICOM: the
//! patient and study modules are copied from its [`StudyInfo`] (PS3.3 C.7.1.1,
//! C.7.2.1), each object in a new series of its own. For any other input they
//! go into a new study (a new Study Instance UID, the study date and time
//! now, the Study ID `YYYYMMDDHHMMSS`) whose patient module holds the type-2
//! attributes empty, or the patient ID given (`--patient-id`). One [`Filing`]
//! serves every object of a run, so the PDF and the SR of a video share their
//! new study.
//!
//! UIDs are the `2.25.` form of a version-4 UUID (PS3.5 B.2): 122 bits hashed
//! from the time, the process, a counter and std's per-thread random keys.
//! Dates and times are local. For a new study the Timezone Offset From UTC is
//! written; for a source's study it is not, as the source's own offset (which
//! its study times are in) is not known here; the Acquisition DateTime carries
//! its offset itself.
//!
//! The PSA, PSD and Myer–Cotton codes are private (no standard code exists):
//! coding scheme `99STENO`, described in each SR's Coding Scheme Identification
//! Sequence.
//!
//! | code value | meaning | units (UCUM) |
//! |---|---|---|
//! | `PSA` | Percentage of stenosis by area: (1 − A_sten/A_ref)·100 | `%` |
//! | `PSD` | Percentage of stenosis by diameter: (1 − d_sten/d_ref)·100 | `%` |
//! | `MCGRADE` | Myer-Cotton grade (1–4) | `{grade}` |
//!
//! Every object written passes dicom3tools' `dciodvfy` with no error
//! (`tests/dicom_out.rs`).
//!
//! Privacy: the patient module is written only into the DICOM objects the
//! user asks for; nothing here names the video file.

pub mod content;
pub mod pdf;
pub mod sr;

use std::collections::hash_map::RandomState;
use std::hash::BuildHasher;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use dicom_core::value::DataSetSequence;
use dicom_core::{DataElement, PrimitiveValue, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::{FileMetaTableBuilder, InMemDicomObject};

use crate::io::dicom::StudyInfo;
use crate::workflow::ProcedureAnalysis;

/// A data element of an in-memory object.
pub type Element = dicom_object::mem::InMemElement;

/// Our Implementation Class UID (PS3.7 D.3.3.2), fixed for the software.
pub const IMPLEMENTATION_CLASS_UID: &str = "2.25.44529040712213296898628364935906444826";
/// Manufacturer, model and device observer name.
pub const MANUFACTURER: &str = "Stenoscope";
/// The software version written as Software Versions and Algorithm Version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Why a DICOM object could not be written; each message names the file.
#[derive(Debug, thiserror::Error)]
pub enum DicomError {
    #[error("{}: cannot encode the DICOM object: {reason}", .path.display())]
    Encode { path: PathBuf, reason: String },
    #[error("{}: cannot write: {source}", .path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error(
        "{}: nothing to report as a measurement: {reason}",
        .path.display()
    )]
    NotMeasured { path: PathBuf, reason: String },
    #[error("{}: the PDF ({len} bytes) is too large for a DICOM element", .path.display())]
    TooLarge { path: PathBuf, len: usize },
    #[error(
        "--patient-id {given} differs from the source's Patient ID {found}: results are filed in \
         the source's study, under its patient; leave --patient-id out for a DICOM source"
    )]
    PatientMismatch { given: String, found: String },
}

/// Where and when the objects of one run are filed: the patient and study
/// (copied from the source, or a new study), and the time they are made.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Filing {
    /// The patient and study written; the series and instance of the source
    /// (empty for a new study).
    pub study: StudyInfo,
    /// True when `study` came from a DICOM source: its instance is referenced.
    pub from_source: bool,
    /// Content date, `YYYYMMDD`.
    pub date: String,
    /// Content time, `HHMMSS`.
    pub time: String,
    /// The local offset from UTC, `+HHMM` or `-HHMM`.
    pub offset: String,
}

impl Filing {
    /// The filing of a run's objects: into `source`'s study when the input is
    /// DICOM, else a new study with an empty patient module or `patient_id`.
    ///
    /// # Errors
    /// [`DicomError::PatientMismatch`] when `patient_id` is given for a DICOM
    /// source and differs from its Patient ID.
    pub fn new(source: Option<&StudyInfo>, patient_id: Option<&str>) -> Result<Self, DicomError> {
        Self::at(source, patient_id, &Clock::now())
    }

    /// As [`Filing::new`], at the time `clock` says.
    ///
    /// # Errors
    /// As [`Filing::new`].
    pub fn at(
        source: Option<&StudyInfo>,
        patient_id: Option<&str>,
        clock: &Clock,
    ) -> Result<Self, DicomError> {
        let (study, from_source) = match source {
            Some(s) => {
                if let Some(id) = patient_id
                    && id != s.patient_id
                {
                    return Err(DicomError::PatientMismatch {
                        given: id.to_string(),
                        found: s.patient_id.clone(),
                    });
                }
                let mut study = s.clone();
                // A source without a study UID cannot be joined: file a new study.
                if study.study_instance_uid.is_empty() {
                    study.study_instance_uid = new_uid();
                }
                (study, true)
            }
            None => (
                StudyInfo {
                    patient_id: patient_id.unwrap_or_default().to_string(),
                    study_instance_uid: new_uid(),
                    study_date: clock.date.clone(),
                    study_time: clock.time.clone(),
                    // The date and time: an ID a DICOMDIR can index (SH, 14 characters).
                    study_id: format!("{}{}", clock.date, clock.time),
                    ..StudyInfo::default()
                },
                false,
            ),
        };
        Ok(Self {
            study,
            from_source,
            date: clock.date.clone(),
            time: clock.time.clone(),
            offset: clock.offset.clone(),
        })
    }

    /// The date and time as a DT with its offset: `YYYYMMDDHHMMSS+HHMM`.
    pub fn datetime(&self) -> String {
        format!("{}{}{}", self.date, self.time, self.offset)
    }

    /// The source instance, when the source is DICOM and names one.
    pub fn source_instance(&self) -> Option<(&str, &str)> {
        let s = &self.study;
        (self.from_source && !s.sop_class_uid.is_empty() && !s.sop_instance_uid.is_empty())
            .then_some((s.sop_class_uid.as_str(), s.sop_instance_uid.as_str()))
    }
}

/// The local date, time and offset from UTC.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clock {
    /// `YYYYMMDD`.
    pub date: String,
    /// `HHMMSS`.
    pub time: String,
    /// `+HHMM` or `-HHMM`.
    pub offset: String,
}

impl Clock {
    /// Now, in local time (UTC where the local time cannot be had).
    pub fn now() -> Self {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Self::local(secs).unwrap_or_else(|| Self::utc(secs))
    }

    /// `secs` since the Unix epoch in local time, with the local offset.
    #[cfg(any(target_os = "linux", target_os = "macos"))]
    fn local(secs: u64) -> Option<Self> {
        let t = libc::time_t::try_from(secs).ok()?;
        // SAFETY: `tm` is plain data (its zone pointer may be null) and
        // localtime_r writes only into it; both pointers are valid for the call.
        let mut tm: libc::tm = unsafe { std::mem::zeroed() };
        if unsafe { libc::localtime_r(&t, &mut tm) }.is_null() {
            return None;
        }
        let off_min = tm.tm_gmtoff / 60;
        Some(Self {
            date: format!("{:04}{:02}{:02}", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday),
            // A leap second (60) is written as 59: TM allows it, not every reader does.
            time: format!("{:02}{:02}{:02}", tm.tm_hour, tm.tm_min, tm.tm_sec.min(59)),
            offset: format!(
                "{}{:02}{:02}",
                if off_min < 0 { '-' } else { '+' },
                off_min.abs() / 60,
                off_min.abs() % 60
            ),
        })
    }

    #[cfg(not(any(target_os = "linux", target_os = "macos")))]
    fn local(_secs: u64) -> Option<Self> {
        None
    }

    /// `secs` since the Unix epoch in UTC.
    pub fn utc(secs: u64) -> Self {
        let s = secs % 86_400;
        let (y, m, d) = super::pdf::civil_from_days((secs / 86_400) as i64);
        Self {
            date: format!("{y:04}{m:02}{d:02}"),
            time: format!("{:02}{:02}{:02}", s / 3600, s / 60 % 60, s % 60),
            offset: "+0000".into(),
        }
    }
}

/// A new UID: `2.25.` and the decimal of a version-4 UUID (PS3.5 B.2).
pub fn new_uid() -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let pid = std::process::id();
    // Each RandomState has fresh keys, seeded from the OS once per thread.
    let half = |salt: u8| u128::from(RandomState::new().hash_one((nanos, pid, n, salt)));
    let mut v = (half(0) << 64) | half(1);
    // The version (4, random) and the variant (RFC 4122) bits.
    v = (v & !(0xf << 76)) | (0x4 << 76);
    v = (v & !(0x3 << 62)) | (0x2 << 62);
    format!("2.25.{v}")
}

/// A text element (any string VR; an empty value for a type-2 attribute).
pub fn text(tag: dicom_core::Tag, vr: VR, value: &str) -> Element {
    if value.is_empty() {
        DataElement::new(tag, vr, PrimitiveValue::Empty)
    } else {
        DataElement::new(tag, vr, value)
    }
}

/// A sequence element of `items` (none: an empty type-2 sequence).
pub fn sequence(tag: dicom_core::Tag, items: Vec<InMemDicomObject>) -> Element {
    DataElement::new(tag, VR::SQ, DataSetSequence::from(items))
}

/// An object of `elements`.
pub fn object(elements: impl IntoIterator<Item = Element>) -> InMemDicomObject {
    InMemDicomObject::from_element_iter(elements)
}

/// The patient (C.7.1.1) and general study (C.7.2.1) modules of `f`.
pub fn put_patient_and_study(obj: &mut InMemDicomObject, f: &Filing) {
    let s = &f.study;
    for e in [
        text(tags::PATIENT_NAME, VR::PN, &s.patient_name),
        text(tags::PATIENT_ID, VR::LO, &s.patient_id),
        text(tags::PATIENT_BIRTH_DATE, VR::DA, &s.patient_birth_date),
        text(tags::PATIENT_SEX, VR::CS, &s.patient_sex),
        text(tags::STUDY_INSTANCE_UID, VR::UI, &s.study_instance_uid),
        text(tags::STUDY_DATE, VR::DA, &s.study_date),
        text(tags::STUDY_TIME, VR::TM, &s.study_time),
        text(tags::REFERRING_PHYSICIAN_NAME, VR::PN, &s.referring_physician_name),
        text(tags::STUDY_ID, VR::SH, &s.study_id),
        text(tags::ACCESSION_NUMBER, VR::SH, &s.accession_number),
    ] {
        obj.put(e);
    }
    if !s.study_description.is_empty() {
        obj.put(text(tags::STUDY_DESCRIPTION, VR::LO, &s.study_description));
    }
}

/// The series attributes of a new series (Modality, a new UID, returned, the
/// number, the description, its date and time).
pub fn put_series(
    obj: &mut InMemDicomObject,
    f: &Filing,
    modality: &str,
    number: u32,
    description: &str,
) -> String {
    let uid = new_uid();
    for e in [
        text(tags::MODALITY, VR::CS, modality),
        text(tags::SERIES_INSTANCE_UID, VR::UI, &uid),
        text(tags::SERIES_NUMBER, VR::IS, &number.to_string()),
        text(tags::SERIES_DESCRIPTION, VR::LO, description),
        text(tags::SERIES_DATE, VR::DA, &f.date),
        text(tags::SERIES_TIME, VR::TM, &f.time),
    ] {
        obj.put(e);
    }
    uid
}

/// The instance number (1) and the content date and time, which both
/// documents' modules carry.
pub fn put_instance_and_content_time(obj: &mut InMemDicomObject, f: &Filing) {
    obj.put(text(tags::INSTANCE_NUMBER, VR::IS, "1"));
    obj.put(text(tags::CONTENT_DATE, VR::DA, &f.date));
    obj.put(text(tags::CONTENT_TIME, VR::TM, &f.time));
}

/// The SOP common (C.12.1) and general equipment (C.7.5.1) modules: the
/// class, a new instance UID (returned), UTF-8 text, the creation time and
/// who made it.
pub fn put_sop_common_and_equipment(
    obj: &mut InMemDicomObject,
    f: &Filing,
    sop_class_uid: &str,
) -> String {
    let uid = new_uid();
    for e in [
        text(tags::SPECIFIC_CHARACTER_SET, VR::CS, "ISO_IR 192"),
        text(tags::SOP_CLASS_UID, VR::UI, sop_class_uid),
        text(tags::SOP_INSTANCE_UID, VR::UI, &uid),
        text(tags::INSTANCE_CREATION_DATE, VR::DA, &f.date),
        text(tags::INSTANCE_CREATION_TIME, VR::TM, &f.time),
        text(tags::MANUFACTURER, VR::LO, MANUFACTURER),
        text(tags::MANUFACTURER_MODEL_NAME, VR::LO, MANUFACTURER),
        text(tags::SOFTWARE_VERSIONS, VR::LO, VERSION),
    ] {
        obj.put(e);
    }
    if !f.from_source {
        obj.put(text(tags::TIMEZONE_OFFSET_FROM_UTC, VR::SH, &f.offset));
    }
    uid
}

/// `obj` as a DICOM file (Explicit VR Little Endian, with its meta group).
///
/// # Errors
/// [`DicomError::Encode`] naming `path` when the object cannot be encoded.
pub fn encode(obj: InMemDicomObject, path: &Path) -> Result<Vec<u8>, DicomError> {
    let fail = |reason: String| DicomError::Encode { path: path.to_path_buf(), reason };
    let name: String = format!("STENOSCOPE_{VERSION}").chars().take(16).collect();
    let file = obj
        .with_meta(
            FileMetaTableBuilder::new()
                .transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN)
                .implementation_class_uid(IMPLEMENTATION_CLASS_UID)
                .implementation_version_name(name),
        )
        .map_err(|e| fail(e.to_string()))?;
    let mut bytes = Vec::new();
    file.write_all(&mut bytes).map_err(|e| fail(e.to_string()))?;
    Ok(bytes)
}

/// Encodes `obj` and writes it to `path` atomically ([`crate::io::atomic`]).
///
/// # Errors
/// [`DicomError`] naming `path`.
pub fn write(obj: InMemDicomObject, path: &Path) -> Result<(), DicomError> {
    let bytes = encode(obj, path)?;
    crate::io::atomic::write(path, &bytes)
        .map_err(|source| DicomError::Write { path: path.to_path_buf(), source })
}

/// What to file as DICOM, and for whom.
#[derive(Clone, Copy, Debug, Default)]
pub struct Outputs<'a> {
    /// The Encapsulated PDF of the report.
    pub pdf: Option<&'a Path>,
    /// The measurement report (Comprehensive SR).
    pub sr: Option<&'a Path>,
    /// The Patient ID of a new study (input that is not DICOM).
    pub patient_id: Option<&'a str>,
}

/// What was filed: the study and each object's SOP Instance UID.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Filed {
    pub study_instance_uid: String,
    pub pdf: Option<String>,
    pub sr: Option<String>,
}

/// Files the report of `a` as DICOM, as `out` says: the Encapsulated PDF of
/// `report_pdf` and the SR, both in one study (the source's when it is DICOM).
/// Everything is checked before anything is written.
///
/// # Errors
/// [`DicomError`]: a `--patient-id` at odds with a DICOM source, an SR asked
/// of an analysis that measured nothing, or a file that cannot be written.
pub fn file(
    a: &ProcedureAnalysis,
    report_pdf: &[u8],
    out: &Outputs<'_>,
) -> Result<Filed, DicomError> {
    let f = Filing::new(a.source.study.as_deref(), out.patient_id)?;
    let findings = out.sr.map(|p| sr::Findings::of(a, p).map(|x| (p, x))).transpose()?;
    let pdf = out.pdf.map(|p| pdf::write(p, &f, report_pdf)).transpose()?;
    let sr = findings.map(|(p, x)| sr::write(p, &f, &x)).transpose()?;
    Ok(Filed { study_instance_uid: f.study.study_instance_uid, pdf, sr })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uids_are_new_valid_and_short() {
        let a = new_uid();
        let b = new_uid();
        assert_ne!(a, b);
        for u in [&a, &b] {
            assert!(u.starts_with("2.25.") && u.len() <= 64, "{u}");
            let digits = &u[5..];
            assert!(digits.chars().all(|c| c.is_ascii_digit()) && !digits.starts_with('0'), "{u}");
            let v: u128 = digits.parse().unwrap();
            assert_eq!((v >> 76) & 0xf, 4, "version 4");
            assert_eq!((v >> 62) & 0x3, 2, "RFC 4122 variant");
        }
    }

    #[test]
    fn utc_clock_is_civil() {
        // 2024-02-29 13:05:09 UTC.
        let c = Clock::utc(1_709_211_909);
        assert_eq!(
            (c.date.as_str(), c.time.as_str(), c.offset.as_str()),
            ("20240229", "130509", "+0000")
        );
        let now = Clock::now();
        assert_eq!((now.date.len(), now.time.len(), now.offset.len()), (8, 6, 5));
    }

    #[test]
    fn a_new_study_takes_the_patient_id_and_a_source_keeps_its_own() {
        let clock = Clock::utc(0);
        let f = Filing::at(None, Some("P-7"), &clock).unwrap();
        assert!(!f.from_source && f.study.patient_id == "P-7" && f.study.patient_name.is_empty());
        assert_eq!(
            (f.study.study_date.as_str(), f.study.study_time.as_str()),
            ("19700101", "000000")
        );
        assert!(f.study.study_instance_uid.starts_with("2.25."));
        let src = StudyInfo {
            patient_id: "H123".into(),
            study_instance_uid: "1.2.3".into(),
            ..StudyInfo::default()
        };
        let g = Filing::at(Some(&src), None, &clock).unwrap();
        assert!(g.from_source && g.study == src);
        assert!(Filing::at(Some(&src), Some("H123"), &clock).is_ok());
        let e = Filing::at(Some(&src), Some("X"), &clock).unwrap_err();
        assert!(e.to_string().contains("H123"), "{e}");
    }
}
