//! DICOM in: the study a recording belongs to, and (in the submodules) its frames.
//!
//! Privacy: the patient and study values read here ([`StudyInfo`]) are shown and
//! written out only as [`super::study`] says.

pub use super::study::StudyInfo;

pub mod frames;
mod lengths;
pub(crate) mod pixel;
pub mod series;
pub mod video;

use std::path::Path;

use dicom_dictionary_std::tags;
use dicom_object::{InMemDicomObject, OpenFileOptions};

use super::source::{FrameSource, SourceError};

/// What a DICOM file holds, read from the data set before its pixel data.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub transfer_syntax: String,
    pub study: StudyInfo,
    pub rows: usize,
    pub columns: usize,
    pub frames: usize,
    pub samples_per_pixel: usize,
    pub bits_allocated: usize,
    pub planar_configuration: usize,
    pub photometric: String,
    /// From Frame Time (ms) or Cine Rate; `None` when the file gives neither.
    pub fps: Option<f64>,
}

/// How a transfer syntax's pixel data is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coding {
    /// MPEG-4 AVC / H.264 (PS3.5 §8.2.7): an Annex-B stream over the fragments.
    H264,
    /// MPEG-2 or HEVC: through the ffmpeg command line.
    FfmpegVideo,
    /// One JPEG image per frame.
    Jpeg,
    /// Uncompressed little-endian frames.
    Native,
}

/// The coding of a transfer syntax, or `None` when Stenoscope cannot read it.
pub fn coding(transfer_syntax: &str) -> Option<Coding> {
    match transfer_syntax {
        "1.2.840.10008.1.2.4.102"
        | "1.2.840.10008.1.2.4.103"
        | "1.2.840.10008.1.2.4.104"
        | "1.2.840.10008.1.2.4.105"
        | "1.2.840.10008.1.2.4.106"
        | "1.2.840.10008.1.2.4.102.1"
        | "1.2.840.10008.1.2.4.103.1"
        | "1.2.840.10008.1.2.4.104.1"
        | "1.2.840.10008.1.2.4.105.1"
        | "1.2.840.10008.1.2.4.106.1" => Some(Coding::H264),
        "1.2.840.10008.1.2.4.100"
        | "1.2.840.10008.1.2.4.101"
        | "1.2.840.10008.1.2.4.100.1"
        | "1.2.840.10008.1.2.4.101.1"
        | "1.2.840.10008.1.2.4.107"
        | "1.2.840.10008.1.2.4.108" => Some(Coding::FfmpegVideo),
        "1.2.840.10008.1.2.4.50" | "1.2.840.10008.1.2.4.51" => Some(Coding::Jpeg),
        "1.2.840.10008.1.2" | "1.2.840.10008.1.2.1" => Some(Coding::Native),
        _ => None,
    }
}

/// True when the file has the DICOM marker ("DICM" after the 128-byte preamble).
///
/// # Errors
/// An I/O error naming the file.
pub fn looks_like_dicom(path: &Path) -> Result<bool, SourceError> {
    use std::io::Read;
    let mut head = [0u8; 132];
    let mut f = std::fs::File::open(path)
        .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?;
    let mut n = 0;
    while n < head.len() {
        match f.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) => return Err(SourceError::Io { path: path.to_path_buf(), source: e }),
        }
    }
    Ok(n == 132 && &head[128..] == b"DICM")
}

/// True when the file is DICOM; an error when it is named as DICOM (`.dcm`,
/// `.dicom`, DICOMDIR) but is not, whatever else it may be.
///
/// # Errors
/// [`SourceError::Dicom`] for a file named as DICOM without the marker; I/O errors.
pub fn is_dicom(path: &Path) -> Result<bool, SourceError> {
    if looks_like_dicom(path)? {
        return Ok(true);
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if matches!(ext.as_deref(), Some("dcm" | "dicom")) || series::named_dicomdir(path) {
        return Err(bad(
            path,
            "not a DICOM file: no 'DICM' marker after the 128-byte preamble (PS3.10 §7.1)",
        ));
    }
    Ok(false)
}

/// A DICOM date (YYYYMMDD) as YYYY-MM-DD; anything else as it is.
pub fn format_date(da: &str) -> String {
    let d = da.trim();
    if d.len() == 8 && d.bytes().all(|b| b.is_ascii_digit()) {
        format!("{}-{}-{}", &d[..4], &d[4..6], &d[6..])
    } else {
        d.to_string()
    }
}

pub(crate) fn bad(path: &Path, reason: impl Into<String>) -> SourceError {
    SourceError::Dicom { path: path.to_path_buf(), reason: reason.into() }
}

fn text(obj: &InMemDicomObject, tag: dicom_core::Tag) -> String {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_str().ok().map(|s| s.trim_end_matches(['\0', ' ']).trim().to_string()))
        .unwrap_or_default()
}

fn number(obj: &InMemDicomObject, tag: dicom_core::Tag) -> Option<f64> {
    let e = obj.element_opt(tag).ok().flatten()?;
    e.to_float64().ok().or_else(|| e.to_str().ok()?.trim().parse().ok())
}

/// A UID of the file meta, without its padding.
fn meta_uid(uid: &str) -> String {
    uid.trim_end_matches(['\0', ' ']).to_string()
}

/// Reads the header of a DICOM file: everything before its pixel data.
///
/// # Errors
/// [`SourceError::Dicom`] naming the file when it is not DICOM or cannot be parsed.
pub fn read_header(path: &Path) -> Result<Header, SourceError> {
    if !looks_like_dicom(path)? {
        return Err(bad(
            path,
            "not a DICOM file: no 'DICM' marker after the 128-byte preamble (PS3.10 §7.1)",
        ));
    }
    let len = std::fs::metadata(path)
        .map_err(|e| SourceError::Io { path: path.to_path_buf(), source: e })?
        .len();
    lengths::check(path, len).map_err(|e| bad(path, e))?;
    let obj = OpenFileOptions::new()
        .read_until(tags::PIXEL_DATA)
        .open_file(path)
        .map_err(|e| bad(path, format!("cannot parse the DICOM data set: {e}")))?;
    let transfer_syntax = meta_uid(obj.meta().transfer_syntax());
    let study = StudyInfo {
        patient_name: text(&obj, tags::PATIENT_NAME),
        patient_id: text(&obj, tags::PATIENT_ID),
        patient_birth_date: text(&obj, tags::PATIENT_BIRTH_DATE),
        patient_sex: text(&obj, tags::PATIENT_SEX),
        study_instance_uid: text(&obj, tags::STUDY_INSTANCE_UID),
        study_date: text(&obj, tags::STUDY_DATE),
        study_time: text(&obj, tags::STUDY_TIME),
        study_id: text(&obj, tags::STUDY_ID),
        accession_number: text(&obj, tags::ACCESSION_NUMBER),
        referring_physician_name: text(&obj, tags::REFERRING_PHYSICIAN_NAME),
        study_description: text(&obj, tags::STUDY_DESCRIPTION),
        series_instance_uid: text(&obj, tags::SERIES_INSTANCE_UID),
        series_description: text(&obj, tags::SERIES_DESCRIPTION),
        modality: text(&obj, tags::MODALITY),
        // A DICOMDIR names its SOP class in the file meta only.
        sop_class_uid: Some(text(&obj, tags::SOP_CLASS_UID))
            .filter(|u| !u.is_empty())
            .unwrap_or_else(|| meta_uid(obj.meta().media_storage_sop_class_uid())),
        sop_instance_uid: Some(text(&obj, tags::SOP_INSTANCE_UID))
            .filter(|u| !u.is_empty())
            .unwrap_or_else(|| meta_uid(obj.meta().media_storage_sop_instance_uid())),
    };
    let count = |tag| number(&obj, tag).filter(|v| v.is_finite() && *v >= 0.0).map(|v| v as usize);
    let fps = number(&obj, tags::FRAME_TIME)
        .filter(|t| t.is_finite() && *t > 0.0)
        .map(|t| 1000.0 / t)
        .or_else(|| number(&obj, tags::CINE_RATE).filter(|r| r.is_finite() && *r > 0.0))
        .or_else(|| {
            number(&obj, tags::RECOMMENDED_DISPLAY_FRAME_RATE).filter(|r| r.is_finite() && *r > 0.0)
        });
    Ok(Header {
        transfer_syntax,
        rows: count(tags::ROWS).unwrap_or(0),
        columns: count(tags::COLUMNS).unwrap_or(0),
        frames: count(tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1),
        samples_per_pixel: count(tags::SAMPLES_PER_PIXEL).unwrap_or(1),
        bits_allocated: count(tags::BITS_ALLOCATED).unwrap_or(8),
        planar_configuration: count(tags::PLANAR_CONFIGURATION).unwrap_or(0),
        photometric: text(&obj, tags::PHOTOMETRIC_INTERPRETATION),
        fps,
        study,
    })
}

/// Opens the frames of a DICOM image or video file.
///
/// # Errors
/// [`SourceError`] naming the file: not DICOM, no pixel data, a transfer syntax
/// Stenoscope cannot read, damaged fragments.
pub fn open(path: &Path) -> Result<Box<dyn FrameSource>, SourceError> {
    let header = read_header(path)?;
    if header.study.sop_class_uid == series::MEDIA_STORAGE_DIRECTORY {
        let listed = series::list(path)?;
        return open(&series::single_video(path, &listed)?);
    }
    if header.rows == 0 || header.columns == 0 {
        return Err(bad(
            path,
            format!(
                "the file holds no pixel data: it is not an image or video ({}, SOP class {})",
                series::sop_class_name(&header.study.sop_class_uid),
                header.study.sop_class_uid
            ),
        ));
    }
    match coding(&header.transfer_syntax) {
        Some(Coding::H264) => Ok(Box::new(video::open_h264(path, &header)?)),
        Some(Coding::FfmpegVideo) => video::open_ffmpeg(path, &header),
        Some(Coding::Jpeg | Coding::Native) => {
            Ok(Box::new(frames::DicomFrames::open(path, header)?))
        }
        None => Err(bad(
            path,
            format!(
                "the transfer syntax {} is not one Stenoscope reads (H.264, MPEG-2, HEVC with ffmpeg, JPEG Baseline, or uncompressed little endian); convert the file, e.g. with dcmtk's `dcmdjpeg` or `dcmconv +te`",
                if header.transfer_syntax.is_empty() {
                    "(none given)"
                } else {
                    &header.transfer_syntax
                }
            ),
        )),
    }
}
