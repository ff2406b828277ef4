//! Who a recording belongs to, as its DICOM file says ([`super::dicom`] reads
//! it; every source carries it in its [`super::SourceInfo`]).
//!
//! Privacy: these are the patient and study values of the file. They are shown
//! in the app's header (which the user can hide) and written out only where the
//! user asks (`--include-patient`, the report's patient checkbox); the UIDs
//! alone link results back to the study.

/// Who and what a DICOM recording belongs to: the patient, study and series
/// attributes that results written back must carry (PS3.3 C.7.1.1, C.7.2.1, C.7.3.1).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct StudyInfo {
    pub patient_name: String,
    pub patient_id: String,
    pub patient_birth_date: String,
    pub patient_sex: String,
    pub study_instance_uid: String,
    pub study_date: String,
    pub study_time: String,
    pub study_id: String,
    pub accession_number: String,
    pub referring_physician_name: String,
    pub study_description: String,
    pub series_instance_uid: String,
    pub series_description: String,
    pub modality: String,
    pub sop_class_uid: String,
    pub sop_instance_uid: String,
}
