#!/usr/bin/env python3
"""Probe: the scope's radial light and response from wall patches followed
through the procedure.

Not part of the build; a measurement to decide whether to build it. The
albedo of a wall patch does not change from frame to frame, so the ratio of
its brightness in two frames leaves only the light and the geometry. For a
camera near the axis of a locally straight airway of radius R, the wall seen
at angle psi from the lumen's axis lies at distance R / sin psi and is seen
at incidence cos theta = sin psi, so its linear radiance is

    L = rho * F(alpha) * sin^3(psi) / R^2 * g,

with F the radial light (spot times lens fall-off, alpha the ray's angle to
the optical axis) and g the frame's exposure. The pixel is p = L^(1/gamma),
so for one patch seen in frames i and j

    ln p_j - ln p_i = beta * 3 (ln sin psi_j - ln sin psi_i)
                      + F'(alpha_j) - F'(alpha_i) + h_j - h_i,

beta = 1/gamma, F' = beta ln F, h = beta ln g. That is linear in beta, the
coefficients of F' on a basis in u = 1 - cos alpha (u, u^2) and the frames'
h; it is fitted robustly (Huber IRLS) over patches followed by pyramidal
Lucas-Kanade with a backward check, off the dark region, the highlights and
the view's edge, over the frames from the keyframe - BEFORE to + AFTER (the
subglottic airway). The light and gamma found are compared with gt.json's
photometry, and written as the estimator's light (gamma, spot_mu,
vignetting_k fitted to F over the view), so that `--analyze` measures PSA
with it.

Options by environment: PSIMIN (degrees, 35), BEFORE/AFTER (frames about
the keyframe, 25/10), SPAN (frames a patch is followed, 8), HP (the sigma of
the high-pass image the patches are tracked on, 2; 0 for the gray image),
OFFSETS=1 (a lateral camera offset per frame: ln G gains 2 e.(cos phi, sin phi)/R),
ORACLE=1 (patches moved with gt.json's camera path on the cylinder of the
subglottic radius instead of tracked).

What it found (working seeds, README "Mismatch suite"): with the response
free, beta goes to 0. Under auto-exposure the advance brightens every patch
nearly alike (3 d ln sin psi = 1.5 sin 2psi dD/R, within 25 % over 35-65
degrees), so the frame's gain takes it and gamma is not identifiable; and
the scope's lateral tremor moves ln d^2 between frames more than the advance
does, even on exact tracks.

Needs opencv-python and a release build. Usage:
  tools/photocal_probe.py SUITE [CASE ...] [--analyze] [--fix-gamma]
"""

import json
import math
import os

import cv2
import numpy as np

import looming_probe  # noqa: E402 (tools/, the script's own folder)
from looming_probe import gray_frames, highpass, lumen_axis, open_case, run_analyze, run_suite, suite_parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "stenoscope")
ERODE = 9
PSIMIN = math.radians(float(os.environ.get("PSIMIN", "35")))
BEFORE = int(os.environ.get("BEFORE", "25"))
AFTER = int(os.environ.get("AFTER", "10"))
SPAN = int(os.environ.get("SPAN", "8"))
HP = float(os.environ.get("HP", "2"))
ORACLE = bool(os.environ.get("ORACLE"))
OFFSETS = bool(os.environ.get("OFFSETS"))


class Camera(looming_probe.Camera):
    def project(self, pc):
        """Camera-frame points -> pixels."""
        c = self.c
        x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
        if c["model"] == "pinhole":
            nx, ny = x / z, y / z
        else:
            k = c["distortion"]
            rr = np.hypot(x, y)
            th = np.arctan2(rr, z)
            td = th * (1 + k[0] * th**2 + k[1] * th**4 + k[2] * th**6 + k[3] * th**8)
            s = np.where(rr > 0, td / np.maximum(rr, 1e-12), 0.0)
            nx, ny = x * s, y * s
        return np.stack([c["fx"] * nx + c["cx"], c["fy"] * ny + c["cy"]], 1)


def huber_lstsq(A, y, iters=15, k=1.345):
    w = np.ones(len(y))
    x = None
    for _ in range(iters):
        sw = np.sqrt(w)
        x, *_ = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)
        r = y - A @ x
        s = 1.4826 * np.median(np.abs(r - np.median(r))) + 1e-9
        a = np.abs(r) / (k * s)
        w = np.where(a <= 1, 1.0, 1.0 / a)
    return x, r, w


def probe(suite, case, fix_gamma, analyze):
    d, g, calib, cache, base = open_case(suite, case, "photocal")
    if base is None:
        return None, f"{case:30s} no keyframe"
    cam = Camera(calib)
    kf = base["keyframe"]
    frames = gray_frames(os.path.join(d, "video.mp4"))
    W, H = cam.w, cam.h
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    uv_all = np.stack([xx.ravel(), yy.ravel()], 1)
    rays_all = cam.rays(uv_all)
    circle = calib.get("fov", {}).get("circle") if calib.get("fov") else None
    if circle:
        fov = np.hypot(uv_all[:, 0] - circle[0], uv_all[:, 1] - circle[1]) <= circle[2]
    else:
        fov = np.ones(H * W, bool)
    # alpha at the visible edge: the view's largest angle
    u_edge = float(1 - rays_all[fov][:, 2].min())

    lo_f, hi_f = max(0, kf - BEFORE), min(len(frames) - 1, kf + AFTER)
    tracked = {t: highpass(frames[t], HP) if HP > 0 else frames[t] for t in range(lo_f, hi_f + 1)}
    smooth = {t: cv2.GaussianBlur(frames[t].astype(np.float32), (0, 0), 1.0) for t in range(lo_f, hi_f + 1)}
    info = {}
    for t in range(lo_f, hi_f + 1):
        ax, dark = lumen_axis(frames[t], fov, rays_all)
        dd = cv2.dilate(dark.reshape(H, W).astype(np.uint8), np.ones((7, 7), np.uint8))
        ok = cv2.erode((fov.reshape(H, W) & (dd == 0)).astype(np.uint8), np.ones((ERODE, ERODE), np.uint8))
        info[t] = (ax, ok)
    # observations: (track id, frame, ln p, 3 ln sin psi, u)
    obs = []
    tid = 0
    for t0 in range(lo_f, hi_f, 2):
        ax, ok = info[t0]
        p0 = cv2.goodFeaturesToTrack(tracked[t0], 300, 0.003, 3, mask=ok * 255)
        if p0 is None:
            continue
        pts = p0.reshape(-1, 2)
        alive = np.ones(len(pts), bool)
        ids = np.arange(tid, tid + len(pts))
        tid += len(pts)
        track_pts = [(t0, pts.copy(), alive.copy())]
        cur = p0
        if ORACLE:
            poses = [np.array(m).reshape(4, 4) for m in g["camera_from_world"]]
            Rm, tv = poses[t0][:3, :3], poses[t0][:3, 3]
            c0 = -Rm.T @ tv
            dw = cam.rays(pts) @ Rm  # world directions (R^T r)
            rad = g["geometry_mm"]["subglottis_radius"]
            a_ = dw[:, 0] ** 2 + dw[:, 1] ** 2
            b_ = 2 * (c0[0] * dw[:, 0] + c0[1] * dw[:, 1])
            cc = c0[0] ** 2 + c0[1] ** 2 - rad**2
            tt = (-b_ + np.sqrt(np.maximum(b_**2 - 4 * a_ * cc, 0))) / (2 * np.maximum(a_, 1e-12))
            X = c0 + tt[:, None] * dw
        for t in range(t0 + 1, min(hi_f, t0 + SPAN) + 1):
            if ORACLE:
                pc_ = X @ poses[t][:3, :3].T + poses[t][:3, 3]
                p1 = cam.project(pc_).astype(np.float32).reshape(-1, 1, 2)
                alive &= pc_[:, 2] > 0.5
                cur = p1
                track_pts.append((t, p1.reshape(-1, 2).copy(), alive.copy()))
                continue
            p1, s1, _ = cv2.calcOpticalFlowPyrLK(tracked[t - 1], tracked[t], cur, None, winSize=(9, 9), maxLevel=2)
            p2, s2, _ = cv2.calcOpticalFlowPyrLK(tracked[t], tracked[t - 1], p1, None, winSize=(9, 9), maxLevel=2)
            good = (s1.ravel() == 1) & (s2.ravel() == 1) & (np.linalg.norm((p2 - cur).reshape(-1, 2), axis=1) < 0.3)
            alive &= good
            cur = p1
            track_pts.append((t, p1.reshape(-1, 2).copy(), alive.copy()))
        for t, P, al in track_pts:
            ax, ok = info[t]
            xi = np.clip(np.round(P[:, 0]).astype(int), 0, W - 1)
            yi = np.clip(np.round(P[:, 1]).astype(int), 0, H - 1)
            inside = al & (ok[yi, xi] > 0) & (P[:, 0] >= 0) & (P[:, 0] < W) & (P[:, 1] >= 0) & (P[:, 1] < H)
            val = cv2.remap(smooth[t], P[:, 0].astype(np.float32).reshape(-1, 1), P[:, 1].astype(np.float32).reshape(-1, 1), cv2.INTER_LINEAR).ravel()
            inside &= (val > 12) & (val < 235)
            r = cam.rays(P)
            cpsi = np.clip(r @ ax, -1, 1)
            psi = np.arccos(cpsi)
            inside &= psi > PSIMIN
            e1 = np.cross(ax, [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(ax, e1)
            phi = np.arctan2(r @ e2, r @ e1)
            for k in np.nonzero(inside)[0]:
                obs.append((ids[k], t, math.log(val[k]), 3 * math.log(math.sin(psi[k])), 1 - r[k, 2], math.cos(phi[k]), math.sin(phi[k])))
    if len(obs) < 50:
        return None, f"{case:30s} {len(obs)} observations only"
    obs = np.array(obs)
    # differences against each track's first sample
    order = np.lexsort((obs[:, 1], obs[:, 0]))
    obs = obs[order]
    rows, ys, fr = [], [], []
    first = {}
    for o in obs:
        k = int(o[0])
        if k not in first:
            first[k] = o
            continue
        a = first[k]
        if o[1] - a[1] < 2:
            continue
        rows.append((o[3] - a[3], (o[4] - a[4]) / u_edge, ((o[4] / u_edge) ** 2 - (a[4] / u_edge) ** 2)))
        ys.append(o[2] - a[2])
        fr.append((int(a[1]), int(o[1]), a[5], a[6], o[5], o[6]))
    rows = np.array(rows)
    ys = np.array(ys)
    fidx = {t: i for i, t in enumerate(range(lo_f, hi_f + 1))}
    G = np.zeros((len(ys), len(fidx)))
    nf = len(fidx)
    if OFFSETS:
        G = np.zeros((len(ys), 3 * nf))
    for i, (a, b, ca, sa, cb, sb) in enumerate(fr):
        G[i, fidx[b]] += 1
        G[i, fidx[a]] -= 1
        if OFFSETS:
            G[i, nf + fidx[b]] += cb
            G[i, 2 * nf + fidx[b]] += sb
            G[i, nf + fidx[a]] -= ca
            G[i, 2 * nf + fidx[a]] -= sa
    G = np.delete(G, [0, nf, 2 * nf] if OFFSETS else [0], axis=1)  # the first frame's gain and offset are 0
    beta_decl = 1 / calib.get("light", {}).get("gamma", 2.2)
    if fix_gamma:
        A = np.concatenate([rows[:, 1:], G], 1)
        x, res, w = huber_lstsq(A, ys - beta_decl * rows[:, 0])
        beta = beta_decl
        c1, c2 = x[0], x[1]
    else:
        A = np.concatenate([rows, G], 1)
        x, res, w = huber_lstsq(A, ys)
        beta, c1, c2 = x[0], x[1], x[2]
    gamma = 1 / beta
    # ln F(u) = (c1 s + c2 s^2) / beta, s = u / u_edge
    ph = g["photometry"]["truth"]
    uu = np.linspace(0, u_edge, 50)
    lnF_fit = (c1 * uu / u_edge + c2 * (uu / u_edge) ** 2) / beta
    # the truth at the same u, along the principal ray's image radius (r̂ per u)
    # r̂ for u: from the pixels of the view
    pix_u = 1 - rays_all[fov][:, 2]
    cx, cy = calib["cx"], calib["cy"]
    r_edge = circle[2] if circle else math.hypot(cx, cy)
    pix_r = np.hypot(uv_all[fov][:, 0] - cx, uv_all[fov][:, 1] - cy) / r_edge
    srt = np.argsort(pix_u)
    r_of_u = np.interp(uu, pix_u[srt], pix_r[srt])
    fa, fb = ph["falloff"]
    lnF_true = -ph["spot_mu"] * uu + np.log(np.maximum(1 - fa * r_of_u**2 - fb * r_of_u**4, 0.05))
    lnF_decl = -calib.get("light", {}).get("spot_mu", 2.767) * uu
    # the estimator's light fitted to lnF_fit: -mu u + k ln(1-u)
    B = np.stack([-uu, np.log(1 - uu)], 1)
    mk, *_ = np.linalg.lstsq(B, lnF_fit, rcond=None)
    mu_fit, k_fit = float(mk[0]), float(mk[1])
    if k_fit < 0:
        mu_fit, k_fit = float(np.linalg.lstsq(-uu[:, None], lnF_fit, rcond=None)[0][0]), 0.0
    line = (
        f"{case:30s} kf {kf:3d} n {len(ys):6d} gamma {gamma:5.2f} (true {ph['gamma']:.2f})"
        f"  lnF edge fit {lnF_fit[-1]:6.2f} true {lnF_true[-1]:6.2f} decl {lnF_decl[-1]:6.2f}"
        f"  mid fit {lnF_fit[25]:6.2f} true {lnF_true[25]:6.2f}  mu {mu_fit:5.2f} k {k_fit:5.2f}"
    )
    result = {"gamma": gamma, "mu": mu_fit, "k": k_fit, "edge_err": float(lnF_fit[-1] - lnF_true[-1]),
              "edge_err_decl": float(lnF_decl[-1] - lnF_true[-1]), "psa_base": base.get("psa"), "psa_true": g["psa"]}
    if analyze:
        c2j = json.loads(json.dumps(calib))
        c2j.setdefault("light", {})
        c2j["light"]["gamma"] = float(np.clip(gamma, 1.5, 3.0))
        c2j["light"]["spot_mu"] = max(mu_fit, 0.0)
        c2j["light"]["vignetting_k"] = k_fit
        tag = "fixg" if fix_gamma else "free"
        path = os.path.join(cache, f"calib-{tag}.json")
        json.dump(c2j, open(path, "w"))
        j = run_analyze(d, os.path.join(cache, f"cal-{tag}.json"), ["--band", "0"], calib=path)
        psa = j.get("psa") if j else None
        result["psa_cal"] = psa
        line += f"  PSA base {base.get('psa') or float('nan'):6.1f} cal {psa if psa is not None else float('nan'):6.1f} truth {g['psa']:5.1f}"
    return result, line


def main():
    ap = suite_parser(__doc__)
    ap.add_argument("--analyze", action="store_true")
    ap.add_argument("--fix-gamma", action="store_true")
    a = ap.parse_args()
    res = run_suite(a.suite, a.cases, lambda c: probe(a.suite, c, a.fix_gamma, a.analyze))
    e = np.array([r["edge_err"] for r in res])
    e0 = np.array([r["edge_err_decl"] for r in res])
    print(f"edge ln error: fit {np.mean(np.abs(e)):.3f} (mean {np.mean(e):+.3f}), declared {np.mean(np.abs(e0)):.3f}")
    if a.analyze:
        b = [abs(r["psa_base"] - r["psa_true"]) for r in res if r.get("psa_base") is not None and r.get("psa_cal") is not None]
        c = [abs(r["psa_cal"] - r["psa_true"]) for r in res if r.get("psa_base") is not None and r.get("psa_cal") is not None]
        print(f"PSA MAE base {np.mean(b):.2f} calibrated {np.mean(c):.2f} over {len(b)}")


if __name__ == "__main__":
    main()
