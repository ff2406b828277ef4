#!/usr/bin/env python3
"""Wraps a test clip as DICOM with pydicom, an implementation other than
Stenoscope's, for tests/dicom_in.rs. Patient values are made up.

    wrap.py h264   CLIP.mp4 OUT.dcm [--fragments N] [--frame-time MS]
    wrap.py mpeg2  STREAM.m2v OUT.dcm --frames N --size WxH
    wrap.py jpeg   FRAMES_DIR OUT.dcm --size WxH   (the folder's *.jpg, in name order)
    wrap.py native RAW.rgb OUT.dcm --frames N --size WxH
    wrap.py nopixels OUT.dcm
    wrap.py syntax CLIP.mp4 OUT.dcm            (H.264 bytes under an unknown transfer syntax)
    wrap.py dicomdir FOLDER OUT_DIR            (a DICOMDIR and copies of the folder's *.dcm)

The H.264 stream is the MP4's, copied to Annex B by ffmpeg's h264_mp4toannexb.
"""
import argparse
import pathlib
import subprocess

import pydicom
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.encaps import encapsulate
from pydicom.uid import generate_uid

VIDEO_ENDOSCOPIC = "1.2.840.10008.5.1.4.1.1.77.1.1.1"
MF_TRUE_COLOR_SC = "1.2.840.10008.5.1.4.1.1.7.4"
H264_HIGH_41 = "1.2.840.10008.1.2.4.102"
MPEG2_MPML = "1.2.840.10008.1.2.4.100"
JPEG_BASELINE = "1.2.840.10008.1.2.4.50"
EXPLICIT_LE = "1.2.840.10008.1.2.1"
STUDY = "1.2.826.0.1.3680043.8.498.1"


def base(sop_class, transfer_syntax, series_number=1):
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = sop_class
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = transfer_syntax
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = sop_class
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.PatientName = "Doe^Jane"
    ds.PatientID = "TEST-123"
    ds.PatientBirthDate = "19700101"
    ds.PatientSex = "F"
    ds.StudyInstanceUID = STUDY
    ds.StudyDate = "20261201"
    ds.StudyTime = "101500"
    ds.StudyID = "1"
    ds.AccessionNumber = "A1"
    ds.ReferringPhysicianName = ""
    ds.StudyDescription = "Laryngotracheoscopy"
    ds.SeriesInstanceUID = generate_uid()
    ds.SeriesNumber = series_number
    ds.Modality = "ES"
    ds.InstanceNumber = 1
    return ds


def image(ds, width, height, frames, photometric, frame_time=40.0):
    ds.Rows = height
    ds.Columns = width
    ds.SamplesPerPixel = 3
    ds.PhotometricInterpretation = photometric
    ds.PlanarConfiguration = 0
    ds.BitsAllocated = 8
    ds.BitsStored = 8
    ds.HighBit = 7
    ds.PixelRepresentation = 0
    ds.NumberOfFrames = frames
    ds.FrameTime = frame_time
    ds.CineRate = round(1000.0 / frame_time)
    ds.FrameIncrementPointer = pydicom.tag.Tag(0x0018, 0x1063)


def probe(clip):
    out = subprocess.run(
        ["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_packets",
         "-show_entries", "stream=width,height,nb_read_packets", "-of", "csv=p=0", str(clip)],
        check=True, capture_output=True, text=True).stdout.strip().split(",")
    return int(out[0]), int(out[1]), int(out[2])


def annex_b(clip):
    return subprocess.run(
        ["ffmpeg", "-v", "error", "-i", str(clip), "-map", "0:v:0", "-c:v", "copy",
         "-bsf:v", "h264_mp4toannexb", "-f", "h264", "-"],
        check=True, capture_output=True).stdout


def split(stream, n):
    """n fragments of uneven, even-length sizes (a fragment's length is even, PS3.5 A.4)."""
    if len(stream) % 2:
        stream += b"\0"
    cuts = sorted({(len(stream) * k // (n * n + 1)) * 2 // 2 * 2 for k in range(1, n)})
    cuts = [c - c % 2 for c in cuts]
    bounds = [0] + cuts + [len(stream)]
    return [stream[a:b] for a, b in zip(bounds, bounds[1:]) if b > a]


def encapsulated(fragments):
    # One "frame" per fragment list: pydicom writes the items as given, with an empty offset table.
    return encapsulate(fragments, has_bot=False)


def save(ds, out):
    ds.save_as(out, enforce_file_format=True)


def save_video(ds, w, h, frames, stream, a, out):
    """A video IOD: the stream in a.fragments fragments."""
    image(ds, w, h, frames, "YBR_PARTIAL_420", a.frame_time)
    ds.LossyImageCompression = "01"
    ds.PixelData = encapsulated(split(stream, a.fragments))
    ds["PixelData"].VR = "OB"
    save(ds, out)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("mode")
    p.add_argument("paths", nargs="+")
    p.add_argument("--fragments", type=int, default=1)
    p.add_argument("--frame-time", type=float, default=40.0)
    p.add_argument("--frames", type=int)
    p.add_argument("--size")
    a = p.parse_args()
    if a.mode in ("h264", "syntax"):
        clip, out = a.paths
        w, h, n = probe(clip)
        # "syntax": a transfer syntax Stenoscope does not read (JPEG 2000).
        ds = base(VIDEO_ENDOSCOPIC, H264_HIGH_41 if a.mode == "h264" else "1.2.840.10008.1.2.4.90")
        save_video(ds, w, h, n, annex_b(clip), a, out)
    elif a.mode == "mpeg2":
        stream, out = a.paths
        w, h = map(int, a.size.split("x"))
        ds = base(VIDEO_ENDOSCOPIC, MPEG2_MPML)
        save_video(ds, w, h, a.frames, pathlib.Path(stream).read_bytes(), a, out)
    elif a.mode == "jpeg":
        folder, out = a.paths
        files = sorted(pathlib.Path(folder).glob("*.jpg"))
        frames = [f.read_bytes() for f in files]
        w, h = map(int, a.size.split("x"))
        ds = base(MF_TRUE_COLOR_SC, JPEG_BASELINE)
        image(ds, w, h, len(frames), "YBR_FULL_422", a.frame_time)
        ds.ConversionType = "WSD"
        ds.LossyImageCompression = "01"
        ds.PixelData = encapsulate([f + b"\0" * (len(f) % 2) for f in frames], has_bot=True)
        ds["PixelData"].VR = "OB"
        save(ds, out)
    elif a.mode == "native":
        raw, out = a.paths
        w, h = map(int, a.size.split("x"))
        ds = base(MF_TRUE_COLOR_SC, EXPLICIT_LE)
        image(ds, w, h, a.frames, "RGB", a.frame_time)
        ds.ConversionType = "WSD"
        ds.PixelData = pathlib.Path(raw).read_bytes()
        ds["PixelData"].VR = "OB"
        save(ds, out)
    elif a.mode == "nopixels":
        (out,) = a.paths
        ds = base(VIDEO_ENDOSCOPIC, EXPLICIT_LE)
        save(ds, out)
    elif a.mode == "dicomdir":
        folder, out = a.paths
        from pydicom.fileset import FileSet
        fs = FileSet()
        for f in sorted(pathlib.Path(folder).glob("*.dcm")):
            fs.add(pydicom.dcmread(f))
        fs.write(out)
    else:
        raise SystemExit(f"unknown mode {a.mode}")


if __name__ == "__main__":
    main()
