//! Periodic triangle meshes (which may fold over) and their BVH ray caster.

use glam::{DVec2, DVec3};

use crate::geom::{Hit, Mesostructure, Ray, wrap01_2};

/// One period of a periodic surface as a triangle mesh with boundary (a topological disc).
///
/// The tile is repeated with period 1 in x and y. Its boundary consists of four chains of edges
/// between the four corner vertices; the chain from corner 1 to corner 2 is the chain from corner 0
/// to corner 3 shifted by `(1, 0, 0)`, and the chain from corner 3 to corner 2 is the chain from
/// corner 0 to corner 1 shifted by `(0, 1, 0)` (the mesh need not be welded across the tile border:
/// the seam vertices appear twice). Inside, the surface may fold over (it need not be a
/// heightfield) and may reach beyond the square; triangles are counter-clockwise seen from their
/// outer side, which for an open surface over the reference plane is the side facing up.
#[derive(Clone, Debug, PartialEq)]
pub struct TileMesh {
    /// Vertex positions (x and y in tile widths, z the height above the reference plane).
    pub positions: Vec<DVec3>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    /// The corner vertices, in the order of the flat square's corners `(0,0)`, `(1,0)`, `(1,1)`,
    /// `(0,1)` relative to [`TileMesh::origin`]. Used by the mean value parameterization.
    pub corners: [u32; 4],
    /// Where the flat square starts: the parameterization maps corner 0 to `origin` and the tile to
    /// `[origin, origin + (1,1)]` (taken modulo 1 in flat space). For a tile whose corner 0 lies at
    /// `(x0, y0, z)` this is normally `(x0, y0)`, so that a flat tile gets the identity.
    pub origin: DVec2,
}

impl TileMesh {
    /// A tile from a grid of `(nx+1)·(ny+1)` vertices `f(a/nx, b/ny)` for `a ∈ 0..=nx`,
    /// `b ∈ 0..=ny` (vertex `b·(nx+1) + a`), two triangles per grid cell split along the diagonal
    /// `(a, b)`–`(a+1, b+1)`. `f` must be periodic: `f(1, t) = f(0, t) + (1, 0, 0)` and
    /// `f(t, 1) = f(t, 0) + (0, 1, 0)`. The origin is `f(0, 0)`'s x and y.
    pub fn from_grid(nx: usize, ny: usize, f: impl Fn(f64, f64) -> DVec3) -> Self {
        assert!(nx > 0 && ny > 0, "empty grid");
        let mut positions = Vec::with_capacity((nx + 1) * (ny + 1));
        for b in 0..=ny {
            for a in 0..=nx {
                positions.push(f(a as f64 / nx as f64, b as f64 / ny as f64));
            }
        }
        let v = |a: usize, b: usize| (b * (nx + 1) + a) as u32;
        let mut triangles = Vec::with_capacity(2 * nx * ny);
        for b in 0..ny {
            for a in 0..nx {
                triangles.push([v(a, b), v(a + 1, b), v(a + 1, b + 1)]);
                triangles.push([v(a, b), v(a + 1, b + 1), v(a, b + 1)]);
            }
        }
        let origin = positions[0].truncate();
        Self {
            positions,
            triangles,
            corners: [v(0, 0), v(nx, 0), v(nx, ny), v(0, ny)],
            origin,
        }
    }

    /// A folded sheet for tests and examples: the heightfield `z = h(x, y)` sheared along x by
    /// `x' = x + shear·z`. Where `shear·∂h/∂x < −1` the sheet folds over itself (overhangs: some
    /// vertical lines cross it three times).
    pub fn sheared_heightfield(
        nx: usize,
        ny: usize,
        shear: f64,
        h: impl Fn(f64, f64) -> f64,
    ) -> Self {
        Self::from_grid(nx, ny, |x, y| {
            let z = h(x, y);
            DVec3::new(x + shear * z, y, z)
        })
    }

    /// The three corners of a triangle.
    pub fn triangle(&self, f: usize) -> [DVec3; 3] {
        let t = self.triangles[f];
        t.map(|v| self.positions[v as usize])
    }

    /// Unit geometric normal of a triangle (by its winding).
    pub fn face_normal(&self, f: usize) -> DVec3 {
        let [a, b, c] = self.triangle(f);
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// Area of a triangle.
    pub fn face_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.triangle(f);
        0.5 * (b - a).cross(c - a).length()
    }

    /// How much the tile folds over itself: the area, seen from above (the triangles projected
    /// onto the xy plane), of the triangles turned over against the prevailing orientation, as a
    /// fraction of all triangles' projected area. 0 for a heightfield's mesh (every point of the
    /// tile under one surface); above 0 where the surface has overhangs, which a heightfield
    /// cannot represent. 0 for a mesh without projected area.
    pub fn overhang_fraction(&self) -> f64 {
        let (mut pos, mut neg) = (0.0f64, 0.0f64);
        for f in 0..self.triangles.len() {
            let [a, b, c] = self.triangle(f);
            let z = (b - a).cross(c - a).z * 0.5;
            if z > 0.0 {
                pos += z;
            } else {
                neg -= z;
            }
        }
        let total = pos + neg;
        if total > 0.0 {
            pos.min(neg) / total
        } else {
            0.0
        }
    }

    /// Axis-aligned bounds of all vertices.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        self.positions.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        )
    }

    /// Area-weighted unit vertex normals.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut n = vec![DVec3::ZERO; self.positions.len()];
        for (f, t) in self.triangles.iter().enumerate() {
            let [a, b, c] = self.triangle(f);
            let fnrm = (b - a).cross(c - a);
            for &v in t {
                n[v as usize] += fnrm;
            }
        }
        n.into_iter().map(|v| v.normalize_or_zero()).collect()
    }
}

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// First child (inner) or first triangle (leaf).
    start: u32,
    /// Number of triangles (leaf) or 0 (inner; children at `start` and `start + 1`).
    count: u32,
}

#[derive(Clone, Copy, Debug)]
struct Tri {
    v0: DVec3,
    e1: DVec3,
    e2: DVec3,
}

const LEAF_SIZE: usize = 4;

/// A periodic mesostructure made of a [`TileMesh`] and its flat-space coordinates, with a BVH.
///
/// Rays are followed through the unit cells of the x–y lattice they cross (a lattice aligned with
/// the tile's lower bounds), in order; in each cell the translated copies of the tile whose bounds
/// overlap the cell (one for a tile no wider than the period, up to four for a tile overhanging
/// its borders) are tested through the BVH, keeping only hits inside the cell, so the first cell
/// with a hit holds the nearest hit. Rays may cross any
/// number of periods.
#[derive(Clone, Debug)]
pub struct MeshTracer {
    mesh: TileMesh,
    uvs: Vec<DVec2>,
    normals: Vec<DVec3>,
    tris: Vec<Tri>,
    /// Triangle index of each BVH slot.
    order: Vec<u32>,
    nodes: Vec<Node>,
    lo: DVec3,
    hi: DVec3,
}

impl MeshTracer {
    /// A tracer over a mesh; `uvs` are per-vertex flat coordinates (for example from
    /// [`crate::mvc_parameterize`]), or `None` for `(u, v) = (x, y)` of the hit.
    ///
    /// # Panics
    /// If the mesh has no triangles or `uvs` has the wrong length.
    pub fn new(mesh: TileMesh, uvs: Option<Vec<DVec2>>) -> Self {
        assert!(!mesh.triangles.is_empty(), "mesh without triangles");
        let uvs = uvs.unwrap_or_else(|| mesh.positions.iter().map(|p| p.truncate()).collect());
        assert_eq!(uvs.len(), mesh.positions.len(), "one uv per vertex");
        let tris: Vec<Tri> = (0..mesh.triangles.len())
            .map(|f| {
                let [a, b, c] = mesh.triangle(f);
                Tri {
                    v0: a,
                    e1: b - a,
                    e2: c - a,
                }
            })
            .collect();
        let normals = (0..mesh.triangles.len())
            .map(|f| mesh.face_normal(f))
            .collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let centroids: Vec<DVec3> = tris.iter().map(|t| t.v0 + (t.e1 + t.e2) / 3.0).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        nodes.push(Node {
            lo: DVec3::ZERO,
            hi: DVec3::ZERO,
            start: 0,
            count: 0,
        });
        build(&tris, &centroids, &mut order, 0, &mut nodes, 0, tris.len());
        let (lo, hi) = (nodes[0].lo, nodes[0].hi);
        Self {
            mesh,
            uvs,
            normals,
            tris,
            order,
            nodes,
            lo,
            hi,
        }
    }

    /// The mesh.
    pub fn mesh(&self) -> &TileMesh {
        &self.mesh
    }

    /// Per-vertex flat coordinates.
    pub fn uvs(&self) -> &[DVec2] {
        &self.uvs
    }

    /// Nearest hit `(t, face, b1, b2)` in one translated copy with `t ∈ [t0, t1]`; with `any`, the
    /// first hit found instead.
    fn traverse(
        &self,
        o: DVec3,
        d: DVec3,
        inv: DVec3,
        t0: f64,
        mut t1: f64,
        any: bool,
    ) -> Option<(f64, u32, f64, f64)> {
        let mut best = None;
        let mut stack = [0u32; 64];
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if node.count > 0 {
                for slot in node.start..node.start + node.count {
                    let f = self.order[slot as usize];
                    let tri = &self.tris[f as usize];
                    if let Some((t, b1, b2)) = intersect_tri(tri, o, d, t0, t1) {
                        t1 = t;
                        best = Some((t, f, b1, b2));
                        if any {
                            return best;
                        }
                    }
                }
            } else {
                let (a, b) = (node.start, node.start + 1);
                let ta = box_entry(&self.nodes[a as usize], o, inv, t0, t1);
                let tb = box_entry(&self.nodes[b as usize], o, inv, t0, t1);
                match (ta, tb) {
                    (Some(x), Some(y)) => {
                        // push the far child first so the near one is popped first
                        if x <= y {
                            stack[sp] = b;
                            stack[sp + 1] = a;
                        } else {
                            stack[sp] = a;
                            stack[sp + 1] = b;
                        }
                        sp += 2;
                    }
                    (Some(_), None) => {
                        stack[sp] = a;
                        sp += 1;
                    }
                    (None, Some(_)) => {
                        stack[sp] = b;
                        sp += 1;
                    }
                    (None, None) => {}
                }
            }
        }
        best
    }

    fn make_hit(&self, ray: &Ray, t: f64, f: u32, b1: f64, b2: f64, copy: DVec2) -> Hit {
        let tri = self.mesh.triangles[f as usize];
        let [ua, ub, uc] = tri.map(|v| self.uvs[v as usize]);
        let uv_unwrapped = ua * (1.0 - b1 - b2) + ub * b1 + uc * b2 + copy;
        Hit {
            t,
            position: ray.at(t),
            normal: self.normals[f as usize],
            face: f,
            uv: wrap01_2(uv_unwrapped),
            uv_unwrapped,
        }
    }

    /// Walks the lattice cells along the ray; the nearest hit with the translation of the copy hit,
    /// or with `any` the first hit found in the first cell holding one.
    #[allow(clippy::type_complexity)]
    fn walk(
        &self,
        ray: &Ray,
        t_min: f64,
        t_max: f64,
        any: bool,
    ) -> Option<((f64, u32, f64, f64), DVec2)> {
        const EPS: f64 = 1e-9;
        let (mut t, t_end) = clip_slab(ray, self.lo.z, self.hi.z, t_min, t_max)?;
        let (o, d) = (ray.origin, ray.dir);
        let inv = d.recip();
        // lattice cells [lo + m, lo + m + 1] (x and y): copy k of the tile, spanning
        // [lo + k, hi + k], overlaps cell m for k ∈ (m − ext, m]; overlaps thinner than 1e-9 are
        // seams shared with the neighbouring copy and skipped
        let (lx, ly) = (self.lo.x, self.lo.y);
        let ext = self.hi - self.lo;
        let q = DVec3::new(o.x - lx, o.y - ly, o.z);
        loop {
            let p = q + d * t;
            let cx = floor_biased(p.x, d.x);
            let cy = floor_biased(p.y, d.y);
            let tx = if d.x > 0.0 {
                (cx + 1.0 - q.x) / d.x
            } else if d.x < 0.0 {
                (cx - q.x) / d.x
            } else {
                f64::INFINITY
            };
            let ty = if d.y > 0.0 {
                (cy + 1.0 - q.y) / d.y
            } else if d.y < 0.0 {
                (cy - q.y) / d.y
            } else {
                f64::INFINITY
            };
            let mut t_exit = tx.min(ty).min(t_end);
            if t_exit <= t {
                t_exit = t.next_up();
            }
            let mut best: Option<((f64, u32, f64, f64), DVec2)> = None;
            let (ta, mut tb) = ((t - EPS).max(t_min), (t_exit + EPS).min(t_max));
            let kx0 = (cx - ext.x + 1e-9).floor() as i64 + 1;
            let ky0 = (cy - ext.y + 1e-9).floor() as i64 + 1;
            for ky in ky0..=cy as i64 {
                for kx in kx0..=cx as i64 {
                    let shift = DVec2::new(kx as f64, ky as f64);
                    let oo = o - shift.extend(0.0);
                    if let Some(h) = self.traverse(oo, d, inv, ta, tb, any) {
                        tb = h.0;
                        best = Some((h, shift));
                        if any {
                            return best;
                        }
                    }
                }
            }
            if best.is_some() {
                return best;
            }
            if t_exit >= t_end {
                return None;
            }
            t = t_exit;
        }
    }
}

fn build(
    tris: &[Tri],
    centroids: &[DVec3],
    order: &mut [u32],
    node: usize,
    nodes: &mut Vec<Node>,
    start: usize,
    end: usize,
) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    let mut clo = lo;
    let mut chi = hi;
    for &f in &order[start..end] {
        let t = &tris[f as usize];
        for p in [t.v0, t.v0 + t.e1, t.v0 + t.e2] {
            lo = lo.min(p);
            hi = hi.max(p);
        }
        clo = clo.min(centroids[f as usize]);
        chi = chi.max(centroids[f as usize]);
    }
    nodes[node].lo = lo;
    nodes[node].hi = hi;
    let n = end - start;
    let ext = chi - clo;
    if n <= LEAF_SIZE || ext.max_element() <= 0.0 {
        nodes[node].start = start as u32;
        nodes[node].count = n as u32;
        return;
    }
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = n / 2;
    order[start..end].select_nth_unstable_by(mid, |&a, &b| {
        centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
    });
    let left = nodes.len();
    let empty = Node {
        lo: DVec3::ZERO,
        hi: DVec3::ZERO,
        start: 0,
        count: 0,
    };
    nodes.push(empty);
    nodes.push(empty);
    nodes[node].start = left as u32;
    nodes[node].count = 0;
    build(tris, centroids, order, left, nodes, start, start + mid);
    build(tris, centroids, order, left + 1, nodes, start + mid, end);
}

/// Entry parameter of a ray into a box within `[t0, t1]`, if it enters.
#[inline]
fn box_entry(n: &Node, o: DVec3, inv: DVec3, t0: f64, t1: f64) -> Option<f64> {
    let a = (n.lo - o) * inv;
    let b = (n.hi - o) * inv;
    // NaN (0·∞ for rays in a face plane) is dropped by max/min, keeping the box conservative.
    let tmin = a.min(b).max_element().max(t0);
    let tmax = a.max(b).min_element().min(t1);
    (tmin <= tmax).then_some(tmin)
}

/// Möller–Trumbore; returns `(t, b1, b2)` with `t ∈ [t0, t1]`.
#[inline]
fn intersect_tri(tri: &Tri, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<(f64, f64, f64)> {
    const EPS: f64 = 1e-12;
    let p = d.cross(tri.e2);
    let det = tri.e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - tri.v0;
    let b1 = s.dot(p) * inv;
    if !(-EPS..=1.0 + EPS).contains(&b1) {
        return None;
    }
    let q = s.cross(tri.e1);
    let b2 = d.dot(q) * inv;
    if b2 < -EPS || b1 + b2 > 1.0 + EPS {
        return None;
    }
    let t = tri.e2.dot(q) * inv;
    (t >= t0 && t <= t1).then_some((t, b1, b2))
}

/// `floor(p)`, taking a point on a cell border into the cell the ray is entering.
#[inline]
pub(crate) fn floor_biased(p: f64, d: f64) -> f64 {
    let bias = 1e-9 * p.abs().max(1.0);
    if d > 0.0 {
        floor(p + bias)
    } else if d < 0.0 {
        floor(p - bias)
    } else {
        floor(p)
    }
}

/// `x.floor()` without a call into the C library (the baseline x86-64 target has no rounding
/// instruction): through an integer where `x` fits one exactly, the same value (a zero may lose
/// its sign).
#[inline]
pub(crate) fn floor(x: f64) -> f64 {
    if x.abs() < 4.0e15 {
        let t = x as i64 as f64;
        if t > x { t - 1.0 } else { t }
    } else {
        x.floor()
    }
}

/// Clips `[t_min, t_max]` to the slab `z ∈ [z_lo, z_hi]`.
#[inline]
pub(crate) fn clip_slab(
    ray: &Ray,
    z_lo: f64,
    z_hi: f64,
    t_min: f64,
    t_max: f64,
) -> Option<(f64, f64)> {
    let (oz, dz) = (ray.origin.z, ray.dir.z);
    let (a, b) = if dz == 0.0 {
        if oz < z_lo || oz > z_hi {
            return None;
        }
        (t_min, t_max)
    } else {
        let ta = (z_lo - oz) / dz;
        let tb = (z_hi - oz) / dz;
        (ta.min(tb).max(t_min), ta.max(tb).min(t_max))
    };
    if a > b {
        return None;
    }
    // Rays that stay inside the slab are followed for at most MAX_TRAVEL tile widths.
    let horizontal = ray.dir.truncate().length();
    let cap = if horizontal > 0.0 {
        a + MAX_TRAVEL / horizontal
    } else {
        f64::INFINITY
    };
    let b = b.min(cap);
    b.is_finite().then_some((a, b))
}

/// The longest horizontal distance (tile widths) a ray is followed.
pub const MAX_TRAVEL: f64 = 4096.0;

impl Mesostructure for MeshTracer {
    fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        let ((t, f, b1, b2), copy) = self.walk(ray, t_min, t_max, false)?;
        Some(self.make_hit(ray, t, f, b1, b2, copy))
    }

    /// Any-hit: stops at the first triangle found (in the first lattice cell holding one).
    fn occluded(&self, ray: &Ray, t_min: f64, t_max: f64) -> bool {
        self.walk(ray, t_min, t_max, true).is_some()
    }

    fn z_range(&self) -> (f64, f64) {
        (self.lo.z, self.hi.z)
    }
}
