//! The VDIM offsets cast from a stored heightfield (spec §9.12, annex VC): one algorithm, fixed to
//! the last step, so that a reader computes the offsets a writer left out. A level whose
//! offsets are cast stores the layer `vdim_cast` ([`CastAttrs`]) instead of `vdim_offset`;
//! [`crate::Reader::read_vdim_offset`] casts them.
//!
//! [`cast_offsets`] computes `Δ_v(i, j)` of §9.3 for one view as annex VC.2 says:
//!
//! 1. **Surface.** The heightfield `meso_height` (`Wm × Hm` samples, §9.5), periodic, read as
//!    binary64. Cell `(ci, cj)` is the square between the texel centres `(ci, cj)`, `(ci+1, cj)`,
//!    `(ci, cj+1)` and `(ci+1, cj+1)` (indices modulo the grid); it holds two triangles cut by the
//!    diagonal from `(ci, cj)` to `(ci+1, cj+1)`: triangle 0 is `[(ci, cj), (ci+1, cj),
//!    (ci+1, cj+1)]` (local coordinates `s ≥ r`) and triangle 1 is `[(ci, cj), (ci+1, cj+1),
//!    (ci, cj+1)]` (`s ≤ r`), each the plane through its three samples. (`s`, `r`) are the
//!    coordinates in the cell, in grid units, `x = (ci + ½ + s)/Wm`, `y = (cj + ½ + r)/Hm`.
//! 2. **Flat map.** [`FlatMap::Identity`]: a hit's unwrapped flat coordinates are its `(x, y)`.
//!    [`FlatMap::PerVertex`]: `(Wm+1)·(Hm+1)` flat coordinates, vertex `j·(Wm+1) + i` at texel
//!    centre `(i, j)` of one period (the mesh of a heightfield, so `meso_uv` of such a file),
//!    interpolated linearly over the hit triangle (its barycentric coordinates), plus the whole
//!    periods between that period and the one hit.
//! 3. **Rays.** For reference texel `(i, j)` of a `W × H` grid and `k` rays per axis, the points
//!    `p_ab = ((i + (a+½)/k)/W, (j + (b+½)/k)/H, z_r)` of the reference plane, `b` the outer and
//!    `a` the inner index, `a, b ∈ 0..k`. Each ray follows the line through `p_ab` along the view
//!    vector `v` (§2.4), from the viewer (above every sample and above `z_r`) downwards.
//! 4. **Hit.** The point of the surface on that line nearest the viewer: the largest `s` such
//!    that `p_ab + s·v` lies on a triangle, over all triangles of all periods. Points on an edge
//!    belong to both triangles; both give the same flat coordinates (the map is continuous), so a
//!    tie between triangles is no choice. A heightfield covers the plane, so every ray hits.
//! 5. **Average.** The mean of the `k²` unwrapped flat coordinates, summed in ray order. (A ray
//!    that found no hit through rounding would be left out of the mean; a texel with none takes
//!    its own centre.)
//! 6. **Offset.** `Δ = mean_v − mean_zenith`, each axis clamped to `[−4, 4]` (§9.3), then rounded to
//!    the nearest multiple of `1/(G·Wf)` along `u` and `1/(G·Hf)` along `v` (`G` grid steps per flat
//!    texel, `Wf × Hf` the flat grid of the level; halves away from zero), stored as `f32`.
//!
//! The arithmetic is binary64. Two implementations of steps 1–5 that round differently (a fused
//! multiply-add, another form of the plane equation) give means that differ by a few ulps; after
//! step 6 the offsets are the same except where a mean lies within those ulps of a rounding tie
//! (a half step of the grid), or where a ray grazes an edge of an occlusion, so that a rounding
//! difference changes the surface it hits. A spec text for the cast must state both cases; a
//! reader's results are exact otherwise.
//!
//! The tracer walks a min/max hierarchy of the cells (blocks of `2^k × 2^k` cells). It skips
//! blocks the ray's height range over the block misses, and visits cells in ray order, so the
//! first cell with a hit holds the nearest hit: the hierarchy changes the speed only (tested
//! against testing every cell).

use rayon::prelude::*;

use serde_json::{Value, json};

use crate::Direction;
use crate::array::{ArraySpec, DType};
use crate::error::{Error, FormatKind, Location, Result};
use crate::layers;

/// Most rays per texel axis the cast accepts.
pub const MAX_RAYS: u32 = 16;

/// Grid steps per flat texel of the compressed offsets (annex FZ.5), and of the cast's rounding.
pub const GRID_STEPS: u32 = 16;

/// Most grid steps per flat texel `attrs.grid_steps` may give (annex VC.1.2).
pub const MAX_GRID_STEPS: u32 = 1024;

/// The attributes of a `vdim_cast` layer (annex VC.1.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CastAttrs {
    /// Rays per reference-texel axis, `1..=16`.
    pub rays: u32,
    /// Rounding steps per flat texel, `1..=1024`.
    pub grid_steps: u32,
    /// `flat_map = "meso_uv"` (`false`: `"identity"`).
    pub meso_uv: bool,
}

impl CastAttrs {
    /// The attributes of a `vdim_cast` array: FB6016 when one is missing, mistyped or out of
    /// range (annex VC.1.2).
    pub fn from_spec(spec: &ArraySpec) -> Result<Self> {
        let bad =
            |m: String| Error::format(FormatKind::CastAttrs, Location::array(spec.label()), m);
        let int = |key: &str, max: u32| -> Result<u32> {
            let v = spec.attrs.get(key);
            match v.and_then(Value::as_u64) {
                Some(x) if (1..=u64::from(max)).contains(&x) && !v.is_some_and(Value::is_f64) => {
                    Ok(x as u32)
                }
                _ => Err(bad(format!(
                    "attrs.{key} is {}, expected an integer in 1..={max}",
                    v.map_or("missing".to_string(), Value::to_string)
                ))),
            }
        };
        let rays = int("rays", MAX_RAYS)?;
        let grid_steps = int("grid_steps", MAX_GRID_STEPS)?;
        let meso_uv = match spec.attrs.get("flat_map").and_then(Value::as_str) {
            Some("identity") => false,
            Some("meso_uv") => true,
            other => {
                return Err(bad(format!(
                    "attrs.flat_map is {other:?}, expected \"identity\" or \"meso_uv\""
                )));
            }
        };
        Ok(CastAttrs {
            rays,
            grid_steps,
            meso_uv,
        })
    }

    /// The `vdim_cast` array of `views` views at `level` with these attributes.
    pub fn spec(&self, level: u64, views: u64) -> ArraySpec {
        let mut spec = ArraySpec::new(layers::VDIM_CAST, level, DType::U8, &[views], &[views]);
        spec.attrs.insert("rays".into(), json!(self.rays));
        spec.attrs
            .insert("grid_steps".into(), json!(self.grid_steps));
        spec.attrs.insert(
            "flat_map".into(),
            json!(if self.meso_uv { "meso_uv" } else { "identity" }),
        );
        spec
    }
}

/// How a hit on the heightfield maps to flat space (step 2 of the [module](self) text).
#[derive(Clone, Debug, PartialEq)]
pub enum FlatMap {
    /// `(u, v) = (x, y)` of the hit, unwrapped.
    Identity,
    /// `(Wm+1)·(Hm+1)` flat coordinates, vertex `j·(Wm+1) + i` at texel centre `(i, j)`.
    PerVertex(Vec<[f64; 2]>),
}

/// A hit found by a walk: `(t, local cell x, local cell y, period offset, triangle, s, r)`.
type Found = (f64, usize, usize, [f64; 2], u32, f64, f64);

#[derive(Clone, Debug)]
struct Level {
    w: usize,
    h: usize,
    range: Vec<(f64, f64)>,
}

/// A surface ready for [`cast_map`] (step 1 of the [module](self) text): the periodic
/// heightfield of `vdim_cast` or the periodic tile mesh of `vdim_cast_mesh`, with its flat map.
#[derive(Clone, Debug)]
pub struct CastSurface(Surface);

#[derive(Clone, Debug)]
enum Surface {
    Height(HeightSurface),
    Mesh(MeshSurface),
}

impl CastSurface {
    /// The heightfield `hf` with flat coordinates `uv` (`None`: the identity map), for
    /// `vdim_cast`.
    ///
    /// Errors (naming the array) when the heightfield is empty, its values are not `w·h` finite
    /// numbers, or `uv` does not hold `(w+1)·(h+1)` finite pairs.
    pub fn new(hf: &layers::Heightfield, uv: Option<&[[f32; 2]]>) -> Result<Self> {
        HeightSurface::new(hf, uv).map(|s| Self(Surface::Height(s)))
    }

    /// The tile mesh `mesh` (one period, repeated with period 1 in `x` and `y`), for
    /// `vdim_cast_mesh` (annex VC.2, step 1b); with `meso_uv` its flat coordinates are the
    /// mesh's `uv` (plus the periods crossed), otherwise the hit's `(x, y)`.
    ///
    /// Errors when the mesh has no triangles, a vertex count that differs from its UVs, a
    /// triangle index out of range or a value that is not finite (spec §9.5, FB6009).
    pub fn mesh(mesh: &layers::Mesh, meso_uv: bool) -> Result<Self> {
        MeshSurface::new(mesh, meso_uv).map(|s| Self(Surface::Mesh(s)))
    }

    /// Lowest and highest point of the surface.
    pub fn z_range(&self) -> (f64, f64) {
        match &self.0 {
            Surface::Height(s) => s.z_range(),
            Surface::Mesh(s) => (s.lo[2], s.hi[2]),
        }
    }

    /// Whether this is a tile mesh (`vdim_cast_mesh`).
    pub fn is_mesh(&self) -> bool {
        matches!(self.0, Surface::Mesh(_))
    }

    /// Unwrapped flat coordinates of the first hit of the ray `o + t·d`, `t ≥ 0`, `d.z < 0`, or
    /// `None`.
    pub fn first_hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<[f64; 2]> {
        match &self.0 {
            Surface::Height(s) => s.first_hit(o, d),
            Surface::Mesh(s) => s.first_hit(o, d),
        }
    }

    /// An upper bound on the periods (copies of the tile) one ray of `view` tests: the tile
    /// copies whose bounds the ray's stretch between the lowest and highest point of the surface
    /// overlaps, at least 1. The work of a view's cast is its rays times this (annex VC.2.2).
    pub fn periods_per_ray(&self, view: Direction) -> u64 {
        let (zlo, zhi) = self.z_range();
        let (ex, ey) = match &self.0 {
            Surface::Height(_) => (1.0, 1.0),
            Surface::Mesh(s) => (s.hi[0] - s.lo[0], s.hi[1] - s.lo[1]),
        };
        let v = view.to_vector();
        let dz = (zhi - zlo).max(0.0);
        let (sx, sy) = if v[2] > 0.0 {
            (dz * v[0].abs() / v[2], dz * v[1].abs() / v[2])
        } else {
            (f64::INFINITY, f64::INFINITY)
        };
        let n = ((sx + ex).ceil() + 1.0) * ((sy + ey).ceil() + 1.0);
        if n.is_finite() && n < 1.8e19 {
            (n as u64).max(1)
        } else {
            u64::MAX
        }
    }

    #[cfg(test)]
    fn first_hit_exhaustive(&self, o: [f64; 3], d: [f64; 3]) -> Option<[f64; 2]> {
        match &self.0 {
            Surface::Height(s) => s.first_hit_exhaustive(o, d),
            Surface::Mesh(s) => s.first_hit_exhaustive(o, d),
        }
    }
}

/// One triangle of the mesh: a corner and two edges.
#[derive(Clone, Copy, Debug)]
struct MeshTri {
    v0: [f64; 3],
    e1: [f64; 3],
    e2: [f64; 3],
}

/// A node of the mesh's bounding volume hierarchy.
#[derive(Clone, Copy, Debug)]
struct MeshNode {
    lo: [f64; 3],
    hi: [f64; 3],
    /// First child (inner node, the second at `start + 1`) or first slot of `order` (leaf).
    start: u32,
    /// Triangles of a leaf; 0 for an inner node.
    count: u32,
}

/// A mesh hit `(t, triangle, β, γ)` and the copy `(P, Q)` it is in.
type MeshHit = ((f64, u32, f64, f64), [f64; 2]);

/// A periodic tile mesh with a bounding volume hierarchy over one period (annex VC.2, step 1b).
/// The hierarchy only makes the search fast: [`MeshSurface::first_hit`] finds the hit nearest the
/// viewer over every copy of every triangle the ray can meet, as testing every triangle does
/// (tested).
#[derive(Clone, Debug)]
struct MeshSurface {
    tris: Vec<MeshTri>,
    /// Flat coordinates of each triangle's corners (`meso_uv`), or `None` for the identity.
    uv: Option<Vec<[[f64; 2]; 3]>>,
    nodes: Vec<MeshNode>,
    order: Vec<u32>,
    lo: [f64; 3],
    hi: [f64; 3],
}

const MESH_LEAF: usize = 4;
/// Tolerance of the barycentric tests: a ray through an edge shared by two triangles must not
/// pass between them through rounding.
const MESH_EPS: f64 = 1e-12;

fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl MeshSurface {
    fn new(mesh: &layers::Mesh, meso_uv: bool) -> Result<Self> {
        let n = mesh.positions.len();
        if mesh.triangles.is_empty() || n == 0 {
            return Err(Error::usage(
                "meso_triangles: a mesh cast needs at least one triangle (annex VC.2, step 1b)",
            ));
        }
        if mesh.uv.len() != n {
            return Err(Error::usage(format!(
                "meso_uv: {} pairs for {n} vertices of meso_vertices (spec §9.5)",
                mesh.uv.len()
            )));
        }
        if let Some(k) = mesh
            .positions
            .iter()
            .position(|p| !p.iter().all(|x| x.is_finite()))
        {
            return Err(Error::usage(format!(
                "meso_vertices: vertex {k} is not finite (spec §9.5)"
            )));
        }
        if let Some(k) = mesh
            .uv
            .iter()
            .position(|p| !p.iter().all(|x| x.is_finite()))
        {
            return Err(Error::usage(format!(
                "meso_uv: vertex {k} is not finite (spec §9.5)"
            )));
        }
        if let Some((f, t)) = mesh
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&v| v as usize >= n))
        {
            return Err(Error::usage(format!(
                "meso_triangles: triangle {f} is {t:?}, expected vertex indices below {n} (spec                  §9.5)"
            )));
        }
        let pos = |v: u32| mesh.positions[v as usize].map(f64::from);
        let tris: Vec<MeshTri> = mesh
            .triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (pos(t[0]), pos(t[1]), pos(t[2]));
                MeshTri {
                    v0: a,
                    e1: sub3(b, a),
                    e2: sub3(c, a),
                }
            })
            .collect();
        let uv = meso_uv.then(|| {
            mesh.triangles
                .iter()
                .map(|t| t.map(|v| mesh.uv[v as usize].map(f64::from)))
                .collect()
        });
        let bounds = |t: &MeshTri| {
            let b = [t.v0[0] + t.e1[0], t.v0[1] + t.e1[1], t.v0[2] + t.e1[2]];
            let c = [t.v0[0] + t.e2[0], t.v0[1] + t.e2[1], t.v0[2] + t.e2[2]];
            let lo = [0, 1, 2].map(|k| t.v0[k].min(b[k]).min(c[k]));
            let hi = [0, 1, 2].map(|k| t.v0[k].max(b[k]).max(c[k]));
            (lo, hi)
        };
        let boxes: Vec<([f64; 3], [f64; 3])> = tris.iter().map(bounds).collect();
        let centroid: Vec<[f64; 3]> = boxes
            .iter()
            .map(|(lo, hi)| [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k])))
            .collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = vec![MeshNode {
            lo: [0.0; 3],
            hi: [0.0; 3],
            start: 0,
            count: 0,
        }];
        // (node, first slot, end slot): median splits on the longest axis of the centroids
        let mut todo = vec![(0usize, 0usize, tris.len())];
        while let Some((node, a, b)) = todo.pop() {
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            let (mut clo, mut chi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for &f in &order[a..b] {
                let (l, h) = boxes[f as usize];
                let c = centroid[f as usize];
                for k in 0..3 {
                    lo[k] = lo[k].min(l[k]);
                    hi[k] = hi[k].max(h[k]);
                    clo[k] = clo[k].min(c[k]);
                    chi[k] = chi[k].max(c[k]);
                }
            }
            nodes[node].lo = lo;
            nodes[node].hi = hi;
            if b - a <= MESH_LEAF {
                nodes[node].start = a as u32;
                nodes[node].count = (b - a) as u32;
                continue;
            }
            let axis = (0..3)
                .max_by(|&x, &y| (chi[x] - clo[x]).total_cmp(&(chi[y] - clo[y])))
                .unwrap_or(0);
            let mid = a + (b - a) / 2;
            order[a..b].select_nth_unstable_by(mid - a, |&x, &y| {
                centroid[x as usize][axis].total_cmp(&centroid[y as usize][axis])
            });
            let first = nodes.len();
            for _ in 0..2 {
                nodes.push(MeshNode {
                    lo: [0.0; 3],
                    hi: [0.0; 3],
                    start: 0,
                    count: 0,
                });
            }
            nodes[node].start = first as u32;
            nodes[node].count = 0;
            todo.push((first, a, mid));
            todo.push((first + 1, mid, b));
        }
        let (lo, hi) = (nodes[0].lo, nodes[0].hi);
        Ok(Self {
            tris,
            uv,
            nodes,
            order,
            lo,
            hi,
        })
    }

    /// Two-sided ray–triangle test (Möller–Trumbore): `(t, β, γ)` with the barycentric
    /// coordinates clamped into the triangle.
    #[inline]
    fn hit_tri(tri: &MeshTri, o: [f64; 3], d: [f64; 3]) -> Option<(f64, f64, f64)> {
        let p = cross3(d, tri.e2);
        let det = dot3(tri.e1, p);
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let inv = 1.0 / det;
        let tv = sub3(o, tri.v0);
        let beta = dot3(tv, p) * inv;
        if !(-MESH_EPS..=1.0 + MESH_EPS).contains(&beta) {
            return None;
        }
        let q = cross3(tv, tri.e1);
        let gamma = dot3(d, q) * inv;
        if gamma < -MESH_EPS || beta + gamma > 1.0 + MESH_EPS {
            return None;
        }
        let t = dot3(tri.e2, q) * inv;
        let (beta, gamma) = (beta.clamp(0.0, 1.0), gamma.clamp(0.0, 1.0));
        let s = beta + gamma;
        let (beta, gamma) = if s > 1.0 {
            (beta / s, gamma / s)
        } else {
            (beta, gamma)
        };
        Some((t, beta, gamma))
    }

    /// Entry of the ray into a node's box (padded by 1e-9) within `[t0, t1]`.
    #[inline]
    fn box_entry(n: &MeshNode, o: [f64; 3], d: [f64; 3], t0: f64, t1: f64) -> Option<f64> {
        let (mut a, mut b) = (t0, t1);
        for k in 0..3 {
            let pad = 1e-9 * (1.0 + n.lo[k].abs().max(n.hi[k].abs()));
            let (lo, hi) = (n.lo[k] - pad, n.hi[k] + pad);
            if d[k] == 0.0 {
                if o[k] < lo || o[k] > hi {
                    return None;
                }
                continue;
            }
            let (x, y) = ((lo - o[k]) / d[k], (hi - o[k]) / d[k]);
            a = a.max(x.min(y));
            b = b.min(x.max(y));
            if a > b {
                return None;
            }
        }
        Some(a)
    }

    /// The nearest hit `(t, triangle, β, γ)` with `t ∈ [t0, t1]` in the copy at the origin.
    fn nearest(
        &self,
        o: [f64; 3],
        d: [f64; 3],
        t0: f64,
        mut t1: f64,
    ) -> Option<(f64, u32, f64, f64)> {
        let mut best = None;
        let mut stack = [0u32; 96];
        let mut sp = 0usize;
        if Self::box_entry(&self.nodes[0], o, d, t0, t1).is_some() {
            sp = 1;
        }
        while sp > 0 {
            sp -= 1;
            let node = self.nodes[stack[sp] as usize];
            if node.count > 0 {
                for slot in node.start..node.start + node.count {
                    let f = self.order[slot as usize];
                    if let Some((t, b, g)) = Self::hit_tri(&self.tris[f as usize], o, d)
                        && t >= t0
                        && t <= t1
                        && best.is_none_or(|(bt, bf, _, _): (f64, u32, f64, f64)| {
                            t < bt || (t == bt && f < bf)
                        })
                    {
                        t1 = t;
                        best = Some((t, f, b, g));
                    }
                }
                continue;
            }
            let (a, b) = (node.start, node.start + 1);
            let ta = Self::box_entry(&self.nodes[a as usize], o, d, t0, t1);
            let tb = Self::box_entry(&self.nodes[b as usize], o, d, t0, t1);
            // the far child first, so that the near one is searched first
            let mut push = |n: u32| {
                if sp < stack.len() {
                    stack[sp] = n;
                    sp += 1;
                }
            };
            match (ta, tb) {
                (Some(x), Some(y)) if x <= y => {
                    push(b);
                    push(a);
                }
                (Some(_), Some(_)) => {
                    push(a);
                    push(b);
                }
                (Some(_), None) => push(a),
                (None, Some(_)) => push(b),
                (None, None) => {}
            }
        }
        best
    }

    /// The copies `(P, Q)` the ray can meet and its stretch `[t0, t1]` through the surface's
    /// height range, or `None` when it misses the slab.
    #[allow(clippy::type_complexity)]
    fn copies(&self, o: [f64; 3], d: [f64; 3]) -> Option<((f64, f64), [i64; 4])> {
        if d[2] >= 0.0 {
            return None;
        }
        let pad = 1e-9 * (1.0 + self.lo[2].abs().max(self.hi[2].abs()));
        let t0 = ((self.hi[2] + pad - o[2]) / d[2]).max(0.0);
        let t1 = (self.lo[2] - pad - o[2]) / d[2];
        if t0
            .partial_cmp(&t1)
            .is_none_or(|o| o == std::cmp::Ordering::Greater)
        {
            return None;
        }
        let (pa, pb) = (
            [o[0] + d[0] * t0, o[1] + d[1] * t0],
            [o[0] + d[0] * t1, o[1] + d[1] * t1],
        );
        let mut r = [0i64; 4];
        for k in 0..2 {
            let (lo, hi) = (pa[k].min(pb[k]), pa[k].max(pb[k]));
            // copy P spans [lo_k + P, hi_k + P]
            let first = (lo - self.hi[k] - 1e-9).ceil();
            let last = (hi - self.lo[k] + 1e-9).floor();
            if !(first.is_finite() && last.is_finite()) || first.abs() > 4e15 || last.abs() > 4e15 {
                return None;
            }
            r[2 * k] = first as i64;
            r[2 * k + 1] = last as i64;
        }
        Some(((t0, t1), r))
    }

    fn flat(
        &self,
        o: [f64; 3],
        d: [f64; 3],
        hit: (f64, u32, f64, f64),
        copy: [f64; 2],
    ) -> [f64; 2] {
        let (t, f, b, g) = hit;
        match &self.uv {
            None => [o[0] + d[0] * t, o[1] + d[1] * t],
            Some(uv) => {
                let [ua, ub, uc] = uv[f as usize];
                let a = 1.0 - b - g;
                [
                    ua[0] * a + ub[0] * b + uc[0] * g + copy[0],
                    ua[1] * a + ub[1] * b + uc[1] * g + copy[1],
                ]
            }
        }
    }

    fn first_hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<[f64; 2]> {
        let ((t0, mut t1), [x0, x1, y0, y1]) = self.copies(o, d)?;
        let mut best: Option<MeshHit> = None;
        for q in y0..=y1 {
            for p in x0..=x1 {
                let copy = [p as f64, q as f64];
                let oc = [o[0] - copy[0], o[1] - copy[1], o[2]];
                if let Some(h) = self.nearest(oc, d, t0, t1)
                    && best.is_none_or(|(b, _)| h.0 < b.0)
                {
                    t1 = h.0;
                    best = Some((h, copy));
                }
            }
        }
        best.map(|(h, copy)| self.flat(o, d, h, copy))
    }

    /// The same by testing every triangle of every copy, without the hierarchy.
    #[cfg(test)]
    fn first_hit_exhaustive(&self, o: [f64; 3], d: [f64; 3]) -> Option<[f64; 2]> {
        let ((t0, t1), [x0, x1, y0, y1]) = self.copies(o, d)?;
        let mut best: Option<MeshHit> = None;
        for q in y0..=y1 {
            for p in x0..=x1 {
                let copy = [p as f64, q as f64];
                let oc = [o[0] - copy[0], o[1] - copy[1], o[2]];
                for (f, tri) in self.tris.iter().enumerate() {
                    if let Some((t, b, g)) = Self::hit_tri(tri, oc, d)
                        && t >= t0
                        && t <= t1
                        && best.is_none_or(|(bh, _)| t < bh.0)
                    {
                        best = Some(((t, f as u32, b, g), copy));
                    }
                }
            }
        }
        best.map(|(h, copy)| self.flat(o, d, h, copy))
    }
}

/// A periodic heightfield with its flat map and min/max hierarchy (annex VC.2, step 1a).
#[derive(Clone, Debug)]
struct HeightSurface {
    w: usize,
    h: usize,
    /// Corner heights `[h(i,j), h(i+1,j), h(i,j+1), h(i+1,j+1)]` of each cell.
    cells: Vec<[f64; 4]>,
    levels: Vec<Level>,
    flat: FlatMap,
}

impl HeightSurface {
    /// The surface of `hf` with flat coordinates `uv` (`None`: the identity map).
    ///
    /// Errors (naming the array) when the heightfield is empty, its values are not `w·h` finite
    /// numbers, or `uv` does not hold `(w+1)·(h+1)` finite pairs.
    pub fn new(hf: &layers::Heightfield, uv: Option<&[[f32; 2]]>) -> Result<Self> {
        let (w, h) = (hf.width, hf.height);
        let n = w
            .checked_mul(h)
            .ok_or_else(|| Error::usage("meso_height: size overflows"))?;
        if n == 0 || hf.values.len() != n {
            return Err(Error::usage(format!(
                "meso_height: expected {w} × {h} = {n} > 0 values, found {}",
                hf.values.len()
            )));
        }
        if let Some(k) = hf.values.iter().position(|x| !x.is_finite()) {
            return Err(Error::usage(format!(
                "meso_height: value {k} is not finite (spec §9.5)"
            )));
        }
        let flat = match uv {
            None => FlatMap::Identity,
            Some(uv) => {
                let m = (w + 1) * (h + 1);
                if uv.len() != m {
                    return Err(Error::usage(format!(
                        "meso_uv: expected ({w}+1)·({h}+1) = {m} vertices for the heightfield's \
                         mesh, found {}",
                        uv.len()
                    )));
                }
                if let Some(k) = uv
                    .iter()
                    .position(|p| !(p[0].is_finite() && p[1].is_finite()))
                {
                    return Err(Error::usage(format!("meso_uv: vertex {k} is not finite")));
                }
                FlatMap::PerVertex(
                    uv.iter()
                        .map(|p| [f64::from(p[0]), f64::from(p[1])])
                        .collect(),
                )
            }
        };
        let get = |i: usize, j: usize| f64::from(hf.values[(j % h) * w + (i % w)]);
        let mut cells = Vec::with_capacity(n);
        let mut range = Vec::with_capacity(n);
        for j in 0..h {
            for i in 0..w {
                let c = [get(i, j), get(i + 1, j), get(i, j + 1), get(i + 1, j + 1)];
                cells.push(c);
                range.push((
                    c.iter().copied().fold(f64::INFINITY, f64::min),
                    c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                ));
            }
        }
        let mut levels = vec![Level { w, h, range }];
        while let Some(prev) = levels.last().filter(|l| l.w > 1 || l.h > 1) {
            let (nw, nh) = (prev.w.div_ceil(2), prev.h.div_ceil(2));
            let mut range = vec![(f64::INFINITY, f64::NEG_INFINITY); nw * nh];
            for y in 0..prev.h {
                for x in 0..prev.w {
                    let (lo, hi) = prev.range[y * prev.w + x];
                    let r = &mut range[(y / 2) * nw + x / 2];
                    r.0 = r.0.min(lo);
                    r.1 = r.1.max(hi);
                }
            }
            levels.push(Level {
                w: nw,
                h: nh,
                range,
            });
        }
        Ok(Self {
            w,
            h,
            cells,
            levels,
            flat,
        })
    }

    /// Lowest and highest sample.
    pub fn z_range(&self) -> (f64, f64) {
        self.levels[self.levels.len() - 1].range[0]
    }

    /// Unwrapped flat coordinates of the first hit of the ray `o + t·d`, `t ≥ 0`, `d.z < 0`, or
    /// `None`.
    pub fn first_hit(&self, o: [f64; 3], d: [f64; 3]) -> Option<[f64; 2]> {
        let (t, ci, cj, period, k, s, r) = self.walk(o, d)?;
        Some(self.flat_coords(o, d, t, ci, cj, period, k, s, r))
    }

    /// The same by testing every cell the ray crosses over its height range, without the
    /// hierarchy or the walk (the hierarchy must not change results).
    #[cfg(test)]
    fn first_hit_exhaustive(&self, o: [f64; 3], d: [f64; 3]) -> Option<[f64; 2]> {
        let (zlo, zhi) = self.z_range();
        let pad = 1e-9 * (1.0 + zlo.abs().max(zhi.abs()));
        let (ta, tb) = ((zhi + pad - o[2]) / d[2], (zlo - pad - o[2]) / d[2]);
        let (t0, t1) = (ta.max(0.0), tb);
        let (gw, gh) = (self.w as f64, self.h as f64);
        let og = [o[0] * gw - 0.5, o[1] * gh - 0.5, o[2]];
        let dg = [d[0] * gw, d[1] * gh, d[2]];
        let pa = [og[0] + dg[0] * t0, og[1] + dg[1] * t0];
        let pb = [og[0] + dg[0] * t1, og[1] + dg[1] * t1];
        let (x0, x1) = (
            pa[0].min(pb[0]).floor() - 1.0,
            pa[0].max(pb[0]).floor() + 1.0,
        );
        let (y0, y1) = (
            pa[1].min(pb[1]).floor() - 1.0,
            pa[1].max(pb[1]).floor() + 1.0,
        );
        let mut best: Option<Found> = None;
        let mut cy = y0;
        while cy <= y1 {
            let mut cx = x0;
            while cx <= x1 {
                let (lx, bx) = wrap_axis(cx, self.w);
                let (ly, by) = wrap_axis(cy, self.h);
                let corners = self.cells[ly * self.w + lx];
                for k in 0..2 {
                    if let Some((t, s, r)) = triangle_hit(corners, k, cx, cy, og, dg)
                        && t >= t0
                        && best.is_none_or(|b| t < b.0)
                    {
                        best = Some((t, lx, ly, [bx / gw, by / gh], k, s, r));
                    }
                }
                cx += 1.0;
            }
            cy += 1.0;
        }
        let (t, ci, cj, period, k, s, r) = best?;
        Some(self.flat_coords(o, d, t, ci, cj, period, k, s, r))
    }

    #[allow(clippy::too_many_arguments)]
    fn flat_coords(
        &self,
        o: [f64; 3],
        d: [f64; 3],
        t: f64,
        ci: usize,
        cj: usize,
        period: [f64; 2],
        k: u32,
        s: f64,
        r: f64,
    ) -> [f64; 2] {
        match &self.flat {
            FlatMap::Identity => [o[0] + d[0] * t, o[1] + d[1] * t],
            FlatMap::PerVertex(uv) => {
                let (s, r) = (s.clamp(0.0, 1.0), r.clamp(0.0, 1.0));
                let v = |i: usize, j: usize| uv[j * (self.w + 1) + i];
                let (a, c) = (v(ci, cj), v(ci + 1, cj + 1));
                let (b, wa, wb, wc) = if k == 0 {
                    (v(ci + 1, cj), 1.0 - s, (s - r).max(0.0), r)
                } else {
                    (v(ci, cj + 1), 1.0 - r, (r - s).max(0.0), s)
                };
                [
                    a[0] * wa + b[0] * wb + c[0] * wc + period[0],
                    a[1] * wa + b[1] * wb + c[1] * wc + period[1],
                ]
            }
        }
    }

    /// The first cell hit along the ray: `(t, local cell, period offset, triangle, s, r)`.
    fn walk(&self, o: [f64; 3], d: [f64; 3]) -> Option<Found> {
        let top = self.levels.len() - 1;
        let (zlo, zhi) = self.levels[top].range[0];
        // The slab is padded: a hit on a face at exactly the lowest (or highest) height lies at
        // the slab's end up to rounding and must not be cut off.
        let pad = 1e-9 * (1.0 + zlo.abs().max(zhi.abs()));
        if d[2] >= 0.0 {
            return None;
        }
        let (ta, tb) = ((zhi + pad - o[2]) / d[2], (zlo - pad - o[2]) / d[2]);
        let t_min = 0.0;
        let (mut t, t_end) = (ta.max(t_min), tb);
        if t > t_end {
            return None;
        }
        let (nw, nh) = (self.w, self.h);
        let (w, h) = (nw as f64, nh as f64);
        // grid space: texel centre (i, j) at integer (i, j); t is unchanged by this affine map
        let o = [o[0] * w - 0.5, o[1] * h - 0.5, o[2]];
        let d = [d[0] * w, d[1] * h, d[2]];
        let mut level = top;
        loop {
            let p = [o[0] + d[0] * t, o[1] + d[1] * t];
            let cx = floor_biased(p[0], d[0]);
            let cy = floor_biased(p[1], d[1]);
            let lv = &self.levels[level];
            let (lx, basex) = wrap_axis(cx, nw);
            let (ly, basey) = wrap_axis(cy, nh);
            let (bx, x0, x1) = block(lx, basex, nw, level);
            let (by, y0, y1) = block(ly, basey, nh, level);
            let exit = |o: f64, d: f64, lo: f64, hi: f64| {
                if d > 0.0 {
                    (hi - o) / d
                } else if d < 0.0 {
                    (lo - o) / d
                } else {
                    f64::INFINITY
                }
            };
            let mut t_exit = exit(o[0], d[0], x0, x1)
                .min(exit(o[1], d[1], y0, y1))
                .min(t_end);
            if t_exit <= t {
                t_exit = t.next_up();
            }
            let (za, zb) = (o[2] + d[2] * t, o[2] + d[2] * t_exit);
            let (rlo, rhi) = (za.min(zb), za.max(zb));
            let (blo, bhi) = lv.range[by * lv.w + bx];
            let margin = 1e-12 * (1.0 + bhi.abs());
            if rlo <= bhi + margin && rhi >= blo - margin {
                if level > 0 {
                    level -= 1;
                    continue;
                }
                let t_lo = if t <= t_min {
                    t_min
                } else {
                    t - 1e-12 * t.abs().max(1.0)
                };
                let corners = self.cells[ly * nw + lx];
                if let Some((th, k, s, r)) = cell_hit(corners, cx, cy, o, d, t, t_lo, t_exit) {
                    return Some((th, lx, ly, [basex / w, basey / h], k, s, r));
                }
            }
            if t_exit >= t_end {
                return None;
            }
            t = t_exit;
            if level < top {
                level += 1;
            }
        }
    }
}

/// The two triangles of a cell at unwrapped grid position `(cx, cy)` against the grid-space ray
/// `o + t·d`, `t ∈ [t_lo, t1]`, `t0` the ray's entry into the cell: `(t, triangle, s, r)` of the
/// nearer.
#[inline]
#[allow(clippy::too_many_arguments)]
fn cell_hit(
    corners: [f64; 4],
    cx: f64,
    cy: f64,
    o: [f64; 3],
    d: [f64; 3],
    t0: f64,
    t_lo: f64,
    t1: f64,
) -> Option<(f64, u32, f64, f64)> {
    const EPS: f64 = 1e-10;
    let [h00, h10, h01, h11] = corners;
    let (s0, r0, z0) = (
        o[0] + d[0] * t0 - cx,
        o[1] + d[1] * t0 - cy,
        o[2] + d[2] * t0,
    );
    let mut best: Option<(f64, u32, f64, f64)> = None;
    for (k, gx, gy) in [(0u32, h10 - h00, h11 - h10), (1u32, h11 - h01, h01 - h00)] {
        // the plane z = h00 + gx·s + gy·r
        let den = d[2] - gx * d[0] - gy * d[1];
        if den == 0.0 {
            continue;
        }
        let dt = (h00 + gx * s0 + gy * r0 - z0) / den;
        let t = t0 + dt;
        if t < t_lo || t > t1 {
            continue;
        }
        let (s, r) = (s0 + d[0] * dt, r0 + d[1] * dt);
        let inside = if k == 0 { s >= r - EPS } else { s <= r + EPS };
        if inside && best.is_none_or(|b| t < b.0) {
            best = Some((t, k, s, r));
        }
    }
    best
}

#[cfg(test)]
/// Triangle `k` of a cell against the grid-space ray, with no hierarchy and no walk: `(t, s, r)`
/// when the ray meets it inside the triangle (edges included, up to `1e-10`).
fn triangle_hit(
    corners: [f64; 4],
    k: u32,
    cx: f64,
    cy: f64,
    o: [f64; 3],
    d: [f64; 3],
) -> Option<(f64, f64, f64)> {
    const EPS: f64 = 1e-10;
    let [h00, h10, h01, h11] = corners;
    let (gx, gy) = if k == 0 {
        (h10 - h00, h11 - h10)
    } else {
        (h11 - h01, h01 - h00)
    };
    let (s0, r0) = (o[0] - cx, o[1] - cy);
    let den = d[2] - gx * d[0] - gy * d[1];
    if den == 0.0 {
        return None;
    }
    let t = (h00 + gx * s0 + gy * r0 - o[2]) / den;
    let (s, r) = (s0 + d[0] * t, r0 + d[1] * t);
    let in_cell = (-EPS..=1.0 + EPS).contains(&s) && (-EPS..=1.0 + EPS).contains(&r);
    let in_tri = if k == 0 { s >= r - EPS } else { s <= r + EPS };
    (in_cell && in_tri).then_some((t, s, r))
}

/// `⌊p⌋`, nudged along the ray's direction so that a point on a cell border lies in the cell the
/// ray enters.
#[inline]
fn floor_biased(p: f64, d: f64) -> f64 {
    let bias = 1e-9 * p.abs().max(1.0);
    if d > 0.0 {
        (p + bias).floor()
    } else if d < 0.0 {
        (p - bias).floor()
    } else {
        p.floor()
    }
}

/// Unwrapped cell `c` of a periodic axis of `n` cells as its local index and the unwrapped index
/// of local cell 0 of its period.
#[inline]
fn wrap_axis(c: f64, n: usize) -> (usize, f64) {
    let n_f = n as f64;
    let mut period = (c / n_f).floor();
    let mut local = c - period * n_f;
    if local < 0.0 {
        local += n_f;
        period -= 1.0;
    } else if local >= n_f {
        local -= n_f;
        period += 1.0;
    }
    ((local as usize).min(n - 1), period * n_f)
}

/// The level-`level` block holding local cell `local`: its index and unwrapped cell range.
#[inline]
fn block(local: usize, base: f64, n: usize, level: usize) -> (usize, f64, f64) {
    let b = local >> level;
    let start = (b << level) as f64 + base;
    let end = (((b + 1) << level).min(n)) as f64 + base;
    (b, start, end)
}

/// The reference grid of a cast and its rounding (steps 3 and 6 of the [module](self) text).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CastGrid {
    /// Reference width `W`.
    pub width: usize,
    /// Reference height `H`.
    pub height: usize,
    /// Rays per texel axis `k` (`1..=MAX_RAYS`).
    pub rays: u32,
    /// The reference plane `z_r` (`mesostructure.reference_plane`, 0 by default).
    pub reference_z: f64,
    /// Rounding steps per unit along `u` and `v` (`G·Wf`, `G·Hf`).
    pub steps: [f64; 2],
}

impl CastGrid {
    /// The grid of level `level` of `meta`, `k` rays per axis, [`GRID_STEPS`] per flat texel.
    pub fn for_level(meta: &crate::Metadata, level: u64, rays: u32) -> Self {
        Self::for_level_steps(meta, level, rays, GRID_STEPS)
    }

    /// The grid of level `level` of `meta`, `k` rays per axis, `g` rounding steps per flat
    /// texel (annex VC.2, step 6).
    pub fn for_level_steps(meta: &crate::Metadata, level: u64, rays: u32, g: u32) -> Self {
        let ls = |n: u64| layers::level_size(n, level);
        Self {
            width: ls(meta.reference.width) as usize,
            height: ls(meta.reference.height) as usize,
            rays,
            reference_z: meta
                .mesostructure
                .as_ref()
                .and_then(|m| m.reference_plane)
                .unwrap_or(0.0),
            steps: [
                (u64::from(g) * ls(meta.flat.width)) as f64,
                (u64::from(g) * ls(meta.flat.height)) as f64,
            ],
        }
    }

    fn check(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 || !(1..=MAX_RAYS).contains(&self.rays) {
            return Err(Error::usage(format!(
                "VDIM cast: a {} × {} grid with {} rays per axis (expected a non-empty grid, \
                 1 to {MAX_RAYS} rays)",
                self.width, self.height, self.rays
            )));
        }
        if !self.reference_z.is_finite() || !self.steps.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(Error::usage(
                "VDIM cast: reference plane or steps not finite",
            ));
        }
        Ok(())
    }
}

/// Step 3–5: the mean unwrapped flat coordinates seen through every texel of `grid` from `view`
/// (`θ < 90°`), `[H, W]`, row 0 first.
pub fn cast_map(surface: &CastSurface, view: Direction, grid: &CastGrid) -> Result<Vec<[f64; 2]>> {
    grid.check()?;
    if !(view.theta.is_finite() && view.phi.is_finite() && (0.0..90.0).contains(&view.theta)) {
        return Err(Error::usage(format!(
            "VDIM cast: view θ = {} (expected 0 ≤ θ < 90)",
            view.theta
        )));
    }
    let v = view.to_vector();
    let (w, h, k) = (grid.width, grid.height, grid.rays as usize);
    let z_ref = grid.reference_z;
    let z_start = surface.z_range().1.max(z_ref) + 1e-3;
    let dir = [-v[0], -v[1], -v[2]];
    let rows: Vec<Vec<[f64; 2]>> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut row = Vec::with_capacity(w);
            for i in 0..w {
                let (mut sum, mut hits) = ([0.0f64; 2], 0usize);
                for b in 0..k {
                    for a in 0..k {
                        let x = (i as f64 + (a as f64 + 0.5) / k as f64) / w as f64;
                        let y = (j as f64 + (b as f64 + 0.5) / k as f64) / h as f64;
                        let s = (z_start - z_ref) / v[2];
                        let o = [x + v[0] * s, y + v[1] * s, z_start];
                        if let Some(p) = surface.first_hit(o, dir) {
                            sum[0] += p[0];
                            sum[1] += p[1];
                            hits += 1;
                        }
                    }
                }
                row.push(if hits == 0 {
                    [(i as f64 + 0.5) / w as f64, (j as f64 + 0.5) / h as f64]
                } else {
                    [sum[0] / hits as f64, sum[1] / hits as f64]
                });
            }
            row
        })
        .collect();
    Ok(rows.into_iter().flatten().collect())
}

/// Step 6 for one axis: `d` clamped to `[−4, 4]` and rounded to the nearest multiple of
/// `1/steps` (halves away from zero).
pub fn round_to_grid(d: f64, steps: f64) -> f64 {
    (d.clamp(-4.0, 4.0) * steps).round() / steps
}

/// The offsets `Δ_v` of one view (`[H, W, 2]` as `f32`, on the grid) from the zenith map
/// `zenith` (= [`cast_map`] of `θ = 0`). The zenith view itself gives zeros.
pub fn cast_offsets(
    surface: &CastSurface,
    view: Direction,
    zenith: &[[f64; 2]],
    grid: &CastGrid,
) -> Result<Vec<f32>> {
    let map = cast_map(surface, view, grid)?;
    if zenith.len() != map.len() {
        return Err(Error::usage(format!(
            "VDIM cast: zenith map of {} texels for a grid of {}",
            zenith.len(),
            map.len()
        )));
    }
    Ok(map
        .iter()
        .zip(zenith)
        .flat_map(|(p, z)| {
            [
                round_to_grid(p[0] - z[0], grid.steps[0]) as f32,
                round_to_grid(p[1] - z[1], grid.steps[1]) as f32,
            ]
        })
        .collect())
}

/// `R(i, j)`: the zenith map wrapped to `[0, 1)` per axis (`vdim_ref`, §9.3), as `f32`.
pub fn reference_from_zenith(zenith: &[[f64; 2]]) -> Vec<f32> {
    let wrap = |x: f64| {
        let y = x - x.floor();
        if y >= 1.0 { 0.0 } else { y }
    };
    zenith
        .iter()
        .flat_map(|p| [wrap(p[0]) as f32, wrap(p[1]) as f32])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sines(w: usize, h: usize, amp: f64) -> layers::Heightfield {
        let mut values = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                let (x, y) = ((i as f64 + 0.5) / w as f64, (j as f64 + 0.5) / h as f64);
                let z = amp
                    * (0.5
                        + 0.3 * (std::f64::consts::TAU * (2.0 * x + y)).sin()
                        + 0.2 * (std::f64::consts::TAU * 3.0 * y).cos()
                        + 0.15 * (std::f64::consts::TAU * (5.0 * x - 2.0 * y)).sin());
                values.push(z as f32);
            }
        }
        layers::Heightfield {
            width: w,
            height: h,
            values,
        }
    }

    /// `rays` rays per view of `views` (θ, φ) through the unit square: the accelerated and the
    /// exhaustive search hit the same flat coordinates; the number of rays compared.
    fn hits_agree(s: &CastSurface, views: &[(f64, f64)], rays: usize, always: &str) -> usize {
        let mut n = 0;
        for view in views {
            let v = Direction::new(view.0, view.1).to_vector();
            let dir = [-v[0], -v[1], -v[2]];
            for q in 0..rays {
                let (x, y) = (q as f64 * 0.6180339 % 1.0, q as f64 * 0.4142135 % 1.0);
                let o = [x + v[0] * 1.0 / v[2], y + v[1] * 1.0 / v[2], 1.0];
                let (a, b) = (s.first_hit(o, dir), s.first_hit_exhaustive(o, dir));
                let (a, b) = (a.expect(always), b.unwrap());
                assert!(
                    (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
                    "{view:?} ray {q}: {a:?} vs {b:?}"
                );
                n += 1;
            }
        }
        n
    }

    #[test]
    fn the_hierarchy_does_not_change_the_hits() {
        let hf = sines(13, 10, 0.2);
        let uv: Vec<[f32; 2]> = (0..=10)
            .flat_map(|j| {
                (0..=13).map(move |i| {
                    let (x, y) = ((i as f32 + 0.5) / 13.0, (j as f32 + 0.5) / 10.0);
                    [x + 0.02 * (6.0 * y).sin(), y + 0.03 * (4.0 * x).cos()]
                })
            })
            .collect();
        for s in [
            CastSurface::new(&hf, None).unwrap(),
            CastSurface::new(&hf, Some(&uv)).unwrap(),
        ] {
            let views = [(30.0, 10.0), (60.0, 200.0), (75.0, 95.0), (85.0, 300.0)];
            assert_eq!(
                hits_agree(&s, &views, 400, "a heightfield is always hit"),
                1600
            );
        }
    }

    /// A periodic sheet over an `n × n` grid, `z = h(x, y)` sheared along `x` by `shear·z`: it
    /// folds over where `shear·∂h/∂x < −1`. Flat coordinates: the unsheared `(x, y)`.
    fn folded_sheet(n: usize, shear: f64, amp: f64) -> layers::Mesh {
        let h = |x: f64, y: f64| {
            amp * (0.5
                + 0.4 * (std::f64::consts::TAU * x).sin()
                + 0.1 * (std::f64::consts::TAU * 2.0 * y).cos())
        };
        let (mut positions, mut uv, mut triangles) = (Vec::new(), Vec::new(), Vec::new());
        for b in 0..=n {
            for a in 0..=n {
                let (x, y) = (a as f64 / n as f64, b as f64 / n as f64);
                let z = h(x, y);
                positions.push([(x + shear * z) as f32, y as f32, z as f32]);
                uv.push([x as f32, y as f32]);
            }
        }
        let v = |a: usize, b: usize| (b * (n + 1) + a) as u32;
        for b in 0..n {
            for a in 0..n {
                triangles.push([v(a, b), v(a + 1, b), v(a + 1, b + 1)]);
                triangles.push([v(a, b), v(a + 1, b + 1), v(a, b + 1)]);
            }
        }
        layers::Mesh {
            positions,
            uv,
            triangles,
        }
    }

    #[test]
    fn the_mesh_hierarchy_does_not_change_the_hits() {
        // shear·amp·0.4·2π ≈ 1.5 > 1: the sheet folds over (some vertical lines cross it 3 times)
        let mesh = folded_sheet(24, 3.0, 0.2);
        for meso_uv in [false, true] {
            let s = CastSurface::mesh(&mesh, meso_uv).unwrap();
            assert!(s.is_mesh());
            let views = [(0.0, 0.0), (30.0, 10.0), (60.0, 200.0), (75.0, 95.0)];
            assert_eq!(
                hits_agree(&s, &views, 300, "the sheet covers the plane"),
                1200
            );
        }
    }

    #[test]
    fn a_flat_mesh_shifts_by_its_height_and_its_periods() {
        // The flat sheet z = 0.125 as a mesh, seen from 45° along +y: the same offsets as the
        // flat heightfield, across the periods its rays cross.
        let mut mesh = folded_sheet(3, 0.0, 0.0);
        for p in &mut mesh.positions {
            p[2] = 0.125;
        }
        let g = CastGrid {
            width: 8,
            height: 8,
            rays: 2,
            reference_z: 0.0,
            steps: [128.0, 128.0],
        };
        for meso_uv in [false, true] {
            let s = CastSurface::mesh(&mesh, meso_uv).unwrap();
            let zen = cast_map(&s, Direction::new(0.0, 0.0), &g).unwrap();
            for (k, p) in zen.iter().enumerate() {
                let (i, j) = (k % 8, k / 8);
                assert!((p[0] - (i as f64 + 0.5) / 8.0).abs() < 1e-12, "{k}: {p:?}");
                assert!((p[1] - (j as f64 + 0.5) / 8.0).abs() < 1e-12, "{k}: {p:?}");
            }
            let off = cast_offsets(&s, Direction::new(45.0, 90.0), &zen, &g).unwrap();
            for o in off.chunks_exact(2) {
                assert_eq!(o[0], 0.0);
                assert_eq!(o[1], 0.125, "z·tan 45° along +y");
            }
            assert_eq!(s.periods_per_ray(Direction::new(0.0, 0.0)), 4);
        }
    }

    #[test]
    fn a_mesh_with_a_gap_leaves_its_rays_out() {
        // One triangle covering half of the period: rays through the other half have no hit,
        // and a texel whose rays all miss takes its own centre (annex VC.2, step 5).
        let mesh = layers::Mesh {
            positions: vec![[0.0, 0.0, 0.1], [1.0, 0.0, 0.1], [1.0, 1.0, 0.1]],
            uv: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
            triangles: vec![[0, 1, 2]],
        };
        let s = CastSurface::mesh(&mesh, true).unwrap();
        let g = CastGrid {
            width: 4,
            height: 4,
            rays: 1,
            reference_z: 0.0,
            steps: [64.0, 64.0],
        };
        let zen = cast_map(&s, Direction::new(0.0, 0.0), &g).unwrap();
        for (k, p) in zen.iter().enumerate() {
            let (i, j) = (k % 4, k / 4);
            assert_eq!(*p, [(i as f64 + 0.5) / 4.0, (j as f64 + 0.5) / 4.0]);
        }
        let bad = layers::Mesh {
            triangles: vec![[0, 1, 3]],
            ..mesh.clone()
        };
        assert!(CastSurface::mesh(&bad, true).is_err(), "index out of range");
        let nan = layers::Mesh {
            positions: vec![[0.0, 0.0, f32::NAN], [1.0, 0.0, 0.1], [1.0, 1.0, 0.1]],
            ..mesh.clone()
        };
        assert!(CastSurface::mesh(&nan, true).is_err(), "not finite");
        let short = layers::Mesh {
            uv: vec![[0.0, 0.0]],
            ..mesh
        };
        assert!(CastSurface::mesh(&short, true).is_err(), "uv count");
    }

    #[test]
    fn the_work_bound_counts_the_periods_a_ray_crosses() {
        // A tall field seen at 80°: its rays cross many periods, and the bound says so.
        let hf = layers::Heightfield {
            width: 2,
            height: 2,
            values: vec![0.0, 10.0, 0.0, 10.0],
        };
        let s = CastSurface::new(&hf, None).unwrap();
        let n = s.periods_per_ray(Direction::new(80.0, 0.0));
        // 10·tan 80° ≈ 56.7 periods along x
        assert_eq!(
            n,
            (57 + 1 + 1) * (1 + 1),
            "⌈56.7 + 1⌉ + 1 along x, ⌈0 + 1⌉ + 1 along y"
        );
        assert_eq!(s.periods_per_ray(Direction::new(0.0, 0.0)), 4);
    }

    #[test]
    fn a_flat_field_shifts_by_its_height() {
        // A flat field at height z is seen from (θ, φ) displaced by z·tan θ·(cos φ, sin φ).
        let hf = layers::Heightfield {
            width: 4,
            height: 4,
            values: vec![0.125; 16],
        };
        let s = CastSurface::new(&hf, None).unwrap();
        let g = CastGrid {
            width: 8,
            height: 8,
            rays: 2,
            reference_z: 0.0,
            steps: [128.0, 128.0],
        };
        let zen = cast_map(&s, Direction::new(0.0, 0.0), &g).unwrap();
        for (k, p) in zen.iter().enumerate() {
            let (i, j) = (k % 8, k / 8);
            assert!((p[0] - (i as f64 + 0.5) / 8.0).abs() < 1e-12, "{k}: {p:?}");
            assert!((p[1] - (j as f64 + 0.5) / 8.0).abs() < 1e-12, "{k}: {p:?}");
        }
        let view = Direction::new(45.0, 90.0);
        let off = cast_offsets(&s, view, &zen, &g).unwrap();
        for o in off.chunks_exact(2) {
            assert_eq!(o[0], 0.0);
            assert_eq!(o[1], 0.125, "z·tan 45° along +y, on the 1/128 grid");
        }
        let zero = cast_offsets(&s, Direction::new(0.0, 0.0), &zen, &g).unwrap();
        assert!(zero.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn rounding_is_onto_the_grid_and_clamped() {
        assert_eq!(round_to_grid(0.0312, 64.0), 2.0 / 64.0);
        assert_eq!(
            round_to_grid(-1.5 / 64.0, 64.0),
            -2.0 / 64.0,
            "halves away from zero"
        );
        assert_eq!(round_to_grid(9.0, 64.0), 4.0);
        assert_eq!(round_to_grid(-9.0, 64.0), -4.0);
    }

    #[test]
    fn bad_input_is_an_error() {
        let bad = layers::Heightfield {
            width: 2,
            height: 2,
            values: vec![0.0, f32::NAN, 0.0, 0.0],
        };
        assert!(CastSurface::new(&bad, None).is_err());
        let short = layers::Heightfield {
            width: 2,
            height: 2,
            values: vec![0.0; 3],
        };
        assert!(CastSurface::new(&short, None).is_err());
        let ok = layers::Heightfield {
            width: 2,
            height: 2,
            values: vec![0.0; 4],
        };
        assert!(
            CastSurface::new(&ok, Some(&[[0.0, 0.0]; 8])).is_err(),
            "needs 9 uvs"
        );
        let s = CastSurface::new(&ok, None).unwrap();
        let mut g = CastGrid {
            width: 2,
            height: 2,
            rays: 0,
            reference_z: 0.0,
            steps: [32.0, 32.0],
        };
        assert!(cast_map(&s, Direction::new(10.0, 0.0), &g).is_err());
        g.rays = 1;
        assert!(cast_map(&s, Direction::new(90.0, 0.0), &g).is_err());
        assert!(cast_map(&s, Direction::new(89.0, 0.0), &g).is_ok());
    }
}
