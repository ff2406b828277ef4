#!/usr/bin/env python3
"""Can the lens and spotlight fall-off be recovered from the procedure itself?

A feasibility probe for issue 12's photometric self-calibration, run on
mismatch-suite phantoms (`stenoscope synth OUT --mismatch-suite`), outside the
build. It fits, over frames before the keyframe interval, a per-frame model of
the airway as a straight cylinder of radius 1 (camera offset from its axis,
axis tilt, gain) lit by the declared light times an unknown radial factor
exp(c1 r^2 + c2 r^4), r the image radius (1 at the visible edge), the ideal
Lambertian wall giving

    gamma * ln(I / 255) - ln spot(psi) = ln k_t + c1 r^2 + c2 r^4 + ln cos(theta) - 2 ln d,

by robust least squares over lit pixels. It prints the fitted radial factor
next to the truth that `gt.json` records (`photometry.truth`), at
r = 0.25, 0.5, 0.75 and 1, both relative to the image centre. The truth is
read only to be printed.

    tools/selfcal_probe.py SUITE_DIR CASE [CASE ...]

Needs ffmpeg, numpy and scipy. About a minute and a half a case at 160x128.
Environment: FRAMES=a,b (default 0 to the keyframe interval's start, every
third frame), RMIN (darkest red level used, default 40), RNMIN (smallest
image radius used, 0 to 1, default 0).
"""

import json
import os
import subprocess
import sys

import numpy as np
from scipy.optimize import least_squares

RADII = np.array([0.25, 0.5, 0.75, 1.0])


def rays_of(cal):
    """Unit rays of every pixel, the angle to the optical axis and the image radius."""
    w, h = cal["width"], cal["height"]
    ys, xs = np.mgrid[0:h, 0:w].astype(float)
    u = (xs - cal["cx"]) / cal["fx"]
    v = (ys - cal["cy"]) / cal["fy"]
    rd = np.hypot(u, v)
    if cal["model"] == "pinhole":
        th = np.arctan(rd)
    else:  # Kannala-Brandt: invert theta_d(theta) by Newton's method
        k = cal["distortion"]
        th = rd.copy()
        for _ in range(30):
            f = th * (1 + k[0] * th**2 + k[1] * th**4 + k[2] * th**6 + k[3] * th**8) - rd
            df = 1 + 3 * k[0] * th**2 + 5 * k[1] * th**4 + 7 * k[2] * th**6 + 9 * k[3] * th**8
            th -= f / df
    phi = np.arctan2(v, u)
    rays = np.stack([np.sin(th) * np.cos(phi), np.sin(th) * np.sin(phi), np.cos(th)], -1)
    return rays, th, np.hypot(xs - cal["cx"], ys - cal["cy"])


def probe(suite, case):
    d = f"{suite}/{case}"
    cal = json.load(open(f"{d}/calib.json"))
    gt = json.load(open(f"{d}/gt.json"))
    w, h = cal["width"], cal["height"]
    raw = subprocess.run(
        ["ffmpeg", "-v", "error", "-i", f"{d}/video.mp4", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True,
        check=True,
    ).stdout
    frames = np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3)
    rays, th, rimg = rays_of(cal)
    fov = cal.get("fov", {}).get("circle")
    inside = rimg <= (fov[2] - 2 if fov else np.inf)
    rn = rimg / (fov[2] if fov else np.hypot(cal["cx"], cal["cy"]))
    light = cal["light"]
    log_spot = -light["spot_mu"] * (1 - np.cos(th))
    lo, hi = (int(x) for x in os.environ.get("FRAMES", "0,-1").split(","))
    k0 = gt["keyframe_interval"][0]
    hi = max(k0, 12) if hi < 0 else hi
    rmin = float(os.environ.get("RMIN", "40"))
    rn_min = float(os.environ.get("RNMIN", "0"))
    every_other = (np.arange(h)[:, None] % 2 == 0) & (np.arange(w)[None, :] % 2 == 0)
    data = []
    for t in range(lo, hi, 3):
        red = frames[t, :, :, 0].astype(float)
        m = inside & every_other & (red >= rmin) & (red < 250) & (rn >= rn_min)
        data.append((np.nonzero(m), light["gamma"] * np.log(red[m] / 255.0) - log_spot[m]))

    def residuals(p):
        c1, c2 = p[0], p[1]
        out = []
        for i, ((iy, ix), y) in enumerate(data):
            ox, oy, ax, ay, log_k = p[2 + 5 * i : 7 + 5 * i]
            a = np.array([ax, ay, 1.0])
            a /= np.linalg.norm(a)
            p0 = np.array([ox, oy, 0.0])
            om = rays[iy, ix]
            # The ray s*om meets the cylinder |x - p0 - ((x - p0).a) a| = 1.
            perp = om - (om @ a)[:, None] * a
            c = -p0 + (p0 @ a) * a
            qa, qb, qc = (perp * perp).sum(1), perp @ c, c @ c - 1
            s = (-qb + np.sqrt(np.maximum(qb * qb - qa * qc, 1e-12))) / np.maximum(qa, 1e-12)
            radial = s[:, None] * perp + c
            cos = np.clip((radial * om).sum(1), 1e-3, 1)
            r2 = rn[iy, ix] ** 2
            pred = log_k + c1 * r2 + c2 * r2 * r2 + np.log(cos) - 2 * np.log(np.maximum(s, 1e-6))
            out.append(pred - y)
        return np.concatenate(out)

    start = np.zeros(2 + 5 * len(data))
    for i, (_, y) in enumerate(data):
        start[2 + 5 * i + 4] = np.median(y)
    fit = least_squares(residuals, start, loss="soft_l1", f_scale=0.1, max_nfev=200)
    c1, c2 = fit.x[:2]
    est = c1 * RADII**2 + c2 * RADII**4
    truth_of = gt["photometry"]["truth"]
    lens = np.maximum(1 - truth_of["falloff"][0] * rn**2 - truth_of["falloff"][1] * rn**4, 0.05)
    truth = (light["gamma"] / truth_of["gamma"]) * (
        -truth_of["spot_mu"] * (1 - np.cos(th)) + np.log(lens)
    ) - log_spot
    centre = truth[inside & (rn < 0.05)].mean()
    at = [truth[inside & (np.abs(rn - r) < 0.03)] for r in RADII]
    tb = np.array([x.mean() - centre if x.size else np.nan for x in at])
    print(f"{case}: perturbed {gt['photometry']['perturbed']}, {len(data)} frames")
    print("  fitted ln factor ", " ".join(f"{x:6.2f}" for x in est))
    print("  true ln factor   ", " ".join(f"{x:6.2f}" for x in tb))


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    for name in sys.argv[2:]:
        probe(sys.argv[1], name)
