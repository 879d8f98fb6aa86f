//! Ray casting against periodic heightfields through a min/max mip hierarchy.

use glam::{DVec2, DVec3};

use crate::geom::{Hit, Mesostructure, Ray, wrap01_2};
use crate::heightfield::Heightfield;
use crate::mesh::{clip_slab, floor_biased};

/// How a heightfield hit is mapped to flat space.
#[derive(Clone, Debug, PartialEq)]
pub enum FlatMap {
    /// `(u, v) = (x, y)` of the hit, modulo 1.
    Identity,
    /// Per-vertex flat coordinates of [`Heightfield::to_mesh`] (for example its mean value
    /// parameterization), interpolated linearly over each triangle.
    PerVertex(Vec<DVec2>),
}

#[derive(Clone, Debug)]
struct Level {
    w: usize,
    h: usize,
    /// `(min, max)` of the heights over each block of `2^k × 2^k` cells.
    range: Vec<(f64, f64)>,
}

/// A periodic heightfield prepared for fast ray casting.
///
/// Level 0 of the hierarchy holds, per cell (the square between four neighbouring texel centres),
/// the minimum and maximum of its four corner heights; level `k` holds them for blocks of
/// `2^k × 2^k` cells (the last block of a row or column is smaller when the size is not a power of
/// two), up to one block for the whole tile. A ray is clipped to the height range, then walks the
/// blocks it crosses in order, skipping any block whose height range its own height range over the
/// block misses, descending where they overlap and testing the two triangles of level-0 cells
/// exactly. Coordinates are unwrapped, so rays may cross any number of periods.
#[derive(Clone, Debug)]
pub struct HeightfieldTracer {
    hf: Heightfield,
    /// Corner heights `[h(i,j), h(i+1,j), h(i,j+1), h(i+1,j+1)]` of each cell.
    cells: Vec<[f64; 4]>,
    levels: Vec<Level>,
    flat: FlatMap,
}

impl HeightfieldTracer {
    /// A tracer with the identity flat map.
    pub fn new(hf: Heightfield) -> Self {
        Self::with_flat_map(hf, FlatMap::Identity)
    }

    /// A tracer with a given flat map.
    ///
    /// # Panics
    /// If a per-vertex map does not have `(W+1)·(H+1)` entries.
    pub fn with_flat_map(hf: Heightfield, flat: FlatMap) -> Self {
        let (w, h) = (hf.width(), hf.height());
        if let FlatMap::PerVertex(uv) = &flat {
            assert_eq!(
                uv.len(),
                (w + 1) * (h + 1),
                "one uv per vertex of Heightfield::to_mesh"
            );
        }
        let mut range = Vec::with_capacity(w * h);
        let mut cells = Vec::with_capacity(w * h);
        for j in 0..h as i64 {
            for i in 0..w as i64 {
                let c = [
                    hf.get(i, j),
                    hf.get(i + 1, j),
                    hf.get(i, j + 1),
                    hf.get(i + 1, j + 1),
                ];
                cells.push(c);
                range.push((
                    c.iter().copied().fold(f64::INFINITY, f64::min),
                    c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                ));
            }
        }
        let mut levels = vec![Level { w, h, range }];
        while levels.last().is_some_and(|l| l.w > 1 || l.h > 1) {
            let prev = levels.last().expect("non-empty");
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
        Self {
            hf,
            cells,
            levels,
            flat,
        }
    }

    /// The heightfield.
    pub fn heightfield(&self) -> &Heightfield {
        &self.hf
    }

    /// The flat map.
    pub fn flat_map(&self) -> &FlatMap {
        &self.flat
    }

    /// Exact test of the two triangles of cell `(cx, cy)` (unwrapped grid units) for the grid-space
    /// ray `o + t·d`, `t ∈ [t_lo, t1]`, where `t0` is the ray's entry into the cell; returns
    /// `(t, triangle k, s, r)` of the nearest.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn cell_hit(
        corners: [f64; 4],
        cx: f64,
        cy: f64,
        o: DVec3,
        d: DVec3,
        t0: f64,
        t_lo: f64,
        t1: f64,
    ) -> Option<(f64, u32, f64, f64)> {
        const EPS: f64 = 1e-10;
        let [h00, h10, h01, h11] = corners;
        // local coordinates at t0, relative to the cell corner
        let p = o + d * t0;
        let (s0, r0, z0) = (p.x - cx, p.y - cy, p.z);
        let mut best: Option<(f64, u32, f64, f64)> = None;
        for (k, gx, gy) in [(0u32, h10 - h00, h11 - h10), (1u32, h11 - h01, h01 - h00)] {
            // plane z = h00 + gx·s + gy·r
            let den = d.z - gx * d.x - gy * d.y;
            if den == 0.0 {
                continue;
            }
            let dt = (h00 + gx * s0 + gy * r0 - z0) / den;
            let t = t0 + dt;
            if t < t_lo || t > t1 {
                continue;
            }
            let (s, r) = (s0 + d.x * dt, r0 + d.y * dt);
            let inside = if k == 0 { s >= r - EPS } else { s <= r + EPS };
            if inside && best.is_none_or(|b| t < b.0) {
                best = Some((t, k, s, r));
            }
        }
        best
    }

    #[allow(clippy::too_many_arguments)]
    fn make_hit(
        &self,
        ray: &Ray,
        t: f64,
        ci: usize,
        cj: usize,
        period: DVec2,
        k: u32,
        s: f64,
        r: f64,
    ) -> Hit {
        let (w, h) = (self.hf.width(), self.hf.height());
        let (s, r) = (s.clamp(0.0, 1.0), r.clamp(0.0, 1.0));
        let position = ray.at(t);
        let [h00, h10, h01, h11] = self.cells[cj * w + ci];
        let (gx, gy) = if k == 0 {
            (h10 - h00, h11 - h10)
        } else {
            (h11 - h01, h01 - h00)
        };
        let normal = DVec3::new(-gx * w as f64, -gy * h as f64, 1.0).normalize();
        let uv_unwrapped = match &self.flat {
            FlatMap::Identity => position.truncate(),
            FlatMap::PerVertex(uvs) => {
                let v = |i: usize, j: usize| uvs[j * (w + 1) + i];
                let (a, c) = (v(ci, cj), v(ci + 1, cj + 1));
                let p = if k == 0 {
                    a * (1.0 - s) + v(ci + 1, cj) * (s - r).max(0.0) + c * r
                } else {
                    a * (1.0 - r) + c * s + v(ci, cj + 1) * (r - s).max(0.0)
                };
                p + period
            }
        };
        Hit {
            t,
            position,
            normal,
            face: (2 * (cj * w + ci)) as u32 + k,
            uv: wrap01_2(uv_unwrapped),
            uv_unwrapped,
        }
    }
}

/// The level of the min/max hierarchy a walk starts at (or the top, when lower). Starting at the
/// top costs one descent per level for every ray, although a ray entering the slab overlaps the
/// range of every coarse block; the walk climbs a level after each block it leaves, so a long ray
/// still skips at the coarser levels.
const START_LEVEL: usize = 2;

impl HeightfieldTracer {
    /// The first cell hit along the ray: `(t, local cell, period offset, triangle, s, r)`.
    #[allow(clippy::type_complexity)]
    fn walk(
        &self,
        ray: &Ray,
        t_min: f64,
        t_max: f64,
    ) -> Option<(f64, usize, usize, DVec2, u32, f64, f64)> {
        let top = self.levels.len() - 1;
        let (zlo, zhi) = self.levels[top].range[0];
        // The slab is padded: a hit on a face at exactly the lowest (or highest) height, such as a
        // flat base, lies at the slab's end up to rounding and must not be cut off.
        let pad = 1e-9 * (1.0 + zlo.abs().max(zhi.abs()));
        let (mut t, t_end) = clip_slab(ray, zlo - pad, zhi + pad, t_min, t_max)?;
        let (nw, nh) = (self.hf.width(), self.hf.height());
        let (w, h) = (nw as f64, nh as f64);
        // grid space: texel centre (i, j) at integer (i, j); t is unchanged by this affine map
        let o = DVec3::new(ray.origin.x * w - 0.5, ray.origin.y * h - 0.5, ray.origin.z);
        let d = DVec3::new(ray.dir.x * w, ray.dir.y * h, ray.dir.z);
        // reciprocals once per ray: the loop multiplies
        let (inv_x, inv_y) = (1.0 / d.x, 1.0 / d.y);
        let (inv_w, inv_h) = (1.0 / w, 1.0 / h);
        let mut level = top.min(START_LEVEL);
        loop {
            let p = o + d * t;
            let cx = floor_biased(p.x, d.x);
            let cy = floor_biased(p.y, d.y);
            let lv = &self.levels[level];
            let (lx, basex) = wrap_axis(cx, nw, inv_w);
            let (ly, basey) = wrap_axis(cy, nh, inv_h);
            let (bx, x0, x1) = block(lx, basex, nw, level);
            let (by, y0, y1) = block(ly, basey, nh, level);
            let tx = if d.x > 0.0 {
                (x1 - o.x) * inv_x
            } else if d.x < 0.0 {
                (x0 - o.x) * inv_x
            } else {
                f64::INFINITY
            };
            let ty = if d.y > 0.0 {
                (y1 - o.y) * inv_y
            } else if d.y < 0.0 {
                (y0 - o.y) * inv_y
            } else {
                f64::INFINITY
            };
            let mut t_exit = tx.min(ty).min(t_end);
            if t_exit <= t {
                t_exit = t.next_up();
            }
            let (za, zb) = (o.z + d.z * t, o.z + d.z * t_exit);
            let (rlo, rhi) = (za.min(zb), za.max(zb));
            let (blo, bhi) = lv.range[by * lv.w + bx];
            let margin = 1e-12 * (1.0 + bhi.abs());
            let overlaps = rlo <= bhi + margin && rhi >= blo - margin;
            if overlaps {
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
                if let Some((th, k, s, r)) = Self::cell_hit(corners, cx, cy, o, d, t, t_lo, t_exit)
                {
                    let period = DVec2::new(basex / w, basey / h);
                    return Some((th, lx, ly, period, k, s, r));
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

impl Mesostructure for HeightfieldTracer {
    fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        let (t, ci, cj, period, k, s, r) = self.walk(ray, t_min, t_max)?;
        Some(self.make_hit(ray, t, ci, cj, period, k, s, r))
    }

    /// The walk visits cells in ray order and stops at the first cell with a hit; this skips
    /// building the [`Hit`].
    fn occluded(&self, ray: &Ray, t_min: f64, t_max: f64) -> bool {
        self.walk(ray, t_min, t_max).is_some()
    }

    fn z_range(&self) -> (f64, f64) {
        self.levels[self.levels.len() - 1].range[0]
    }
}

/// Unwrapped cell `c` of a periodic axis of `n` cells as its local index in `0..n` and the
/// unwrapped index of local cell 0 of its period.
#[inline]
fn wrap_axis(c: f64, n: usize, inv_n: f64) -> (usize, f64) {
    let n_f = n as f64;
    // `c · (1/n)` may round across a multiple of n; the correction below takes it back
    let mut period = crate::mesh::floor(c * inv_n);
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

/// The level-`level` block holding local cell `local` of a periodic axis of `n` cells (period
/// starting at unwrapped cell `base`): its index in the level and its unwrapped cell range
/// `[start, end)`.
#[inline]
fn block(local: usize, base: f64, n: usize, level: usize) -> (usize, f64, f64) {
    let b = local >> level;
    let start = (b << level) as f64 + base;
    let end = (((b + 1) << level).min(n)) as f64 + base;
    (b, start, end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_without_libm_equals_floor() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            1.0 - f64::EPSILON,
            -1.0 + f64::EPSILON / 2.0,
            4.0e15 - 0.5,
            -4.0e15 + 0.5,
            4.0e15,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut s = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..100_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            xs.push((s as f64 / u64::MAX as f64 - 0.5) * 2f64.powi((s % 60) as i32));
        }
        for x in xs {
            assert_eq!(crate::mesh::floor(x), x.floor(), "{x:e}");
            assert_eq!(
                crate::mesh::floor(x.next_up()),
                x.next_up().floor(),
                "{x:e}"
            );
        }
        assert!(crate::mesh::floor(f64::NAN).is_nan());
    }

    #[test]
    fn blocks_wrap_and_clip() {
        let b = |c: f64, n: usize, level: usize| {
            let (l, base) = wrap_axis(c, n, 1.0 / n as f64);
            block(l, base, n, level)
        };
        assert_eq!(b(5.0, 12, 0), (5, 5.0, 6.0));
        assert_eq!(b(5.0, 12, 2), (1, 4.0, 8.0));
        assert_eq!(b(11.0, 12, 3), (1, 8.0, 12.0));
        assert_eq!(b(-1.0, 12, 3), (1, -4.0, 0.0));
        assert_eq!(b(25.0, 12, 4), (0, 24.0, 36.0));
        assert_eq!(b(-36.0, 12, 0), (0, -36.0, -35.0));
        assert_eq!(wrap_axis(-1.0, 7, 1.0 / 7.0), (6, -7.0));
        // multiples of n, where c · (1/n) may round to the wrong side
        for n in [3usize, 7, 12, 255] {
            for k in -1000i64..1000 {
                for c in [k as f64 * n as f64, (k as f64 * n as f64).next_down()] {
                    let (l, base) = wrap_axis(c.floor(), n, 1.0 / n as f64);
                    let want = c.floor().rem_euclid(n as f64);
                    assert_eq!((l as f64, base), (want, c.floor() - want), "c {c}, n {n}");
                }
            }
        }
    }
}
