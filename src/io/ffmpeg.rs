//! Every other container or codec (AVI/MJPEG, MKV, MPEG-2, …) through the
//! `ffmpeg` command line, piped as raw RGB. Needs only the `ffmpeg` and
//! `ffprobe` programs at run time, no build-time dependency.
//!
//! Reading consecutive frames keeps one ffmpeg process streaming. Any other
//! index restarts it with an accurate input seek to that frame's timestamp,
//! which ffmpeg resolves by decoding from the previous keyframe.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

use super::source::{FrameSource, SourceError, SourceInfo};
use crate::pipeline::frame::{GrayPlane, RgbFrame};

/// True when both `ffmpeg` and `ffprobe` run.
pub fn available() -> bool {
    let runs = |p: &str| {
        Command::new(p)
            .arg("-version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    runs("ffmpeg") && runs("ffprobe")
}

struct Stream {
    child: Child,
    stdout: ChildStdout,
    next: usize,
    /// The frame ffmpeg was started at (0: without a seek).
    from: usize,
}

impl Drop for Stream {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub struct FfmpegSource {
    info: SourceInfo,
    /// What ffmpeg reads: the user's file, or a stream copied out of it.
    input: PathBuf,
    /// False for a raw stream: a seek then decodes from its start.
    seekable: bool,
    /// Keeps a copied stream alive while any handle reads it.
    keep: Option<std::sync::Arc<dyn std::any::Any + Send + Sync>>,
    stream: Option<Stream>,
    /// Frames where decoding can start cheaply (keyframes), when known.
    chunks: Vec<usize>,
    /// Packets whose bytes run to the file's last byte (a cut-short file's
    /// partial packet is one of them).
    at_end: usize,
    /// Frames where decoding starts exactly (IDR pictures), ascending, when the
    /// file's keyframes include others: a seek then starts ffmpeg at the last
    /// of them and reads on to the frame. Empty: ffmpeg's own seek.
    exact_starts: Vec<usize>,
    /// The RGB frame [`FrameSource::gray_into`] reads into, reused.
    scratch: RgbFrame,
}

/// Probes `input`, naming `path` (the user's file) in errors and in the info;
/// also the frames a seek must start at to give every frame after it (see
/// [`open_gop_starts`]).
fn probe(path: &Path, input: &Path) -> Result<(SourceInfo, Vec<usize>, usize), SourceError> {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-count_packets"])
        .args([
            "-show_entries",
            "stream=width,height,avg_frame_rate,r_frame_rate,nb_read_packets:stream_side_data=rotation:packet=pts,flags,pos,size",
        ])
        .args(["-of", "default=noprint_wrappers=1"])
        .arg(input)
        .output()
        .map_err(|_| SourceError::FfmpegMissing { path: path.to_path_buf() })?;
    if !out.status.success() {
        let msg = String::from_utf8_lossy(&out.stderr)
            .trim()
            .lines()
            .last()
            .unwrap_or("unknown error")
            .to_string();
        return Err(SourceError::Ffmpeg { path: path.to_path_buf(), reason: msg });
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let field =
        |k: &str| text.lines().find_map(|l| l.strip_prefix(&format!("{k}="))).map(str::trim);
    let rate = |s: Option<&str>| -> Option<f64> {
        let (a, b) = s?.split_once('/')?;
        let (a, b): (f64, f64) = (a.parse().ok()?, b.parse().ok()?);
        (b > 0.0 && a > 0.0).then_some(a / b)
    };
    let reason =
        || SourceError::Ffmpeg { path: path.to_path_buf(), reason: "no video stream found".into() };
    let width: usize = field("width").and_then(|v| v.parse().ok()).ok_or_else(reason)?;
    let height: usize = field("height").and_then(|v| v.parse().ok()).ok_or_else(reason)?;
    // ffmpeg turns the frames as the display matrix says: a quarter turn swaps the sides.
    let rotation: f64 = field("rotation").and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let quarter = (rotation / 90.0).round().rem_euclid(2.0) == 1.0;
    let (width, height) = if quarter { (height, width) } else { (width, height) };
    let frames: usize = field("nb_read_packets").and_then(|v| v.parse().ok()).unwrap_or(0);
    let fps = rate(field("avg_frame_rate")).or_else(|| rate(field("r_frame_rate"))).unwrap_or(25.0);
    if frames == 0 {
        return Err(SourceError::NoVideoFrames { path: path.to_path_buf() });
    }
    let info = SourceInfo {
        path: path.to_path_buf(),
        frames,
        fps,
        width,
        height,
        backend: "ffmpeg",
        study: None,
    };
    let packets = packets(&text);
    let len = std::fs::metadata(input).map_or(0, |m| m.len());
    let at_end = packets.iter().filter(|p| p.end == Some(len)).count();
    Ok((info, open_gop_starts(&packets), at_end))
}

/// One of ffprobe's packets, in decode order.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Packet {
    /// The presentation time (`None`: not given).
    pts: Option<i64>,
    key: bool,
    /// The byte after the packet's last (`None`: no position given).
    end: Option<u64>,
}

/// ffprobe's packets from its `pts=`, `size=`, `pos=` and `flags=` lines,
/// each packet's ending with its `flags=` line.
fn packets(text: &str) -> Vec<Packet> {
    let (mut pts, mut pos, mut size) = (None, None, None);
    let mut out = Vec::new();
    for line in text.lines() {
        let number = |prefix: &str| line.strip_prefix(prefix).map(str::trim);
        if let Some(v) = number("pts=") {
            pts = v.parse::<i64>().ok();
        } else if let Some(v) = number("pos=") {
            pos = v.parse::<u64>().ok();
        } else if let Some(v) = number("size=") {
            size = v.parse::<u64>().ok();
        } else if let Some(flags) = line.strip_prefix("flags=") {
            let end = pos.zip(size).map(|(p, s): (u64, u64)| p.saturating_add(s));
            out.push(Packet { pts, key: flags.starts_with('K'), end });
            (pts, pos, size) = (None, None, None);
        }
    }
    out
}

/// Where a file has open GOPs (pictures after a keyframe in decode order but
/// shown before it, which refer to the GOP before: HEVC's CRA with its RASL
/// pictures, x264's open GOP), the frame index of every keyframe; else none.
/// ffmpeg's own seek to a frame shortly after such a keyframe starts at the
/// keyframe, cannot decode its leading pictures and drops them, and the first
/// frame out is a later one (frame 72 for 70 on an HEVC file with keyint 24).
/// Started at the keyframe's own time instead, every frame from it on decodes.
/// A packet without a time leaves the frames' order unknown: none then.
fn open_gop_starts(packets: &[Packet]) -> Vec<usize> {
    let Some(timed) = packets.iter().map(|p| p.pts.map(|t| (t, p.key))).collect::<Option<Vec<_>>>()
    else {
        return Vec::new();
    };
    let mut key_pts = None;
    let open = timed.iter().any(|&(p, key)| {
        if key {
            key_pts = Some(p);
        }
        key_pts.is_some_and(|k| p < k)
    });
    if !open {
        return Vec::new();
    }
    let mut shown: Vec<i64> = timed.iter().map(|p| p.0).collect();
    shown.sort_unstable();
    let mut starts: Vec<usize> =
        timed.iter().filter(|p| p.1).map(|p| shown.partition_point(|&s| s < p.0)).collect();
    starts.sort_unstable();
    starts.dedup();
    if starts.first() != Some(&0) {
        starts.insert(0, 0);
    }
    starts
}

/// Raises the pipe buffer from 64 KiB to 1 MiB: whole frames then cross in a
/// few system calls, which halves the cost of streaming raw video.
#[cfg(target_os = "linux")]
fn widen_pipe(pipe: &ChildStdout) {
    use std::os::fd::AsRawFd;
    const F_SETPIPE_SZ: libc::c_int = 1031;
    // SAFETY: fcntl on a file descriptor we own; failure only leaves the default size.
    unsafe {
        libc::fcntl(pipe.as_raw_fd(), F_SETPIPE_SZ, 1 << 20);
    }
}

#[cfg(not(target_os = "linux"))]
fn widen_pipe(_pipe: &ChildStdout) {}

impl FfmpegSource {
    /// Probes a file with ffprobe.
    ///
    /// # Errors
    /// [`SourceError::FfmpegMissing`] when ffmpeg is not installed, [`SourceError::Ffmpeg`] when it cannot read the file.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        if !available() {
            return Err(SourceError::FfmpegMissing { path: path.to_path_buf() });
        }
        let (info, exact_starts, at_end) = probe(path, path)?;
        Ok(Self {
            info,
            input: path.to_path_buf(),
            seekable: true,
            keep: None,
            stream: None,
            chunks: vec![0],
            at_end,
            exact_starts,
            scratch: RgbFrame::default(),
        })
    }

    /// A raw video stream at `input`, copied out of the file `path` (named in
    /// errors); `keep` is held while any handle reads it. Raw streams carry no
    /// timestamps, so a seek decodes from the start of the stream.
    ///
    /// # Errors
    /// As [`FfmpegSource::open`].
    pub fn open_stream(
        path: &Path,
        input: PathBuf,
        keep: std::sync::Arc<dyn std::any::Any + Send + Sync>,
    ) -> Result<Self, SourceError> {
        if !available() {
            return Err(SourceError::FfmpegMissing { path: path.to_path_buf() });
        }
        Ok(Self {
            info: probe(path, &input)?.0,
            input,
            seekable: false,
            keep: Some(keep),
            stream: None,
            chunks: vec![0],
            at_end: 0,
            exact_starts: Vec::new(),
            scratch: RgbFrame::default(),
        })
    }

    /// The DICOM study the frames belong to.
    pub fn with_study(mut self, study: Option<std::sync::Arc<super::study::StudyInfo>>) -> Self {
        self.info.study = study;
        self
    }

    /// Declares keyframe positions (from a container index), so that several
    /// single-threaded ffmpeg processes can decode chunks in parallel.
    /// Only as many chunks as cores are kept, evenly spaced, since every chunk
    /// costs an ffmpeg start.
    /// The frame count from the container's own index (edit lists honoured),
    /// instead of the probe's packet count.
    pub fn with_frames(mut self, frames: usize) -> Self {
        if frames > 0 {
            self.info.frames = frames;
        }
        self
    }

    pub fn with_chunks(mut self, chunks: Vec<usize>) -> Self {
        if chunks.first() != Some(&0) || !self.seekable {
            return self;
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let n = self.info.frames;
        let mut kept = vec![0];
        for k in 1..cores {
            let target = n * k / cores;
            // The keyframe nearest the even split.
            if let Some(&c) = chunks.iter().min_by_key(|&&c| c.abs_diff(target))
                && c > *kept.last().unwrap_or(&0)
            {
                kept.push(c);
            }
        }
        self.chunks = kept;
        self
    }

    /// The file was cut short while it was written: ffprobe counts the
    /// partial packet that runs to its last byte, but ffmpeg decodes no frame
    /// from it, so the count leaves it out (at worst one whole frame, should
    /// the cut fall between two).
    pub fn cut_short(mut self) -> Self {
        if self.info.frames > self.at_end {
            self.info.frames -= self.at_end;
        }
        self
    }

    /// Seeks start at the last of `starts` (frames where decoding starts
    /// exactly, the first 0) at or before the frame, for a file whose
    /// keyframes include pictures a decoder cannot start from exactly.
    pub fn with_exact_starts(mut self, starts: Vec<usize>) -> Self {
        if starts.first() == Some(&0) && self.seekable {
            self.exact_starts = starts;
        }
        self
    }

    fn start(&mut self, index: usize) -> Result<(), SourceError> {
        let path: PathBuf = self.info.path.clone();
        let index = if self.seekable { index } else { 0 };
        let mut cmd = Command::new("ffmpeg");
        cmd.args(["-v", "error", "-nostdin"]);
        if self.chunks.len() > 1 {
            // Chunks are decoded by parallel processes: one thread each.
            cmd.args(["-threads", "1"]);
        }
        if index > 0 {
            // Half a frame early: the first frame at or after this time is frame `index`.
            let t = (index as f64 - 0.5) / self.info.fps;
            cmd.args(["-ss", &format!("{t:.6}")]);
        }
        cmd.arg("-i").arg(&self.input);
        cmd.args([
            "-map",
            "0:v:0",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-fps_mode",
            "passthrough",
            "-",
        ]);
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|_| SourceError::FfmpegMissing { path: path.clone() })?;
        let stdout = child.stdout.take().ok_or_else(|| SourceError::Ffmpeg {
            path: path.clone(),
            reason: "no output pipe".into(),
        })?;
        widen_pipe(&stdout);
        self.stream = Some(Stream { child, stdout, next: index, from: index });
        Ok(())
    }
}

impl FrameSource for FfmpegSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn frame(&mut self, index: usize) -> Result<RgbFrame, SourceError> {
        let mut f = RgbFrame::default();
        self.frame_into(index, &mut f)?;
        Ok(f)
    }

    fn frame_into(&mut self, index: usize, dst: &mut RgbFrame) -> Result<(), SourceError> {
        self.check_index(index)?;
        match self.seek_and_read(index, dst) {
            // ffmpeg's seek gave no frame at all (an MPEG-TS whose only
            // keyframe is its first, for one): from now on the file is read
            // forward from its start, as a raw stream is.
            Err(ReadError { seek_failed: true, .. }) => {
                self.seekable = false;
                self.exact_starts.clear();
                self.seek_and_read(index, dst).map_err(|e| e.error)
            }
            r => r.map_err(|e| e.error),
        }
    }

    fn gray_into(&mut self, index: usize, dst: &mut GrayPlane) -> Result<(), SourceError> {
        let mut rgb = std::mem::take(&mut self.scratch);
        let read = self.frame_into(index, &mut rgb);
        if read.is_ok() {
            crate::pipeline::segment::gray_into(&rgb, dst);
        }
        self.scratch = rgb;
        read
    }

    fn chunk_starts(&self) -> Vec<usize> {
        self.chunks.clone()
    }

    fn reopen(&self) -> Result<Box<dyn FrameSource>, SourceError> {
        Ok(Box::new(Self {
            info: self.info.clone(),
            input: self.input.clone(),
            seekable: self.seekable,
            keep: self.keep.clone(),
            stream: None,
            chunks: self.chunks.clone(),
            at_end: self.at_end,
            exact_starts: self.exact_starts.clone(),
            scratch: RgbFrame::default(),
        }))
    }
}

/// A failed read, and whether it was the first after a seek (ffmpeg then
/// found nothing to decode from there).
struct ReadError {
    error: SourceError,
    seek_failed: bool,
}

impl FfmpegSource {
    /// Frame `index` into `dst`: read on, or restart ffmpeg where the frame
    /// can be reached from.
    fn seek_and_read(&mut self, index: usize, dst: &mut RgbFrame) -> Result<(), ReadError> {
        let next = self.stream.as_ref().map(|s| s.next);
        if next != Some(index) {
            let behind = next.is_some_and(|n| n < index);
            let exact = self.exact_starts.partition_point(|&s| s <= index).checked_sub(1);
            let started = match exact.map(|k| self.exact_starts[k]) {
                // Reading on from where the stream is gets there too.
                Some(from) if behind && next.is_some_and(|n| n >= from) => Ok(()),
                Some(from) => self.start(from),
                None if self.seekable || !behind => self.start(index),
                None => Ok(()),
            };
            started.map_err(|error| ReadError { error, seek_failed: false })?;
            // A raw stream starts at frame 0: decode forward to `index`.
            while self.stream.as_ref().is_some_and(|s| s.next < index) {
                let n = self.stream.as_ref().map_or(0, |s| s.next);
                self.read_next(n, dst)?;
            }
        }
        self.read_next(index, dst)
    }

    /// Reads the stream's next frame, which is frame `index`, into `dst`.
    fn read_next(&mut self, index: usize, dst: &mut RgbFrame) -> Result<(), ReadError> {
        let (w, h) = (self.info.width, self.info.height);
        dst.width = w;
        dst.height = h;
        dst.data.resize(w * h * 3, 0);
        let Some(stream) = self.stream.as_mut() else {
            let reason = "ffmpeg did not start".into();
            let error = SourceError::Ffmpeg { path: self.info.path.clone(), reason };
            return Err(ReadError { error, seek_failed: false });
        };
        if let Err(e) = stream.stdout.read_exact(&mut dst.data) {
            let seek_failed = stream.from > 0 && stream.next == stream.from;
            self.stream = None;
            let reason = format!("stream ended before frame {index}: {e}");
            let error = SourceError::Ffmpeg { path: self.info.path.clone(), reason };
            return Err(ReadError { error, seek_failed });
        }
        stream.next += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{Packet, open_gop_starts, packets};

    #[test]
    fn packets_are_read_with_their_end() {
        let text = "pts=0\nsize=100\npos=48\nflags=K_\npts=N/A\nsize=52\npos=N/A\nflags=__\n";
        assert_eq!(
            packets(text),
            [
                Packet { pts: Some(0), key: true, end: Some(148) },
                Packet { pts: None, key: false, end: None },
            ]
        );
    }

    /// Packets of these presentation times and key flags, in decode order.
    fn timed(list: &[(i64, bool)]) -> Vec<Packet> {
        list.iter().map(|&(t, key)| Packet { pts: Some(t), key, end: None }).collect()
    }

    #[test]
    fn keyframes_are_seek_starts_only_where_a_gop_is_open() {
        // Closed GOPs with B-frames: nothing after a keyframe is shown before it.
        let closed = timed(&[(0, true), (3, false), (1, false), (2, false), (4, true)]);
        assert!(open_gop_starts(&closed).is_empty());
        // A CRA at 6 whose leading pictures 4 and 5 follow it in decode order.
        let open = timed(&[
            (0, true),
            (3, false),
            (1, false),
            (2, false),
            (6, true),
            (4, false),
            (5, false),
            (7, false),
        ]);
        assert_eq!(open_gop_starts(&open), vec![0, 6]);
        // Packets without times cannot be ranked.
        let mut untimed = open.clone();
        untimed[2].pts = None;
        assert!(open_gop_starts(&untimed).is_empty());
    }
}
