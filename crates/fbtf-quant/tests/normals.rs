//! Normal schemes: exhaustive re-encoding, seams, brute-force nearest checks, error bounds and
//! the measured errors against independent expectations.

use fbtf_quant::normal::{cube, oct, sf};
use fbtf_quant::report::{distinct_normals, hard_cases};
use fbtf_quant::rng::SplitMix64;
use fbtf_quant::{Error, NormalEncoder, NormalScheme, angle_deg};
use proptest::prelude::*;
use rayon::prelude::*;

fn f64v(n: [f32; 3]) -> [f64; 3] {
    [n[0] as f64, n[1] as f64, n[2] as f64]
}

fn f32v(n: [f64; 3]) -> [f32; 3] {
    [n[0] as f32, n[1] as f32, n[2] as f32]
}

/// The `f32` input an encoder sees for `p`, as an `f64` unit vector.
fn query(p: [f64; 3]) -> [f64; 3] {
    let q = f64v(f32v(p));
    let l = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
    [q[0] / l, q[1] / l, q[2] / l]
}

/// Angle between the decoded normal of `p`'s code and `p`'s `f32` input.
fn err_deg(enc: NormalEncoder, p: [f64; 3]) -> f64 {
    let c = enc.encode(f32v(p)).expect("valid input");
    angle_deg(f64v(enc.scheme().decode(c).expect("valid code")), query(p))
}

/// Every valid code decodes to a unit vector and re-encodes to itself with every encoder.
fn reencode_all(s: NormalScheme, encoders: &[NormalEncoder]) -> Vec<(NormalEncoder, usize)> {
    let codes: Vec<u32> = s.codes().collect();
    assert_eq!(codes.len() as u32, s.valid_codes());
    encoders
        .iter()
        .map(|&e| {
            let bad = codes
                .par_iter()
                .filter(|&&c| {
                    let n = s.decode(c).expect("valid code decodes");
                    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                    assert!((l - 1.0).abs() < 1e-6, "{s:?} code {c} has length {l}");
                    e.encode(n).expect("decoded normal encodes") != c
                })
                .count();
            (e, bad)
        })
        .collect()
}

#[test]
fn cube17_every_code_reencodes_to_itself() {
    for (e, bad) in reencode_all(
        NormalScheme::Cube17,
        &[NormalEncoder::CubeTable, NormalEncoder::CubeDirect],
    ) {
        assert_eq!(bad, 0, "{e:?}");
    }
}

#[test]
fn oct17_every_code_reencodes_to_itself() {
    for (e, bad) in reencode_all(
        NormalScheme::Oct17,
        &[NormalEncoder::OctPrecise, NormalEncoder::OctNearest],
    ) {
        assert_eq!(bad, 0, "{e:?}");
    }
}

#[test]
fn sf17_every_code_reencodes_to_itself() {
    // Both the exact encoder and Keinert et al.'s fast inverse map every point to itself.
    for (e, bad) in reencode_all(
        NormalScheme::Sf17,
        &[NormalEncoder::SfNearest, NormalEncoder::SfFast],
    ) {
        assert_eq!(bad, 0, "{e:?}");
    }
}

#[test]
fn codes_are_distinct_directions_across_seams() {
    // Bitwise-distinct decoded normals: no two codes share a direction at face, quadrant or
    // octahedral seams (no sample lies on a seam).
    assert_eq!(distinct_normals(NormalScheme::Cube17), 98_304);
    assert_eq!(distinct_normals(NormalScheme::Oct17), 131_044);
    assert_eq!(distinct_normals(NormalScheme::Sf17), 131_072);
    // And they are not merely bitwise distinct: the closest pair of the cube scheme is far
    // apart compared to f32 rounding (neighbours across a seam are one cell apart).
    let lut = cube::lut();
    let a = f64v(lut[0]);
    let mirrored = [a[0], -a[1], a[2]]; // the SH neighbour across the quadrant seam
    assert!(angle_deg(a, mirrored) > 0.3);
}

#[test]
fn unused_codes_are_errors() {
    // cube17: headers 24..31 (faces 6 and 7).
    let mut unused = 0;
    for code in 0u32..1 << 17 {
        let valid = NormalScheme::Cube17.decode(code).is_ok();
        assert_eq!(valid, code >> 12 < 24);
        if !valid {
            unused += 1;
            assert!(matches!(
                NormalScheme::Cube17.decode(code),
                Err(Error::UnusedNormalCode {
                    scheme: "cube17",
                    ..
                })
            ));
        }
    }
    assert_eq!(unused, 8 * 4096);
    for code in 131_044..1 << 17 {
        assert!(NormalScheme::Oct17.decode(code).is_err());
    }
    assert!(NormalScheme::Oct17.decode(131_043).is_ok());
    assert!(NormalScheme::Sf17.decode((1 << 17) - 1).is_ok());
    assert!(NormalScheme::Sf17.decode(1 << 17).is_err());
}

#[test]
fn cube17_decode_is_algorithm_2() {
    let lut = cube::lut();
    // lut[i*64 + j] = normalize(1, tan(pi (i+1/2)/256), tan(pi (j+1/2)/256)).
    let (i, j) = (5usize, 40usize);
    let t = |k: usize| (std::f64::consts::PI * (k as f64 + 0.5) / 256.0).tan();
    let l = (1.0 + t(i) * t(i) + t(j) * t(j)).sqrt();
    let e = lut[i * 64 + j];
    assert!((e[0] as f64 - 1.0 / l).abs() < 1e-7);
    assert!((e[1] as f64 - t(i) / l).abs() < 1e-7);
    assert!((e[2] as f64 - t(j) / l).abs() < 1e-7);
    let [x, y, z] = e;
    let idx = (i * 64 + j) as u32;
    let code = |face: u32, sh: u32, sv: u32| (face << 2 | sh << 1 | sv) << 12 | idx;
    let d = |c| NormalScheme::Cube17.decode(c).expect("valid");
    assert_eq!(d(code(0, 0, 0)), [x, y, z]); // +X
    assert_eq!(d(code(1, 0, 0)), [-x, y, z]); // -X
    assert_eq!(d(code(2, 0, 0)), [z, x, y]); // +Y
    assert_eq!(d(code(3, 1, 0)), [z, -x, -y]); // -Y, SH
    assert_eq!(d(code(4, 0, 1)), [-z, y, x]); // +Z, SV
    assert_eq!(d(code(5, 1, 1)), [-z, -y, -x]); // -Z, SH, SV
}

#[test]
fn cube17_warp_is_tan_pi_t_over_4() {
    // The printed warp tan(4t/pi) maps the face edge t = 1 to 3.26, outside the face; the
    // implemented tan(pi t/4) maps it to 1. The last cell centre sits half a cell inside.
    assert!(((4.0f64 / std::f64::consts::PI).tan() - 3.2613).abs() < 1e-3);
    let lut = cube::lut();
    let last = lut[63 * 64 + 63];
    let u = last[1] as f64 / last[0] as f64;
    let expected = (std::f64::consts::PI * 63.5 / 256.0).tan();
    assert!((u - expected).abs() < 1e-6 && u < 1.0);
}

/// Brute-force nearest over all decoded normals for sample directions, in `f64`.
fn brute_force_check(encoders: &[NormalEncoder], samples: &[[f64; 3]]) {
    let s = encoders[0].scheme();
    let pts: Vec<[f64; 3]> = s
        .codes()
        .map(|c| query(f64v(s.decode(c).expect("valid"))))
        .collect();
    let worst: Vec<f64> = samples
        .par_iter()
        .map(|&p| {
            let q = query(p);
            let best = pts
                .iter()
                .copied()
                .max_by(|a, b| {
                    let (da, db) = (
                        a[0] * q[0] + a[1] * q[1] + a[2] * q[2],
                        b[0] * q[0] + b[1] * q[1] + b[2] * q[2],
                    );
                    da.total_cmp(&db)
                })
                .expect("non-empty");
            let best_deg = angle_deg(best, q);
            encoders
                .iter()
                .map(|&e| err_deg(e, p) - best_deg)
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let max_excess = worst.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // f32 decoded values and f32 dot products: allow rounding-level differences only.
    assert!(
        max_excess < 1e-4,
        "{encoders:?}: an encoder missed the nearest code by {max_excess} degrees"
    );
}

fn samples(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = SplitMix64::new(seed);
    let mut v: Vec<[f64; 3]> = (0..n).map(|_| rng.unit_vector()).collect();
    // Plus a thinned set of hard cases (edges, corners, poles, seams).
    v.extend(hard_cases(1, seed).into_iter().step_by(23));
    v
}

#[test]
fn cube17_encoders_return_the_nearest_code() {
    brute_force_check(
        &[NormalEncoder::CubeTable, NormalEncoder::CubeDirect],
        &samples(1500, 1),
    );
}

#[test]
fn oct17_nearest_returns_the_nearest_code() {
    brute_force_check(&[NormalEncoder::OctNearest], &samples(1500, 2));
}

#[test]
fn sf17_nearest_returns_the_nearest_code() {
    brute_force_check(&[NormalEncoder::SfNearest], &samples(1500, 3));
}

#[test]
fn table_and_direct_encoders_agree() {
    let mut rng = SplitMix64::new(4);
    for _ in 0..200_000 {
        let p = f32v(rng.unit_vector());
        assert_eq!(
            cube::encode_table(p),
            cube::encode_direct(p),
            "disagree on {p:?}"
        );
    }
}

/// The warped coordinate (in cells) of `u` with the library `atan` and with the polynomial.
fn warped(u: f32) -> (f32, f32) {
    let scale = 256.0 / std::f32::consts::PI;
    (u.atan() * scale - 0.5, cube::atan01(u) * scale - 0.5)
}

#[test]
fn polynomial_atan_stays_well_inside_the_fallback_margin() {
    // Every 16th f32 in [0, 1] (about 67 M values; between two tested values both functions
    // move by less than 16 ulp x 82 cells/rad, under 1e-4 cells) and both ends exactly.
    let end = 1.0f32.to_bits();
    let worst = (0..=end / 16)
        .into_par_iter()
        .map(|k| {
            let (a, b) = warped(f32::from_bits((k * 16).min(end)));
            (a - b).abs()
        })
        .reduce(|| 0.0, f32::max);
    let (a, b) = warped(1.0);
    let worst = worst.max((a - b).abs());
    assert!(
        worst < cube::ATAN_MARGIN / 4.0,
        "polynomial atan off by {worst} cells"
    );
    // Against f64 atan: the minimax error is below 2e-8 rad plus f32 rounding.
    let mut rng = SplitMix64::new(11);
    for _ in 0..100_000 {
        let u = (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        let e = (cube::atan01(u) as f64 - (u as f64).atan()).abs();
        assert!(e < 2e-7, "atan01({u}) off by {e}");
    }
}

#[test]
fn fast_direct_encoder_equals_the_reference() {
    // Random directions, directions next to cell boundaries (where the fallbacks act), and
    // non-unit lengths.
    let mut rng = SplitMix64::new(12);
    let edge = |k: f64| (std::f64::consts::PI * k / 256.0).tan();
    let mut pts: Vec<[f32; 3]> = (0..300_000).map(|_| f32v(rng.unit_vector())).collect();
    for _ in 0..300_000 {
        let i = (rng.next_u64() % 65) as f64;
        let j = rng.next_u64() % 6400;
        let jitter = ((rng.next_u64() % 2001) as f64 - 1000.0) * 1e-7;
        let (u, v) = (edge(i + jitter), edge(j as f64 / 100.0));
        let s = [1.0f64, -1.0][(rng.next_u64() & 1) as usize];
        let p = [s, u, v];
        let sc = [1.0f32, 3.5e-10, 7e12, 1e-25, 1e25][(rng.next_u64() % 5) as usize];
        pts.push(f32v(p).map(|c| c * sc));
        pts.push([p[2] as f32, p[0] as f32, p[1] as f32]);
    }
    // Directions on and next to the bisector of two neighbouring samples, where the f32 dot
    // products of the fast path cannot tell the two apart.
    let lut = cube::lut64();
    for _ in 0..300_000 {
        let (i, j) = (
            (rng.next_u64() % 63) as usize,
            (rng.next_u64() % 63) as usize,
        );
        let (di, dj) = [(1, 0), (0, 1), (1, 1)][(rng.next_u64() % 3) as usize];
        let (a, b) = (lut[i * 64 + j], lut[(i + di) * 64 + j + dj]);
        let e = 1e-8 * ((rng.next_u64() % 201) as f64 - 100.0);
        let m = [a[0] + b[0], a[1] + b[1] + e, a[2] + b[2] - e];
        pts.push(f32v(m));
        pts.push([-m[1] as f32, m[0] as f32, -m[2] as f32]);
    }
    pts.extend(hard_cases(1, 13).into_iter().map(f32v));
    let bad = pts
        .par_iter()
        .filter(|&&p| {
            let p = fbtf_quant::prepare_normal(p).expect("valid");
            cube::encode_direct(p) != cube::encode_direct_reference(p)
        })
        .count();
    assert_eq!(bad, 0, "{bad} of {} differ", pts.len());
    // The block-wise slice encoder too (odd length: a partial last block).
    let pts = &pts[..pts.len() / 2 * 2 - 1];
    let mut codes = vec![0u32; pts.len()];
    NormalEncoder::CubeDirect
        .encode_slice(pts, &mut codes)
        .expect("valid normals");
    let bad = (0..pts.len())
        .into_par_iter()
        .filter(|&k| {
            let p = fbtf_quant::prepare_normal(pts[k]).expect("valid");
            codes[k] != cube::encode_direct_reference(p)
        })
        .count();
    assert_eq!(bad, 0, "slice encoder: {bad} of {} differ", pts.len());
}

#[test]
fn slice_encoders_stop_at_the_first_invalid_normal() {
    let mut rng = SplitMix64::new(14);
    let mut normals: Vec<[f32; 3]> = (0..300).map(|_| f32v(rng.unit_vector())).collect();
    normals[200] = [f32::NAN, 0.0, 1.0];
    normals[250] = [0.0; 3];
    for e in NormalEncoder::ALL {
        let mut codes = vec![u32::MAX; normals.len()];
        match e.encode_slice(&normals, &mut codes) {
            Err(Error::InvalidNormal { normal }) => assert!(normal[0].is_nan(), "{e:?}"),
            other => panic!("{e:?}: {other:?}"),
        }
        for k in 0..200 {
            assert_eq!(codes[k], e.encode(normals[k]).expect("valid"), "{e:?} {k}");
        }
        assert!(
            codes[200..].iter().all(|&c| c == u32::MAX),
            "{e:?} wrote past it"
        );
    }
}

#[test]
fn fast_sf_inverse_is_checked_against_the_exact_encoder() {
    // Keinert et al.'s inverse is not proven exact: compare it with the exact encoder. It has
    // missed on none of 10 M vectors in the report; here a smaller sample must agree too.
    let mut rng = SplitMix64::new(5);
    let n = 200_000;
    let mut misses = 0;
    let mut excess = 0.0f64;
    for _ in 0..n {
        let p = rng.unit_vector();
        let (a, b) = (
            err_deg(NormalEncoder::SfFast, p),
            err_deg(NormalEncoder::SfNearest, p),
        );
        assert!(
            a >= b - 1e-5,
            "the exact encoder lost to the fast one: {a} < {b}"
        );
        if a > b + 1e-5 {
            misses += 1;
            excess = excess.max(a - b);
        }
    }
    assert_eq!(
        misses, 0,
        "{misses} misses, largest excess {excess} degrees"
    );
}

#[test]
fn measured_errors_match_expectations() {
    let mut rng = SplitMix64::new(6);
    let pts: Vec<[f64; 3]> = (0..300_000).map(|_| rng.unit_vector()).collect();
    let stats = |e: NormalEncoder| {
        let errs: Vec<f64> = pts.par_iter().map(|&p| err_deg(e, p)).collect();
        let max = errs.iter().copied().fold(0.0, f64::max);
        (max, errs.iter().sum::<f64>() / errs.len() as f64)
    };
    // Thesis scheme, nearest code: max ~0.50, mean ~0.25 degrees.
    let (max, mean) = stats(NormalEncoder::CubeTable);
    assert!((0.48..=0.51).contains(&max), "cube17 max {max}");
    assert!((0.24..=0.26).contains(&mean), "cube17 mean {mean}");
    // Octahedral, square 362x362 grid, precise: max ~0.445 (the 0.55 expected for "oct at
    // 17 bits" is the 9+8-bit snorm split of Cigolle et al.'s layout; see the annex).
    let (max, mean) = stats(NormalEncoder::OctPrecise);
    assert!((0.43..=0.46).contains(&max), "oct17 max {max}");
    assert!((0.215..=0.23).contains(&mean), "oct17 mean {mean}");
    // Spherical Fibonacci: mean 0.214 (Keinert et al.); the maximum over random samples is
    // below their 0.432, which is reached by a local search (see the report).
    let (max, mean) = stats(NormalEncoder::SfNearest);
    assert!((0.38..=0.44).contains(&max), "sf17 max {max}");
    assert!((0.208..=0.22).contains(&mean), "sf17 mean {mean}");
}

#[test]
fn proven_bounds_hold_on_hard_cases() {
    let hard = hard_cases(4, 7);
    for e in NormalEncoder::ALL {
        let Some(bound) = e.error_bound_deg() else {
            continue;
        };
        let worst = hard
            .par_iter()
            .map(|&p| err_deg(e, p))
            .reduce(|| 0.0, f64::max);
        assert!(worst <= bound + 1e-6, "{e:?}: {worst} > bound {bound}");
    }
}

#[test]
fn bad_normals_have_defined_behaviour() {
    for e in NormalEncoder::ALL {
        for bad in [
            [f32::NAN, 0.0, 1.0],
            [0.0, f32::INFINITY, 0.0],
            [f32::NEG_INFINITY, 1.0, 1.0],
            [0.0, 0.0, 0.0],
            [-0.0, 0.0, -0.0],
        ] {
            assert!(
                matches!(e.encode(bad), Err(Error::InvalidNormal { .. })),
                "{e:?} {bad:?}"
            );
        }
        // Non-unit normals encode their direction; any finite non-zero length works.
        let n = [0.3f32, -0.5, 0.81];
        let c = e.encode(n).expect("valid");
        for s in [1e-30f32, 1e-3, 3.0, 1e30, f32::MAX / 2.0] {
            assert_eq!(
                e.encode(n.map(|x| x * s)).expect("valid"),
                c,
                "{e:?} scale {s}"
            );
        }
        // Subnormal input.
        assert_eq!(
            e.encode([0.0, 0.0, 1e-44]).expect("valid"),
            e.encode([0.0, 0.0, 1.0]).expect("valid")
        );
        // Signed zeros are zeros.
        assert_eq!(
            e.encode([-0.0, -0.0, 1.0]).expect("valid"),
            e.encode([0.0, 0.0, 1.0]).expect("valid")
        );
    }
}

#[test]
fn bounds_are_sane() {
    // The proven bounds are upper bounds of the measured maxima, not far above them.
    let b = |e: NormalEncoder| e.error_bound_deg().expect("bound");
    assert!((0.497..0.6).contains(&b(NormalEncoder::CubeTable)));
    assert!((0.445..0.7).contains(&b(NormalEncoder::OctPrecise)));
    assert!((0.432..0.75).contains(&b(NormalEncoder::SfNearest)));
    let (two, more) = cube::table_multi_fraction();
    assert!(two < 0.4 && more < 0.05, "{two} {more}");
    assert!(oct::nearest_mean_candidates() < 16.0);
    assert!(sf::nearest_mean_candidates() < 16.0);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, .. ProptestConfig::default() })]

    #[test]
    fn decode_encode_within_bound(x in -1.0f32..1.0, y in -1.0f32..1.0, z in -1.0f32..1.0) {
        prop_assume!(x * x + y * y + z * z > 1e-6);
        let p = [x as f64, y as f64, z as f64];
        for e in NormalEncoder::ALL {
            let err = err_deg(e, p);
            let bound = e.error_bound_deg().unwrap_or(0.44);
            prop_assert!(err <= bound + 1e-6, "{:?}: {} > {}", e, err, bound);
        }
    }
}

#[test]
fn slice_apis_match_the_per_item_ones() {
    let mut rng = SplitMix64::new(8);
    let mut normals: Vec<[f32; 3]> = (0..5000).map(|_| f32v(rng.unit_vector())).collect();
    for e in NormalEncoder::ALL {
        let s = e.scheme();
        let mut codes = vec![0u32; normals.len()];
        e.encode_slice(&normals, &mut codes).expect("valid normals");
        let mut dec = vec![[0f32; 3]; normals.len()];
        s.decode_slice(&codes, &mut dec).expect("valid codes");
        for k in 0..normals.len() {
            assert_eq!(codes[k], e.encode(normals[k]).expect("valid"));
            assert_eq!(dec[k], s.decode(codes[k]).expect("valid"));
        }
    }
    normals[17] = [0.0; 3];
    let mut codes = vec![0u32; normals.len()];
    assert!(matches!(
        NormalEncoder::CubeTable.encode_slice(&normals, &mut codes),
        Err(Error::InvalidNormal { .. })
    ));
    let mut dec = vec![[0f32; 3]; 2];
    assert!(matches!(
        NormalScheme::Cube17.decode_slice(&[0, 0x1_8000], &mut dec),
        Err(Error::UnusedNormalCode { code: 0x1_8000, .. })
    ));
    assert!(
        NormalScheme::Oct17
            .decode_slice(&[0, 131_044], &mut dec)
            .is_err()
    );
}
