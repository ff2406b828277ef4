#!/usr/bin/env python3
"""A Python/OpenCV reference of the paper's step 1, written from METHOD.md
(not from the paper's code), for speed comparisons only: it is not part of
the build and no test depends on it (tools/reference-bench.sh runs it).

    reference_step1.py VIDEO --circle CX,CY,R [--start N] [--per-frame]

Frames come from cv2.VideoCapture. Grayscale is OpenCV's BGR->GRAY; the
min-max stretch, the darkest pixel and the threshold (<= 50) are taken inside
the field of view, a fixed circle; 8-connected components qualify when their
area is over 10000/896000 of the field of view and their box holds the
darkest pixel; a frame with none repeats the previous detections; the IoU
tracker (IoU > 0.5, a track dies on its 26th consecutive miss, new tracks only
when none existed at the frame's start) runs from the tracking start. The
keyframe is the first frame where no track remains after one existed: the
reference stops there unless --per-frame asks for every frame. Prints JSON.
"""
import argparse
import json

import cv2
import numpy as np

THRESHOLD = 50
MIN_AREA_FRACTION = 10_000 / 896_000
IOU = 0.5
MAX_LOST = 25


def iou(a, b):
    ax0, ay0, ax1, ay1 = a[0], a[1], a[0] + a[2], a[1] + a[3]
    bx0, by0, bx1, by1 = b[0], b[1], b[0] + b[2], b[1] + b[3]
    w = min(ax1, bx1) - max(ax0, bx0)
    h = min(ay1, by1) - max(ay0, by0)
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / (a[2] * a[3] + b[2] * b[3] - inter)


def detections(bgr, mask, min_area):
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    lo, hi, (px, py), _ = cv2.minMaxLoc(gray, mask)
    if hi <= lo:
        return []
    # The stretch and the threshold collapse to one gray level: v' <= 50 with
    # v' = round((v - lo) * 255 / (hi - lo)), as NORM_MINMAX rounds.
    stretched = cv2.normalize(gray, None, 0, 255, cv2.NORM_MINMAX, mask=mask)
    fg = ((stretched <= THRESHOLD) & (mask > 0)).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    out = []
    for k in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[k])
        if area > min_area and x <= px <= x + w and y <= py <= y + h:
            out.append((x, y, w, h))
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("video")
    p.add_argument("--circle", required=True, help="CX,CY,R of the field of view")
    p.add_argument("--start", type=int, default=0)
    p.add_argument("--per-frame", action="store_true")
    a = p.parse_args()
    cx, cy, r = (float(v) for v in a.circle.split(","))
    cap = cv2.VideoCapture(a.video)
    if not cap.isOpened():
        raise SystemExit(f"{a.video}: cannot open")
    mask = None
    tracks = []  # [box, lost]
    existed = False
    previous = []
    keyframe = None
    index = -1
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        index += 1
        if index < a.start:
            continue
        if mask is None:
            h, w = bgr.shape[:2]
            ys, xs = np.mgrid[0:h, 0:w]
            mask = (((xs - cx) ** 2 + (ys - cy) ** 2) <= r * r).astype(np.uint8) * 255
            min_area = MIN_AREA_FRACTION * int(np.count_nonzero(mask))
        dets = detections(bgr, mask, min_area)
        if dets:
            previous = dets
        else:
            dets = previous
        had_tracks = bool(tracks)
        free = list(dets)
        for t in tracks:
            best = max(free, key=lambda d: iou(t[0], d), default=None)
            if best is not None and iou(t[0], best) > IOU:
                t[0], t[1] = best, 0
                free.remove(best)
            else:
                t[1] += 1
        tracks = [t for t in tracks if t[1] <= MAX_LOST]
        if not had_tracks:
            tracks += [[d, 0] for d in free]
        existed = existed or bool(tracks)
        if existed and not tracks and keyframe is None:
            keyframe = index
            if not a.per_frame:
                break
    print(json.dumps({"keyframe": keyframe, "frames_read": index + 1}))


if __name__ == "__main__":
    main()
