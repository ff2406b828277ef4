//! The series a DICOMDIR or a folder of DICOM files holds (PS3.10 §8, PS3.3
//! F.5): the image-level directory records name their files (Referenced File
//! ID, relative to the DICOMDIR's folder); a folder is searched for files with
//! the DICOM marker. Each file's own header then gives its series.

use std::path::{Path, PathBuf};

use dicom_dictionary_std::tags;
use dicom_object::OpenFileOptions;

use super::{Header, bad, coding, looks_like_dicom, read_header};
use crate::io::source::SourceError;

/// The Media Storage Directory SOP class of a DICOMDIR.
pub const MEDIA_STORAGE_DIRECTORY: &str = "1.2.840.10008.1.3.10";
/// How deep a folder is searched for DICOM files.
const MAX_DEPTH: usize = 4;
/// The most files a listing reads.
const MAX_FILES: usize = 100_000;

/// One instance of a series.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Instance {
    pub path: PathBuf,
    pub sop_class_uid: String,
    pub transfer_syntax: String,
    pub frames: usize,
    pub rows: usize,
    pub columns: usize,
    /// Whether Stenoscope can read its frames.
    pub readable: bool,
}

/// A series: its UIDs and instances. The header's patient values are kept
/// for the app's header only; listings print them only when asked.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Series {
    pub series_instance_uid: String,
    pub study_instance_uid: String,
    pub modality: String,
    pub description: String,
    pub instances: Vec<Instance>,
}

impl Series {
    /// The instances Stenoscope can open as a procedure.
    pub fn videos(&self) -> impl Iterator<Item = &Instance> {
        self.instances.iter().filter(|i| i.readable && i.frames > 1)
    }
}

/// A name for a SOP class in listings.
pub fn sop_class_name(uid: &str) -> &'static str {
    match uid {
        "1.2.840.10008.5.1.4.1.1.77.1.1.1" => "Video Endoscopic",
        "1.2.840.10008.5.1.4.1.1.77.1.2.1" => "Video Microscopic",
        "1.2.840.10008.5.1.4.1.1.77.1.4.1" => "Video Photographic",
        "1.2.840.10008.5.1.4.1.1.77.1.1" => "VL Endoscopic Image",
        "1.2.840.10008.5.1.4.1.1.7.4" => "Multi-frame True Color SC",
        "1.2.840.10008.5.1.4.1.1.7" => "Secondary Capture",
        "1.2.840.10008.5.1.4.1.1.104.1" => "Encapsulated PDF",
        "1.2.840.10008.5.1.4.1.1.88.33" => "Comprehensive SR",
        MEDIA_STORAGE_DIRECTORY => "DICOMDIR",
        _ => "other",
    }
}

/// True when the file is named DICOMDIR, as PS3.10 names a directory.
pub fn named_dicomdir(path: &Path) -> bool {
    path.file_name().is_some_and(|n| n.eq_ignore_ascii_case("DICOMDIR"))
}

/// True when `path` is a DICOMDIR: named so, or a DICOM file of the directory SOP class.
pub fn is_dicomdir(path: &Path) -> bool {
    path.is_file()
        && (named_dicomdir(path)
            || read_header(path).is_ok_and(|h| h.study.sop_class_uid == MEDIA_STORAGE_DIRECTORY))
}

/// The files a DICOMDIR's records name, in record order.
fn dicomdir_files(path: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let obj = OpenFileOptions::new()
        .open_file(path)
        .map_err(|e| bad(path, format!("cannot parse the DICOMDIR: {e}")))?;
    let root = path.parent().unwrap_or(Path::new("."));
    let records = obj
        .element_opt(tags::DIRECTORY_RECORD_SEQUENCE)
        .ok()
        .flatten()
        .and_then(|e| e.items())
        .ok_or_else(|| bad(path, "the DICOMDIR has no Directory Record Sequence (0004,1220)"))?;
    let mut files = Vec::new();
    for record in records {
        let Some(id) = record.element_opt(tags::REFERENCED_FILE_ID).ok().flatten() else {
            continue;
        };
        let parts =
            id.to_multi_str().map_err(|e| bad(path, format!("a Referenced File ID: {e}")))?;
        let mut file = root.to_path_buf();
        for part in parts.iter() {
            let part = part.trim();
            // Components are plain names (PS3.10 §8.2): never climb out of the folder.
            if part.is_empty() || part == "." || part == ".." || part.contains(['/', '\\']) {
                return Err(bad(
                    path,
                    format!("the Referenced File ID component '{part}' is not a plain name"),
                ));
            }
            file.push(part);
        }
        files.push(file);
    }
    Ok(files)
}

fn folder_files(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) -> Result<(), SourceError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| SourceError::Io { path: dir.to_path_buf(), source: e })?;
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if out.len() >= MAX_FILES {
            break;
        }
        if p.is_dir() {
            if depth < MAX_DEPTH {
                folder_files(&p, depth + 1, out)?;
            }
        } else if looks_like_dicom(&p).unwrap_or(false) {
            out.push(p);
        }
    }
    Ok(())
}

/// Lists the series of a DICOMDIR, of a folder (its DICOMDIR when it has one,
/// else its DICOM files, four levels deep), or of one DICOM file.
///
/// # Errors
/// [`SourceError`] naming the path when it cannot be read, or a DICOMDIR is damaged.
pub fn list(path: &Path) -> Result<Vec<Series>, SourceError> {
    let files = if path.is_dir() {
        let dir_file = path.join("DICOMDIR");
        if dir_file.is_file() {
            dicomdir_files(&dir_file)?
        } else {
            let mut out = Vec::new();
            folder_files(path, 0, &mut out)?;
            out
        }
    } else if is_dicomdir(path) {
        dicomdir_files(path)?
    } else {
        vec![path.to_path_buf()]
    };
    let mut series: Vec<Series> = Vec::new();
    for file in files {
        // A record whose file is missing or unreadable is listed by nothing: say so.
        let header: Header = read_header(&file)?;
        if header.study.sop_class_uid == MEDIA_STORAGE_DIRECTORY {
            continue;
        }
        let instance = Instance {
            readable: coding(&header.transfer_syntax).is_some(),
            path: file,
            sop_class_uid: header.study.sop_class_uid.clone(),
            transfer_syntax: header.transfer_syntax.clone(),
            frames: header.frames,
            rows: header.rows,
            columns: header.columns,
        };
        let uid = &header.study.series_instance_uid;
        match series.iter_mut().find(|s| !uid.is_empty() && &s.series_instance_uid == uid) {
            Some(s) => s.instances.push(instance),
            None => series.push(Series {
                series_instance_uid: uid.clone(),
                study_instance_uid: header.study.study_instance_uid.clone(),
                modality: header.study.modality.clone(),
                description: header.study.series_description.clone(),
                instances: vec![instance],
            }),
        }
    }
    Ok(series)
}

/// A listing as lines for a terminal or an error message (no patient values).
pub fn describe(series: &[Series]) -> String {
    let mut out = String::new();
    for (k, s) in series.iter().enumerate() {
        out.push_str(&format!(
            "series {} ({}{}), UID {}:\n",
            k + 1,
            if s.modality.is_empty() { "no modality" } else { &s.modality },
            if s.description.is_empty() { String::new() } else { format!(", {}", s.description) },
            s.series_instance_uid
        ));
        for i in &s.instances {
            out.push_str(&format!(
                "  {} — {}, {} frame{} {}x{}{}\n",
                i.path.display(),
                sop_class_name(&i.sop_class_uid),
                i.frames,
                if i.frames == 1 { "" } else { "s" },
                i.columns,
                i.rows,
                if i.readable { "" } else { ", transfer syntax not readable" }
            ));
        }
    }
    out
}

/// The one video of `series` (the [`list`] of `path`, a DICOMDIR or DICOM
/// folder), or an error that lists what it holds when there is none or more
/// than one.
///
/// # Errors
/// [`SourceError::Dicom`] naming the path, with the listing.
pub fn single_video(path: &Path, series: &[Series]) -> Result<PathBuf, SourceError> {
    let videos: Vec<&Instance> = series.iter().flat_map(Series::videos).collect();
    match videos.as_slice() {
        [one] => Ok(one.path.clone()),
        [] if series.is_empty() => Err(bad(path, "holds no DICOM files")),
        [] => Err(bad(
            path,
            format!("holds no multi-frame video Stenoscope can read:\n{}", describe(series)),
        )),
        many => Err(bad(
            path,
            format!("holds {} videos; open one of these files:\n{}", many.len(), describe(series)),
        )),
    }
}
