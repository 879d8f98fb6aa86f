//! Exact nearest-point machinery used to build the table encoders.
//!
//! [`PointIndex`] is a uniform 3D grid over `[-1, 1]^3` holding unit vectors; it answers
//! "all points within angle `a` of `c`" exactly. [`CubeCandidates`] is a cube map of
//! `g x g` texels per face (linear in the face coordinates, like a GPU cube-map texture)
//! where each texel lists every point that is the nearest point of *some* direction in the
//! texel. The list is built with a self-certifying bound: if `p0` is the point nearest to
//! the texel centre `c` (angle `d0`) and `r` is the texel's circumradius around `c`, then
//! for any direction `q` in the texel its nearest point `p*` satisfies
//! `angle(c, p*) <= angle(c, q) + angle(q, p*) <= r + angle(q, p0) <= 2r + d0`.
//! Keeping every point within `d0 + 2r` of `c` therefore makes the lookup exact.

use crate::geom::{dot64, normalize64};

/// A uniform 3D grid of unit vectors for exact angular range queries.
pub(crate) struct PointIndex {
    n: usize,
    h: f64,
    start: Vec<u32>,
    items: Vec<u32>,
    pts: Vec<[f64; 3]>,
}

impl PointIndex {
    /// Indexes `points` (unit vectors) in an `n x n x n` grid.
    pub(crate) fn new(points: &[[f64; 3]], n: usize) -> Self {
        let h = 2.0 / n as f64;
        let pts: Vec<[f64; 3]> = points.to_vec();
        let cell = |p: [f64; 3]| {
            let c = |x: f64| (((x + 1.0) / h) as usize).min(n - 1);
            (c(p[0]) * n + c(p[1])) * n + c(p[2])
        };
        let mut count = vec![0u32; n * n * n + 1];
        for &p in &pts {
            count[cell(p) + 1] += 1;
        }
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let start = count.clone();
        let mut fill = count;
        let mut items = vec![0u32; pts.len()];
        for (i, &p) in pts.iter().enumerate() {
            let c = cell(p);
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        Self {
            n,
            h,
            start,
            items,
            pts,
        }
    }

    /// Calls `f(index, cos_angle)` for every point within `angle` radians of unit vector `c`.
    pub(crate) fn for_each_within(&self, c: [f64; 3], angle: f64, mut f: impl FnMut(u32, f64)) {
        let chord = 2.0 * (angle.min(std::f64::consts::PI) / 2.0).sin() + 1e-12;
        let cos_a = angle.cos();
        let range = |x: f64| {
            let lo = (((x - chord + 1.0) / self.h).floor().max(0.0) as usize).min(self.n - 1);
            let hi = (((x + chord + 1.0) / self.h).floor().max(0.0) as usize).min(self.n - 1);
            lo..=hi
        };
        for a in range(c[0]) {
            for b in range(c[1]) {
                let row = (a * self.n + b) * self.n;
                for z in range(c[2]) {
                    let cell = row + z;
                    let (s, e) = (self.start[cell] as usize, self.start[cell + 1] as usize);
                    for &i in &self.items[s..e] {
                        let d = dot64(self.pts[i as usize], c);
                        if d >= cos_a {
                            f(i, d);
                        }
                    }
                }
            }
        }
    }

    /// The point nearest to unit vector `c` (largest dot product; ties to the lower index) and its angle.
    pub(crate) fn nearest(&self, c: [f64; 3], first_radius: f64) -> (u32, f64) {
        let mut r = first_radius;
        loop {
            let mut best = (u32::MAX, f64::NEG_INFINITY);
            self.for_each_within(c, r, |i, d| {
                if d > best.1 || (d == best.1 && i < best.0) {
                    best = (i, d);
                }
            });
            if best.0 != u32::MAX {
                let ang = best.1.clamp(-1.0, 1.0).acos();
                if ang <= r {
                    return (best.0, ang);
                }
            }
            if r >= std::f64::consts::PI {
                // Cannot happen for a non-empty index: the whole sphere was searched.
                return (best.0, best.1.clamp(-1.0, 1.0).acos());
            }
            r = (r * 2.0).min(std::f64::consts::PI);
        }
    }
}

/// The candidates of one spherical quadrilateral region (a texel), given its corners and
/// centre direction (all unit vectors): every point within `d0 + 2r` of the centre.
///
/// Returns `d0 + r`, an upper bound of the nearest-point error anywhere in the region.
pub(crate) fn region_candidates(
    index: &PointIndex,
    centre: [f64; 3],
    corners: &[[f64; 3]; 4],
    first_radius: f64,
    out: &mut Vec<u32>,
) -> f64 {
    // Geodesically convex region: the farthest point from the centre is a corner.
    let r = corners
        .iter()
        .map(|&k| dot64(k, centre).clamp(-1.0, 1.0).acos())
        .fold(0.0f64, f64::max);
    let (_, d0) = index.nearest(centre, first_radius);
    // A small margin covers float rounding of the texel coordinates and dot products.
    let rho = d0 + 2.0 * r + 1e-6;
    let start = out.len();
    index.for_each_within(centre, rho, |i, _| out.push(i));
    // Prune: `p` is never the nearest in the texel if some other candidate `p'` is nearer at
    // every corner (the set of directions nearer to `p'` than to `p` is a hemisphere, convex,
    // so it then holds the whole texel). The margin covers directions that rounding puts one
    // ulp outside their texel.
    let cand: Vec<u32> = out.drain(start..).collect();
    for &i in &cand {
        let p = index.pts[i as usize];
        let dominated = cand.iter().any(|&j| {
            let q = index.pts[j as usize];
            let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
            j != i && corners.iter().all(|&c| dot64(c, d) > 1e-8)
        });
        if !dominated {
            out.push(i);
        }
    }
    out[start..].sort_unstable();
    d0 + r
}

/// A cube map of candidate lists, `g x g` texels per face, linear in the face coordinates.
pub(crate) struct CubeCandidates {
    g: usize,
    start: Vec<u32>,
    cands: Vec<u32>,
    bound: f64,
}

/// Face frame: the major axis, and the two axes that carry the face coordinates `(u, v)`.
#[inline]
fn face_axes(axis: usize) -> (usize, usize) {
    ((axis + 1) % 3, (axis + 2) % 3)
}

impl CubeCandidates {
    /// Builds the table for `points` (unit vectors).
    pub(crate) fn build(points: &[[f64; 3]], g: usize, first_radius: f64) -> Self {
        use rayon::prelude::*;
        let index = PointIndex::new(points, 64);
        let rows: Vec<(Vec<u32>, Vec<u32>, f64)> = (0..6 * g)
            .into_par_iter()
            .map(|row| {
                let face = row / g;
                let ti = row % g;
                let axis = face / 2;
                let sign = if face % 2 == 1 { -1.0 } else { 1.0 };
                let (au, av) = face_axes(axis);
                let dir = |u: f64, v: f64| {
                    let mut p = [0.0; 3];
                    p[axis] = sign;
                    p[au] = u;
                    p[av] = v;
                    normalize64(p)
                };
                let coord = |k: f64| k / g as f64 * 2.0 - 1.0;
                let mut counts = Vec::with_capacity(g);
                let mut cands = Vec::new();
                let mut bound = 0.0f64;
                for tj in 0..g {
                    let (u0, u1) = (coord(ti as f64), coord(ti as f64 + 1.0));
                    let (v0, v1) = (coord(tj as f64), coord(tj as f64 + 1.0));
                    let corners = [dir(u0, v0), dir(u1, v0), dir(u0, v1), dir(u1, v1)];
                    let centre = dir(0.5 * (u0 + u1), 0.5 * (v0 + v1));
                    let before = cands.len();
                    let b = region_candidates(&index, centre, &corners, first_radius, &mut cands);
                    bound = bound.max(b);
                    counts.push((cands.len() - before) as u32);
                }
                (counts, cands, bound)
            })
            .collect();
        let mut start = Vec::with_capacity(6 * g * g + 1);
        let mut cands = Vec::new();
        let mut bound = 0.0f64;
        start.push(0u32);
        for (counts, c, b) in rows {
            bound = bound.max(b);
            let mut acc = *start.last().unwrap_or(&0);
            for k in counts {
                acc += k;
                start.push(acc);
            }
            cands.extend_from_slice(&c);
        }
        Self {
            g,
            start,
            cands,
            bound,
        }
    }

    /// Upper bound (radians) of the angle between any direction and its nearest point.
    pub(crate) fn error_bound(&self) -> f64 {
        self.bound
    }

    /// The texel holding direction `n` (finite, non-zero).
    #[inline]
    fn texel(&self, n: [f32; 3]) -> usize {
        let a = [n[0].abs(), n[1].abs(), n[2].abs()];
        let axis = if a[0] >= a[1] && a[0] >= a[2] {
            0
        } else if a[1] >= a[2] {
            1
        } else {
            2
        };
        let face = 2 * axis + usize::from(n[axis] < 0.0);
        let (au, av) = face_axes(axis);
        let inv = 1.0 / a[axis];
        let g = self.g as f32;
        let t = |x: f32| (((x * inv + 1.0) * 0.5 * g) as usize).min(self.g - 1);
        (face * self.g + t(n[au])) * self.g + t(n[av])
    }

    /// The nearest point to `n` (finite, non-zero): largest dot product with the exact unit
    /// points, computed in `f64`; ties to the lower index.
    #[inline]
    pub(crate) fn nearest(&self, points: &[[f64; 3]], n: [f32; 3]) -> u32 {
        let t = self.texel(n);
        let (s, e) = (self.start[t] as usize, self.start[t + 1] as usize);
        let q = [n[0] as f64, n[1] as f64, n[2] as f64];
        let mut best = (0u32, f64::NEG_INFINITY);
        for &i in &self.cands[s..e] {
            let p = points[i as usize];
            let d = p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
            if d > best.1 {
                best = (i, d);
            }
        }
        best.0
    }

    /// Mean number of candidates per texel (a cost figure for the report).
    pub(crate) fn mean_candidates(&self) -> f64 {
        self.cands.len() as f64 / (self.start.len() - 1) as f64
    }
}
