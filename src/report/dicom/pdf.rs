//! The report as an Encapsulated PDF (PS3.3 A.45.1, SOP class
//! 1.2.840.10008.5.1.4.1.1.104.1): patient, general study, encapsulated
//! document series (Modality DOC, a new series), general and SC equipment
//! (conversion type WSD: a workstation made it), encapsulated document and
//! SOP common modules.

use std::path::Path;

use dicom_core::value::PrimitiveValue;
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;

use super::{DicomError, Filing, object, sequence, text};

/// The series number of the report's new series.
pub const SERIES_NUMBER: u32 = 9001;
/// The document title (and series description).
pub const TITLE: &str = "Subglottic stenosis measurement report";

/// The Encapsulated PDF of `pdf` filed as `f` says, and its SOP Instance UID.
///
/// # Arguments
/// * `f` - the patient and study, and the time.
/// * `pdf` - the PDF document's bytes.
/// * `path` - the file it is meant for (named in errors).
///
/// # Errors
/// [`DicomError::TooLarge`] when the PDF does not fit a DICOM element (4 GiB).
pub fn encapsulated(
    f: &Filing,
    pdf: &[u8],
    path: &Path,
) -> Result<(InMemDicomObject, String), DicomError> {
    let len = u32::try_from(pdf.len())
        .ok()
        .filter(|&l| l < u32::MAX - 1)
        .ok_or(DicomError::TooLarge { path: path.to_path_buf(), len: pdf.len() })?;
    let mut obj = InMemDicomObject::new_empty();
    let uid = super::put_sop_common_and_equipment(&mut obj, f, uids::ENCAPSULATED_PDF_STORAGE);
    super::put_patient_and_study(&mut obj, f);
    super::put_series(&mut obj, f, "DOC", SERIES_NUMBER, TITLE);
    super::put_instance_and_content_time(&mut obj, f);
    // The value is padded to an even length with one zero byte; the length
    // attribute keeps the document's own.
    let mut bytes = pdf.to_vec();
    if bytes.len() % 2 == 1 {
        bytes.push(0);
    }
    for e in [
        text(tags::CONVERSION_TYPE, VR::CS, "WSD"),
        text(tags::ACQUISITION_DATE_TIME, VR::DT, &f.datetime()),
        text(tags::BURNED_IN_ANNOTATION, VR::CS, "YES"),
        text(tags::DOCUMENT_TITLE, VR::ST, TITLE),
        sequence(tags::CONCEPT_NAME_CODE_SEQUENCE, vec![]),
        text(tags::MIME_TYPE_OF_ENCAPSULATED_DOCUMENT, VR::LO, "application/pdf"),
        DataElement::new(tags::ENCAPSULATED_DOCUMENT_LENGTH, VR::UL, PrimitiveValue::from(len)),
        DataElement::new(tags::ENCAPSULATED_DOCUMENT, VR::OB, PrimitiveValue::from(bytes)),
    ] {
        obj.put(e);
    }
    // The report is derived from the source's frames.
    if let Some((class, instance)) = f.source_instance() {
        obj.put(sequence(
            tags::SOURCE_INSTANCE_SEQUENCE,
            vec![object([
                text(tags::REFERENCED_SOP_CLASS_UID, VR::UI, class),
                text(tags::REFERENCED_SOP_INSTANCE_UID, VR::UI, instance),
            ])],
        ));
    }
    Ok((obj, uid))
}

/// Writes `pdf` as an Encapsulated PDF to `path`, atomically; returns its SOP Instance UID.
///
/// # Errors
/// [`DicomError`] naming `path`.
pub fn write(path: &Path, f: &Filing, pdf: &[u8]) -> Result<String, DicomError> {
    let (obj, uid) = encapsulated(f, pdf, path)?;
    super::write(obj, path)?;
    Ok(uid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_odd_pdf_is_padded_and_its_length_kept() {
        let f = Filing::new(None, None).unwrap();
        let (obj, uid) = encapsulated(&f, b"%PDF-x", Path::new("a.dcm")).unwrap();
        assert!(uid.starts_with("2.25."));
        let (odd, _) = encapsulated(&f, b"%PDF-", Path::new("a.dcm")).unwrap();
        let doc = odd.element(tags::ENCAPSULATED_DOCUMENT).unwrap().to_bytes().unwrap();
        assert_eq!(&doc[..], b"%PDF-\0");
        let len = odd.element(tags::ENCAPSULATED_DOCUMENT_LENGTH).unwrap().to_int::<u32>().unwrap();
        assert_eq!(len, 5);
        assert_eq!(obj.element(tags::MODALITY).unwrap().to_str().unwrap(), "DOC");
        assert!(obj.element(tags::SOURCE_INSTANCE_SEQUENCE).is_err(), "no source to cite");
    }
}
