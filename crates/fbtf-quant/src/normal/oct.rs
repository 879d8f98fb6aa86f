//! Octahedral normal code at 17 bits (`oct17`; Cigolle et al., JCGT 2014), with a cell-centred
//! `362 x 362` grid on the octahedral square: 131,044 codes, `code = row * 362 + col`.
//!
//! The grid is cell-centred (`u = (2 col + 1) / 362 - 1`), so no sample lies on the square's
//! border, where the octahedral fold maps two border points to one direction: no duplicates at
//! the seams. Codes 131,044..131,071 are unused.

use std::sync::OnceLock;

use crate::geom::normalize64;

use super::index::CubeCandidates;

/// Samples per side of the octahedral square.
pub const N: u32 = 362;
/// Number of valid codes.
pub const VALID_CODES: u32 = N * N;

/// The exact decoded direction of a valid code, in `f64`.
pub fn decode64(code: u32) -> [f64; 3] {
    let (row, col) = (code / N, code % N);
    let u = (2 * col + 1) as f64 / N as f64 - 1.0;
    let v = (2 * row + 1) as f64 / N as f64 - 1.0;
    let z = 1.0 - u.abs() - v.abs();
    let (x, y) = if z < 0.0 {
        ((1.0 - v.abs()).copysign(u), (1.0 - u.abs()).copysign(v))
    } else {
        (u, v)
    };
    normalize64([x, y, z])
}

/// All decoded normals in `f64` (the exact directions the encoders compare against).
pub fn table64() -> &'static [[f64; 3]] {
    static T: OnceLock<Vec<[f64; 3]>> = OnceLock::new();
    T.get_or_init(|| (0..VALID_CODES).map(decode64).collect())
}

/// All decoded normals, indexed by code.
pub fn table() -> &'static [[f32; 3]] {
    static T: OnceLock<Vec<[f32; 3]>> = OnceLock::new();
    T.get_or_init(|| {
        (0..VALID_CODES)
            .map(|c| {
                let p = decode64(c);
                [p[0] as f32, p[1] as f32, p[2] as f32]
            })
            .collect()
    })
}

/// Whether `code` is valid.
#[inline]
pub fn is_valid(code: u32) -> bool {
    code < VALID_CODES
}

/// Decodes a code (`None` for an unused code) by table lookup (the 1.5 MB table fits a
/// per-core L2 cache; [`decode_computed`] needs no table).
#[inline]
pub fn decode(code: u32) -> Option<[f32; 3]> {
    decode_table(code)
}

/// Decodes by table lookup (the `f64` direction rounded to `f32`).
#[inline]
pub fn decode_table(code: u32) -> Option<[f32; 3]> {
    table().get(code as usize).copied()
}

/// Decodes by computation in `f32` (no table): the same directions to within `f32` rounding.
#[inline]
pub fn decode_computed(code: u32) -> Option<[f32; 3]> {
    if code >= VALID_CODES {
        return None;
    }
    let (row, col) = (code / N, code % N);
    let s = 2.0 / N as f32;
    let u = (col as f32 + 0.5) * s - 1.0;
    let v = (row as f32 + 0.5) * s - 1.0;
    let z = 1.0 - u.abs() - v.abs();
    let t = (-z).max(0.0);
    // Cigolle's fold written without branches: shifts x, y towards the axes by the excess.
    let x = u - t.copysign(u);
    let y = v - t.copysign(v);
    let inv = 1.0 / (x * x + y * y + z * z).sqrt();
    Some([x * inv, y * inv, z * inv])
}

/// The continuous octahedral coordinates of a finite non-zero direction, in `[-1, 1]^2`.
#[inline]
fn oct_coords(n: [f32; 3]) -> (f32, f32) {
    let l1 = n[0].abs() + n[1].abs() + n[2].abs();
    let (px, py) = (n[0] / l1, n[1] / l1);
    if n[2] < 0.0 {
        ((1.0 - py.abs()).copysign(px), (1.0 - px.abs()).copysign(py))
    } else {
        (px, py)
    }
}

/// "Precise" encoder (Cigolle et al.): of the four grid samples around the direction's
/// octahedral coordinates, the one whose decoded direction is nearest.
///
/// `n` must be finite and non-zero (see [`crate::prepare_normal`]).
#[inline]
pub fn encode_precise(n: [f32; 3]) -> u32 {
    let t = table64();
    let (u, v) = oct_coords(n);
    let h = N as f32 * 0.5;
    let base = |w: f32| (((w + 1.0) * h - 0.5).max(0.0) as u32).min(N - 2);
    let (c0, r0) = (base(u), base(v));
    let q = [n[0] as f64, n[1] as f64, n[2] as f64];
    let mut best = (0u32, f64::NEG_INFINITY);
    for (dr, dc) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        let code = (r0 + dr) * N + c0 + dc;
        let p = t[code as usize];
        let d = p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
        if d > best.1 {
            best = (code, d);
        }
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

/// The continuous octahedral map of `(u, v)` in `[-1, 1]^2`, in `f64`.
fn oct_dir(u: f64, v: f64) -> [f64; 3] {
    let z = 1.0 - u.abs() - v.abs();
    let (x, y) = if z < 0.0 {
        ((1.0 - v.abs()).copysign(u), (1.0 - u.abs()).copysign(v))
    } else {
        (u, v)
    };
    normalize64([x, y, z])
}

/// A proven upper bound (radians) of the error of the precise encoder (and so of the nearest
/// one): the largest angle between a sample and its grid cell. A cell lies in one quadrant of
/// the square (the grid is even); the diagonal `|u| + |v| = 1` may split it in two convex
/// pieces, each mapped by a central projection of one octahedron face, so the farthest point
/// is a corner of a piece: a cell corner or a crossing of the diagonal with a cell edge. The
/// precise encoder always considers the sample of the cell holding the direction.
pub fn error_bound() -> f64 {
    static B: OnceLock<f64> = OnceLock::new();
    *B.get_or_init(compute_error_bound)
}

fn compute_error_bound() -> f64 {
    let n = N as f64;
    let edge = |k: u32| 2.0 * k as f64 / n - 1.0;
    let mut worst = 0.0f64;
    for code in 0..VALID_CODES {
        let (row, col) = (code / N, code % N);
        let s = decode64(code);
        let (u0, u1, v0, v1) = (edge(col), edge(col + 1), edge(row), edge(row + 1));
        let mut pts = vec![(u0, v0), (u1, v0), (u0, v1), (u1, v1)];
        let (su, sv) = (
            if u0 + u1 < 0.0 { -1.0 } else { 1.0 },
            if v0 + v1 < 0.0 { -1.0 } else { 1.0 },
        );
        let (a0, a1) = (u0.abs().min(u1.abs()), u0.abs().max(u1.abs()));
        let (b0, b1) = (v0.abs().min(v1.abs()), v0.abs().max(v1.abs()));
        for a in [a0, a1] {
            let b = 1.0 - a;
            if (b0..=b1).contains(&b) {
                pts.push((su * a, sv * b));
            }
        }
        for b in [b0, b1] {
            let a = 1.0 - b;
            if (a0..=a1).contains(&a) {
                pts.push((su * a, sv * b));
            }
        }
        for (u, v) in pts {
            worst = worst.max(crate::geom::angle64(s, oct_dir(u, v)));
        }
    }
    worst
}

/// A proven upper bound (radians) of the nearest encoder's error, from its candidate table.
pub fn nearest_error_bound() -> f64 {
    candidates().error_bound().min(error_bound())
}
