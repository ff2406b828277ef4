#!/usr/bin/env python3
"""Probe: PSA from the looming of the stenosis ring as the scope advances.

Not part of the build; a measurement to decide whether to build it. For each
case of a mismatch suite (`stenoscope synth OUT --mismatch-suite`) it measures
every frame of keyframe ± HALF with `stenoscope analyze --keyframe F --band 0`
and takes the stenosis section's angular radius, tan psi_s = sqrt(A_s/pi)/z_s.
That is a ratio of two lengths of one frame's model, so the depth's unknown
scale cancels, and a radial error of the light model scales both alike: it is
nearly free of the photometry. For a fixed ring of radius R_s ahead of a
camera that advances by D along the airway,

    cot psi_s = (z_s - D) / R_s,

so cot psi_s against D is a line of slope -1/R_s. With D in units of the
reference radius, PSA = (1 - R_s^2) * 100.

D comes from the near wall, without the photometry either: features tracked
from frame to frame (Shi-Tomasi corners, pyramidal Lucas-Kanade, kept when
the backward track returns within 0.3 px) on a wall of radius R seen from
near its axis move as cot psi' = cot psi - dD/R, psi the angle to the lumen
axis (the ray to the dark region). dD/R is the mean over eight azimuth
sectors of the median of cot psi - cot psi' over the corners beyond PSIMIN
degrees from the axis. The corners are found and tracked on the gray image,
or with `--highpass SIGMA` on the log image less its Gaussian blur of SIGMA
px (normalised over the view, so that the black border does not bleed in):
the shading moves with the light, which rides on the scope, so corners of
shading move less than the wall. `--oracle` takes D from gt.json's camera path instead
(the reference radius from gt.json too), to separate the two parts.

Needs opencv-python and a release build. Usage:
  tools/looming_probe.py SUITE [CASE ...] [--half 10] [--highpass SIGMA] [--oracle]
prints one line per case: the ring's PSA, the estimator's PSA, the truth,
the fitted motion range against the true one, and the fit's residual.
"""

import argparse
import json
import math
import os
import subprocess
import sys

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "stenoscope")
PSIMIN = math.radians(35.0)
ERODE = 15  # px kept off the field of view's edge and the dark region (a corner on the border does not move)


class Camera:
    def __init__(self, c):
        self.c = c
        self.w, self.h = c["width"], c["height"]

    def normalised(self, uv):
        """Pixel -> (x/z, y/z)."""
        c = self.c
        x = (uv[:, 0] - c["cx"]) / c["fx"]
        y = (uv[:, 1] - c["cy"]) / c["fy"]
        if c["model"] == "pinhole":
            return np.stack([x, y], 1)
        k = c["distortion"]
        rd = np.hypot(x, y)
        th = rd.copy()
        for _ in range(30):
            f = th * (1 + k[0] * th**2 + k[1] * th**4 + k[2] * th**6 + k[3] * th**8) - rd
            fp = 1 + 3 * k[0] * th**2 + 5 * k[1] * th**4 + 7 * k[2] * th**6 + 9 * k[3] * th**8
            th = th - f / fp
        s = np.where(rd > 0, np.tan(th) / np.maximum(rd, 1e-12), 1.0)
        return np.stack([x * s, y * s], 1)

    def rays(self, uv):
        n = self.normalised(uv)
        r = np.concatenate([n, np.ones((len(n), 1))], 1)
        return r / np.linalg.norm(r, axis=1, keepdims=True)


def analyze(case_dir, frame, cache):
    args = ["--keyframe", str(frame), "--band", "0"] if frame is not None else []
    return run_analyze(case_dir, os.path.join(cache, f"{frame}.json"), args)


def run_analyze(case_dir, out, args, calib=None):
    """`stenoscope analyze` of the case's video with ARGS (and CALIB, else the
    case's calib.json), its JSON cached in OUT; None when it gave none."""
    if not os.path.exists(out):
        calib = calib or os.path.join(case_dir, "calib.json")
        r = subprocess.run([BIN, "analyze", os.path.join(case_dir, "video.mp4"), "--calib", calib, *args], capture_output=True)
        with open(out, "wb") as f:
            f.write(r.stdout)
    try:
        with open(out) as f:
            return json.load(f)
    except ValueError:
        return None


def suite_parser(doc):
    """The probes' command line: SUITE [CASE ...], described by DOC's first line."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("suite")
    ap.add_argument("cases", nargs="*")
    return ap


def open_case(suite, case, tag):
    """The case's folder, gt.json, calib.json, a cache folder .TAG/CASE in the
    suite, and its `analyze --band 0` at the automatic keyframe (None when it
    found no keyframe)."""
    d = os.path.join(suite, case)
    g = json.load(open(os.path.join(d, "gt.json")))
    calib = json.load(open(os.path.join(d, "calib.json")))
    cache = os.path.join(suite, f".{tag}", case)
    os.makedirs(cache, exist_ok=True)
    base = run_analyze(d, os.path.join(cache, "base.json"), ["--band", "0"])
    if not base or base.get("keyframe") is None:
        base = None
    return d, g, calib, cache, base


def run_suite(suite, cases, probe):
    """probe(case) -> (result, line) over CASES, or every case of SUITE with a
    gt.json when none are given, printing each line; the results not None."""
    cases = cases or sorted(c for c in os.listdir(suite) if os.path.exists(os.path.join(suite, c, "gt.json")))
    out = []
    for c in cases:
        r, line = probe(c)
        print(line, flush=True)
        if r is not None:
            out.append(r)
    return out


def gray_frames(path, colour=False):
    """Every frame of a video, as 8-bit gray (or BGR with COLOUR)."""
    cap = cv2.VideoCapture(path)
    frames = []
    while True:
        ok, im = cap.read()
        if not ok:
            return frames
        frames.append(im if colour else cv2.cvtColor(im, cv2.COLOR_BGR2GRAY))


def lumen_axis(frame, fov, rays_all):
    """The lumen's direction (the mean ray of the dark region holding the
    darkest pixel, thresholded as step 1 does) and that region's mask."""
    H, W = frame.shape
    gray = frame.astype(float).ravel()
    lo, hi = gray[fov].min(), gray[fov].max()
    m = ((gray - lo) / max(hi - lo, 1) * 255 <= 50) & fov
    _, lab = cv2.connectedComponents(m.reshape(H, W).astype(np.uint8), connectivity=8)
    i = int(np.argmin(np.where(fov, gray, 1e9)))
    l = lab.ravel()[i]
    dark = lab.ravel() == l if l > 0 else np.eye(1, H * W, i, dtype=bool).ravel()
    a = rays_all[dark].sum(0)
    return a / np.linalg.norm(a), dark


def highpass(gray, sigma):
    """The log image less its Gaussian blur, the blur normalised over the
    pixels inside the view (brighter than 8), scaled back to 8 bits."""
    inside = (gray > 8).astype(np.float32)
    log = np.log(gray.astype(np.float32) + 4.0)
    smooth = cv2.GaussianBlur(log * inside, (0, 0), sigma) / np.maximum(cv2.GaussianBlur(inside, (0, 0), sigma), 1e-3)
    return np.clip(128 + 200 * (log - smooth) * inside, 0, 255).astype(np.uint8)


def probe(suite, case, half, oracle, sigma):
    d = os.path.join(suite, case)
    g = json.load(open(os.path.join(d, "gt.json")))
    cam = Camera(json.load(open(os.path.join(d, "calib.json"))))
    cache = os.path.join(suite, ".looming", case)
    os.makedirs(cache, exist_ok=True)
    base = analyze(d, None, cache)
    if not base or base.get("psa") is None:
        return f"{case:30s} not measured"
    kf = base["keyframe"]
    frames = gray_frames(os.path.join(d, "video.mp4"))
    tracked = [highpass(f, sigma) for f in frames] if sigma > 0 else frames
    W, H = cam.w, cam.h
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    uv_all = np.stack([xx.ravel(), yy.ravel()], 1)
    rays_all = cam.rays(uv_all)
    circle = cam.c.get("fov", {}).get("circle")
    fov = np.ones(H * W, bool) if not circle else np.hypot(uv_all[:, 0] - circle[0], uv_all[:, 1] - circle[1]) <= circle[2]

    def axis_and_dark(f):
        return lumen_axis(frames[f], fov, rays_all)

    def advance(fa, fb):
        """dD/R from frame fa to fb."""
        ax, dark = axis_and_dark(fa)
        mask = cv2.erode((fov & ~dark).reshape(H, W).astype(np.uint8) * 255, np.ones((ERODE, ERODE), np.uint8))
        p0 = cv2.goodFeaturesToTrack(tracked[fa], 400, 0.005, 3, mask=mask)
        if p0 is None:
            return float("nan")
        p1, s1, _ = cv2.calcOpticalFlowPyrLK(tracked[fa], tracked[fb], p0, None, winSize=(9, 9), maxLevel=2)
        p2, s2, _ = cv2.calcOpticalFlowPyrLK(tracked[fb], tracked[fa], p1, None, winSize=(9, 9), maxLevel=2)
        ok = (s1.ravel() == 1) & (s2.ravel() == 1) & (np.linalg.norm((p2 - p0).reshape(-1, 2), axis=1) < 0.3)
        ra, rb = cam.rays(p0.reshape(-1, 2)[ok]), cam.rays(p1.reshape(-1, 2)[ok])
        pa, pb = np.arccos(np.clip(ra @ ax, -1, 1)), np.arccos(np.clip(rb @ ax, -1, 1))
        keep = pa > PSIMIN
        ra, dcot = ra[keep], 1 / np.tan(pa[keep]) - 1 / np.tan(pb[keep])
        e1 = np.cross(ax, [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(ax, e1)
        sector = (((np.arctan2(ra @ e2, ra @ e1) + math.pi) / (2 * math.pi) * 8).astype(int)) % 8
        meds = [np.median(dcot[sector == s]) for s in range(8) if (sector == s).sum() > 3]
        return float(np.mean(meds)) if meds else float("nan")

    poses = [np.array(m).reshape(4, 4) for m in g["camera_from_world"]]
    centre_z = [float((-p[:3, :3].T @ p[:3, 3])[2]) for p in poses]
    r_ref = math.sqrt(g["reference_area_mm2"] / math.pi)
    rows = []
    for step in (1, -1):
        D, t = 0.0, kf
        while True:
            if step == 1 or t != kf:
                j = analyze(d, t, cache)
                if j and j.get("measurable"):
                    cot = j["stenosis_depth"] / math.sqrt(j["stenosis_area"] / math.pi)
                    true_d = (centre_z[t] - centre_z[kf]) / r_ref
                    rows.append((t, true_d if oracle else D, cot, true_d))
            n = t + step
            if abs(n - kf) > half or not 0 <= n < len(frames):
                break
            dd = advance(t, n) if step == 1 else -advance(n, t)
            if not math.isfinite(dd):
                break
            D, t = D + dd, n
    rows = np.array(sorted(rows))
    A = np.stack([rows[:, 1], np.ones(len(rows))], 1)
    coef, *_ = np.linalg.lstsq(A, rows[:, 2], rcond=None)
    r_s = -1 / coef[0]
    resid = float(np.std(rows[:, 2] - A @ coef))
    return (
        f"{case:30s} kf {kf:3d} PSA ring {(1 - r_s**2) * 100:7.1f} estimator {base['psa']:6.1f} truth {g['psa']:5.1f}"
        f"  D {rows[:, 1].min():.2f}..{rows[:, 1].max():.2f} (true {rows[:, 3].min():.2f}..{rows[:, 3].max():.2f})"
        f"  resid {resid:.3f}"
    )


def main():
    ap = suite_parser(__doc__)
    ap.add_argument("--half", type=int, default=10)
    ap.add_argument("--highpass", type=float, default=0.0, help="track corners on the log image less its blur of this sigma, px (0, the default: the gray image)")
    ap.add_argument("--oracle", action="store_true", help="the camera's advance from gt.json")
    a = ap.parse_args()
    cases = a.cases or sorted(c for c in os.listdir(a.suite) if os.path.exists(os.path.join(a.suite, c, "gt.json")))
    for c in cases:
        try:
            print(probe(a.suite, c, a.half, a.oracle, a.highpass), flush=True)
        except (np.linalg.LinAlgError, ValueError, IndexError) as e:
            print(f"{c:30s} failed: {e}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
