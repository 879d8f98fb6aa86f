//! The factorized codec (spec annex FZ): exact recovery of low-rank data, masked fitting, the
//! version rule, and random shapes.

use fbtf::factor::FactorTransfer;
use fbtf::*;
use fbtf_compress::{Options, factorize, write_factorized};
use proptest::prelude::*;

/// A deterministic pseudo-random value in `[0, 1)`.
fn hash01(k: u64) -> f32 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

struct Input {
    bytes: Vec<u8>,
    /// `[V, L, H, W, C]` linear samples as written.
    samples: Vec<f32>,
    /// `[V][H·W]` mask.
    mask: Vec<u8>,
}

/// A `f32_linear` Flat-BTF whose samples, in YCoCg, are of rank `rank` per channel (positive
/// factors, so that every RGB value stays positive), with view `v` hiding texels where
/// `hide(v, t)`; `garbage` replaces the undefined samples by other values.
fn low_rank_file(
    (v, l, h, w, c): (usize, usize, usize, usize, usize),
    rank: usize,
    hide: impl Fn(usize, usize) -> bool,
    garbage: bool,
) -> Input {
    let t = h * w;
    let mut samples = vec![0f32; v * l * t * c];
    for ch in 0..c {
        for n in 0..rank {
            for vv in 0..v {
                for ll in 0..l {
                    let a = 0.2 + hash01((((ch * 97 + n) * 89 + vv) * 83 + ll) as u64);
                    for tt in 0..t {
                        let s =
                            0.5 + 0.5 * hash01((((ch * 71 + n) * 67) * 61 + tt) as u64 + (1 << 20));
                        // Y >= 0.1 dominates |Co| + |Cg| <= 0.05: RGB stays positive
                        let scale = if ch == 0 { 1.0 } else { 0.02 };
                        samples[((vv * l + ll) * t + tt) * c + ch] += scale * a * s / rank as f32;
                    }
                }
            }
        }
    }
    if c == 3 {
        // the values above are (Y, Co, Cg): to RGB (annex FZ.2.2)
        for px in samples.chunks_exact_mut(3) {
            let (y, co, cg) = (px[0], px[1], px[2]);
            px[0] = y + co - cg;
            px[1] = y + cg;
            px[2] = y - co - cg;
        }
    }
    let mut mask = vec![1u8; v * t];
    for vv in 0..v {
        for tt in 0..t {
            if hide(vv, tt) {
                mask[vv * t + tt] = 0;
                if garbage {
                    for ll in 0..l {
                        for ch in 0..c {
                            samples[((vv * l + ll) * t + tt) * c + ch] =
                                5.0 * hash01((vv * 1000 + tt * 10 + ll + ch) as u64);
                        }
                    }
                }
            }
        }
    }
    let views: Vec<Direction> = (0..v)
        .map(|k| Direction::new(10.0 * k as f64, 0.0))
        .collect();
    let lights: Vec<Direction> = (0..l)
        .map(|k| Direction::new(8.0 * k as f64, 90.0))
        .collect();
    let channels: Vec<String> = ["R", "G", "B", "A"][..c]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let meta = Metadata::new(
        "low-rank",
        Resolution {
            width: w as u64,
            height: h as u64,
        },
        Resolution {
            width: w as u64,
            height: h as u64,
        },
        DirectionSet::from_list(views),
        DirectionSet::from_list(lights),
        Samples {
            encoding: SampleEncoding::F32Linear,
            channels,
            ..Samples::rgb(SampleEncoding::F32Linear)
        },
        Provenance::this_tool("codec test", vec![]),
    );
    let mut wr = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    let (vu, lu, hu, wu, cu) = (v as u64, l as u64, h as u64, w as u64, c as u64);
    let id = wr
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::F32,
            &[vu, lu, hu, wu, cu],
            &[1, lu, hu, wu, cu],
        ))
        .unwrap();
    let bytes: Vec<u8> = samples.iter().flat_map(|x| x.to_le_bytes()).collect();
    wr.write_array(id, &bytes).unwrap();
    if mask.contains(&0) {
        let id = wr
            .add_array(
                ArraySpec::new("mask", 0, DType::Bit, &[vu, hu, wu], &[1, hu, wu])
                    .with_codecs(vec![]),
            )
            .unwrap();
        wr.write_array(id, &mask).unwrap();
    }
    Input {
        bytes: wr.finish().unwrap(),
        samples,
        mask,
    }
}

/// Compresses in memory; returns the compressed file's bytes.
fn compress(input: &[u8], opts: &Options) -> Vec<u8> {
    let r = Reader::from_bytes(input.to_vec()).unwrap();
    let f = factorize(&r, opts, &|_, _, _| {}).unwrap();
    let mut meta = r.meta().clone();
    meta.arrays.clear();
    let mut w = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    write_factorized(&r, &f, &mut w, 3).unwrap();
    w.finish().unwrap()
}

fn decoded(bytes: &[u8]) -> Vec<f32> {
    let r = Reader::from_bytes(bytes.to_vec()).unwrap();
    assert!(r.is_factorized(0));
    let s = r.reflectance_shape(0).unwrap();
    let mut out = vec![0f32; s.iter().product::<u64>() as usize];
    r.read_reflectance_linear_into(0, &[0; 5], &s, &mut out)
        .unwrap();
    out
}

fn linear(rank: usize) -> Options {
    Options::default()
        .with_components(rank)
        .with_chroma_components(Some(rank))
        .with_transfer(FactorTransfer::Linear)
        .with_iterations(8)
}

#[test]
fn a_low_rank_btf_is_recovered_to_f16_precision() {
    let input = low_rank_file((4, 5, 6, 7, 3), 2, |_, _| false, false);
    let out = compress(&input.bytes, &linear(2));
    let got = decoded(&out);
    let worst = got
        .iter()
        .zip(&input.samples)
        .map(|(a, b)| (a - b).abs() / b.abs().max(0.05))
        .fold(0f32, f32::max);
    // f16 factors: 2^-11 relative per factor, a few products summed
    assert!(worst < 4e-3, "worst relative error {worst}");
    // The image and ABRDF reads agree with the region read.
    let r = Reader::from_bytes(out).unwrap();
    let img = r.read_image_linear(2, 3, 0).unwrap();
    let t = 6 * 7 * 3;
    assert_eq!(img, got[(2 * 5 + 3) * t..(2 * 5 + 4) * t].to_vec());
    let mut ab = vec![0f32; 4 * 5 * 3];
    r.read_abrdf_linear_into(1, 2, 0, &mut ab).unwrap();
    for (k, x) in ab.chunks_exact(3).enumerate() {
        let at = (k * 42 + 2 * 7 + 1) * 3;
        assert_eq!(x, &got[at..at + 3], "abrdf sample {k}");
    }
}

#[test]
fn the_masked_fit_ignores_undefined_samples() {
    let hide = |v: usize, t: usize| v > 0 && (t * 7 + v * 3).is_multiple_of(5);
    let clean = low_rank_file((5, 4, 6, 6, 3), 2, hide, false);
    let dirty = low_rank_file((5, 4, 6, 6, 3), 2, hide, true);
    assert_ne!(clean.samples, dirty.samples);
    let a = decoded(&compress(&clean.bytes, &linear(2)));
    let b = decoded(&compress(&dirty.bytes, &linear(2)));
    let t = 36;
    let mut worst = 0f32;
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        let v = k / (4 * t * 3);
        let tt = (k / 3) % t;
        if clean.mask[v * t + tt] == 1 {
            worst = worst.max((x - y).abs());
            // and the fit recovers the defined samples
            assert!((x - clean.samples[k]).abs() < 5e-3, "sample {k}");
        }
    }
    // the same fit up to the f16 rounding of both
    assert!(worst < 2e-3, "defined samples moved by {worst}");
}

#[test]
fn a_1_0_reader_refuses_a_factorized_file_with_fb4004() {
    let input = low_rank_file((2, 2, 4, 4, 3), 1, |_, _| false, false);
    let out = compress(&input.bytes, &linear(1));
    assert_eq!(u16::from_le_bytes([out[12], out[13]]), 1, "minor version");
    let e =
        Reader::from_source(out.clone(), ReadOptions::default().with_reader_minor(0)).unwrap_err();
    assert_eq!(e.code(), Some("FB4004"), "{e}");
    // This reader reads it, and a file without factors keeps minor version 0.
    Reader::from_bytes(out).unwrap();
    assert_eq!(u16::from_le_bytes([input.bytes[12], input.bytes[13]]), 0);
}

#[test]
fn components_beyond_the_data_are_refused() {
    let input = low_rank_file((2, 2, 2, 2, 1), 1, |_, _| false, false);
    let r = Reader::from_bytes(input.bytes).unwrap();
    let e = factorize(&r, &Options::default().with_components(5), &|_, _, _| {})
        .err()
        .expect("refused");
    assert!(e.to_string().contains("at most the 4"), "{e}");
    let e = factorize(&r, &Options::default().with_components(0), &|_, _, _| {})
        .err()
        .expect("refused");
    assert!(e.to_string().contains("components [0]"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn any_shape_and_component_count_round_trips(
        v in 1usize..4, l in 1usize..4, h in 1usize..6, w in 1usize..6,
        rgb in any::<bool>(), n in 1usize..6, hide_mod in 2usize..7,
    ) {
        let c = if rgb { 3 } else { 1 };
        let n = n.min(v * l).min(h * w);
        let input = low_rank_file((v, l, h, w, c), 2, |vv, t| (vv + t).is_multiple_of(hide_mod), false);
        let out = compress(&input.bytes, &linear(n));
        let r = Reader::from_bytes(out.clone()).unwrap();
        prop_assert_eq!(r.reflectance_shape(0).unwrap(), [v, l, h, w, c].map(|x| x as u64));
        let got = decoded(&out);
        prop_assert!(got.iter().all(|x| x.is_finite() && *x >= 0.0));
        let report = fbtf_validate::validate_source(out, "prop.fbtf", &fbtf_validate::Options {
            deep: true,
            ..Default::default()
        }).unwrap();
        prop_assert!(report.valid, "{}", report.to_text());
    }
}

/// `low_rank_file` with cast shadows: sample `(v, l, t)` zeroed in every view where
/// `shadow(l, t)` (as a texel in flat space is one surface point, its shadow depends on the
/// light alone).
fn shadowed_file(
    dims: (usize, usize, usize, usize, usize),
    rank: usize,
    shadow: impl Fn(usize, usize) -> bool,
) -> Input {
    let (v, l, h, w, c) = dims;
    let base = low_rank_file(dims, rank, |_, _| false, false);
    let t = h * w;
    let mut samples = base.samples.clone();
    for vv in 0..v {
        for ll in 0..l {
            for tt in 0..t {
                if shadow(ll, tt) {
                    let at = ((vv * l + ll) * t + tt) * c;
                    samples[at..at + c].iter_mut().for_each(|x| *x = 0.0);
                }
            }
        }
    }
    // the same file with the shadowed samples: rewrite the reflectance
    let r = Reader::from_bytes(base.bytes).unwrap();
    let mut meta = r.meta().clone();
    meta.arrays.clear();
    let mut wr = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    let s = r.reflectance_shape(0).unwrap();
    let id = wr
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::F32,
            &s,
            &[1, s[1], s[2], s[3], s[4]],
        ))
        .unwrap();
    let bytes: Vec<u8> = samples.iter().flat_map(|x| x.to_le_bytes()).collect();
    wr.write_array(id, &bytes).unwrap();
    Input {
        bytes: wr.finish().unwrap(),
        samples,
        mask: base.mask,
    }
}

fn worst_relative(got: &[f32], want: &[f32]) -> f32 {
    got.iter()
        .zip(want)
        .map(|(a, b)| (a - b).abs() / b.abs().max(0.05))
        .fold(0f32, f32::max)
}

/// Root mean square difference.
fn rms(got: &[f32], want: &[f32]) -> f32 {
    (got.iter()
        .zip(want)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f32>()
        / got.len() as f32)
        .sqrt()
}

#[test]
fn shadows_of_a_low_rank_btf_are_cast_out_with_the_visibility() {
    // Rank 2 under lights whose shadows move across the texels (40 % of the (light, texel)
    // pairs): without the visibility the shadow edges are not rank 2 and the fit spends its two
    // components on them; with it the shadows are the map and the rest is rank 2 again. The fit
    // imputes the samples in shadow (EM, annex FZ.5), which on this pattern converges slowly, so
    // the bound is a ratio, measured: 0.0176 against 0.2006 RMS at 6 iterations.
    let shadow = |l: usize, t: usize| (t % 7 + l) % 5 < 2;
    let input = shadowed_file((4, 5, 6, 7, 3), 2, shadow);
    let plain = decoded(&compress(
        &input.bytes,
        &linear(2).with_shadows(false).with_iterations(6),
    ));
    let out = compress(
        &input.bytes,
        &linear(2).with_shadows(true).with_iterations(6),
    );
    let with = decoded(&out);
    let (e_plain, e_with) = (rms(&plain, &input.samples), rms(&with, &input.samples));
    assert!(
        e_with < e_plain / 8.0,
        "RMS error {e_with} with the visibility, {e_plain} without"
    );
    // The layer is there, found from the samples: 0 exactly where the shadow is.
    let r = Reader::from_bytes(out.clone()).unwrap();
    assert_eq!(u16::from_le_bytes([out[12], out[13]]), 4, "minor version");
    let f = r.factors(0).unwrap().unwrap();
    let q = f.visibility.as_ref().expect("factor_visibility");
    for l in 0..5 {
        for t in 0..42 {
            assert_eq!(
                q[l * 42 + t],
                if shadow(l, t) { 0 } else { 255 },
                "({l}, {t})"
            );
        }
    }
    // A shadowed sample decodes to exactly 0 through every read, and the reads agree.
    let (l, t) = (0, 0);
    assert!(shadow(l, t));
    let img = r.read_image_linear(1, l as u64, 0).unwrap();
    assert_eq!(&img[t * 3..t * 3 + 3], &[0.0; 3]);
    let mut ab = vec![0f32; 4 * 5 * 3];
    r.read_abrdf_linear_into((t % 7) as u64, (t / 7) as u64, 0, &mut ab)
        .unwrap();
    for (k, x) in ab.chunks_exact(3).enumerate() {
        let at = (k * 42 + t) * 3;
        assert_eq!(x, &with[at..at + 3], "abrdf sample {k}");
        if shadow(k % 5, t) {
            assert_eq!(x, &[0.0; 3]);
        }
    }
    // A 1.3 reader refuses the file (the layer is critical), the validator accepts it.
    let e =
        Reader::from_source(out.clone(), ReadOptions::default().with_reader_minor(3)).unwrap_err();
    assert_eq!(e.code(), Some("FB4004"), "{e}");
    let report = fbtf_validate::validate_source(
        out,
        "shadows.fbtf",
        &fbtf_validate::Options {
            deep: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(report.valid, "{}", report.to_text());
}

#[test]
fn a_file_without_shadows_gets_no_visibility_below_its_shadow_threshold() {
    // Every sample of low_rank_file is lit (Y >= 0.1): the map is all 255, and the fit equals
    // the plain one up to the f16 rounding.
    let input = low_rank_file((3, 4, 5, 5, 3), 2, |_, _| false, false);
    let out = compress(&input.bytes, &linear(2).with_shadows(true));
    let r = Reader::from_bytes(out.clone()).unwrap();
    let f = r.factors(0).unwrap().unwrap();
    assert!(f.visibility.as_ref().unwrap().iter().all(|&q| q == 255));
    assert!(worst_relative(&decoded(&out), &input.samples) < 4e-3);
}

/// `factor_spatial` at level 0 of a file, as `f32`, and its stored bytes.
fn factors(bytes: &[u8], name: &str) -> (Vec<f32>, u64) {
    let r = Reader::from_bytes(bytes.to_vec()).unwrap();
    let id = r.array(name, 0).unwrap();
    let raw = r.read_array(id).unwrap();
    let values = raw
        .chunks_exact(2)
        .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
        .collect();
    let stored = r
        .arrays()
        .filter(|(_, a)| a.spec.name == name)
        .map(|(_, a)| a.stored_bytes)
        .sum();
    (values, stored)
}

/// The largest power of two (from 2^8 down to 2^-24) of which every value is a multiple.
fn common_step(values: &[f32]) -> f32 {
    (-8..=24)
        .map(|e| 2f32.powi(-e))
        .find(|&st| values.iter().all(|&x| (x / st).fract() == 0.0))
        .unwrap()
}

#[test]
fn rounded_factors_take_power_of_two_steps_and_cost_at_most_their_share_of_the_error() {
    // Rank 4 fitted with 2 components: the residual is the other two. Each of the two roundings
    // (angular, then spatial) may add at most 5 % of its variance: at most 10 % in all, about
    // 5 % of the RMS error; the spatial solve between them takes up part of the first.
    let input = low_rank_file((4, 5, 32, 32, 3), 4, |_, _| false, false);
    let fit = |q: f64| linear(2).with_quantization(q);
    let plain = compress(&input.bytes, &fit(0.0));
    let rounded = compress(&input.bytes, &fit(0.05));
    let (e_plain, e_rounded) = (
        rms(&decoded(&plain), &input.samples),
        rms(&decoded(&rounded), &input.samples),
    );
    assert!(e_plain > 1e-3, "the fit should leave a residual: {e_plain}");
    assert!(e_rounded >= e_plain * 0.999, "{e_rounded} vs {e_plain}");
    assert!(
        e_rounded <= e_plain * (1.10f32).sqrt() * 1.01,
        "rounding added more than its share: {e_rounded} vs {e_plain}"
    );
    // Every component's plane is a multiple of one power of two, coarser than f16's own steps
    // (1/1024 of the largest value) for most of the values.
    for (name, plane) in [("factor_spatial", 32 * 32), ("factor_angular", 4 * 5)] {
        let (values, stored_rounded) = factors(&rounded, name);
        let (plain_values, stored_plain) = factors(&plain, name);
        for (k, p) in values.chunks_exact(plane).enumerate() {
            let magnitude = p.iter().fold(0f32, |m, &x| m.max(x.abs()));
            if magnitude == 0.0 {
                continue;
            }
            let step = common_step(p);
            assert!(
                step >= magnitude / 1024.0,
                "{name} component {k}: step {step}, values up to {magnitude}"
            );
        }
        assert_ne!(values, plain_values, "{name}");
        // and the cleared bits cost less after shuffle and zstd
        if name == "factor_spatial" {
            assert!(
                stored_rounded * 10 < stored_plain * 8,
                "{name}: {stored_rounded} vs {stored_plain} bytes"
            );
        }
    }
}

#[test]
fn the_kept_mask_is_written_again_in_one_tile_with_the_same_bits() {
    // The input's mask comes in one tile per view, uncompressed; the output keeps every bit in
    // as few tiles as 4 MiB allow (here one) through zstd (annex FZ.5).
    let input = low_rank_file((6, 3, 16, 16, 3), 2, |v, t| (v * 7 + t) % 5 == 0, false);
    let out = compress(&input.bytes, &linear(2));
    let (a, b) = (
        Reader::from_bytes(input.bytes.clone()).unwrap(),
        Reader::from_bytes(out).unwrap(),
    );
    let (ia, ib) = (a.array("mask", 0).unwrap(), b.array("mask", 0).unwrap());
    assert_eq!(a.read_array(ia).unwrap(), input.mask);
    assert_eq!(b.read_array(ib).unwrap(), input.mask);
    assert_eq!(a.info(ia).spec.chunk_shape, vec![1, 16, 16]);
    let spec = &b.info(ib).spec;
    assert_eq!(spec.chunk_shape, vec![6, 16, 16]);
    assert_eq!(
        spec.codecs,
        vec![fbtf::Codec::Zstd {
            level: fbtf_compress::SMALL_LAYER_ZSTD
        }]
    );
}

#[test]
fn an_exact_fit_keeps_its_factors_with_the_default_rounding() {
    // No residual: the step is f16's least one and the rounding changes nothing.
    let input = low_rank_file((4, 5, 6, 7, 3), 2, |_, _| false, false);
    let opts = linear(2);
    assert_eq!(opts.quantization, fbtf_compress::DEFAULT_QUANTIZATION);
    let a = compress(&input.bytes, &opts);
    let b = compress(&input.bytes, &opts.clone().with_quantization(0.0));
    let (x, y) = (decoded(&a), decoded(&b));
    assert!(worst_relative(&x, &y) < 1e-3, "{}", worst_relative(&x, &y));
}

#[test]
fn a_rounding_fraction_outside_0_to_1_or_a_zstd_level_outside_1_to_22_is_refused_by_name() {
    let input = low_rank_file((2, 2, 4, 4, 3), 1, |_, _| false, false);
    let r = Reader::from_bytes(input.bytes).unwrap();
    for q in [-0.1, 2.0, f64::NAN] {
        let e = factorize(&r, &linear(1).with_quantization(q), &|_, _, _| {})
            .err()
            .unwrap_or_else(|| panic!("quantization {q} accepted"));
        assert!(e.to_string().contains("quantization"), "{e}");
    }
    for level in [0, 23, -1] {
        let e = factorize(&r, &linear(1).with_zstd_level(level), &|_, _, _| {})
            .err()
            .unwrap_or_else(|| panic!("zstd level {level} accepted"));
        assert!(e.to_string().contains("zstd level"), "{e}");
    }
}
