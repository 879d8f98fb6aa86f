//! The four procedural materials (after the thesis's data set, §7.1).

use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

use fbtf_meso::{Heightfield, SplitMix64, TileMesh, wrap_half};
use glam::{DVec2, DVec3};

use crate::shade::Phong;

/// Which procedural material.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MaterialKind {
    /// Hollow concentric studs of red plastic on a grey plane (heightfield, two Phong materials).
    Bouton,
    /// Two marble slabs on granite whose edges fold under (a mesh with overhangs, MVC flat space).
    Isba,
    /// A simplified knit: rows of V-shaped loops of yarn (heightfield, diffuse).
    Tricot,
    /// A sponge: a plateau riddled with random pits (heightfield, diffuse).
    Eponge,
}

impl MaterialKind {
    /// All materials, in the thesis's order.
    pub const ALL: [MaterialKind; 4] = [
        MaterialKind::Bouton,
        MaterialKind::Isba,
        MaterialKind::Tricot,
        MaterialKind::Eponge,
    ];

    /// The lower-case name (`bouton`, `isba`, `tricot`, `eponge`).
    pub fn name(self) -> &'static str {
        match self {
            MaterialKind::Bouton => "bouton",
            MaterialKind::Isba => "isba",
            MaterialKind::Tricot => "tricot",
            MaterialKind::Eponge => "eponge",
        }
    }

    /// One line saying what the material is.
    pub fn description(self) -> &'static str {
        match self {
            MaterialKind::Bouton => {
                "hollow concentric studs of red plastic on a grey plane; two homogeneous Phong materials; heightfield"
            }
            MaterialKind::Isba => {
                "two marble slabs on granite, their edges folding under (overhangs); triangle mesh"
            }
            MaterialKind::Tricot => "simplified knit of V-shaped yarn loops; diffuse; heightfield",
            MaterialKind::Eponge => "sponge-like plateau with random pits; diffuse; heightfield",
        }
    }
}

impl fmt::Display for MaterialKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for MaterialKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let low = s.to_ascii_lowercase().replace('é', "e");
        MaterialKind::ALL
            .into_iter()
            .find(|m| m.name() == low)
            .ok_or_else(|| format!("unknown material '{s}' (bouton, isba, tricot, eponge)"))
    }
}

/// The relief of a material: a heightfield or a general tile mesh.
#[derive(Clone, Debug)]
pub enum Geometry {
    /// A tileable heightfield (its surface is [`Heightfield::to_mesh`]).
    Heightfield(Heightfield),
    /// A tile mesh that may fold over.
    Mesh(TileMesh),
}

/// What a surface point looks like: its BRDF, from the material's own surface coordinates.
pub(crate) type Albedo = dyn Fn(DVec2, DVec3, DVec3) -> Phong + Send + Sync;

/// A procedural material: relief, per-vertex smooth normals and surface coordinates, and a BRDF
/// defined on the surface.
pub struct Material {
    /// Which material.
    pub kind: MaterialKind,
    /// The relief.
    pub geometry: Geometry,
    /// The relief as a tile mesh (for a heightfield, [`Heightfield::to_mesh`]).
    pub mesh: TileMesh,
    /// Smooth unit normal per mesh vertex (from the generating function, periodic).
    pub vertex_normals: Vec<DVec3>,
    /// The generating surface coordinates `(s, t)` per mesh vertex (unwrapped): the point of the
    /// material's own definition domain, used by the procedural BRDF.
    pub vertex_params: Vec<DVec2>,
    /// Largest height above the reference plane, in tile widths.
    pub max_height: f64,
    pub(crate) brdf: Box<Albedo>,
}

impl fmt::Debug for Material {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Material")
            .field("kind", &self.kind)
            .field("vertices", &self.mesh.positions.len())
            .field("triangles", &self.mesh.triangles.len())
            .field("max_height", &self.max_height)
            .finish()
    }
}

impl Material {
    /// Builds a material with `res` grid cells per side of its relief (heightfield samples or mesh
    /// grid), deterministic in `seed`.
    pub fn new(kind: MaterialKind, res: usize, seed: u64) -> Self {
        let res = res.max(8);
        match kind {
            MaterialKind::Bouton => bouton(res),
            MaterialKind::Isba => isba(res, seed),
            MaterialKind::Tricot => tricot(res, seed),
            MaterialKind::Eponge => eponge(res, seed),
        }
    }

    /// A flat material at height `z` with a uniform diffuse BRDF (for tests: no parallax, no
    /// masking).
    pub fn flat(res: usize, z: f64) -> Self {
        from_heightfield(
            MaterialKind::Tricot,
            Heightfield::flat(res, res, z),
            |_, _, _| Phong::diffuse([0.5, 0.4, 0.3]),
        )
    }

    /// A heightfield material from any heightfield and a BRDF `f(position (x, y), point, normal)`.
    pub fn from_heightfield_fn(
        hf: Heightfield,
        brdf: impl Fn(DVec2, DVec3, DVec3) -> Phong + Send + Sync + 'static,
    ) -> Self {
        from_heightfield(MaterialKind::Tricot, hf, brdf)
    }

    /// The BRDF at a surface point with surface coordinates `param`, position `p` and shading
    /// normal `n`.
    pub fn brdf_at(&self, param: DVec2, p: DVec3, n: DVec3) -> Phong {
        (self.brdf)(param, p, n)
    }

    /// Whether the relief is a heightfield.
    pub fn heightfield(&self) -> Option<&Heightfield> {
        match &self.geometry {
            Geometry::Heightfield(h) => Some(h),
            Geometry::Mesh(_) => None,
        }
    }
}

fn from_heightfield(
    kind: MaterialKind,
    hf: Heightfield,
    brdf: impl Fn(DVec2, DVec3, DVec3) -> Phong + Send + Sync + 'static,
) -> Material {
    let mesh = hf.to_mesh();
    let (w, h) = (hf.width(), hf.height());
    let mut vertex_normals = Vec::with_capacity(mesh.positions.len());
    for j in 0..=h as i64 {
        for i in 0..=w as i64 {
            vertex_normals.push(hf.vertex_normal(i, j));
        }
    }
    let vertex_params = mesh.positions.iter().map(|p| p.truncate()).collect();
    let max_height = hf.min_max().1;
    Material {
        kind,
        geometry: Geometry::Heightfield(hf),
        mesh,
        vertex_normals,
        vertex_params,
        max_height,
        brdf: Box::new(brdf),
    }
}

/// Periodic distance vector from `c` to `p` in the unit tile.
fn pdiff(p: DVec2, c: DVec2) -> DVec2 {
    DVec2::new(wrap_half(p.x - c.x), wrap_half(p.y - c.y))
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Smooth periodic value noise with `k` cells per tile side.
fn value_noise(p: DVec2, k: u32, seed: u64) -> f64 {
    let kf = f64::from(k);
    let (gx, gy) = (p.x.rem_euclid(1.0) * kf, p.y.rem_euclid(1.0) * kf);
    let (x0, y0) = (gx.floor(), gy.floor());
    let (fx, fy) = (gx - x0, gy - y0);
    let corner = |dx: u32, dy: u32| {
        let ix = (x0 as u32 + dx) % k;
        let iy = (y0 as u32 + dy) % k;
        SplitMix64(seed ^ (u64::from(ix) << 32 | u64::from(iy)).wrapping_mul(0x9E37_79B9_7F4A_7C15))
            .next_f64()
    };
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let a = corner(0, 0) * (1.0 - sx) + corner(1, 0) * sx;
    let b = corner(0, 1) * (1.0 - sx) + corner(1, 1) * sx;
    a * (1.0 - sy) + b * sy
}

fn bouton(res: usize) -> Material {
    // 3×3 studs per tile: an outer ring wall, a hollow, and a smaller concentric inner ring.
    const H: f64 = 0.05;
    const BASE: f64 = 0.004;
    let studs: Vec<DVec2> = (0..9)
        .map(|k| {
            DVec2::new(
                (f64::from(k % 3) + 0.5) / 3.0,
                (f64::from(k / 3) + 0.5) / 3.0,
            )
        })
        .collect();
    let radius = |p: DVec2| {
        studs
            .iter()
            .map(|c| pdiff(p, *c).length())
            .fold(f64::INFINITY, f64::min)
    };
    let e = 0.008;
    let disk = move |r: f64, b: f64| smoothstep(b + e, b - e, r);
    let band = move |r: f64, a: f64, b: f64| smoothstep(a - e, a + e, r) * disk(r, b);
    // a hollow floor at 0.3 H inside an outer ring wall (0.09..0.13) of height H and an inner
    // concentric ring (0.03..0.05) of 0.8 H
    let profile = move |r: f64| {
        BASE + 0.3 * H * disk(r, 0.13)
            + 0.7 * H * band(r, 0.09, 0.13)
            + 0.5 * H * band(r, 0.03, 0.05)
    };
    let hf = Heightfield::from_fn(res, res, move |x, y| profile(radius(DVec2::new(x, y))));
    from_heightfield(MaterialKind::Bouton, hf, move |param, _, _| {
        let r = studs
            .iter()
            .map(|c| pdiff(param, *c).length())
            .fold(f64::INFINITY, f64::min);
        if r < 0.13 + 0.5 * e {
            Phong::new([0.55, 0.04, 0.03], 0.35, 60.0)
        } else {
            Phong::new([0.30, 0.30, 0.32], 0.06, 12.0)
        }
    })
}

fn tricot(res: usize, seed: u64) -> Material {
    // 4 columns × 6 rows of V loops; each loop has two legs, slanted capsules of yarn.
    const H: f64 = 0.05;
    let (nc, nr) = (4.0, 6.0);
    let legs = move |p: DVec2| -> (f64, f64) {
        // returns (height, along-yarn coordinate) of the highest yarn at p
        let g = DVec2::new(p.x.rem_euclid(1.0) * nc, p.y.rem_euclid(1.0) * nr);
        let (cx, cy) = (g.x.floor(), g.y.floor());
        let mut best = (0.0, 0.0);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let o = DVec2::new(cx + f64::from(dx), cy + f64::from(dy));
                for side in [-1.0, 1.0] {
                    // leg from the loop's bottom centre up and out to one side, in cell units
                    let a = o + DVec2::new(0.5, -0.15);
                    let b = o + DVec2::new(0.5 + side * 0.42, 1.15);
                    let ab = b - a;
                    // cells are 1/nc wide and 1/nr high: measure distance in tile units
                    let scale = DVec2::new(1.0 / nc, 1.0 / nr);
                    let (ga, gab) = (a * scale, ab * scale);
                    let gp = g * scale;
                    let t = ((gp - ga).dot(gab) / gab.length_squared()).clamp(0.0, 1.0);
                    let d = (gp - ga - gab * t).length();
                    let r = 0.055;
                    if d < r {
                        let z = H * (1.0 - (d / r).powi(2)).sqrt() * (0.85 + 0.15 * (1.0 - t));
                        if z > best.0 {
                            best = (z, t);
                        }
                    }
                }
            }
        }
        best
    };
    let hf = Heightfield::from_fn(res, res, move |x, y| {
        let (z, t) = legs(DVec2::new(x, y));
        // fibre twist ripple along the yarn
        z * (1.0 - 0.06 * (TAU * 5.0 * t).sin().abs()) + 0.002
    });
    let tint = SplitMix64(seed).range(0.0, 1.0);
    from_heightfield(MaterialKind::Tricot, hf, move |param, p, _| {
        let shade = (p.z / H).clamp(0.0, 1.0);
        let row = (param.y.rem_euclid(1.0) * nr).floor();
        let stripe = if (row as i64) % 3 == 0 { 0.75 } else { 1.0 };
        let v = 0.08 * value_noise(param, 32, seed);
        let k = (0.35 + 0.65 * shade) * stripe;
        Phong::diffuse([
            (0.62 + v + 0.1 * tint) * k,
            (0.16 + v) * k,
            (0.22 + 0.1 * (1.0 - tint)) * k,
        ])
    })
}

fn eponge(res: usize, seed: u64) -> Material {
    const H: f64 = 0.06;
    let mut rng = SplitMix64(seed ^ 0x5EED);
    let pits: Vec<(DVec2, f64)> = (0..70)
        .map(|_| {
            (
                DVec2::new(rng.next_f64(), rng.next_f64()),
                rng.range(0.025, 0.075),
            )
        })
        .collect();
    let depth = move |p: DVec2| {
        let f = pits
            .iter()
            .map(|(c, r)| pdiff(p, *c).length() / r)
            .fold(f64::INFINITY, f64::min);
        smoothstep(0.55, 1.05, f)
    };
    let hf = Heightfield::from_fn(res, res, move |x, y| {
        let p = DVec2::new(x, y);
        H * (0.1 + 0.9 * depth(p)) * (0.9 + 0.1 * value_noise(p, 16, seed))
    });
    from_heightfield(MaterialKind::Eponge, hf, move |param, p, _| {
        let d = (p.z / H).clamp(0.0, 1.0);
        let v = 0.1 * value_noise(param, 48, seed ^ 7);
        let k = 0.3 + 0.7 * d;
        Phong::diffuse([(0.80 + v) * k, (0.62 + v) * k, (0.16 + 0.5 * v) * k])
    })
}

/// The isba slabs: centre, half extents and height.
const SLABS: [(DVec2, DVec2, f64); 2] = [
    (DVec2::new(0.27, 0.5), DVec2::new(0.17, 0.36), 0.045),
    (DVec2::new(0.74, 0.5), DVec2::new(0.18, 0.40), 0.038),
];

fn isba(res: usize, seed: u64) -> Material {
    const E: f64 = 0.018; // edge width
    const FOLD: f64 = 0.7; // outward shift per unit height
    let slab_h = |p: DVec2, k: usize| {
        let (c, half, h) = SLABS[k];
        let d = pdiff(p, c).abs();
        h * smoothstep(half.x + E, half.x - E, d.x) * smoothstep(half.y + E, half.y - E, d.y)
    };
    let surf = move |s: f64, t: f64| -> DVec3 {
        let p = DVec2::new(s, t);
        let mut z = 0.003 + 0.002 * value_noise(p, 24, seed);
        let mut shift = DVec2::ZERO;
        for (k, (c, half, _)) in SLABS.iter().enumerate() {
            let hk = slab_h(p, k);
            let d = pdiff(p, *c) / *half;
            // outward direction, ≈ ±1 near the edges and small in the middle
            let out = DVec2::new(d.x.clamp(-1.0, 1.0).powi(9), d.y.clamp(-1.0, 1.0).powi(9));
            shift += out * (FOLD * hk);
            z += hk;
        }
        DVec3::new(s + shift.x, t + shift.y, z)
    };
    let mesh = TileMesh::from_grid(res, res, surf);
    let eps = 0.25 / res as f64;
    let mut vertex_normals = Vec::with_capacity(mesh.positions.len());
    let mut vertex_params = Vec::with_capacity(mesh.positions.len());
    for b in 0..=res {
        for a in 0..=res {
            let (s, t) = (a as f64 / res as f64, b as f64 / res as f64);
            let ds = surf(s + eps, t) - surf(s - eps, t);
            let dt = surf(s, t + eps) - surf(s, t - eps);
            vertex_normals.push(ds.cross(dt).normalize());
            vertex_params.push(DVec2::new(s, t));
        }
    }
    let max_height = mesh.bounds().1.z;
    Material {
        kind: MaterialKind::Isba,
        geometry: Geometry::Mesh(mesh.clone()),
        mesh,
        vertex_normals,
        vertex_params,
        max_height,
        brdf: Box::new(move |param, _, _| {
            let on = |k: usize| slab_h(param, k) / SLABS[k].2;
            if on(0) > 0.5 {
                // white marble with grey veins
                let q = param * 6.0;
                let vein = (TAU * (q.x + 0.8 * q.y) + 4.0 * value_noise(param, 8, seed))
                    .sin()
                    .abs()
                    .powf(0.25);
                let g = 0.55 + 0.35 * vein;
                Phong::new([g, g, g * 0.97], 0.25, 80.0)
            } else if on(1) > 0.5 {
                // green marble
                let q = param * 5.0;
                let vein = (TAU * (0.7 * q.x - q.y) + 5.0 * value_noise(param, 8, seed ^ 3))
                    .sin()
                    .abs()
                    .powf(0.3);
                Phong::new(
                    [0.10 + 0.25 * vein, 0.30 + 0.3 * vein, 0.18 + 0.2 * vein],
                    0.25,
                    80.0,
                )
            } else {
                // granite: grey with dark and light speckles
                let n = value_noise(param, 96, seed ^ 11);
                let g = if n < 0.25 {
                    0.12
                } else if n > 0.8 {
                    0.62
                } else {
                    0.38
                };
                Phong::new([g, g * 0.98, g * 0.95], 0.08, 20.0)
            }
        }),
    }
}
