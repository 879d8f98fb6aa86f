//! The thesis's cube-based 17-bit normal code (`cube17`, thesis section 9.3).
//!
//! Code layout (17 bits): `header (5) | i (6) | j (6)`, `header = face << 2 | SH << 1 | SV`,
//! faces `+X -X +Y -Y +Z -Z` numbered 0..5 (cube-map order). Headers 24..31 (faces 6 and 7)
//! are unused. The quarter-face table holds, for `i, j in 0..64`,
//! `lut[i*64 + j] = normalize(1, tan(pi (i + 1/2) / 256), tan(pi (j + 1/2) / 256))`,
//! i.e. the cell centres of a 64x64 grid in the warped coordinate `t`, mapped to the face by
//! `tan(pi t / 4)`. Decoding is Algorithm 2 of the thesis.

use std::sync::OnceLock;

use crate::geom::normalize64;

use super::index::{PointIndex, region_candidates};

/// Number of cells per quarter-face side.
pub const K: usize = 64;
/// Number of valid codes: 24 quarter faces x 4096.
pub const VALID_CODES: u32 = 24 * 4096;
/// First unused header value.
pub const FIRST_UNUSED_HEADER: u32 = 24;

/// Resolution (texels per side, linear in face coordinates) of the quarter-face lookup table.
pub const TABLE_RES: usize = 512;

/// The warped sample coordinate of cell `k`: `tan(pi (k + 1/2) / (4 K))`.
fn warp(k: usize) -> f64 {
    (std::f64::consts::PI * (k as f64 + 0.5) / (4.0 * K as f64)).tan()
}

/// The quarter-face table of Algorithm 2 (`xyzLookup`): 4096 unit vectors with `x` the major
/// axis, rounded to `f32`.
pub fn lut() -> &'static [[f32; 3]] {
    static LUT: OnceLock<Vec<[f32; 3]>> = OnceLock::new();
    LUT.get_or_init(|| {
        lut64()
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect()
    })
}

/// The quarter-face table in `f64` (the exact directions the encoders compare against).
pub fn lut64() -> &'static [[f64; 3]] {
    static LUT: OnceLock<Vec<[f64; 3]>> = OnceLock::new();
    LUT.get_or_init(|| {
        let mut v = Vec::with_capacity(K * K);
        for i in 0..K {
            for j in 0..K {
                v.push(normalize64([1.0, warp(i), warp(j)]));
            }
        }
        v
    })
}

/// Whether `code` (17 bits) is a valid `cube17` code.
#[inline]
pub fn is_valid(code: u32) -> bool {
    code < (1 << 17) && (code >> 12) < FIRST_UNUSED_HEADER
}

/// Decodes a valid code with Algorithm 2 (`None` for an unused header or a code over 17 bits).
#[inline]
pub fn decode(code: u32) -> Option<[f32; 3]> {
    if !is_valid(code) {
        return None;
    }
    Some(decode_with(lut(), code))
}

/// Per header: sign-bit masks for the table's `x, y, z` and the permutation of Algorithm 2
/// (output component `k` is table component `perm[k]`). Headers 24..31 are never used.
const HEADERS: [([u32; 3], [usize; 3]); 32] = {
    let mut t = [([0u32; 3], [0usize; 3]); 32];
    let mut h = 0;
    while h < 24 {
        let face = h >> 2;
        let neg = 1u32 << 31;
        let sx = if face & 1 != 0 { neg } else { 0 };
        let sy = if h & 2 != 0 { neg } else { 0 }; // SH: y = -y
        let sz = if h & 1 != 0 { neg } else { 0 }; // SV: z = -z
        // +-X: (x, y, z); +-Y: (z, x, y); +-Z: (z, y, x).
        let perm = match face >> 1 {
            0 => [0, 1, 2],
            1 => [2, 0, 1],
            _ => [2, 1, 0],
        };
        t[h] = ([sx, sy, sz], perm);
        h += 1;
    }
    t
};

/// Algorithm 2 on a valid code, without branches: the symmetries are sign flips and the face
/// a permutation, both read from a 24-entry header table.
#[inline]
pub(crate) fn decode_with(lut: &[[f32; 3]], code: u32) -> [f32; 3] {
    let (signs, perm) = HEADERS[(code >> 12 & 31) as usize];
    let e = lut[(code & 0xFFF) as usize];
    let v = [
        f32::from_bits(e[0].to_bits() ^ signs[0]),
        f32::from_bits(e[1].to_bits() ^ signs[1]),
        f32::from_bits(e[2].to_bits() ^ signs[2]),
    ];
    [v[perm[0]], v[perm[1]], v[perm[2]]]
}

/// The quarter face of a finite non-zero direction: `(header, x, y, z)` with `x = |major|`,
/// `y, z >= 0` the table-space coordinates (the inverse of Algorithm 2's permutations).
#[inline]
fn quarter(n: [f32; 3]) -> (u32, f32, f32, f32) {
    let a = [n[0].abs(), n[1].abs(), n[2].abs()];
    // Ties between axes go to the lower axis; both sides of a tie are equally near.
    // Bitwise `&` (not `&&`): no branches.
    let is_x = (a[0] >= a[1]) & (a[0] >= a[2]);
    let is_y = !is_x & (a[1] >= a[2]);
    // Table-space (x, y, z) per face: X: (n0, n1, n2), Y: (n1, n2, n0), Z: (n2, n1, n0).
    // Selected by index rather than by branches (random directions defeat branch prediction).
    let axis = u32::from(!is_x) + u32::from(!is_x & !is_y);
    let ax = axis as usize;
    let (m, ly, lz) = (n[ax], n[[1, 2, 1][ax]], n[[2, 0, 0][ax]]);
    let face = 2 * axis + u32::from(m < 0.0);
    let header = face << 2 | u32::from(ly < 0.0) << 1 | u32::from(lz < 0.0);
    (header, m.abs(), ly.abs(), lz.abs())
}

/// Direct encoder: computes the cell by inverting the warp (`atan`) and returns the nearest of
/// the 2x2 cell centres around the direction (the nearest code overall; the nearest sample of a
/// direction always lies in its own quarter face, by the mirror symmetries of the sample set).
///
/// The fast path inverts the warp with a polynomial [`atan01`] and compares the four candidates
/// with `f32` dot products; it falls back to [`encode_direct_reference`] (library `atan`,
/// `f64` dot products) where either could change the answer: when a warped coordinate lies
/// within [`ATAN_MARGIN`] cells of a cell boundary, or when the two best `f32` dot products are
/// within their rounding error of each other. The result is always that of
/// [`encode_direct_reference`].
///
/// `n` must be finite and non-zero (see [`crate::prepare_normal`]).
#[inline]
pub fn encode_direct(n: [f32; 3]) -> u32 {
    encode_direct_with(lut(), n)
}

/// Width (in cells of the warped coordinate) of the band around a cell boundary where the fast
/// direct encoder falls back to the reference. The polynomial `atan` and the library's differ by
/// far less (the tests bound the difference at a quarter of this over `[0, 1]`).
pub const ATAN_MARGIN: f32 = 1.0 / 1024.0;

/// Polynomial `atan` on `[0, 1]` (Abramowitz & Stegun 4.4.49, a minimax fit with error
/// below `2e-8` rad), evaluated in `f32`.
#[inline]
pub fn atan01(x: f32) -> f32 {
    // The published coefficients of x^3, x^5, ..., x^17, rounded to f32.
    const C: [f64; 8] = [
        -0.333_331_452_8,
        0.199_935_508_5,
        -0.142_088_994_4,
        0.106_562_639_3,
        -0.075_289_640_0,
        0.042_909_613_8,
        -0.016_165_736_7,
        0.002_866_225_7,
    ];
    let c = C.map(|v| v as f32);
    // Estrin's scheme in x^2 (shorter dependency chains than Horner's rule).
    let x2 = x * x;
    let x4 = x2 * x2;
    let x8 = x4 * x4;
    let p01 = c[0] + c[1] * x2;
    let p23 = c[2] + c[3] * x2;
    let p45 = c[4] + c[5] * x2;
    let p67 = c[6] + c[7] * x2;
    let p = (p01 + p23 * x4) + (p45 + p67 * x4) * x8;
    x + x * x2 * p
}

/// The lower cell index of the 2x2 block along one axis for the warped coordinate `a` (in
/// cells, cell centres at integers), and 1 where `a` is within [`ATAN_MARGIN`] of a boundary
/// that changes the block.
#[inline]
fn block_base(a: f32) -> (usize, u32) {
    // `a` is in [-0.5, 63.5]. `i` is the floor of `a` by rounding `a - 0.5` to an integer with
    // the 1.5 * 2^23 trick (a saturating `as` cast does not vectorize well). Where that rounding
    // is off by one (`a` within 1e-5 of an integer), `f` is within the margin of 0 or 1 and the
    // direction is flagged, except at the ends, where the clamped block is the same anyway.
    const MAGIC: f32 = 12_582_912.0;
    let i = ((a - 0.5 + MAGIC).to_bits() & 0x7F_FFFF) as i32 - 0x40_0000;
    let f = a - i as f32;
    // Blocks start at 0..=62: boundaries at 1..=62 matter, crossing 0 or 63 does not.
    // Sign bits and unsigned range tests in integer arithmetic: bools here become branches.
    let lo = (f - ATAN_MARGIN).to_bits() >> 31 & u32::from(((i - 1) as u32) < 62);
    let hi = (1.0 - ATAN_MARGIN - f).to_bits() >> 31 & u32::from((i as u32) < 62);
    (i.clamp(0, K as i32 - 2) as usize, lo | hi)
}

/// [`encode_direct`] with the `f32` table passed in.
#[inline]
pub(crate) fn encode_direct_with(lut: &[[f32; 3]], n: [f32; 3]) -> u32 {
    let (header, x, y, z) = quarter(n);
    let inv = 1.0 / x;
    let scale = (4 * K) as f32 / std::f32::consts::PI;
    let (i0, ni) = block_base(atan01((y * inv).min(1.0)) * scale - 0.5);
    let (j0, nj) = block_base(atan01((z * inv).min(1.0)) * scale - 0.5);
    let base = i0 * K + j0;
    let dot = |k: usize| {
        let p = lut[base + k];
        p[0] * x + p[1] * y + p[2] * z
    };
    let d = [dot(0), dot(1), dot(K), dot(K + 1)];
    let m = d[0].max(d[1]).max(d[2].max(d[3]));
    // All terms are non-negative, so each f32 dot product is within a relative 4 * 2^-24 of
    // the f64 one against the exact directions (table rounding, three products, two sums):
    // a lead of 2^-20 m, over twice that, cannot be reversed in f64.
    let t = m - m * (1.0 / 1_048_576.0);
    // `d > t` as the sign bit of `t - d` (no NaN here; `d == t` gives +0).
    let above = d.map(|v| ((t - v).to_bits() >> 31) as usize);
    let count = above[0] + above[1] + above[2] + above[3];
    if (ni | nj) != 0 || count != 1 {
        return encode_direct_reference(n);
    }
    let off = above[1] + above[2] * K + above[3] * (K + 1);
    header << 12 | (base + off) as u32
}

/// The reference direct encoder: library `atan` for the cell, `f64` dot products against the
/// exact directions ([`lut64`]) for the 2x2 candidates (ties to the smallest code).
///
/// `n` must be finite and non-zero (see [`crate::prepare_normal`]).
pub fn encode_direct_reference(n: [f32; 3]) -> u32 {
    let lut = lut64();
    let (header, x, y, z) = quarter(n);
    let inv = 1.0 / x;
    let scale = (4 * K) as f32 / std::f32::consts::PI;
    let base = |t: f32| {
        let a = (t * inv).min(1.0).atan() * scale - 0.5;
        (a.max(0.0) as usize).min(K - 2)
    };
    let (i0, j0) = (base(y), base(z));
    let (x, y, z) = (x as f64, y as f64, z as f64);
    let mut best = (0usize, f64::NEG_INFINITY);
    for (di, dj) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        let idx = (i0 + di) * K + j0 + dj;
        let p = lut[idx];
        let d = p[0] * x + p[1] * y + p[2] * z;
        if d > best.1 {
            best = (idx, d);
        }
    }
    header << 12 | best.0 as u32
}

/// The lookup table of the table encoder: a `TABLE_RES x TABLE_RES` grid over the quarter face,
/// linear in the face coordinates `u = y/x`, `v = z/x` (as a cube-map texture would be). An
/// entry below `1 << 31` holds two table indices (bits 0..12 and 12..24; equal when one sample
/// is nearest everywhere in the texel), compared without branches; otherwise bits 0..24 are an
/// offset and bits 24..31 a count into `cands`, the samples that are nearest somewhere in the
/// texel.
pub(crate) struct QuarterTable {
    entries: Vec<u32>,
    cands: Vec<u16>,
}

fn quarter_table() -> &'static QuarterTable {
    static T: OnceLock<QuarterTable> = OnceLock::new();
    T.get_or_init(|| {
        use rayon::prelude::*;
        let index = PointIndex::new(lut64(), 64);
        let r = TABLE_RES as f64;
        let rows: Vec<Vec<Vec<u32>>> = (0..TABLE_RES)
            .into_par_iter()
            .map(|ti| {
                let mut row = Vec::with_capacity(TABLE_RES);
                for tj in 0..TABLE_RES {
                    let (u0, u1) = (ti as f64 / r, (ti + 1) as f64 / r);
                    let (v0, v1) = (tj as f64 / r, (tj + 1) as f64 / r);
                    let d = |u: f64, v: f64| normalize64([1.0, u, v]);
                    let corners = [d(u0, v0), d(u1, v0), d(u0, v1), d(u1, v1)];
                    let centre = d(0.5 * (u0 + u1), 0.5 * (v0 + v1));
                    let mut c = Vec::new();
                    let _ = region_candidates(&index, centre, &corners, 0.03, &mut c);
                    row.push(c);
                }
                row
            })
            .collect();
        let mut entries = Vec::with_capacity(TABLE_RES * TABLE_RES);
        let mut cands = Vec::new();
        for c in rows.into_iter().flatten() {
            if c.len() == 1 {
                entries.push(c[0] | c[0] << 12);
            } else if c.len() == 2 {
                entries.push(c[0] | c[1] << 12);
            } else {
                entries.push(1 << 31 | (c.len() as u32) << 24 | cands.len() as u32);
                cands.extend(c.iter().map(|&k| k as u16));
            }
        }
        QuarterTable { entries, cands }
    })
}

/// Builds the table encoder's lookup table now (it is otherwise built on first use).
pub fn warm_up() {
    let _ = lut();
    let _ = direct_tables();
    let _ = quarter_table();
}

/// Table encoder (the GPU-texture way of thesis section 9.3): one texel fetch in a quarter-face
/// table indexed linearly by the face coordinates, then, in the texels crossed by a boundary
/// between cells, a comparison of the few listed candidates. Returns the nearest code.
///
/// `n` must be finite and non-zero (see [`crate::prepare_normal`]).
#[inline]
pub fn encode_table(n: [f32; 3]) -> u32 {
    encode_table_with(quarter_table(), lut64(), n)
}

/// The tables of the table encoder, fetched once for a loop.
pub(crate) fn tables() -> (&'static QuarterTable, &'static [[f64; 3]]) {
    (quarter_table(), lut64())
}

/// [`encode_table`] with its tables passed in.
#[inline]
pub(crate) fn encode_table_with(t: &QuarterTable, lut: &[[f64; 3]], n: [f32; 3]) -> u32 {
    let (header, x, y, z) = quarter(n);
    let inv = 1.0 / x;
    let r = TABLE_RES as f32;
    let ti = ((y * inv * r) as usize).min(TABLE_RES - 1);
    let tj = ((z * inv * r) as usize).min(TABLE_RES - 1);
    let e = t.entries[ti * TABLE_RES + tj];
    let (x, y, z) = (x as f64, y as f64, z as f64);
    let idx = if e & (1 << 31) == 0 {
        let (a, b) = (e & 0xFFF, e >> 12 & 0xFFF);
        let (pa, pb) = (lut[a as usize], lut[b as usize]);
        let da = pa[0] * x + pa[1] * y + pa[2] * z;
        let db = pb[0] * x + pb[1] * y + pb[2] * z;
        // Ties to the lower index (a < b in two-candidate entries).
        if db > da { b } else { a }
    } else {
        let off = (e & 0xFF_FFFF) as usize;
        let cnt = ((e >> 24) & 0x7F) as usize;
        let mut best = (0u32, f64::NEG_INFINITY);
        for &k in &t.cands[off..off + cnt] {
            let p = lut[k as usize];
            let d = p[0] * x + p[1] * y + p[2] * z;
            if d > best.1 {
                best = (u32::from(k), d);
            }
        }
        best.0
    };
    header << 12 | idx
}

/// Fractions of table texels with two candidates and with more than two (cost figures).
pub fn table_multi_fraction() -> (f64, f64) {
    let t = quarter_table();
    let n = t.entries.len() as f64;
    let two = t
        .entries
        .iter()
        .filter(|&&e| e & (1 << 31) == 0 && e & 0xFFF != e >> 12 & 0xFFF)
        .count();
    let more = t.entries.iter().filter(|&&e| e & (1 << 31) != 0).count();
    (two as f64 / n, more as f64 / n)
}

/// A proven upper bound (radians) of the nearest-code error: the largest angle between a
/// sample and the corners of its grid cell (cells are bounded by great circles, so the farthest
/// point of a cell from its sample is a corner), over all cells. The nearest code is never
/// farther than the sample of the cell holding the direction.
pub fn error_bound() -> f64 {
    static B: OnceLock<f64> = OnceLock::new();
    *B.get_or_init(compute_error_bound)
}

fn compute_error_bound() -> f64 {
    let edge = |k: usize| (std::f64::consts::PI * k as f64 / (4.0 * K as f64)).tan();
    let mut worst = 0.0f64;
    for i in 0..K {
        for j in 0..K {
            let s = normalize64([1.0, warp(i), warp(j)]);
            for (a, b) in [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)] {
                let c = normalize64([1.0, edge(a), edge(b)]);
                worst = worst.max(crate::geom::angle64(s, c));
            }
        }
    }
    worst
}

/// The tables of [`encode_direct_slice`]: the warped coordinates `tan(pi (k + 1/2) / 256)` of
/// the cell centres and, per cell, `1 / |(1, t_i, t_j)|`, both computed in `f64` and rounded
/// to `f32` (16 KiB in all).
fn direct_tables() -> (&'static [f32; K + 1], &'static [f32; K * K]) {
    static T: OnceLock<([f32; K + 1], Box<[f32; K * K]>)> = OnceLock::new();
    let t = T.get_or_init(|| {
        // One entry past the last cell, so that masked indices need no bounds checks.
        let tan = std::array::from_fn(|k| warp(k) as f32);
        let mut r = Box::new([0f32; K * K]);
        for (k, v) in r.iter_mut().enumerate() {
            let (a, b) = (warp(k / K), warp(k % K));
            *v = (1.0 / (1.0 + a * a + b * b).sqrt()) as f32;
        }
        (tan, r)
    });
    (&t.0, &t.1)
}

/// Normals per block of [`encode_direct_slice`].
const BLOCK: usize = 64;

/// [`encode_direct`] over a slice, in blocks: each block is validated by
/// [`crate::prepare_normal`]'s rules, then encoded in branch-free passes (quarter face and
/// polynomial `atan`, which the compiler can vectorize; then the four `f32` dot products),
/// then the few flagged directions: those near a cell boundary take [`encode_direct_reference`],
/// those whose two best `f32` dot products are too close compare the same four candidates in
/// `f64` as the reference does. The codes are always the reference's. Returns
/// the index of the first invalid normal, if any; codes before it are written.
pub(crate) fn encode_direct_slice(normals: &[[f32; 3]], out: &mut [u32]) -> Option<usize> {
    let (tan, rtab) = direct_tables();
    let lut64 = lut64();
    let scale = (4 * K) as f32 / std::f32::consts::PI;
    // Structure of arrays, so that the first pass vectorizes.
    let (mut p0, mut p1, mut p2) = ([1f32; BLOCK], [0f32; BLOCK], [0f32; BLOCK]);
    let (mut xs, mut ys, mut zs) = ([0f32; BLOCK], [0f32; BLOCK], [0f32; BLOCK]);
    let mut hdr = [0u32; BLOCK];
    let mut base = [0u32; BLOCK];
    let mut flag = [0u32; BLOCK];
    let (mut ti, mut tj) = ([[0f32; BLOCK]; 2], [[0f32; BLOCK]; 2]);
    let mut rn = [[0f32; BLOCK]; 4];
    let mut codes = [0u32; BLOCK];
    for (bi, (nb, ob)) in normals.chunks(BLOCK).zip(out.chunks_mut(BLOCK)).enumerate() {
        // The common case, branch-free: every normal finite with its largest component in
        // [1e-18, 1e18] (as integers, the magnitude bits order like the values, and NaN and
        // infinities lie above 1e18), so `prepare` only turns `-0.0` into `+0.0`.
        const LO: u32 = 1e-18f32.to_bits();
        const HI: u32 = 1e18f32.to_bits();
        let mut out_of_range = 0u32;
        for (k, n) in nb.iter().enumerate() {
            let b = n.map(|c| c.to_bits() & 0x7FFF_FFFF);
            let mb = b[0].max(b[1]).max(b[2]);
            out_of_range |= u32::from(mb < LO) | u32::from(mb > HI);
            (p0[k], p1[k], p2[k]) = (n[0] + 0.0, n[1] + 0.0, n[2] + 0.0);
        }
        let mut len = nb.len();
        let mut bad = None;
        if out_of_range != 0 {
            for (k, &n) in nb.iter().enumerate() {
                match super::prepare(n) {
                    Some(p) => (p0[k], p1[k], p2[k]) = (p[0], p[1], p[2]),
                    None => {
                        (len, bad) = (k, Some(bi * BLOCK + k));
                        break;
                    }
                }
            }
        }
        // Whole blocks (the tail past `len` holds earlier, valid directions): straight-line
        // code with selects only, which the compiler vectorizes. As [`quarter`] (inputs
        // carry no `-0.0`, so sign bits are `< 0` tests).
        for k in 0..BLOCK {
            let n = [p0[k], p1[k], p2[k]];
            let a = [n[0].abs(), n[1].abs(), n[2].abs()];
            let is_x = (a[0] >= a[1]) & (a[0] >= a[2]);
            let is_y = !is_x & (a[1] >= a[2]);
            let m = if is_x {
                n[0]
            } else if is_y {
                n[1]
            } else {
                n[2]
            };
            let ly = if is_y { n[2] } else { n[1] };
            let lz = if is_x { n[2] } else { n[0] };
            let axis = u32::from(!is_x) + u32::from(!is_x & !is_y);
            let face = 2 * axis + (m.to_bits() >> 31);
            hdr[k] = face << 2 | (ly.to_bits() >> 31) << 1 | lz.to_bits() >> 31;
            let (x, y, z) = (m.abs(), ly.abs(), lz.abs());
            let inv = 1.0 / x;
            let (u, v) = (y * inv, z * inv);
            let ai = atan01(if u < 1.0 { u } else { 1.0 }) * scale - 0.5;
            let aj = atan01(if v < 1.0 { v } else { 1.0 }) * scale - 0.5;
            let (i0, ni) = block_base(ai);
            let (j0, nj) = block_base(aj);
            (xs[k], ys[k], zs[k]) = (x, y, z);
            base[k] = (i0 * K + j0) as u32;
            flag[k] = (ni | nj) << 1;
        }
        // Gather, per direction, the warped coordinates of the 2x2 block and the four
        // normalization factors (small tables that stay in the first-level cache), then
        // compare in straight-line (vectorizable) code. The direction of cell (i, j) is
        // (1, t_i, t_j) r_ij, so its dot product with (x, y, z) is (x + t_i y + t_j z) r_ij:
        // in f32 within a relative 6 * 2^-24 of the f64 one (rounded t and r, two products,
        // two sums, the product by r), so a lead of 2^-20 m still cannot be reversed.
        for k in 0..BLOCK {
            let b = base[k] as usize;
            let (i, j) = ((b / K) & (K - 1), b % K);
            ti[0][k] = tan[i];
            ti[1][k] = tan[i + 1];
            tj[0][k] = tan[j];
            tj[1][k] = tan[j + 1];
            for (o, c) in rn.iter_mut().zip([0, 1, K, K + 1]) {
                o[k] = rtab[(b + c) & (K * K - 1)];
            }
        }
        for k in 0..BLOCK {
            let (x, y, z) = (xs[k], ys[k], zs[k]);
            let (s0, s1) = (x + ti[0][k] * y, x + ti[1][k] * y);
            let (z0, z1) = (tj[0][k] * z, tj[1][k] * z);
            let d = [
                (s0 + z0) * rn[0][k],
                (s0 + z1) * rn[1][k],
                (s1 + z0) * rn[2][k],
                (s1 + z1) * rn[3][k],
            ];
            // No NaN here: plain comparisons (cheaper than `f32::max`).
            let mx = |a: f32, b: f32| if a > b { a } else { b };
            let m = mx(mx(d[0], d[1]), mx(d[2], d[3]));
            let t = m - m * (1.0 / 1_048_576.0);
            let above = d.map(|v| (t - v).to_bits() >> 31);
            let count = above[0] + above[1] + above[2] + above[3];
            let off = above[1] + above[2] * K as u32 + above[3] * (K as u32 + 1);
            flag[k] |= u32::from(count != 1);
            codes[k] = hdr[k] << 12 | (base[k] + off);
        }
        ob[..len].copy_from_slice(&codes[..len]);
        for k in 0..len {
            if flag[k] > 1 {
                // Near a cell boundary: the block itself may differ from the reference's.
                ob[k] = encode_direct_reference([p0[k], p1[k], p2[k]]);
            } else if flag[k] == 1 {
                // The block is the reference's: compare its four candidates in f64 as the
                // reference does (in this order, strict `>`: ties to the smallest code).
                let (x, y, z) = (xs[k] as f64, ys[k] as f64, zs[k] as f64);
                let b = base[k] as usize;
                let mut best = (b, f64::NEG_INFINITY);
                for idx in [b, b + 1, b + K, b + K + 1] {
                    let p = lut64[idx];
                    let d = p[0] * x + p[1] * y + p[2] * z;
                    if d > best.1 {
                        best = (idx, d);
                    }
                }
                ob[k] = hdr[k] << 12 | best.0 as u32;
            }
        }
        if bad.is_some() {
            return bad;
        }
    }
    None
}
