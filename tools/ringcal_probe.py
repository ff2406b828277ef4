#!/usr/bin/env python3
"""Probe: the spot's effective mu from the near wall's rings, one frame at a time.

Not part of the build; a measurement to decide whether to build it. For a
camera on the axis of a straight airway, the wall seen at angle psi from the
axis lies at R / sin psi and is seen at incidence sin psi, so within one frame

    gamma ln p - 3 ln sin psi = ln F(alpha) + c_frame + ln rho,

F the radial light. The albedo rho and the camera's lateral offset (a first
harmonic in azimuth) average out over a ring: each ring of psi (2.5 degree
bins over PSI, default 35-60 degrees, off the dark region) takes the mean over
eight azimuth sectors of the sector's median, and ln F is fitted as
-mu (1 - cos alpha) with one constant per frame, over the frames from the
keyframe + FR (default -15..0), gamma as declared. The fit is trusted only
where it lies inside the plausible range of the effective mu (the declared mu
x0.6-1.4 plus what a lens fall-off of up to 35 % at the edge, in r^2 or r^4,
adds over the fitted rays: the uncalibrated range of `pipeline::light`), else
the declared mu stays. With `--analyze` the case is measured again with the
mu found (`stenoscope analyze --band 0`). With `--rg` the rings are read
off R - G, each channel linearised with the declared gamma: a highlight has
the light's colour (white) and cancels, the mucosa's diffuse red does not.

Needs opencv-python and a release build. Usage:
  tools/ringcal_probe.py SUITE [CASE ...] [--analyze] [--rg]
prints one line per case (mu fitted, the truth's effective mu over the same
rays, the declared one, the range) and the PSA MAE over the stenoses.
"""

import json
import math
import os

import cv2
import numpy as np

from looming_probe import Camera, gray_frames, lumen_axis, open_case, run_analyze, run_suite, suite_parser

PS0, PS1 = (math.radians(float(x)) for x in os.environ.get("PSI", "35,60").split(","))
FR = [int(x) for x in os.environ.get("FR", "-15,0").split(",")]
BIN = math.radians(2.5)
SECTORS = 8


def rings(frame, fov, rays, gamma, colour=None):
    """(u, value) per ring of psi with at least 6 of the 8 sectors seen; with
    COLOUR (the frame in BGR) the value is taken from R - G, linearised."""
    ax, dark = lumen_axis(frame, fov, rays)
    psi = np.arccos(np.clip(rays @ ax, -1, 1))
    sm = cv2.GaussianBlur(frame.astype(np.float32), (0, 0), 1.0).ravel()
    m = fov & ~dark & (psi > PS0) & (psi < PS1) & (sm > 12) & (sm < 235)
    e1 = np.cross(ax, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(ax, e1)
    sector = (((np.arctan2(rays @ e2, rays @ e1) + math.pi) / (2 * math.pi) * SECTORS).astype(int)) % SECTORS
    ring = ((psi - PS0) / BIN).astype(int)
    if colour is None:
        ln_l = gamma * np.log(np.maximum(sm, 1))
    else:
        lin = (cv2.GaussianBlur(colour.astype(np.float32), (0, 0), 1.0) / 255.0) ** gamma
        diff = (lin[:, :, 2] - lin[:, :, 1]).ravel()
        m &= diff > 1e-4
        ln_l = np.log(np.maximum(diff, 1e-6))
    val = ln_l - 3 * np.log(np.maximum(np.sin(psi), 1e-6))
    u = 1 - rays[:, 2]
    out = []
    for b in range(int((PS1 - PS0) / BIN) + 1):
        meds, us = [], []
        for s in range(SECTORS):
            k = m & (ring == b) & (sector == s)
            if k.sum() >= 5:
                meds.append(np.median(val[k]))
                us.append(np.median(u[k]))
        if len(meds) >= 6:
            out.append((np.mean(us), np.mean(meds)))
    return out


def probe(suite, case, analyze, rg):
    d, g, calib, cache, base = open_case(suite, case, "ringcal")
    if base is None:
        return None, f"{case:30s} no keyframe"
    kf = base["keyframe"]
    cam = Camera(calib)
    frames = gray_frames(os.path.join(d, "video.mp4"))
    colours = gray_frames(os.path.join(d, "video.mp4"), colour=True) if rg else None
    H, W = frames[0].shape
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    uv = np.stack([xx.ravel(), yy.ravel()], 1)
    rays = cam.rays(uv)
    circle = (calib.get("fov") or {}).get("circle")
    fov = np.ones(H * W, bool) if not circle else np.hypot(uv[:, 0] - circle[0], uv[:, 1] - circle[1]) <= circle[2] - 3
    light = calib.get("light") or {"gamma": 2.2, "spot_mu": 2.767, "vignetting_k": 0.0}
    mu_d = light["spot_mu"]
    rows, frame_of = [], []
    for t in range(max(0, kf + FR[0]), min(len(frames) - 1, kf + FR[1]) + 1):
        for r in rings(frames[t], fov, rays, light["gamma"], colours[t] if rg else None):
            rows.append(r)
            frame_of.append(t)
    if len(rows) < 10:
        return None, f"{case:30s} too few rings"
    rows = np.array(rows)
    ts = sorted(set(frame_of))
    A = np.zeros((len(rows), 1 + len(ts)))
    A[:, 0] = -rows[:, 0]
    for i, t in enumerate(frame_of):
        A[i, 1 + ts.index(t)] = 1
    mu = float(np.linalg.lstsq(A, rows[:, 1], rcond=None)[0][0])
    # the truth's effective mu, and the plausible range, over the same rays
    u = 1 - rays[:, 2]
    cx, cy = calib["cx"], calib["cy"]
    rr = np.hypot(uv[:, 0] - cx, uv[:, 1] - cy) / (circle[2] if circle else math.hypot(cx, cy))
    sel = fov & (u > rows[:, 0].min()) & (u < rows[:, 0].max())
    B = np.stack([-u[sel], np.ones(sel.sum())], 1)
    ph = g["photometry"]["truth"]
    ln_f = -ph["spot_mu"] * u + np.log(np.maximum(1 - ph["falloff"][0] * rr**2 - ph["falloff"][1] * rr**4, 0.05))
    mu_true = float(np.linalg.lstsq(B, ln_f[sel], rcond=None)[0][0])
    lens = max(float(np.linalg.lstsq(B, np.log(1 - 0.35 * rr[sel] ** p), rcond=None)[0][0]) for p in (2, 4))
    lo, hi = 0.6 * mu_d, 1.4 * mu_d + lens
    used = lo <= mu <= hi
    res = {"healthy": g["healthy"], "truth": g["psa"], "base": base.get("psa")}
    line = (
        f"{case:30s} kf {kf:3d} mu fit {mu:5.2f} truth {mu_true:5.2f} declared {mu_d:5.2f}"
        f" range {lo:.2f}-{hi:.2f} {'used' if used else 'rejected'}"
    )
    if analyze:
        cal = dict(calib, light=dict(light, spot_mu=mu if used else mu_d))
        path = os.path.join(cache, "calib.json")
        json.dump(cal, open(path, "w"))
        j = run_analyze(d, os.path.join(cache, f"mu{cal['light']['spot_mu']:.3f}.json"), ["--band", "0"], calib=path)
        res["cal"] = j.get("psa") if j else None
        fmt = lambda v: f"{v:6.1f}" if v is not None else "     —"  # noqa: E731
        line += f"  PSA {fmt(res['base'])} -> {fmt(res['cal'])} truth {g['psa']:5.1f}"
    return res, line


def main():
    ap = suite_parser(__doc__)
    ap.add_argument("--analyze", action="store_true")
    ap.add_argument("--rg", action="store_true", help="rings of R - G (linear) instead of gray: a white highlight cancels")
    a = ap.parse_args()
    out = run_suite(a.suite, a.cases, lambda c: probe(a.suite, c, a.analyze, a.rg))
    if a.analyze:
        both = [r for r in out if r["base"] is not None and r.get("cal") is not None]
        st = [r for r in both if not r["healthy"]]
        for k in ("base", "cal"):
            mae = np.mean([abs(r[k] - r["truth"]) for r in st])
            worst = max((r[k] for r in both if r["healthy"]), default=float("nan"))
            print(f"{k:5s} PSA MAE {mae:.2f} over {len(st)} stenoses, healthy max {worst:.1f}")


if __name__ == "__main__":
    main()
