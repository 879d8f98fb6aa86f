//! Tileable heightfields.

use std::f64::consts::TAU;

use glam::{DVec2, DVec3};

use crate::geom::{SplitMix64, wrap_half};
use crate::mesh::TileMesh;

/// One term `amplitude · sin(2π(kx·x + ky·y) + phase)` of a periodic sum of sines.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sine {
    /// Integer frequency along x (periods per tile).
    pub kx: i32,
    /// Integer frequency along y (periods per tile).
    pub ky: i32,
    /// Amplitude in tile widths.
    pub amplitude: f64,
    /// Phase in radians.
    pub phase: f64,
}

/// A smooth round bump `height · cos²(π r / (2·radius))` for `r < radius` (periodic distance).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bump {
    /// Centre in the unit tile.
    pub center: DVec2,
    /// Radius in tile widths (below ½).
    pub radius: f64,
    /// Height at the centre in tile widths.
    pub height: f64,
}

/// A tileable grid of heights, one per texel centre.
///
/// Height `(i, j)` (column `i`, row `j`) sits at `((i+½)/W, (j+½)/H)`; row `j = 0` comes first in
/// [`Heightfield::heights`]. The continuous surface is periodic with period 1 in x and y and is the
/// piecewise-linear interpolant of the heights: each cell between four neighbouring texel centres
/// `(i, j)`, `(i+1, j)`, `(i+1, j+1)`, `(i, j+1)` (indices wrap) is split along its diagonal from
/// `(i, j)` to `(i+1, j+1)` into two triangles. This is exactly the surface of
/// [`Heightfield::to_mesh`], so heightfield and mesh ray casting agree.
#[derive(Clone, Debug, PartialEq)]
pub struct Heightfield {
    width: usize,
    height: usize,
    heights: Vec<f64>,
}

impl Heightfield {
    /// A heightfield from its heights, row `j = 0` first.
    ///
    /// # Panics
    /// If `width` or `height` is zero or `heights.len() != width·height`.
    pub fn new(width: usize, height: usize, heights: Vec<f64>) -> Self {
        assert!(width > 0 && height > 0, "empty heightfield");
        assert_eq!(
            heights.len(),
            width * height,
            "heights must hold width·height values"
        );
        Self {
            width,
            height,
            heights,
        }
    }

    /// Samples `f(x, y)` at the texel centres.
    pub fn from_fn(width: usize, height: usize, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut heights = Vec::with_capacity(width * height);
        for j in 0..height {
            for i in 0..width {
                heights.push(f(
                    (i as f64 + 0.5) / width as f64,
                    (j as f64 + 0.5) / height as f64,
                ));
            }
        }
        Self::new(width, height, heights)
    }

    /// A constant height `z`.
    pub fn flat(width: usize, height: usize, z: f64) -> Self {
        Self::new(width, height, vec![z; width * height])
    }

    /// `offset + Σ amplitude·sin(2π(kx·x + ky·y) + phase)` (periodic for integer frequencies).
    pub fn sines(width: usize, height: usize, offset: f64, terms: &[Sine]) -> Self {
        Self::from_fn(width, height, |x, y| {
            offset
                + terms
                    .iter()
                    .map(|s| {
                        s.amplitude
                            * (TAU * (f64::from(s.kx) * x + f64::from(s.ky) * y) + s.phase).sin()
                    })
                    .sum::<f64>()
        })
    }

    /// A random sum of `n_terms` sines with frequencies up to `max_k`, rescaled to
    /// `[0, max_height]`. Deterministic in `seed`.
    pub fn random_sines(
        width: usize,
        height: usize,
        n_terms: usize,
        max_k: i32,
        max_height: f64,
        seed: u64,
    ) -> Self {
        let mut rng = SplitMix64(seed);
        let terms: Vec<Sine> = (0..n_terms)
            .map(|_| {
                let kx = (rng.next_u64() % (2 * max_k as u64 + 1)) as i32 - max_k;
                let mut ky = (rng.next_u64() % (2 * max_k as u64 + 1)) as i32 - max_k;
                if kx == 0 && ky == 0 {
                    ky = 1;
                }
                let k = f64::from(kx * kx + ky * ky).sqrt();
                Sine {
                    kx,
                    ky,
                    amplitude: rng.range(0.3, 1.0) / k,
                    phase: rng.range(0.0, TAU),
                }
            })
            .collect();
        Self::sines(width, height, 0.0, &terms).normalized(max_height)
    }

    /// `base + Σ bumps` (each a periodic `cos²` bump, see [`Bump`]).
    pub fn bumps(width: usize, height: usize, base: f64, bumps: &[Bump]) -> Self {
        Self::from_fn(width, height, |x, y| {
            base + bumps
                .iter()
                .map(|b| {
                    let d = DVec2::new(wrap_half(x - b.center.x), wrap_half(y - b.center.y));
                    let r = d.length();
                    if r < b.radius {
                        let c = (std::f64::consts::FRAC_PI_2 * r / b.radius).cos();
                        b.height * c * c
                    } else {
                        0.0
                    }
                })
                .sum::<f64>()
        })
    }

    /// Rescaled affinely so that its minimum is 0 and its maximum `max_height` (a constant field
    /// becomes 0).
    pub fn normalized(mut self, max_height: f64) -> Self {
        let (lo, hi) = self.min_max();
        let s = if hi > lo { max_height / (hi - lo) } else { 0.0 };
        for h in &mut self.heights {
            *h = (*h - lo) * s;
        }
        self
    }

    /// Grid width W (columns, x).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Grid height H (rows, y).
    pub fn height(&self) -> usize {
        self.height
    }

    /// The heights, row `j = 0` first.
    pub fn heights(&self) -> &[f64] {
        &self.heights
    }

    /// Lowest and highest height.
    pub fn min_max(&self) -> (f64, f64) {
        self.heights
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &h| {
                (lo.min(h), hi.max(h))
            })
    }

    /// Height of texel `(i, j)`, indices taken modulo the grid size.
    #[inline]
    pub fn get(&self, i: i64, j: i64) -> f64 {
        let i = i.rem_euclid(self.width as i64) as usize;
        let j = j.rem_euclid(self.height as i64) as usize;
        self.heights[j * self.width + i]
    }

    /// The cell and the local coordinates `(s, r) ∈ [0,1]²` of a point: the point is
    /// `(ci + s, cj + r)` in grid units, where grid unit `(i, j)` is texel centre `(i, j)`.
    fn locate(&self, x: f64, y: f64) -> (i64, i64, f64, f64) {
        let gx = x * self.width as f64 - 0.5;
        let gy = y * self.height as f64 - 0.5;
        let (ci, cj) = (gx.floor(), gy.floor());
        (ci as i64, cj as i64, gx - ci, gy - cj)
    }

    /// Height of the continuous (piecewise-linear, periodic) surface at `(x, y)`.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let (ci, cj, s, r) = self.locate(x, y);
        let h00 = self.get(ci, cj);
        let h10 = self.get(ci + 1, cj);
        let h01 = self.get(ci, cj + 1);
        let h11 = self.get(ci + 1, cj + 1);
        if s >= r {
            h00 + (h10 - h00) * s + (h11 - h10) * r
        } else {
            h00 + (h11 - h01) * s + (h01 - h00) * r
        }
    }

    /// Gradient `(∂z/∂x, ∂z/∂y)` of the continuous surface at `(x, y)` (of the triangle there).
    pub fn gradient_at(&self, x: f64, y: f64) -> DVec2 {
        let (ci, cj, s, r) = self.locate(x, y);
        let h00 = self.get(ci, cj);
        let h10 = self.get(ci + 1, cj);
        let h01 = self.get(ci, cj + 1);
        let h11 = self.get(ci + 1, cj + 1);
        let g = if s >= r {
            DVec2::new(h10 - h00, h11 - h10)
        } else {
            DVec2::new(h11 - h01, h01 - h00)
        };
        g * DVec2::new(self.width as f64, self.height as f64)
    }

    /// Unit normal of the continuous surface at `(x, y)` (the geometric normal of the triangle there).
    pub fn normal_at(&self, x: f64, y: f64) -> DVec3 {
        let g = self.gradient_at(x, y);
        DVec3::new(-g.x, -g.y, 1.0).normalize()
    }

    /// Smooth unit normal at texel centre `(i, j)` from central differences.
    pub fn vertex_normal(&self, i: i64, j: i64) -> DVec3 {
        let gx = (self.get(i + 1, j) - self.get(i - 1, j)) * 0.5 * self.width as f64;
        let gy = (self.get(i, j + 1) - self.get(i, j - 1)) * 0.5 * self.height as f64;
        DVec3::new(-gx, -gy, 1.0).normalize()
    }

    /// Smooth unit normal at `(x, y)`: vertex normals interpolated over the triangle, normalized.
    pub fn smooth_normal_at(&self, x: f64, y: f64) -> DVec3 {
        let (ci, cj, s, r) = self.locate(x, y);
        let n00 = self.vertex_normal(ci, cj);
        let n11 = self.vertex_normal(ci + 1, cj + 1);
        let n = if s >= r {
            n00 * (1.0 - s) + self.vertex_normal(ci + 1, cj) * (s - r) + n11 * r
        } else {
            n00 * (1.0 - r) + n11 * s + self.vertex_normal(ci, cj + 1) * (r - s)
        };
        n.normalize()
    }

    /// The surface as a tile mesh with boundary (a disc): `(W+1)·(H+1)` vertices, vertex
    /// `j·(W+1) + i` at texel centre `(i, j)` (for `i = W` or `j = H` the wrapped height, shifted by
    /// one period), so the tile spans `[½/W, 1+½/W] × [½/H, 1+½/H]`. Triangle `2·(j·W + i) + k` of
    /// cell `(i, j)` is `[v(i,j), v(i+1,j), v(i+1,j+1)]` for `k = 0` and `[v(i,j), v(i+1,j+1),
    /// v(i,j+1)]` for `k = 1` (counter-clockwise seen from +z).
    pub fn to_mesh(&self) -> TileMesh {
        let (w, h) = (self.width, self.height);
        let mut positions = Vec::with_capacity((w + 1) * (h + 1));
        for j in 0..=h {
            for i in 0..=w {
                positions.push(DVec3::new(
                    (i as f64 + 0.5) / w as f64,
                    (j as f64 + 0.5) / h as f64,
                    self.get(i as i64, j as i64),
                ));
            }
        }
        let v = |i: usize, j: usize| (j * (w + 1) + i) as u32;
        let mut triangles = Vec::with_capacity(2 * w * h);
        for j in 0..h {
            for i in 0..w {
                triangles.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
                triangles.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
            }
        }
        TileMesh {
            positions,
            triangles,
            corners: [v(0, 0), v(w, 0), v(w, h), v(0, h)],
            origin: DVec2::new(0.5 / w as f64, 0.5 / h as f64),
        }
    }

    /// The mean value parameterization of [`Heightfield::to_mesh`] (see
    /// [`crate::mvc_parameterize`]); use its `uvs` with [`crate::FlatMap::PerVertex`].
    pub fn mvc_uvs(
        &self,
        opts: &crate::MvcOptions,
    ) -> Result<crate::Parameterization, crate::ParamError> {
        crate::mvc_parameterize(&self.to_mesh(), opts)
    }

    /// The identity parameterization `(u, v) = (x, y)` as per-vertex coordinates of
    /// [`Heightfield::to_mesh`].
    pub fn identity_uvs(&self) -> Vec<DVec2> {
        self.to_mesh()
            .positions
            .iter()
            .map(|p| p.truncate())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texel_centres_and_interpolation() {
        let hf = Heightfield::from_fn(4, 2, |x, y| x + 10.0 * y);
        // texel (1, 0) has centre (3/8, 1/4)
        assert_eq!(hf.get(1, 0), 0.375 + 2.5);
        assert_eq!(hf.heights()[4], 0.125 + 7.5, "row j = 1 follows row 0");
        // at texel centres the surface equals the samples
        assert!((hf.height_at(0.375, 0.25) - hf.get(1, 0)).abs() < 1e-12);
        // periodic
        assert!((hf.height_at(1.375, -0.75) - hf.get(1, 0)).abs() < 1e-12);
        // linear between samples inside the grid
        let z = hf.height_at(0.5, 0.25);
        assert!((z - 0.5 - 2.5).abs() < 1e-12, "{z}");
    }

    #[test]
    fn surface_is_continuous_and_normals_match_slopes() {
        let hf = Heightfield::random_sines(16, 12, 6, 3, 0.1, 7);
        let (lo, hi) = hf.min_max();
        assert!(lo.abs() < 1e-12 && (hi - 0.1).abs() < 1e-12);
        let mut rng = SplitMix64(3);
        for _ in 0..500 {
            let (x, y) = (rng.next_f64(), rng.next_f64());
            let e = 1e-7;
            let g = hf.gradient_at(x, y);
            // a finite difference inside the same triangle (almost surely) matches the gradient
            let fd = (hf.height_at(x + e, y) - hf.height_at(x - e, y)) / (2.0 * e);
            assert!(
                (fd - g.x).abs() < 1e-4 * (1.0 + g.x.abs()),
                "{fd} vs {}",
                g.x
            );
            // continuity: tiny moves give tiny changes
            assert!((hf.height_at(x + 1e-9, y + 1e-9) - hf.height_at(x, y)).abs() < 1e-7);
            let n = hf.normal_at(x, y);
            assert!((n.length() - 1.0).abs() < 1e-12 && n.z > 0.0);
            let sn = hf.smooth_normal_at(x, y);
            assert!((sn.length() - 1.0).abs() < 1e-12);
        }
        let flat = Heightfield::flat(4, 4, 0.05);
        assert_eq!(flat.normal_at(0.3, 0.9), DVec3::Z);
    }

    #[test]
    fn mesh_matches_surface() {
        let hf = Heightfield::random_sines(5, 7, 4, 2, 0.1, 1);
        let m = hf.to_mesh();
        assert_eq!(m.triangles.len(), 2 * 5 * 7);
        for (f, tri) in m.triangles.iter().enumerate() {
            let c = tri.iter().map(|&v| m.positions[v as usize]).sum::<DVec3>() / 3.0;
            assert!((hf.height_at(c.x, c.y) - c.z).abs() < 1e-12, "face {f}");
            let n = (m.positions[tri[1] as usize] - m.positions[tri[0] as usize])
                .cross(m.positions[tri[2] as usize] - m.positions[tri[0] as usize])
                .normalize();
            assert!((n - hf.normal_at(c.x, c.y)).length() < 1e-9);
        }
    }

    #[test]
    fn bumps_are_periodic() {
        let b = Bump {
            center: DVec2::new(0.02, 0.5),
            radius: 0.1,
            height: 0.08,
        };
        let hf = Heightfield::bumps(64, 64, 0.01, &[b]);
        // the bump wraps over the x = 0 edge
        assert!(hf.height_at(0.99, 0.5) > 0.05);
        assert!((hf.height_at(0.5, 0.1) - 0.01).abs() < 1e-12);
    }
}
