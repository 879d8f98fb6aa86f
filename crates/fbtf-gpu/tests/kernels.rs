//! Each kernel on the device against its CPU reference, and the references against independent
//! expectations. The tests that need a GPU adapter are `#[ignore]`d, so that a run without one
//! lists them as skipped; `cargo nextest run --run-ignored all` (the full suite, and CI with Mesa's
//! lavapipe) runs them, and there a missing adapter is a failure.

use std::sync::OnceLock;

use fbtf::{Reader, SampleEncoding};
use fbtf_gpu::{
    AppearanceSource, BACKGROUND, GpuContext, LoadOptions, Material, Mode, RenderParams, Shape,
    cpu, render_cpu,
};
use fbtf_quant::AppearanceScheme;
use fbtf_quant::rng::SplitMix64;
use fbtf_testkit::synthetic::{SyntheticOptions, synthetic};

/// The adapter, for the `#[ignore]`d tests: without one they fail (they run only when asked for).
fn gpu() -> &'static GpuContext {
    static CTX: OnceLock<GpuContext> = OnceLock::new();
    CTX.get_or_init(|| match GpuContext::new() {
        Ok(g) => {
            eprintln!("GPU adapter: {}", g.describe());
            g
        }
        Err(e) => panic!("this test needs a GPU adapter (CI: Mesa's lavapipe): {e}"),
    })
}

fn material(o: &SyntheticOptions) -> Material {
    let r = Reader::from_bytes(synthetic(o).unwrap()).unwrap();
    Material::load(&r, &LoadOptions::default()).unwrap()
}

fn default_material() -> &'static Material {
    static M: OnceLock<Material> = OnceLock::new();
    M.get_or_init(|| material(&SyntheticOptions::default()))
}

fn max_diff3(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..3).map(move |k| (x[k] - y[k]).abs()))
        .fold(0.0, f32::max)
}

fn rand_dir(rng: &mut SplitMix64, max_theta: f64) -> [f32; 3] {
    let t = (rng.next_f64() * max_theta).to_radians();
    let p = rng.next_f64() * std::f64::consts::TAU;
    [
        (t.sin() * p.cos()) as f32,
        (t.sin() * p.sin()) as f32,
        t.cos() as f32,
    ]
}

// ---- Kernel 1 ----

/// An 8×8 material whose VDIM reference lies at the flat texel centres (flat size = reference
/// size), and a setter of view `v`'s offsets to `(dx, 0)`.
fn identity_vdim_material() -> Material {
    let mut m = material(&SyntheticOptions {
        size: 8,
        flat: 8,
        ..Default::default()
    });
    for j in 0..8 {
        for i in 0..8 {
            let k = (j * 8 + i) * 2;
            m.vdim_ref[k] = (i as f32 + 0.5) / 8.0;
            m.vdim_ref[k + 1] = (j as f32 + 0.5) / 8.0;
        }
    }
    m
}

fn set_offsets(m: &mut Material, v: usize, dx: f32) {
    let per_view = 8 * 8 * 2;
    for k in 0..per_view {
        m.vdim_offset[v * per_view + k] = if k % 2 == 0 { dx } else { 0.0 };
    }
}

#[test]
fn reconstruction_reference_reads_the_flat_texels_the_vdim_names() {
    // A zero offset reads texel (i, j) exactly, an offset of one flat texel reads the neighbour,
    // half a texel the mean of two.
    let mut m = identity_vdim_material();
    let (v, l) = (3, 5);
    let set = |m: &mut Material, dx: f32| set_offsets(m, v, dx);
    set(&mut m, 0.0);
    let img = cpu::reconstruct(&m, v, l);
    for j in 0..8 {
        for i in 0..8 {
            assert_eq!(img[j * 8 + i], m.sample(v, l, i, j));
        }
    }
    set(&mut m, 1.0 / 8.0);
    let img = cpu::reconstruct(&m, v, l);
    for j in 0..8 {
        for i in 0..8 {
            let want = m.sample(v, l, (i + 1) % 8, j);
            assert!(max_diff3(&[img[j * 8 + i]], &[want]) < 1e-6);
        }
    }
    set(&mut m, -0.5 / 8.0);
    let img = cpu::reconstruct(&m, v, l);
    let (a, b) = (m.sample(v, l, 7, 2), m.sample(v, l, 0, 2));
    let mean = [0, 1, 2].map(|k| 0.5 * (a[k] + b[k]));
    assert!(max_diff3(&[img[2 * 8]], &[mean]) < 1e-6, "wrap at x = 0");
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn reconstruction_on_the_device_reads_the_texels_the_reference_reads() {
    let mut m = identity_vdim_material();
    let (v, l) = (3, 5);
    let g = gpu();
    for dx in [0.0, 1.0 / 8.0, -0.5 / 8.0] {
        set_offsets(&mut m, v, dx);
        let gm = g.upload(&m).unwrap();
        let d = g.reconstruct(&gm, v, l).unwrap();
        assert!(
            max_diff3(&d, &cpu::reconstruct(&m, v, l)) < 1e-6,
            "offset {dx}"
        );
    }
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn reconstruction_on_the_device_matches_the_reference() {
    let g = gpu();
    for enc in [SampleEncoding::U8Srgb, SampleEncoding::F16Linear] {
        let m = material(&SyntheticOptions {
            encoding: enc,
            ..Default::default()
        });
        let gm = g.upload(&m).unwrap();
        for (v, l) in [(0, 0), (7, 3), (18, 12), (11, 18)] {
            let want = cpu::reconstruct(&m, v, l);
            let got = g.reconstruct(&gm, v, l).unwrap();
            let d = max_diff3(&got, &want);
            assert!(d < 1e-5, "{enc:?} ({v}, {l}): {d}");
        }
        assert!(g.reconstruct(&gm, m.views.len(), 0).is_err());
    }
}

// ---- Kernel 2 ----

fn meso_grid(m: &Material) -> fbtf_meso::VdimGrid {
    let g = m.vdim_grid.as_ref().unwrap();
    fbtf_meso::VdimGrid {
        spec: fbtf_meso::VdimGridSpec {
            n_theta: g.n_theta,
            n_phi: g.n_phi,
            theta_max_deg: f64::from(g.theta_max_deg),
        },
        width: m.width,
        height: m.height,
        reference: m.vdim_ref.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
        data: g.data.clone(),
    }
}

fn grid_queries(m: &Material, n: usize) -> Vec<(u32, u32, f32, f32)> {
    let mut rng = SplitMix64::new(11);
    let g = m.vdim_grid.as_ref().unwrap();
    let mut q: Vec<(u32, u32, f32, f32)> = (0..n)
        .map(|_| {
            (
                (rng.next_u64() % m.width as u64) as u32,
                (rng.next_u64() % m.height as u64) as u32,
                (rng.next_f64() * 95.0 - 5.0) as f32,
                (rng.next_f64() * 400.0 - 20.0) as f32,
            )
        })
        .collect();
    // Grid views exactly, the pole, θ_max and φ = 0 / 360.
    for p in 0..g.n_theta {
        for b in 0..g.n_phi {
            let t = p as f32 * g.theta_max_deg / (g.n_theta - 1) as f32;
            q.push((3, 4, t, 360.0 * b as f32 / g.n_phi as f32));
        }
    }
    q.extend([(0, 0, 0.0, 0.0), (1, 2, 80.0, 359.9), (5, 5, 40.0, 360.0)]);
    q
}

#[test]
fn grid_reference_follows_the_normative_rule() {
    let m = default_material();
    let g = m.vdim_grid.as_ref().unwrap();
    let mg = meso_grid(m);
    let mut worst = 0.0f32;
    for (i, j, t, p) in grid_queries(m, 4000) {
        let a = cpu::grid_offset(g, m.width, m.height, i as usize, j as usize, t, p);
        let b = mg.offset(i as usize, j as usize, t, p);
        worst = worst.max((a[0] - b[0]).abs()).max((a[1] - b[1]).abs());
    }
    assert!(worst < 1e-6, "{worst}");
    // At a grid view the stored (d, δ) comes back.
    let s = g.data[((3 * g.n_phi + 2) * m.height + 4) * m.width + 6];
    let t = 3.0 * g.theta_max_deg / (g.n_theta - 1) as f32;
    let o = cpu::grid_offset(g, m.width, m.height, 6, 4, t, 90.0);
    assert!((o[0] - s[0] * s[1]).abs() < 1e-6 && (o[1] - s[0] * s[2]).abs() < 1e-6);
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn grid_on_the_device_matches_the_rule_through_buffer_and_texture() {
    let g = gpu();
    let m = default_material();
    let gm = g.upload(m).unwrap();
    let mg = meso_grid(m);
    let q = grid_queries(m, 4000);
    let want: Vec<[f32; 2]> = q
        .iter()
        .map(|&(i, j, t, p)| mg.offset(i as usize, j as usize, t, p))
        .collect();
    let diff = |got: &[[f32; 2]]| {
        got.iter()
            .zip(&want)
            .map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()))
            .fold(0.0f32, f32::max)
    };
    let buf = g.vdim_grid(&gm, &q, false).unwrap();
    assert!(diff(&buf) < 1e-5, "buffer path: {}", diff(&buf));
    if gm.grid_texture {
        let tex = g.vdim_grid(&gm, &q, true).unwrap();
        // Hardware filtering may quantize its weights (8 fractional bits is common); the
        // offsets here are below 0.25, so 1/256 of their range bounds the error.
        let dmax = m
            .vdim_grid
            .as_ref()
            .unwrap()
            .data
            .iter()
            .map(|s| s[0])
            .fold(0.0, f32::max);
        let d = diff(&tex);
        eprintln!("texture path: max error {d} (offsets up to {dmax})");
        assert!(d < dmax / 128.0 + 1e-5, "texture path: {d}");
    } else {
        eprintln!("the device does not filter Rgba32Float: texture path not tested");
        assert!(g.vdim_grid(&gm, &q, true).is_err());
    }
    assert!(
        g.vdim_grid(&gm, &[(m.width as u32, 0, 0.0, 0.0)], false)
            .is_err()
    );
}

// ---- Kernel 3 ----

/// Every 17-bit normal code with a random colour, plus all-ones and all-zeros words.
fn all_codes(rng: &mut SplitMix64) -> Vec<u32> {
    let mut words: Vec<u32> = (0..1u32 << 17)
        .map(|n| fbtf_quant::pack(n, (rng.next_u64() & 0x7FFF) as u16))
        .collect();
    words.extend([0, u32::MAX, 0x7FFF_FFFF]);
    words
}

#[test]
fn dequantization_reference_decodes_every_valid_code() {
    let mut rng = SplitMix64::new(3);
    for scheme in AppearanceScheme::all() {
        let words = all_codes(&mut rng);
        let want = cpu::dequantize(scheme, &words);
        let valid = want.iter().filter(|d| d.valid).count() as u32;
        assert_eq!(
            valid,
            scheme.normal.valid_codes()
                + 1
                + u32::from(scheme.normal == fbtf_quant::NormalScheme::Sf17) * 2,
            "{}",
            scheme.id()
        );
    }
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn dequantization_is_bit_exact_for_every_code_of_every_scheme() {
    let mut rng = SplitMix64::new(3);
    for scheme in AppearanceScheme::all() {
        let m = material(&SyntheticOptions {
            size: 4,
            flat: 4,
            views: fbtf_testkit::synthetic::small_directions()[..3].to_vec(),
            lights: fbtf_testkit::synthetic::small_directions()[..3].to_vec(),
            scheme: Some(scheme),
            grid: None,
            ..Default::default()
        });
        assert_eq!(m.scheme, scheme);
        let words = all_codes(&mut rng);
        let want = cpu::dequantize(scheme, &words);
        let g = gpu();
        let gm = g.upload(&m).unwrap();
        let got = g.dequantize(&gm, &words).unwrap();
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!(
                a.valid == b.valid
                    && a.rgb == b.rgb
                    && a.normal.map(f32::to_bits) == b.normal.map(f32::to_bits),
                "{}: word {:#010x}: device {a:?}, fbtf-quant {b:?}",
                scheme.id(),
                words[k]
            );
        }
    }
}

// ---- Kernel 4 ----

/// Queries at the reference texel centres from view `v` under light `l`.
fn texel_queries(m: &Material, v: usize, l: usize) -> Vec<([f32; 2], [f32; 3], [f32; 3])> {
    let vd = m.views[v].to_vector().map(|x| x as f32);
    let ld = m.lights[l].to_vector().map(|x| x as f32);
    let mut q = Vec::new();
    for j in 0..m.height {
        for i in 0..m.width {
            let (x, y) = (
                (i as f32 + 0.5) / m.width as f32,
                (j as f32 + 0.5) / m.height as f32,
            );
            q.push(([x, y], vd, ld));
        }
    }
    q
}

const SAMPLE_PAIRS: [(usize, usize); 4] = [(0, 0), (4, 9), (13, 2), (18, 18)];

#[test]
fn btf_sampling_at_sample_directions_is_the_classic_image() {
    let m = default_material();
    for (v, l) in SAMPLE_PAIRS {
        let img = cpu::reconstruct(m, v, l);
        let q = texel_queries(m, v, l);
        let s: Vec<[f32; 3]> = q
            .iter()
            .map(|(p, a, b)| cpu::btf_sample(m, p[0], p[1], *a, *b))
            .collect();
        assert!(
            max_diff3(&s, &img) < 1e-4,
            "({v}, {l}): {}",
            max_diff3(&s, &img)
        );
    }
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn btf_sampling_on_the_device_at_sample_directions_is_the_classic_image() {
    let m = default_material();
    let g = gpu();
    let gm = g.upload(m).unwrap();
    for (v, l) in SAMPLE_PAIRS {
        let d = g.btf_sample(&gm, &texel_queries(m, v, l)).unwrap();
        let img = cpu::reconstruct(m, v, l);
        assert!(max_diff3(&d, &img) < 1e-4, "({v}, {l})");
    }
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn btf_sampling_on_the_device_matches_the_reference_anywhere() {
    let g = gpu();
    let m = default_material();
    let gm = g.upload(m).unwrap();
    let mut rng = SplitMix64::new(5);
    let q: Vec<([f32; 2], [f32; 3], [f32; 3])> = (0..20000)
        .map(|_| {
            (
                [
                    (rng.next_f64() * 3.0 - 1.0) as f32,
                    (rng.next_f64() * 3.0 - 1.0) as f32,
                ],
                rand_dir(&mut rng, 85.0),
                rand_dir(&mut rng, 85.0),
            )
        })
        .collect();
    let want: Vec<[f32; 3]> = q
        .iter()
        .map(|(p, a, b)| cpu::btf_sample(m, p[0], p[1], *a, *b))
        .collect();
    let got = g.btf_sample(&gm, &q).unwrap();
    let d = max_diff3(&got, &want);
    assert!(d < 1e-4, "{d}");
    // The values vary: a kernel returning a constant would not pass.
    let spread = want.iter().map(|c| c[0]).fold(0.0f32, f32::max)
        - want.iter().map(|c| c[0]).fold(1.0f32, f32::min);
    assert!(spread > 0.2, "{spread}");
}

// ---- Factorized reflectance (spec §9.11) ----

/// The default synthetic material compressed with 6 luminance components, loaded as its factors.
fn factor_material() -> &'static (Material, Vec<u8>) {
    static M: OnceLock<(Material, Vec<u8>)> = OnceLock::new();
    M.get_or_init(|| {
        let r = Reader::from_bytes(synthetic(&SyntheticOptions::default()).unwrap()).unwrap();
        let opts = fbtf_compress::Options::default().with_components(6);
        let f = fbtf_compress::factorize(&r, &opts, &|_, _, _| {}).unwrap();
        let mut w = fbtf::Writer::in_memory(
            fbtf_compress::output_meta(&r, &f),
            fbtf::WriterOptions::default(),
        )
        .unwrap();
        fbtf_compress::write_factorized(&r, &f, &mut w, 3).unwrap();
        let bytes = w.finish().unwrap();
        let rr = Reader::from_bytes(bytes.clone()).unwrap();
        (Material::load(&rr, &LoadOptions::default()).unwrap(), bytes)
    })
}

#[test]
fn factor_samples_are_the_readers_decoded_samples() {
    let (m, bytes) = factor_material();
    assert_eq!(m.format, fbtf_gpu::TexelFormat::Factors);
    assert_eq!(m.views.len(), m.view_indices.len());
    let r = Reader::from_bytes(bytes.clone()).unwrap();
    let mut worst = 0f32;
    for (v, l) in SAMPLE_PAIRS {
        let img = r
            .read_image_linear(m.view_indices[v] as u64, l as u64, 0)
            .unwrap();
        for b in 0..m.flat_height {
            for a in 0..m.flat_width {
                let s = m.sample(v, l, a, b);
                let t = (b * m.flat_width + a) * 3;
                for k in 0..3 {
                    worst = worst.max((s[k] - img[t + k]).abs());
                }
            }
        }
    }
    // The reader's samples of a u8_srgb file are its 8-bit codes (annex FZ.2.4); the kernels
    // use the unrounded value: at most half a code apart in sRGB, which the transfer's steepest
    // slope (2.4/1.055, at 1) makes at most 0.5/255 · 2.4/1.055 in linear.
    assert!(worst <= 0.5 / 255.0 * 2.4 / 1.055 + 1e-6, "{worst}");
    assert!(worst > 0.0, "the unrounded values are not the codes");
}

#[test]
fn filtered_factors_at_texel_centres_are_the_samples() {
    // At a flat texel centre the bilinear weights are (1, 0, 0, 0): filtering the factors first
    // (annex FZ.2.5) gives the decoded sample itself, bit for bit.
    let (m, _) = factor_material();
    for (v, l) in SAMPLE_PAIRS {
        for (a, b) in [(0, 0), (3, 5), (m.flat_width - 1, m.flat_height - 1)] {
            let uv = [
                (a as f32 + 0.5) / m.flat_width as f32,
                (b as f32 + 0.5) / m.flat_height as f32,
            ];
            let got = cpu::factor_view(m, v, [l as u32, 0, 0], [1.0, 0.0, 0.0], uv);
            assert_eq!(got, m.sample(v, l, a, b), "({v}, {l}) at ({a}, {b})");
        }
    }
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn btf_sampling_of_factors_on_the_device_matches_the_reference() {
    let g = gpu();
    let (m, _) = factor_material();
    let gm = g.upload(m).unwrap();
    let mut rng = SplitMix64::new(11);
    let q: Vec<([f32; 2], [f32; 3], [f32; 3])> = (0..20000)
        .map(|_| {
            (
                [rng.next_f64() as f32, rng.next_f64() as f32],
                rand_dir(&mut rng, 85.0),
                rand_dir(&mut rng, 85.0),
            )
        })
        .collect();
    let want: Vec<[f32; 3]> = q
        .iter()
        .map(|(p, a, b)| cpu::btf_sample(m, p[0], p[1], *a, *b))
        .collect();
    let got = g.btf_sample(&gm, &q).unwrap();
    let d = max_diff3(&got, &want);
    // f32 sums in the same order; pow on the device against powf: far below f16 rounding
    // (2^-11 relative)
    assert!(d < 1e-4, "{d}");
    let spread = want.iter().map(|c| c[0]).fold(0.0f32, f32::max)
        - want.iter().map(|c| c[0]).fold(1.0f32, f32::min);
    assert!(spread > 0.1, "{spread}");
}

// ---- Factorized reflectance with factor_visibility (annex FZ.1.7, FZ.2.2a) ----

/// A `factor_visibility` code for light `l` at flat texel `(a, b)`: a pattern that moves with the
/// light, with texels in shadow (0), fully lit (255) and partly lit between.
fn shadow_code(l: usize, a: usize, b: usize) -> u8 {
    [0, 0, 40, 128, 200, 255, 255, 255][(a + 2 * b + 3 * l) % 8]
}

/// The default synthetic material compressed with 4 luminance components and `--shadows on`,
/// its level-0 `factor_visibility` replaced by [`shadow_code`] (the synthetic bumps cast no
/// shadow, so the codes found from the samples are all 255), loaded as its factors.
fn shadowed_factor_material() -> &'static (Material, Vec<u8>) {
    static M: OnceLock<(Material, Vec<u8>)> = OnceLock::new();
    M.get_or_init(|| {
        let r = Reader::from_bytes(synthetic(&SyntheticOptions::default()).unwrap()).unwrap();
        let opts = fbtf_compress::Options::default()
            .with_components(4)
            .with_shadows(true);
        let mut f = fbtf_compress::factorize(&r, &opts, &|_, _, _| {}).unwrap();
        let meta = r.meta();
        let (fw, fh, nl) = (
            meta.flat.width as usize,
            meta.flat.height as usize,
            meta.lights.len(),
        );
        let level0 = f
            .visibility
            .iter_mut()
            .find(|(lv, _)| *lv == 0)
            .expect("--shadows on writes factor_visibility at level 0");
        assert_eq!(level0.1.len(), nl * fh * fw);
        for l in 0..nl {
            for b in 0..fh {
                for a in 0..fw {
                    level0.1[(l * fh + b) * fw + a] = shadow_code(l, a, b);
                }
            }
        }
        let mut w = fbtf::Writer::in_memory(
            fbtf_compress::output_meta(&r, &f),
            fbtf::WriterOptions::default(),
        )
        .unwrap();
        fbtf_compress::write_factorized(&r, &f, &mut w, 3).unwrap();
        let bytes = w.finish().unwrap();
        let rr = Reader::from_bytes(bytes.clone()).unwrap();
        (Material::load(&rr, &LoadOptions::default()).unwrap(), bytes)
    })
}

/// The same material decoded as if it had no `factor_visibility`.
fn without_visibility(m: &Material) -> Material {
    let mut u = m.clone();
    u.factors.visibility_offset = None;
    u
}

#[test]
fn visibility_codes_are_packed_four_to_a_word() {
    let (m, bytes) = shadowed_factor_material();
    assert_eq!(m.format, fbtf_gpu::TexelFormat::Factors);
    let r = Reader::from_bytes(bytes.clone()).unwrap();
    let f = r.factors(0).unwrap().unwrap();
    let q = f
        .visibility
        .as_ref()
        .expect("the file has factor_visibility");
    let o = m.factors.visibility_offset.expect("loaded");
    // after the angular and spatial factors, the last words of the buffer
    assert!(o >= m.factors.spatial_offset);
    assert_eq!(m.reflectance.len(), o + q.len().div_ceil(4));
    let (fw, fh) = (m.flat_width, m.flat_height);
    for l in 0..m.lights.len() {
        for b in 0..fh {
            for a in 0..fw {
                let t = b * fw + a;
                assert_eq!(q[(l * fh + b) * fw + a], shadow_code(l, a, b));
                assert_eq!(
                    m.factor_share(l, a, b).to_bits(),
                    f.share(l, t).to_bits(),
                    "light {l} at ({a}, {b})"
                );
            }
        }
    }
    // a level without the layer: every share is 1
    let (plain, _) = factor_material();
    assert_eq!(plain.factors.visibility_offset, None);
    assert_eq!(plain.factor_share(3, 1, 2), 1.0);
}

#[test]
fn factor_samples_with_visibility_are_the_readers_decoded_samples() {
    let (m, bytes) = shadowed_factor_material();
    let r = Reader::from_bytes(bytes.clone()).unwrap();
    let unshadowed = without_visibility(m);
    let (fw, fh) = (m.flat_width, m.flat_height);
    let mut img = vec![0f32; fh * fw * 3];
    let (mut worst, mut worst_unshadowed) = (0f32, 0f32);
    let mut dark = 0;
    for (v, l) in SAMPLE_PAIRS {
        r.read_reflectance_linear_into(
            0,
            &[m.view_indices[v] as u64, l as u64, 0, 0, 0],
            &[1, 1, fh as u64, fw as u64, 3],
            &mut img,
        )
        .unwrap();
        for b in 0..fh {
            for a in 0..fw {
                let s = m.sample(v, l, a, b);
                let u = unshadowed.sample(v, l, a, b);
                let t = (b * fw + a) * 3;
                if shadow_code(l, a, b) == 0 {
                    // in shadow: black, on both sides
                    assert_eq!(s, [0.0; 3], "({v}, {l}) at ({a}, {b})");
                    assert_eq!(&img[t..t + 3], &[0.0; 3], "reader ({v}, {l}) at ({a}, {b})");
                    dark += 1;
                }
                for k in 0..3 {
                    worst = worst.max((s[k] - img[t + k]).abs());
                    worst_unshadowed = worst_unshadowed.max((u[k] - img[t + k]).abs());
                }
            }
        }
    }
    assert!(dark > 0);
    // the 8-bit codes of the reader against the kernels' unrounded values: at most half a code
    // (see factor_samples_are_the_readers_decoded_samples)
    let tol = 0.5 / 255.0 * 2.4 / 1.055 + 1e-6;
    assert!(worst <= tol, "{worst}");
    // the shares matter: decoding without them is far from the reader's samples
    assert!(
        worst_unshadowed > 20.0 * tol,
        "without the shares: {worst_unshadowed}"
    );
}

#[test]
fn filtered_factors_with_visibility_at_texel_centres_are_the_samples() {
    // At a flat texel centre the weights are (1, 0, 0, 0) for the shares as for the factors.
    let (m, _) = shadowed_factor_material();
    let (fw, fh) = (m.flat_width, m.flat_height);
    let centre = |a: usize, b: usize| [(a as f32 + 0.5) / fw as f32, (b as f32 + 0.5) / fh as f32];
    for (v, l) in SAMPLE_PAIRS {
        for (a, b) in [(0, 0), (3, 5), (6, 1), (fw - 1, fh - 1)] {
            let got = cpu::factor_view(m, v, [l as u32, 0, 0], [1.0, 0.0, 0.0], centre(a, b));
            assert_eq!(got, m.sample(v, l, a, b), "({v}, {l}) at ({a}, {b})");
        }
    }
    // Between texels the shares are filtered: halfway between a lit texel and one in shadow
    // the light's value lies strictly between none and the unshadowed value. Light 0, row 0:
    // codes 0 at a = 0, 1 and 255 at a = 5, 6, 7.
    let (v, l, b) = (4, 0, 0);
    assert_eq!((shadow_code(l, 1, b), shadow_code(l, 5, b)), (0, 255));
    let mid = [1.0 / fw as f32, 0.5 / fh as f32]; // between a = 0 and a = 1: both in shadow
    assert_eq!(
        cpu::factor_view(m, v, [l as u32, 0, 0], [1.0, 0.0, 0.0], mid),
        [0.0; 3]
    );
    let mid = [6.0 / fw as f32, 0.5 / fh as f32]; // between a = 5 and 6: both lit
    let unshadowed = without_visibility(m);
    let lit = cpu::factor_view(m, v, [l as u32, 0, 0], [1.0, 0.0, 0.0], mid);
    assert_eq!(
        lit,
        cpu::factor_view(&unshadowed, v, [l as u32, 0, 0], [1.0, 0.0, 0.0], mid)
    );
    let edge = [5.0 / fw as f32, 0.5 / fh as f32]; // between a = 4 (200) and a = 5 (255)
    let got = cpu::factor_view(m, v, [l as u32, 0, 0], [1.0, 0.0, 0.0], edge);
    let full = cpu::factor_view(&unshadowed, v, [l as u32, 0, 0], [1.0, 0.0, 0.0], edge);
    for k in 0..3 {
        assert!(got[k] < full[k] && got[k] > 0.0, "{got:?} {full:?}");
    }
}

/// Random queries over one tile.
fn factor_queries(seed: u64, n: usize) -> Vec<([f32; 2], [f32; 3], [f32; 3])> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            (
                [rng.next_f64() as f32, rng.next_f64() as f32],
                rand_dir(&mut rng, 85.0),
                rand_dir(&mut rng, 85.0),
            )
        })
        .collect()
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn factors_with_visibility_on_the_device_match_the_reference() {
    let g = gpu();
    let (m, _) = shadowed_factor_material();
    let gm = g.upload(m).unwrap();
    let unshadowed = without_visibility(m);
    // kernel 1: factor_sample at the four texels of each lookup
    for (v, l) in SAMPLE_PAIRS {
        let want = cpu::reconstruct(m, v, l);
        let got = g.reconstruct(&gm, v, l).unwrap();
        let d = max_diff3(&got, &want);
        assert!(d < 1e-4, "reconstruct ({v}, {l}): {d}");
        let du = max_diff3(&got, &cpu::reconstruct(&unshadowed, v, l));
        assert!(du > 0.05, "reconstruct ({v}, {l}) without the shares: {du}");
    }
    // kernel 4: factor_view, the shares filtered as the factors
    let q = factor_queries(13, 20000);
    let want: Vec<[f32; 3]> = q
        .iter()
        .map(|(p, a, b)| cpu::btf_sample(m, p[0], p[1], *a, *b))
        .collect();
    let got = g.btf_sample(&gm, &q).unwrap();
    let d = max_diff3(&got, &want);
    assert!(d < 1e-4, "{d}");
    let unshadowed_want: Vec<[f32; 3]> = q
        .iter()
        .map(|(p, a, b)| cpu::btf_sample(&unshadowed, p[0], p[1], *a, *b))
        .collect();
    let du = max_diff3(&got, &unshadowed_want);
    assert!(du > 0.05, "without the shares: {du}");
    // the renderer
    let p = render_params(Shape::Sphere, Mode::Btf);
    let c = render_cpu(m, &p).unwrap();
    let d = g.render(&gm, &p).unwrap();
    let (bad, worst) = compare_renders(&d, &c);
    assert!(bad * 200 <= c.len(), "{bad} pixels differ, up to {worst}");
    let (moved, _) = compare_renders(&c, &render_cpu(&unshadowed, &p).unwrap());
    assert!(moved * 10 > c.len(), "only {moved} pixels show the shadows");
}

// ---- Renderer ----

fn compare_renders(a: &[u32], b: &[u32]) -> (usize, u32) {
    let mut bad = 0;
    let mut worst = 0;
    for (x, y) in a.iter().zip(b) {
        let d = (0..3)
            .map(|k| ((x >> (8 * k)) & 255).abs_diff((y >> (8 * k)) & 255))
            .max()
            .unwrap_or(0);
        worst = worst.max(d);
        if d > 1 {
            bad += 1;
        }
    }
    (bad, worst)
}

fn render_params(shape: Shape, mode: Mode) -> RenderParams {
    RenderParams {
        width: 96,
        height: 80,
        shape,
        mode,
        view: fbtf::Direction::new(35.0, 20.0),
        light: fbtf::Direction::new(40.0, 200.0),
        tiles: 2.0,
    }
}

#[test]
fn reference_renders_show_the_material_and_the_background() {
    let m = default_material();
    for shape in [Shape::Plane, Shape::Sphere] {
        for mode in [Mode::Phong, Mode::Btf] {
            let c = render_cpu(m, &render_params(shape, mode)).unwrap();
            let distinct: std::collections::HashSet<u32> = c.iter().copied().collect();
            assert!(
                distinct.len() > 50,
                "{shape:?} {mode:?}: {} colours",
                distinct.len()
            );
            if shape == Shape::Sphere {
                assert_eq!(c[0], BACKGROUND);
                assert_ne!(c[40 * 96 + 48], BACKGROUND);
            }
        }
    }
}

#[test]
#[ignore = "needs a GPU adapter (CI: lavapipe)"]
fn renders_on_the_device_match_the_reference() {
    let m = default_material();
    let g = gpu();
    let gm = g.upload(m).unwrap();
    for shape in [Shape::Plane, Shape::Sphere] {
        for mode in [Mode::Phong, Mode::Btf] {
            let p = render_params(shape, mode);
            let c = render_cpu(m, &p).unwrap();
            let d = g.render(&gm, &p).unwrap();
            let (bad, worst) = compare_renders(&d, &c);
            assert!(
                bad * 200 <= c.len(),
                "{shape:?} {mode:?}: {bad} pixels differ, up to {worst}"
            );
        }
    }
}

#[test]
fn parallax_moves_the_plane_render_with_the_view() {
    let m = default_material();
    let p = |t: f64| RenderParams {
        width: 64,
        height: 64,
        shape: Shape::Plane,
        mode: Mode::Phong,
        view: fbtf::Direction::new(t, 0.0),
        light: fbtf::Direction::new(0.0, 0.0),
        tiles: 1.0,
    };
    let a = render_cpu(m, &p(0.0)).unwrap();
    let b = render_cpu(m, &p(60.0)).unwrap();
    let (bad, _) = compare_renders(&a, &b);
    assert!(bad > 64 * 64 / 10, "only {bad} pixels moved");
}

// ---- Loading ----

#[test]
fn loading_falls_back_to_a_coarser_level_then_to_fewer_views() {
    let bytes = synthetic(&SyntheticOptions {
        level1: true,
        ..Default::default()
    })
    .unwrap();
    let r = Reader::from_bytes(bytes).unwrap();
    let full = Material::load(&r, &LoadOptions::default()).unwrap();
    assert_eq!((full.level, full.views.len(), full.flat_width), (0, 19, 24));
    let l0 = (full.reflectance.len() * 4) as u64;
    let m = Material::load(
        &r,
        &LoadOptions {
            max_bytes: Some(l0 - 1),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        (m.level, m.views.len(), m.flat_width, m.width),
        (1, 19, 12, 8)
    );
    let m = Material::load(
        &r,
        &LoadOptions {
            max_bytes: Some(l0 / 4 / 3),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(m.level, 1);
    assert!(
        m.views.len() < 19 && m.views.len() >= 5,
        "{}",
        m.views.len()
    );
    assert!((m.reflectance.len() * 4) as u64 <= l0 / 12);
    assert!(m.view_indices.contains(&0), "the zenith is kept");
    assert_eq!(m.view_mesh.points.len(), m.views.len());
    assert!(
        Material::load(
            &r,
            &LoadOptions {
                max_bytes: Some(100),
                ..Default::default()
            }
        )
        .is_err()
    );
    let m = Material::load(
        &r,
        &LoadOptions {
            views: Some(vec![0, 5]),
            level: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(m.view_indices, vec![0, 5]);
    assert_eq!(m.vdim_offset.len(), 2 * 8 * 8 * 2);
}

#[test]
fn files_without_appearance_words_get_derived_normals() {
    let m = material(&SyntheticOptions {
        scheme: None,
        flat: 16,
        ..Default::default()
    });
    assert_eq!(m.appearance_source, AppearanceSource::Derived);
    let truth = material(&SyntheticOptions {
        flat: 16,
        ..Default::default()
    });
    let mut sum = 0.0;
    for (a, b) in m.appearance.iter().zip(&truth.appearance) {
        let (na, _) = m.scheme.decode(*a).unwrap();
        let (nb, _) = truth.scheme.decode(*b).unwrap();
        let c = (na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2]).clamp(-1.0, 1.0);
        sum += f64::from(c).acos().to_degrees();
    }
    let mean = sum / m.appearance.len() as f64;
    assert!(mean < 8.0, "mean normal error {mean}°");
}

#[test]
fn png_is_written_atomically_top_row_first() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.png");
    let px: Vec<u32> = (0..6u32).map(|k| 0xFF00_0000 | (k * 40)).collect();
    fbtf_gpu::write_png(&path, 3, 2, &px).unwrap();
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
    let mut rd = dec.read_info().unwrap();
    let mut buf = vec![0; rd.output_buffer_size().unwrap()];
    let info = rd.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (3, 2));
    let red: Vec<u8> = buf.chunks(3).map(|c| c[0]).collect();
    assert_eq!(red, vec![0, 40, 80, 120, 160, 200]);
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "no temporary left"
    );
    assert!(fbtf_gpu::write_png(&path, 4, 2, &px).is_err());
}
