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

/// Decodes by table (`None` for an unused code).
#[inline]
pub fn decode(code: u32) -> Option<[f32; 3]> {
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
    let t = table();
    let (u, v) = oct_coords(n);
    let h = N as f32 * 0.5;
    let base = |w: f32| (((w + 1.0) * h - 0.5).max(0.0) as u32).min(N - 2);
    let (c0, r0) = (base(u), base(v));
    let mut best = (0u32, f32::NEG_INFINITY);
    for (dr, dc) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        let code = (r0 + dr) * N + c0 + dc;
        let p = t[code as usize];
        let d = p[0] * n[0] + p[1] * n[1] + p[2] * n[2];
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
    C.get_or_init(|| CubeCandidates::build(table(), NEAREST_TABLE_RES, 0.02))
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
    candidates().nearest(table(), n)
}

/// Mean candidates per texel of the nearest encoder's table.
pub fn nearest_mean_candidates() -> f64 {
    candidates().mean_candidates()
}
