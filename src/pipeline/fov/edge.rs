//! The view's edge refined along rays from its centre (step 5 of [`super::detect`]).

use super::FovMask;

/// The view's edge must rise at least this far above the border.
pub(super) const MIN_CONTRAST: f64 = 12.0;

/// Directions sampled around the view for the edge's refinement.
const RAYS: usize = 720;
/// A ray's edge point is compared with this many stepped neighbours each side.
const NEIGHBOURS: usize = 4;
/// A ray whose inside is darker than this fraction of the view's contrast is dark inside.
const DARK_RAY: f64 = 0.6;
/// Opposite edge points whose midpoints scatter more than this (median, px)
/// belong to a view that is not centrally symmetric.
const MAX_ASYMMETRY_PX: f64 = 2.0;
/// Mirrored edge points are pulled this far towards the centre.
const MIRROR_INSET_PX: f64 = 2.0;
/// The share of the rise to 20 px inside that the edge's step must make.
const STEP_SHARE: f64 = 0.4;
/// A rise this far above the view just inside, before its edge, is an overlay.
const MIN_OVERLAY_STEP: f64 = 30.0;

/// The view's edge, refined along rays, and how much of it is a clear step.
pub(super) struct Edge {
    /// Points on the edge at the half level between the view and the border,
    /// and where the view meets the frame's edge.
    pub points: Vec<(f64, f64)>,
    /// The fraction of rays off the frame's edge whose edge is a sharp step down
    /// to border: 3 px inside is brighter than 5 px outside (past a soft edge's
    /// ramp) by 40 % of the rise to 20 px inside, and 5 px outside is border,
    /// within a quarter of the contrast.
    pub support: f64,
}

/// Bilinear sample of `o`, `None` outside the frame.
fn sample(o: &[u8], w: usize, h: usize, x: f64, y: f64) -> Option<f64> {
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let v = |x: usize, y: usize| f64::from(o[y * w + x]);
    Some(
        (v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx) * (1.0 - fy)
            + (v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx) * fy,
    )
}

/// Along a profile `f` from `from` to `to` (px along the ray), the first drop
/// below `half`, interpolated; `None` when there is none, or when the profile
/// first rises well above the inside `level` (an overlay touching the view).
fn crossing(
    f: &dyn Fn(f64) -> Option<f64>,
    from: f64,
    to: f64,
    level: f64,
    contrast: f64,
    half: f64,
) -> Option<f64> {
    let bright = level + (0.5 * contrast).max(MIN_OVERLAY_STEP);
    let mut prev = (from, f(from).unwrap_or(level));
    let mut k = from + 0.5;
    while k <= to {
        let v = f(k)?;
        if v > bright {
            return None;
        }
        if v < half {
            let t = if prev.1 > v { (prev.1 - half) / (prev.1 - v) } else { 0.0 };
            return Some(prev.0 + t * (k - prev.0));
        }
        prev = (k, v);
        k += 0.5;
    }
    None
}

/// Moves the coarse mask's edge, ray by ray from its centre, onto the half level
/// between the view just inside (its median 5–12 px in, or the whole view's
/// level there when that is brighter) and the border. Rays
/// whose inside is dark (a lumen or dark periphery at the edge), that find no
/// sharp step (an overlay touching the view) or whose step lies outside its
/// neighbours' keep no point: the convex hull of the
/// others bridges them, inside the view.
pub(super) fn refine_edge(
    o: &[u8],
    coarse: &FovMask,
    border: f64,
    t1: f64,
    view_contrast: f64,
) -> Edge {
    let (w, h) = (coarse.width, coarse.height);
    let b = coarse.bbox();
    let (cx, cy) = (b.x as f64 + b.w as f64 / 2.0, b.y as f64 + b.h as f64 / 2.0);
    let reach = (w + h) as f64;
    let (mut points, mut counted, mut supported) = (Vec::new(), 0usize, 0usize);
    let mut stepped: Vec<(usize, f64)> = Vec::new();
    // Rays off the frame's edge that found no edge, and the edge point each ray keeps.
    let mut blind_rays: Vec<usize> = Vec::new();
    let mut kept: Vec<Option<(f64, f64)>> = vec![None; RAYS];
    for i in 0..RAYS {
        let a = i as f64 * std::f64::consts::TAU / RAYS as f64;
        let (dx, dy) = (a.cos(), a.sin());
        // Walk out to the last sample inside the coarse mask.
        let mut rho = 0.0;
        let mut at_frame_edge = false;
        while rho < reach {
            let (x, y) = ((cx + (rho + 0.5) * dx).round(), (cy + (rho + 0.5) * dy).round());
            if x < 0.0 || y < 0.0 || x >= w as f64 || y >= h as f64 {
                at_frame_edge = true;
                break;
            }
            if !coarse.contains(x as usize, y as usize) {
                break;
            }
            rho += 0.5;
        }
        let point = |r: f64| (cx + r * dx, cy + r * dy);
        let f = |k: f64| sample(o, w, h, cx + (rho + k) * dx, cy + (rho + k) * dy);
        // How far out the frame lets the profile reach (up to 6 px).
        let room = (1..=12).map(|j| 0.5 * j as f64).take_while(|&k| f(k).is_some()).last();
        let frame_edge = match room {
            Some(r) if !at_frame_edge && r >= 1.5 => None,
            _ => Some(room.unwrap_or(0.0)),
        };
        let mut inside: Vec<f64> = (0..15).filter_map(|j| f(-12.0 + 0.5 * j as f64)).collect();
        inside.sort_unstable_by(f64::total_cmp);
        let level = inside.get(inside.len() / 2).copied().unwrap_or(border);
        let contrast = level - border;
        let dark_inside = contrast < MIN_CONTRAST.max(DARK_RAY * view_contrast);
        // The higher of the local and the view's half levels: where the inside
        // is darker than the view (a lumen's rim) the edge is not pushed out.
        let half = border + 0.5 * contrast.max(view_contrast);
        if let Some(room) = frame_edge {
            // The view meets the frame's edge here, unless its own edge comes
            // first. Dark all the way may be a lumen or a corner of border: no
            // point, so the hull bridges it from its neighbours and never takes
            // border in.
            let exit = if dark_inside {
                None
            } else if f(room).is_none_or(|v| v >= half) {
                Some(rho + room)
            } else {
                crossing(&f, -5.0, room, level, contrast, half).map(|c| rho + c)
            };
            if let Some(r) = exit {
                let (x, y) = point(r);
                points.push((x.clamp(0.0, (w - 1) as f64), y.clamp(0.0, (h - 1) as f64)));
            }
            continue;
        }
        let room = room.unwrap_or(0.0);
        counted += 1;
        blind_rays.push(i);
        if dark_inside {
            continue;
        }
        let Some(c) = crossing(&f, -5.0, room, level, contrast, half) else { continue };
        // A step, not a slope: the drop across the edge is a good share of the
        // rise to 20 px deep (a vignette fading into black keeps rising inwards).
        let (Some(inner), Some(out)) = (f(c - 3.0), f((c + 5.0).min(room))) else { continue };
        let deep = f(c - 20.0).unwrap_or(level).max(level);
        if inner - out >= STEP_SHARE * (deep - border).max(MIN_CONTRAST)
            && out <= t1.max(border + 0.25 * contrast)
        {
            supported += 1;
            blind_rays.pop();
            stepped.push((i, rho + c));
        }
    }
    // A step found off its neighbours' line (a lumen's rim or an overlay at the
    // edge) is dropped rather than let bulge the hull.
    let n = stepped.len();
    for (j, &(i, r)) in stepped.iter().enumerate() {
        let mut near: Vec<f64> = (1..=NEIGHBOURS)
            .flat_map(|d| [stepped[(j + d) % n], stepped[(j + n - d % n) % n]])
            .filter(|&(k, _)| {
                (k as i64 - i as i64)
                    .rem_euclid(RAYS as i64)
                    .min((i as i64 - k as i64).rem_euclid(RAYS as i64))
                    <= 2 * NEIGHBOURS as i64
            })
            .map(|(_, r)| r)
            .collect();
        near.sort_unstable_by(f64::total_cmp);
        if let Some(&m) = near.get(near.len() / 2)
            && r > m + 1.0 + 0.004 * m
        {
            blind_rays.push(i);
            continue;
        }
        let a = i as f64 * std::f64::consts::TAU / RAYS as f64;
        kept[i] = Some((cx + r * a.cos(), cy + r * a.sin()));
    }
    points.extend(kept.iter().flatten());
    let mut blind = vec![false; RAYS];
    for i in blind_rays {
        blind[i] = true;
    }
    points.extend(mirrored_into_gaps(&kept, &blind, w, h));
    let support = if counted == 0 { 0.0 } else { supported as f64 / counted as f64 };
    Edge { points, support }
}

/// Scopes draw centrally symmetric views (circle, octagon, rounded rectangle).
/// Where a ray found no edge (a dark lumen on it, or an overlay), the edge found
/// opposite, mirrored through the view's centre, bridges the gap, so a lumen
/// touching the view's edge stays inside the mask. Only when the found edge is
/// symmetric: the midpoints of opposite edge points agree within 2 px.
fn mirrored_into_gaps(
    kept: &[Option<(f64, f64)>],
    blind: &[bool],
    w: usize,
    h: usize,
) -> Vec<(f64, f64)> {
    let half = kept.len() / 2;
    let mids: Vec<(f64, f64)> = (0..half)
        .filter_map(|i| match (kept[i], kept[i + half]) {
            (Some(p), Some(q)) => Some((0.5 * (p.0 + q.0), 0.5 * (p.1 + q.1))),
            _ => None,
        })
        .collect();
    if mids.len() < kept.len() / 40 {
        return Vec::new();
    }
    let median = |mut v: Vec<f64>| {
        v.sort_unstable_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (sx, sy) =
        (median(mids.iter().map(|m| m.0).collect()), median(mids.iter().map(|m| m.1).collect()));
    let spread = median(mids.iter().map(|m| (m.0 - sx).hypot(m.1 - sy)).collect());
    if spread > MAX_ASYMMETRY_PX {
        return Vec::new();
    }
    (0..kept.len())
        .filter(|&i| blind[i])
        .filter_map(|i| kept[(i + half) % kept.len()])
        .map(|(x, y)| {
            // Mirrored, then pulled in: the centre is known to a pixel or two.
            let (mx, my) = (2.0 * sx - x, 2.0 * sy - y);
            let d = (mx - sx).hypot(my - sy).max(1e-9);
            let k = (d - MIRROR_INSET_PX).max(0.0) / d;
            let (px, py) = (sx + k * (mx - sx), sy + k * (my - sy));
            (px.clamp(0.0, (w - 1) as f64), py.clamp(0.0, (h - 1) as f64))
        })
        .collect()
}
