//! 8-connected component labelling on runs (METHOD step 1.4).
//!
//! Foreground pixels are grouped into horizontal runs, runs in neighbouring rows
//! are joined when they touch diagonally or directly, and components are numbered
//! in the raster order of their first pixel, as OpenCV's labelling does.

use super::frame::BoxXywh;

/// A horizontal run of foreground pixels `[x0, x1)` on row `y`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    pub y: u32,
    pub x0: u32,
    pub x1: u32,
}

/// One connected component: its pixel count and bounding box.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Component {
    pub area: u64,
    pub bbox: BoxXywh,
    /// Indices into [`Labelling::runs`] of the runs that make up this component.
    pub runs: Vec<usize>,
}

/// The result of labelling: every run, and the components in label order.
#[derive(Clone, Debug, Default)]
pub struct Labelling {
    pub runs: Vec<Run>,
    pub components: Vec<Component>,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

fn union(parent: &mut [usize], a: usize, b: usize) {
    let ra = find(parent, a);
    let rb = find(parent, b);
    // The smaller index wins, so a root is always the component's first run in raster order.
    if ra < rb {
        parent[rb] = ra;
    } else if rb < ra {
        parent[ra] = rb;
    }
}

/// Labels the 8-connected components of runs given in raster order
/// (rows ascending, and ascending x within a row).
///
/// # Arguments
/// * `runs` - foreground runs, sorted by (y, x0), non-overlapping.
///
/// # Returns
/// The components numbered by the raster position of their first pixel.
pub fn components_8(runs: Vec<Run>) -> Labelling {
    let n = runs.len();
    let mut parent: Vec<usize> = (0..n).collect();
    // Row groups: [start, end) of the runs of each distinct row, in order.
    let mut rows: Vec<(u32, usize, usize)> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        match rows.last_mut() {
            Some(last) if last.0 == r.y => last.2 = i + 1,
            _ => rows.push((r.y, i, i + 1)),
        }
    }
    for w in 1..rows.len() {
        let (py, pi, pj) = rows[w - 1];
        let (cy, ci, cj) = rows[w];
        if cy != py + 1 {
            continue;
        }
        let mut k = pi;
        for i in ci..cj {
            let r = runs[i];
            // A run above touches `r` (8-connectivity) when a.x1 >= r.x0 and a.x0 <= r.x1,
            // both ends being exclusive.
            while k < pj && runs[k].x1 < r.x0 {
                k += 1;
            }
            let mut m = k;
            while m < pj && runs[m].x0 <= r.x1 {
                union(&mut parent, i, m);
                m += 1;
            }
        }
    }
    let mut label_of_root = vec![usize::MAX; n];
    let mut components: Vec<Component> = Vec::new();
    for (i, &r) in runs.iter().enumerate() {
        let root = find(&mut parent, i);
        let len = u64::from(r.x1 - r.x0);
        if label_of_root[root] == usize::MAX {
            label_of_root[root] = components.len();
            components.push(Component {
                area: 0,
                bbox: BoxXywh::new(i64::from(r.x0), i64::from(r.y), 0, 0),
                runs: Vec::new(),
            });
        }
        let c = &mut components[label_of_root[root]];
        c.area += len;
        c.runs.push(i);
        let (x0, y0) = (c.bbox.x.min(i64::from(r.x0)), c.bbox.y.min(i64::from(r.y)));
        let x1 = (c.bbox.x + c.bbox.w).max(i64::from(r.x1));
        let y1 = (c.bbox.y + c.bbox.h).max(i64::from(r.y) + 1);
        c.bbox = BoxXywh::new(x0, y0, x1 - x0, y1 - y0);
    }
    Labelling { runs, components }
}

/// Extracts foreground runs of a row-major boolean predicate over `width × height`.
pub fn runs_of(width: usize, height: usize, mut fg: impl FnMut(usize, usize) -> bool) -> Vec<Run> {
    let mut runs = Vec::new();
    for y in 0..height {
        let mut x = 0;
        while x < width {
            if fg(x, y) {
                let x0 = x;
                while x < width && fg(x, y) {
                    x += 1;
                }
                runs.push(Run { y: y as u32, x0: x0 as u32, x1: x as u32 });
            } else {
                x += 1;
            }
        }
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    fn label(rows: &[&str]) -> Labelling {
        let h = rows.len();
        let w = rows[0].len();
        let cells: Vec<Vec<u8>> = rows.iter().map(|r| r.bytes().collect()).collect();
        components_8(runs_of(w, h, |x, y| cells[y][x] == b'#'))
    }

    #[test]
    fn diagonal_pixels_join_under_8_connectivity() {
        let l = label(&["#...", ".#..", "..#.", "...#"]);
        assert_eq!(l.components.len(), 1);
        assert_eq!(l.components[0].area, 4);
        assert_eq!(l.components[0].bbox, BoxXywh::new(0, 0, 4, 4));
    }

    #[test]
    fn anti_diagonal_joins_too() {
        let l = label(&["...#", "..#.", ".#..", "#..."]);
        assert_eq!(l.components.len(), 1);
    }

    #[test]
    fn separated_blobs_are_numbered_by_first_pixel() {
        let l = label(&["....##", "#.....", "#...##", "......", "..##.."]);
        assert_eq!(l.components.len(), 4);
        assert_eq!(l.components[0].bbox, BoxXywh::new(4, 0, 2, 1));
        assert_eq!(l.components[1].bbox, BoxXywh::new(0, 1, 1, 2));
        assert_eq!(l.components[2].bbox, BoxXywh::new(4, 2, 2, 1));
        assert_eq!(l.components[3].area, 2);
    }

    #[test]
    fn u_shape_merges_two_provisional_labels() {
        // Two arms that only meet at the bottom: the component keeps the first label.
        let l = label(&["#...#", "#...#", "#####", "..#..", "#...."]);
        assert_eq!(l.components.len(), 2);
        assert_eq!(l.components[0].area, 10);
        assert_eq!(l.components[1].bbox, BoxXywh::new(0, 4, 1, 1));
    }

    #[test]
    fn one_wide_run_touches_many_runs_above() {
        let l = label(&["#.#.#.#", "#######", "#.#.#.#"]);
        assert_eq!(l.components.len(), 1);
        assert_eq!(l.components[0].area, 15);
    }

    #[test]
    fn matches_flood_fill_on_random_masks() {
        // Compare with a plain 8-connected flood fill on pseudo-random masks.
        let (w, h) = (37usize, 23usize);
        let mut state = 12345u64;
        for _ in 0..50 {
            let cells: Vec<bool> = (0..w * h)
                .map(|_| {
                    state =
                        state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    (state >> 33) % 100 < 45
                })
                .collect();
            let l = components_8(runs_of(w, h, |x, y| cells[y * w + x]));
            let mut seen = vec![false; w * h];
            let mut areas = Vec::new();
            for start in 0..w * h {
                if !cells[start] || seen[start] {
                    continue;
                }
                let mut stack = vec![start];
                seen[start] = true;
                let mut area = 0;
                while let Some(p) = stack.pop() {
                    area += 1;
                    let (px, py) = ((p % w) as i64, (p / w) as i64);
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let (nx, ny) = (px + dx, py + dy);
                            if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                                let q = ny as usize * w + nx as usize;
                                if cells[q] && !seen[q] {
                                    seen[q] = true;
                                    stack.push(q);
                                }
                            }
                        }
                    }
                }
                areas.push(area);
            }
            let got: Vec<u64> = l.components.iter().map(|c| c.area).collect();
            assert_eq!(got, areas);
        }
    }
}
