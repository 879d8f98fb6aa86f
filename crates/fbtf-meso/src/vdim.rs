//! View-dependent indirection maps (VDIM).

use glam::DVec2;
use rayon::prelude::*;

use crate::geom::{Direction, DirectionVec, Mesostructure, Ray, SplitMix64, wrap01_2};

/// Where the rays of one reference texel start, as sub-texel positions in `[0,1)²`.
///
/// The same positions are used for every view (including the zenith view that defines `R`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SubTexel {
    /// `k×k` rays at the centres of a regular `k×k` subdivision of the texel (`k = 1`: the centre).
    Stratified(u32),
    /// `k×k` rays, one uniformly at random in each stratum of a `k×k` subdivision; deterministic in
    /// `seed` and the texel.
    Jittered {
        /// Strata per axis.
        k: u32,
        /// Random seed.
        seed: u64,
    },
}

impl SubTexel {
    /// Number of rays per texel.
    pub fn count(&self) -> usize {
        let k = match *self {
            SubTexel::Stratified(k) | SubTexel::Jittered { k, .. } => k,
        } as usize;
        k * k
    }

    fn positions(&self, i: usize, j: usize, out: &mut Vec<DVec2>) {
        out.clear();
        match *self {
            SubTexel::Stratified(k) => {
                let k = k.max(1);
                for b in 0..k {
                    for a in 0..k {
                        out.push(DVec2::new(
                            (f64::from(a) + 0.5) / f64::from(k),
                            (f64::from(b) + 0.5) / f64::from(k),
                        ));
                    }
                }
            }
            SubTexel::Jittered { k, seed } => {
                let k = k.max(1);
                let mut rng = SplitMix64(
                    seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
                );
                for b in 0..k {
                    for a in 0..k {
                        out.push(DVec2::new(
                            (f64::from(a) + rng.next_f64()) / f64::from(k),
                            (f64::from(b) + rng.next_f64()) / f64::from(k),
                        ));
                    }
                }
            }
        }
    }
}

/// Resolution and sampling of a VDIM.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VdimOptions {
    /// Reference grid width W.
    pub width: usize,
    /// Reference grid height H.
    pub height: usize,
    /// Rays per texel.
    pub samples: SubTexel,
    /// Height of the reference plane the texels lie on. The convention is the sample's base,
    /// `z = 0`; other values serve data registered to another plane.
    pub reference_z: f64,
}

impl VdimOptions {
    /// `width × height` texels with 2×2 stratified rays per texel.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            samples: SubTexel::Stratified(2),
            reference_z: 0.0,
        }
    }
}

/// The unwrapped flat coordinates seen through every reference texel from one view (`VDIM_v`,
/// not split into `R + Δ` and not reduced modulo 1), row `j = 0` first, and the number of rays
/// that hit nothing.
///
/// For each texel, rays along the lines through the sub-texel points of the reference plane
/// (`z = opts.reference_z`, points in the tile `[0,1)²`) are cast from above the mesostructure
/// towards the plane (see [`Ray::from_viewer`]); the unwrapped flat coordinates of the first hits
/// ([`crate::Hit::uv_unwrapped`]: the hit's flat coordinates plus the whole periods between the
/// reference tile and the copy hit) are averaged. Rays that miss are left out of the average; a
/// texel whose rays all miss gets its own centre. `view` must have `θ < 90°`.
pub fn vdim_map(
    surface: &impl Mesostructure,
    view: Direction,
    opts: &VdimOptions,
) -> (Vec<DVec2>, u64) {
    let (w, h) = (opts.width, opts.height);
    let v = view.to_dvec3();
    let z_ref = opts.reference_z;
    let z_start = surface.z_range().1.max(z_ref) + 1e-3;
    let rows: Vec<(Vec<DVec2>, u64)> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut pos = Vec::with_capacity(opts.samples.count());
            let mut uvs = Vec::with_capacity(opts.samples.count());
            let mut row = Vec::with_capacity(w);
            let mut misses = 0;
            for i in 0..w {
                opts.samples.positions(i, j, &mut pos);
                uvs.clear();
                for s in &pos {
                    let x = (i as f64 + s.x) / w as f64;
                    let y = (j as f64 + s.y) / h as f64;
                    let mut ray = Ray::from_viewer(x, y, v, z_start - z_ref);
                    ray.origin.z += z_ref;
                    match surface.intersect(&ray, 0.0, f64::INFINITY) {
                        Some(hit) => uvs.push(hit.uv_unwrapped),
                        None => misses += 1,
                    }
                }
                row.push(if uvs.is_empty() {
                    DVec2::new((i as f64 + 0.5) / w as f64, (j as f64 + 0.5) / h as f64)
                } else {
                    uvs.iter().sum::<DVec2>() / uvs.len() as f64
                });
            }
            (row, misses)
        })
        .collect();
    let misses = rows.iter().map(|r| r.1).sum();
    (rows.into_iter().flat_map(|r| r.0).collect(), misses)
}

/// A VDIM for an explicit list of views, as reference plus offsets (thesis eq. 8.1).
#[derive(Clone, Debug, PartialEq)]
pub struct Vdim {
    /// Reference grid width W.
    pub width: usize,
    /// Reference grid height H.
    pub height: usize,
    /// The views, in the order of [`Vdim::offsets`].
    pub views: Vec<Direction>,
    /// `R(i, j)`: flat coordinates seen from the zenith, `[H, W]` of `(u, v)` in `[0,1)²`.
    pub reference: Vec<[f32; 2]>,
    /// `Δ_v(i, j) = VDIM_v(i, j) − R(i, j)` on unwrapped coordinates (a displacement, not reduced
    /// modulo 1; each axis clamped to `[−4, 4]`), `[V, H, W]`.
    pub offsets: Vec<[f32; 2]>,
    /// Rays that hit nothing (0 for a heightfield or a tile mesh covering the plane).
    pub misses: u64,
}

impl Vdim {
    /// `Δ_v(i, j)` for view index `v`.
    pub fn offset(&self, v: usize, i: usize, j: usize) -> [f32; 2] {
        self.offsets[(v * self.height + j) * self.width + i]
    }

    /// `VDIM_v(i, j) = R(i, j) + Δ_v(i, j)`, wrapped to `[0,1)²`.
    pub fn lookup(&self, v: usize, i: usize, j: usize) -> DVec2 {
        let r = self.reference[j * self.width + i];
        let d = self.offset(v, i, j);
        wrap01_2(DVec2::new(
            f64::from(r[0]) + f64::from(d[0]),
            f64::from(r[1]) + f64::from(d[1]),
        ))
    }
}

fn to_f32(p: DVec2) -> [f32; 2] {
    [p.x as f32, p.y as f32]
}

/// Builds `R` (zenith view, wrapped to `[0,1)²`) and the unwrapped offsets `Δ_v` (the displacement
/// from the zenith's unwrapped flat coordinates to view `v`'s, per texel) for every view of
/// `views` (θ < 90°), in parallel.
pub fn build_vdim(surface: &impl Mesostructure, views: &[Direction], opts: &VdimOptions) -> Vdim {
    let (zenith, mut misses) = vdim_map(surface, Direction::new(0.0, 0.0), opts);
    let reference: Vec<DVec2> = zenith.iter().map(|p| wrap01_2(*p)).collect();
    let mut offsets = Vec::with_capacity(views.len() * reference.len());
    for &view in views {
        if view.theta == 0.0 {
            offsets.extend(std::iter::repeat_n([0.0f32; 2], reference.len()));
            continue;
        }
        let (map, m) = vdim_map(surface, view, opts);
        misses += m;
        offsets.extend(
            map.iter()
                .zip(&zenith)
                .map(|(p, r)| to_f32((*p - *r).clamp(DVec2::splat(-4.0), DVec2::splat(4.0)))),
        );
    }
    Vdim {
        width: opts.width,
        height: opts.height,
        views: views.to_vec(),
        reference: reference.into_iter().map(to_f32).collect(),
        offsets,
        misses,
    }
}

/// The θ×φ grid of views of a [`VdimGrid`] (thesis eq. 8.2, §8.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VdimGridSpec {
    /// Gθ ≥ 2 polar samples `θ_a = a·θ_max/(Gθ−1)`.
    pub n_theta: usize,
    /// Gφ ≥ 1 azimuths `φ_b = b·360°/Gφ`.
    pub n_phi: usize,
    /// θ_max in degrees (below 90°).
    pub theta_max_deg: f64,
}

impl VdimGridSpec {
    /// A grid with the default θ_max of 80°.
    pub fn new(n_theta: usize, n_phi: usize) -> Self {
        Self {
            n_theta,
            n_phi,
            theta_max_deg: 80.0,
        }
    }

    /// θ_a in degrees.
    pub fn theta(&self, a: usize) -> f64 {
        a as f64 * self.theta_max_deg / (self.n_theta - 1) as f64
    }

    /// φ_b in degrees.
    pub fn phi(&self, b: usize) -> f64 {
        b as f64 * 360.0 / self.n_phi as f64
    }

    /// All grid views, `a` major: index `a·Gφ + b`.
    pub fn views(&self) -> Vec<Direction> {
        (0..self.n_theta)
            .flat_map(|a| (0..self.n_phi).map(move |b| Direction::new(self.theta(a), self.phi(b))))
            .collect()
    }
}

/// A VDIM sampled on a θ×φ grid of views as `(d, δx, δy)` per view and texel.
#[derive(Clone, Debug, PartialEq)]
pub struct VdimGrid {
    /// The view grid.
    pub spec: VdimGridSpec,
    /// Reference grid width W.
    pub width: usize,
    /// Reference grid height H.
    pub height: usize,
    /// `R(i, j)`, `[H, W]`.
    pub reference: Vec<[f32; 2]>,
    /// `(d, δx, δy)`, `[Gθ, Gφ, H, W]`: `Δ = d·δ`, `d ≥ 0`, `|δ| = 1`, `δ = (cos φ_b, sin φ_b)`
    /// where `d = 0`.
    pub data: Vec<[f32; 3]>,
}

impl VdimGrid {
    /// Converts a [`Vdim`] whose views are exactly `spec.views()` in order.
    ///
    /// # Panics
    /// If the views do not match the grid.
    pub fn from_vdim(vdim: &Vdim, spec: VdimGridSpec) -> Self {
        let views = spec.views();
        assert_eq!(
            vdim.views.len(),
            views.len(),
            "view count differs from the grid"
        );
        let n = vdim.width * vdim.height;
        let mut data = Vec::with_capacity(views.len() * n);
        for (k, view) in views.iter().enumerate() {
            assert!(
                (vdim.views[k].theta - view.theta).abs() < 1e-9
                    && (view.theta == 0.0 || (vdim.views[k].phi - view.phi).abs() < 1e-9),
                "view {k} is not on the grid"
            );
            let (s, c) = view.phi.to_radians().sin_cos();
            for off in &vdim.offsets[k * n..(k + 1) * n] {
                let (dx, dy) = (f64::from(off[0]), f64::from(off[1]));
                let d = dx.hypot(dy);
                data.push(if d > 0.0 {
                    [d as f32, (dx / d) as f32, (dy / d) as f32]
                } else {
                    [0.0, c as f32, s as f32]
                });
            }
        }
        Self {
            spec,
            width: vdim.width,
            height: vdim.height,
            reference: vdim.reference.clone(),
            data,
        }
    }

    /// `(d, δx, δy)` of grid view `(a, b)` at texel `(i, j)`.
    pub fn sample(&self, a: usize, b: usize, i: usize, j: usize) -> [f32; 3] {
        self.data[((a * self.spec.n_phi + b) * self.height + j) * self.width + i]
    }

    /// The normative interpolation of `Δ` for any view `(θ, φ)` in degrees at texel `(i, j)`.
    ///
    /// θ is clamped to `[0, θ_max]`; with `tθ = θ/θ_max·(Gθ−1)`, `a0 = min(⌊tθ⌋, Gθ−2)`,
    /// `α = tθ − a0`; with `φ` reduced to `[0, 360)`, `tφ = φ/360·Gφ`, `b0 = ⌊tφ⌋ mod Gφ`,
    /// `b1 = (b0+1) mod Gφ`, `β = tφ − ⌊tφ⌋`. `d` and `δ` are each bilinear in `(α, β)` over the
    /// four samples `(a0|a0+1, b0|b1)`; `δ` is then normalized, or replaced by `(cos φ, sin φ)`
    /// where its length is below `1e-6`; the result is `Δ = d·δ`. Computed in `f32`.
    pub fn offset(&self, i: usize, j: usize, theta_deg: f32, phi_deg: f32) -> [f32; 2] {
        let gt = self.spec.n_theta;
        let gp = self.spec.n_phi;
        let tmax = self.spec.theta_max_deg as f32;
        let th = theta_deg.clamp(0.0, tmax);
        let ft = th / tmax * (gt - 1) as f32;
        let a0 = (ft.floor() as usize).min(gt - 2);
        let al = ft - a0 as f32;
        let ph = phi_deg.rem_euclid(360.0);
        let fp = ph / 360.0 * gp as f32;
        let fl = fp.floor();
        let be = fp - fl;
        let b0 = (fl as usize) % gp;
        let b1 = (b0 + 1) % gp;
        let s00 = self.sample(a0, b0, i, j);
        let s01 = self.sample(a0, b1, i, j);
        let s10 = self.sample(a0 + 1, b0, i, j);
        let s11 = self.sample(a0 + 1, b1, i, j);
        let lerp = |k: usize| {
            (1.0 - al) * ((1.0 - be) * s00[k] + be * s01[k])
                + al * ((1.0 - be) * s10[k] + be * s11[k])
        };
        let d = lerp(0);
        let (mut dx, mut dy) = (lerp(1), lerp(2));
        let len = dx.hypot(dy);
        if len < 1e-6 {
            let (s, c) = phi_deg.to_radians().sin_cos();
            (dx, dy) = (c, s);
        } else {
            dx /= len;
            dy /= len;
        }
        [d * dx, d * dy]
    }

    /// `R(i, j) + Δ(θ, φ)` wrapped to `[0,1)²`.
    pub fn lookup(&self, i: usize, j: usize, theta_deg: f32, phi_deg: f32) -> [f32; 2] {
        let r = self.reference[j * self.width + i];
        let d = self.offset(i, j, theta_deg, phi_deg);
        let w = |x: f32| {
            let y = x - x.floor();
            if y >= 1.0 { 0.0 } else { y }
        };
        [w(r[0] + d[0]), w(r[1] + d[1])]
    }
}

/// Builds a [`VdimGrid`] by ray casting every grid view (the zenith once).
pub fn build_vdim_grid(
    surface: &impl Mesostructure,
    spec: VdimGridSpec,
    opts: &VdimOptions,
) -> VdimGrid {
    assert!(
        spec.n_theta >= 2 && spec.n_phi >= 1,
        "grid needs Gθ ≥ 2 and Gφ ≥ 1"
    );
    VdimGrid::from_vdim(&build_vdim(surface, &spec.views(), opts), spec)
}
