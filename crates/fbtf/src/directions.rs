//! Directions of a set and interpolation between them (thesis §8.1).
//!
//! [`Direction::from_vector`] is the inverse of [`Direction::to_vector`] (spec §2.4). A
//! [`DirectionMesh`] blends measured directions: a Delaunay triangulation of a direction set in
//! projected-disc coordinates `(sin θ cos φ, sin θ sin φ)` ([`project`]: the first two components
//! of the unit vector), and a uniform grid of candidate triangles per cell so that a lookup tests
//! only a few triangles.
//!
//! A lookup of a point `p` tests the candidate triangles of its cell and keeps the one whose
//! smallest barycentric coordinate is largest (the first one on ties): inside the convex hull that
//! is the triangle containing `p`; outside, the nearest one, with its negative coordinates clamped
//! to 0 and the rest renormalized. Renderers that run the lookup elsewhere (the GPU kernels of
//! `fbtf-gpu`) use the same data and the same `f32` formulas ([`barycentric`], [`cell_of`]).

use crate::Direction;

impl Direction {
    /// The direction of a vector (spec §2.4; it need not be normalized, and a zero vector gives
    /// the zenith): `θ = acos(z/|v|)`, `φ = atan2(y, x)` in `[0, 360)`.
    pub fn from_vector(v: [f64; 3]) -> Self {
        let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if len == 0.0 {
            return Direction::new(0.0, 0.0);
        }
        let theta = (v[2] / len).clamp(-1.0, 1.0).acos().to_degrees();
        let mut phi = v[1].atan2(v[0]).to_degrees();
        if phi < 0.0 {
            phi += 360.0;
        }
        Direction::new(theta, phi)
    }
}

/// Cells per side of the lookup grid over `[-1, 1]²`.
pub const GRID: usize = 16;

/// A triangulated direction set with its lookup grid.
#[derive(Clone, Debug, PartialEq)]
pub struct DirectionMesh {
    /// Projected-disc coordinates of each direction, in `f32`.
    pub points: Vec<[f32; 2]>,
    /// Triangles, counter-clockwise, as indices into `points`.
    pub triangles: Vec<[u32; 3]>,
    /// Start of each cell's candidate list in `cell_list` (`GRID² + 1` entries), cells row-major
    /// with `y` the slow axis.
    pub cell_start: Vec<u32>,
    /// Candidate triangles of every cell, cell after cell.
    pub cell_list: Vec<u32>,
}

/// Projected-disc coordinates `(sin θ cos φ, sin θ sin φ)` of a direction: the first two
/// components of its unit vector.
pub fn project(d: Direction) -> [f64; 2] {
    let [x, y, _] = d.to_vector();
    [x, y]
}

fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Whether `d` is strictly inside the circumcircle of the counter-clockwise triangle `abc`.
fn in_circle(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let (ax, ay) = (a[0] - d[0], a[1] - d[1]);
    let (bx, by) = (b[0] - d[0], b[1] - d[1]);
    let (cx, cy) = (c[0] - d[0], c[1] - d[1]);
    let det = (ax * ax + ay * ay) * (bx * cy - cx * by) - (bx * bx + by * by) * (ax * cy - cx * ay)
        + (cx * cx + cy * cy) * (ax * by - bx * ay);
    det > 1e-12
}

/// Bowyer–Watson Delaunay triangulation of distinct points; co-circular ties are broken by
/// insertion order. Returns counter-clockwise triangles over the input indices.
pub fn delaunay(points: &[[f64; 2]]) -> Vec<[u32; 3]> {
    let n = points.len();
    if n < 3 {
        return Vec::new();
    }
    let mut pts = points.to_vec();
    // A super-triangle far outside the unit disc.
    pts.push([-100.0, -100.0]);
    pts.push([100.0, -100.0]);
    pts.push([0.0, 100.0]);
    let mut tris: Vec<[usize; 3]> = vec![[n, n + 1, n + 2]];
    for (k, &p) in points.iter().enumerate() {
        let mut bad = Vec::new();
        let mut keep = Vec::with_capacity(tris.len());
        for t in tris.drain(..) {
            if in_circle(pts[t[0]], pts[t[1]], pts[t[2]], p) {
                bad.push(t);
            } else {
                keep.push(t);
            }
        }
        tris = keep;
        // The cavity's boundary: edges of bad triangles not shared by two bad triangles.
        let mut edges: Vec<(usize, usize)> = Vec::new();
        for t in &bad {
            for e in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                if let Some(pos) = edges.iter().position(|&(a, b)| a == e.1 && b == e.0) {
                    edges.swap_remove(pos);
                } else {
                    edges.push(e);
                }
            }
        }
        for (a, b) in edges {
            if orient(pts[a], pts[b], p) > 0.0 {
                tris.push([a, b, k]);
            }
        }
    }
    tris.into_iter()
        .filter(|t| t.iter().all(|&v| v < n))
        .filter(|t| orient(pts[t[0]], pts[t[1]], pts[t[2]]) > 1e-12)
        .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32])
        .collect()
}

/// Barycentric coordinates of `p` in triangle `abc`, in `f32` (the formula the kernels use).
#[inline]
pub fn barycentric(a: [f32; 2], b: [f32; 2], c: [f32; 2], p: [f32; 2]) -> [f32; 3] {
    let v0 = [b[0] - a[0], b[1] - a[1]];
    let v1 = [c[0] - a[0], c[1] - a[1]];
    let v2 = [p[0] - a[0], p[1] - a[1]];
    let den = v0[0] * v1[1] - v1[0] * v0[1];
    let l1 = (v2[0] * v1[1] - v1[0] * v2[1]) / den;
    let l2 = (v0[0] * v2[1] - v2[0] * v0[1]) / den;
    [1.0 - l1 - l2, l1, l2]
}

/// The lookup cell of a coordinate in `[-1, 1]` (clamped).
#[inline]
pub fn cell_of(x: f32) -> usize {
    let c = ((x + 1.0) * 0.5 * GRID as f32).floor();
    c.clamp(0.0, (GRID - 1) as f32) as usize
}

impl DirectionMesh {
    /// Triangulates a direction set. Directions that project within
    /// `1e-9` of an earlier one are left out of the triangulation (the earlier one stands for
    /// them); fewer than three distinct or only collinear directions give no triangle, and
    /// lookups then return the nearest direction.
    pub fn new(dirs: &[Direction]) -> Self {
        let proj: Vec<[f64; 2]> = dirs.iter().map(|&d| project(d)).collect();
        let mut distinct: Vec<usize> = Vec::new();
        for (k, p) in proj.iter().enumerate() {
            if !distinct
                .iter()
                .any(|&d| (proj[d][0] - p[0]).hypot(proj[d][1] - p[1]) < 1e-9)
            {
                distinct.push(k);
            }
        }
        let sub: Vec<[f64; 2]> = distinct.iter().map(|&k| proj[k]).collect();
        let triangles: Vec<[u32; 3]> = delaunay(&sub)
            .into_iter()
            .map(|t| t.map(|v| distinct[v as usize] as u32))
            .collect();
        let points: Vec<[f32; 2]> = proj.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
        let (cell_start, cell_list) = build_cells(&proj, &triangles);
        DirectionMesh {
            points,
            triangles,
            cell_start,
            cell_list,
        }
    }

    /// The three neighbour directions of a projected point and their weights (summing to 1;
    /// unused slots have weight 0).
    pub fn locate(&self, p: [f32; 2]) -> ([u32; 3], [f32; 3]) {
        if self.triangles.is_empty() {
            let mut best = 0u32;
            let mut bd = f32::INFINITY;
            for (k, q) in self.points.iter().enumerate() {
                let d = (q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1]);
                if d < bd {
                    bd = d;
                    best = k as u32;
                }
            }
            return ([best; 3], [1.0, 0.0, 0.0]);
        }
        let cell = cell_of(p[1]) * GRID + cell_of(p[0]);
        let (s, e) = (
            self.cell_start[cell] as usize,
            self.cell_start[cell + 1] as usize,
        );
        let mut best_t = self.cell_list[s];
        let mut best_b = [0.0f32; 3];
        let mut best_score = f32::NEG_INFINITY;
        for &t in &self.cell_list[s..e] {
            let tri = self.triangles[t as usize];
            let b = barycentric(
                self.points[tri[0] as usize],
                self.points[tri[1] as usize],
                self.points[tri[2] as usize],
                p,
            );
            let score = b[0].min(b[1]).min(b[2]);
            if score > best_score {
                best_score = score;
                best_t = t;
                best_b = b;
            }
        }
        let w = best_b.map(|x| x.max(0.0));
        let sum = w[0] + w[1] + w[2];
        (
            self.triangles[best_t as usize],
            [w[0] / sum, w[1] / sum, w[2] / sum],
        )
    }
}

/// Candidate triangles per cell: every triangle whose bounding box meets the cell, or, for a
/// cell met by none, the triangle nearest to the cell centre.
fn build_cells(pts: &[[f64; 2]], tris: &[[u32; 3]]) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32];
    let mut list = Vec::new();
    let size = 2.0 / GRID as f64;
    for cy in 0..GRID {
        for cx in 0..GRID {
            let (x0, y0) = (-1.0 + cx as f64 * size, -1.0 + cy as f64 * size);
            let (x1, y1) = (x0 + size, y0 + size);
            let before = list.len();
            for (k, t) in tris.iter().enumerate() {
                let vs = t.map(|v| pts[v as usize]);
                let (mut bx0, mut by0, mut bx1, mut by1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
                for v in vs {
                    bx0 = bx0.min(v[0]);
                    by0 = by0.min(v[1]);
                    bx1 = bx1.max(v[0]);
                    by1 = by1.max(v[1]);
                }
                let eps = 1e-6;
                if bx0 <= x1 + eps && bx1 >= x0 - eps && by0 <= y1 + eps && by1 >= y0 - eps {
                    list.push(k as u32);
                }
            }
            if list.len() == before && !tris.is_empty() {
                let c = [(x0 + x1) * 0.5, (y0 + y1) * 0.5];
                let mut best = (f64::INFINITY, 0u32);
                for (k, t) in tris.iter().enumerate() {
                    let d = t
                        .iter()
                        .map(|&v| (pts[v as usize][0] - c[0]).hypot(pts[v as usize][1] - c[1]))
                        .fold(f64::INFINITY, f64::min);
                    if d < best.0 {
                        best = (d, k as u32);
                    }
                }
                list.push(best.1);
            }
            start.push(list.len() as u32);
        }
    }
    (start, list)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn preset(name: &str) -> Vec<Direction> {
        crate::preset_directions(name).unwrap()
    }

    /// SplitMix64 in `[0, 1)`.
    fn rng(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn triangulation_covers_the_hull_once_and_is_delaunay() {
        for name in ["ubo2003-81", "ubo2014-151"] {
            let dirs = preset(name);
            let m = DirectionMesh::new(&dirs);
            let pts: Vec<[f64; 2]> = dirs.iter().map(|&d| project(d)).collect();
            // Euler: a triangulation of n points with h on the hull has 2n - 2 - h triangles.
            // The outer ring is the hull (all of its points are extreme).
            let h = dirs
                .iter()
                .filter(|d| d.theta == dirs.last().unwrap().theta)
                .count();
            assert_eq!(m.triangles.len(), 2 * dirs.len() - 2 - h, "{name}");
            // Empty circumcircles (up to co-circular ties).
            for t in &m.triangles {
                let [a, b, c] = t.map(|v| pts[v as usize]);
                assert!(orient(a, b, c) > 0.0);
                for (k, &d) in pts.iter().enumerate() {
                    if t.contains(&(k as u32)) {
                        continue;
                    }
                    let (ax, ay) = (a[0] - d[0], a[1] - d[1]);
                    let (bx, by) = (b[0] - d[0], b[1] - d[1]);
                    let (cx, cy) = (c[0] - d[0], c[1] - d[1]);
                    let det = (ax * ax + ay * ay) * (bx * cy - cx * by)
                        - (bx * bx + by * by) * (ax * cy - cx * ay)
                        + (cx * cx + cy * cy) * (ax * by - bx * ay);
                    assert!(det < 1e-9, "{name}: point {k} inside a circumcircle");
                }
            }
        }
    }

    #[test]
    fn lookups_reproduce_points_and_interpolate_linearly() {
        let dirs = preset("ubo2003-81");
        let m = DirectionMesh::new(&dirs);
        // At a sample direction the weight is all on it.
        for (k, &d) in dirs.iter().enumerate() {
            let q = project(d);
            let (idx, w) = m.locate([q[0] as f32, q[1] as f32]);
            let wk: f32 = idx
                .iter()
                .zip(w)
                .filter(|(i, _)| **i as usize == k)
                .map(|(_, w)| w)
                .sum();
            assert!(wk > 0.999, "direction {k}: weight {wk}");
        }
        // Inside the hull, weights reproduce the point (linear precision) and are >= 0.
        let mut s = 7;
        for _ in 0..2000 {
            let r = 0.95 * rng(&mut s).sqrt() * 75f64.to_radians().sin();
            let a = rng(&mut s) * std::f64::consts::TAU;
            let p = [(r * a.cos()) as f32, (r * a.sin()) as f32];
            let (idx, w) = m.locate(p);
            assert!(w.iter().all(|&x| x >= 0.0));
            let mut q = [0.0f32; 2];
            for k in 0..3 {
                q[0] += w[k] * m.points[idx[k] as usize][0];
                q[1] += w[k] * m.points[idx[k] as usize][1];
            }
            assert!((q[0] - p[0]).abs() < 1e-5 && (q[1] - p[1]).abs() < 1e-5);
        }
        // Outside the hull (grazing): still a valid convex combination of real neighbours.
        let (_, w) = m.locate([0.0, 0.999]);
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn from_vector_inverts_to_vector() {
        for d in preset("ubo2014-151") {
            let back = Direction::from_vector(d.to_vector());
            assert!((back.theta - d.theta).abs() < 1e-9, "{d:?} -> {back:?}");
            if d.theta > 0.0 {
                let dp = (back.phi - d.phi).rem_euclid(360.0);
                assert!(!(1e-9..=360.0 - 1e-9).contains(&dp), "{d:?} -> {back:?}");
            }
        }
        let v = Direction::from_vector([0.0, -2.0, 0.0]);
        assert_eq!((v.theta, v.phi), (90.0, 270.0));
        assert_eq!(Direction::from_vector([0.0; 3]), Direction::new(0.0, 0.0));
    }

    #[test]
    fn degenerate_sets_fall_back_to_the_nearest_direction() {
        let m = DirectionMesh::new(&[Direction::new(0.0, 0.0); 2]);
        assert!(m.triangles.is_empty());
        assert_eq!(m.locate([0.3, 0.1]), ([0; 3], [1.0, 0.0, 0.0]));
        let m = DirectionMesh::new(&[
            Direction::new(0.0, 0.0),
            Direction::new(30.0, 0.0),
            Direction::new(60.0, 0.0),
        ]);
        assert_eq!(m.locate([0.45, 0.0]).0, [1; 3]);
    }
}
