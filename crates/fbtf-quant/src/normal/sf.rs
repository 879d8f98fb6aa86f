//! Spherical Fibonacci point set with 2^17 points (`sf17`; Keinert et al., "Spherical
//! Fibonacci Mapping", ACM TOG 2015). Code `i` in `0..2^17` is the point
//! `z = 1 - (2i + 1) / 2^17`, `phi = 2 pi frac(i (Phi - 1))`, `Phi = (1 + sqrt 5) / 2`:
//! every code is valid.

use std::f64::consts::{PI, TAU};
use std::sync::OnceLock;

use super::index::CubeCandidates;

/// Number of points (and codes).
pub const POINTS: u32 = 1 << 17;

const PHI: f64 = 1.618_033_988_749_895;

/// The exact decoded direction of code `i` (must be below [`POINTS`]), in `f64`.
pub fn decode64(i: u32) -> [f64; 3] {
    let n = POINTS as f64;
    let f = i as f64 * (PHI - 1.0);
    let phi = TAU * (f - f.floor());
    let z = 1.0 - (2.0 * i as f64 + 1.0) / n;
    let s = (1.0 - z * z).max(0.0).sqrt();
    [phi.cos() * s, phi.sin() * s, z]
}

/// All decoded normals in `f64` (the exact directions the encoders compare against).
pub fn table64() -> &'static [[f64; 3]] {
    static T: OnceLock<Vec<[f64; 3]>> = OnceLock::new();
    T.get_or_init(|| (0..POINTS).map(decode64).collect())
}

/// All decoded normals, indexed by code.
pub fn table() -> &'static [[f32; 3]] {
    static T: OnceLock<Vec<[f32; 3]>> = OnceLock::new();
    T.get_or_init(|| {
        (0..POINTS)
            .map(|c| {
                let p = decode64(c);
                [p[0] as f32, p[1] as f32, p[2] as f32]
            })
            .collect()
    })
}

/// Whether `code` is valid (any 17-bit value).
#[inline]
pub fn is_valid(code: u32) -> bool {
    code < POINTS
}

/// Decodes by table (`None` above 17 bits).
#[inline]
pub fn decode(code: u32) -> Option<[f32; 3]> {
    table().get(code as usize).copied()
}

/// Keinert et al.'s fast inverse mapping (their Listing 2, in `f64`): finds the local
/// Fibonacci lattice basis at the direction's `z`, and returns the nearest of the four lattice
/// points around it. Not always the nearest point: see the report.
///
/// `n` must be finite and non-zero (see [`crate::prepare_normal`]).
pub fn encode_fast(n: [f32; 3]) -> u32 {
    let l = ((n[0] as f64).powi(2) + (n[1] as f64).powi(2) + (n[2] as f64).powi(2)).sqrt();
    let p = [n[0] as f64 / l, n[1] as f64 / l, n[2] as f64 / l];
    let np = POINTS as f64;
    let phi = p[1].atan2(p[0]).min(PI);
    let cos_t = p[2];
    let k = ((np * PI * 5f64.sqrt() * (1.0 - cos_t * cos_t)).ln() / (PHI * PHI).ln())
        .floor()
        .max(2.0);
    let fk = PHI.powf(k) / 5f64.sqrt();
    let (f0, f1) = (fk.round(), (fk * PHI).round());
    let dphi = |f: f64| {
        let x = f * (PHI - 1.0);
        TAU * (x - x.round())
    };
    // Columns are the lattice steps (dphi, dz) of index increments f0 and f1.
    let (a, b, c, d) = (dphi(f0), dphi(f1), -2.0 * f0 / np, -2.0 * f1 / np);
    let det = a * d - b * c;
    let (x, y) = (phi, cos_t - (1.0 - 1.0 / np));
    let c0 = ((d * x - b * y) / det).floor();
    let c1 = ((-c * x + a * y) / det).floor();
    let mut best = (u32::MAX, f64::INFINITY);
    for s in 0..4 {
        let i = f0 * (c0 + (s % 2) as f64) + f1 * (c1 + (s / 2) as f64);
        if !(0.0..np).contains(&i) {
            continue;
        }
        let q = decode64(i as u32);
        let dd = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
        if dd < best.1 {
            best = (i as u32, dd);
        }
    }
    if best.0 == u32::MAX {
        // No lattice corner inside the point range (only near the poles): fall back.
        return encode_nearest(n);
    }
    best.0
}

/// Resolution per cube face of the nearest encoder's candidate table.
pub const NEAREST_TABLE_RES: usize = 256;

fn candidates() -> &'static CubeCandidates {
    static C: OnceLock<CubeCandidates> = OnceLock::new();
    C.get_or_init(|| CubeCandidates::build(table64(), NEAREST_TABLE_RES, 0.02))
}

/// Builds the nearest encoder's table now (it is otherwise built on first use).
pub fn warm_up() {
    let _ = candidates();
}

/// Exact nearest encoder through a cube-map candidate table.
///
/// `n` must be finite and non-zero (see [`crate::prepare_normal`]).
#[inline]
pub fn encode_nearest(n: [f32; 3]) -> u32 {
    candidates().nearest(table64(), n)
}

/// Mean candidates per texel of the nearest encoder's table.
pub fn nearest_mean_candidates() -> f64 {
    candidates().mean_candidates()
}

/// A proven upper bound (radians) of the nearest encoder's error: over the candidate table's
/// texels, the angle from the texel centre to its nearest point plus the texel's radius.
pub fn nearest_error_bound() -> f64 {
    candidates().error_bound()
}
