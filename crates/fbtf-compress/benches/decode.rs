//! Decoding a factorized file (spec §9.11): one flat image, one classic image rebuilt through the
//! VDIM, one ABRDF, warm (the factors decoded once by the first read, as an engine keeps them).
//!
//! The file is a 256×256 × 81 × 81 RGB material with 32/8/8 components (`FBTF_BENCH_SIZE`,
//! `FBTF_BENCH_COMPONENTS` and `FBTF_BENCH_CHROMA`, a quarter of the components by default,
//! change them) whose factors and VDIM are made here: decoding costs
//! the same whatever the values. `cargo bench -p fbtf-compress --bench decode`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fbtf::factor::{FactorColour, FactorModel, FactorTransfer};
use fbtf::*;
use half::f16;

fn env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn file() -> Vec<u8> {
    let n = env("FBTF_BENCH_SIZE", 256);
    let k = env("FBTF_BENCH_COMPONENTS", 32);
    let kc = env("FBTF_BENCH_CHROMA", (k / 4).max(2)).min(k);
    let d = DirectionSet::preset("ubo2003-81").unwrap();
    let (v, l) = (d.len() as u64, d.len() as u64);
    let meta = Metadata::new(
        "decode bench",
        Resolution {
            width: n,
            height: n,
        },
        Resolution {
            width: n,
            height: n,
        },
        d.clone(),
        d,
        Samples::rgb(SampleEncoding::U8Srgb),
        Provenance::this_tool("decode bench", vec![]),
    );
    let model = FactorModel {
        components: vec![k as usize, kc as usize, kc as usize],
        colour: FactorColour::YCoCg,
        transfer: FactorTransfer::Srgb,
    };
    let mut w = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    let rnd = |i: u64| ((i.wrapping_mul(2654435761) >> 7) % 1000) as f32 / 1000.0;
    let f16s = |len: u64, f: &dyn Fn(u64) -> f32| -> Vec<u8> {
        (0..len)
            .flat_map(|i| f16::from_f32(f(i)).to_le_bytes())
            .collect()
    };
    let mut a = ArraySpec::new(
        "factor_angular",
        0,
        DType::F16,
        &[3, k, v, l],
        &[1, k, v, l],
    );
    for (key, val) in model.attrs() {
        a = a.with_attr(key, val);
    }
    let id = w.add_array(a).unwrap();
    w.write_array(id, &f16s(3 * k * v * l, &|i| 0.1 * rnd(i)))
        .unwrap();
    let id = w
        .add_array(ArraySpec::new(
            "factor_spatial",
            0,
            DType::F16,
            &[3, k, n, n],
            &[1, k, 64.min(n), 64.min(n)],
        ))
        .unwrap();
    w.write_array(id, &f16s(3 * k * n * n, &|i| rnd(i + 7)))
        .unwrap();
    let refs: Vec<u8> = (0..n * n)
        .flat_map(|t| {
            let (i, j) = (t % n, t / n);
            [(i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32]
        })
        .flat_map(f32::to_le_bytes)
        .collect();
    let id = w
        .add_array(ArraySpec::new(
            "vdim_ref",
            0,
            DType::F32,
            &[n, n, 2],
            &[n, n, 2],
        ))
        .unwrap();
    w.write_array(id, &refs).unwrap();
    let id = w
        .add_array(ArraySpec::new(
            "vdim_offset",
            0,
            DType::F16,
            &[v, n, n, 2],
            &[1, n, n, 2],
        ))
        .unwrap();
    w.write_array(id, &f16s(v * n * n * 2, &|i| 0.02 * (rnd(i + 3) - 0.5)))
        .unwrap();
    w.finish().unwrap()
}

fn decode(c: &mut Criterion) {
    let r = Reader::from_bytes(file()).unwrap();
    let [_, _, h, wd, ch] = r.reflectance_shape(0).unwrap();
    let mut img = vec![0f32; (h * wd * ch) as usize];
    // warm: the first read decodes the factors once
    r.read_image_linear_into(0, 0, 0, &mut img).unwrap();
    let view = r.classic_view(40, 0).unwrap();
    let mut g = c.benchmark_group("factorized decode");
    g.bench_function("flat image (linear)", |b| {
        b.iter(|| {
            r.read_image_linear_into(black_box(40), 17, 0, &mut img)
                .unwrap()
        })
    });
    g.bench_function("flat image (u8 samples)", |b| {
        b.iter(|| black_box(r.read_image(black_box(40), 17, 0).unwrap()))
    });
    g.bench_function("classic image, VDIM lookup kept", |b| {
        b.iter(|| {
            r.read_image_linear_into(black_box(40), 17, 0, &mut img)
                .unwrap();
            black_box(view.rebuild(&img))
        })
    });
    g.bench_function("classic image, VDIM read too", |b| {
        b.iter(|| {
            let view = r.classic_view(black_box(40), 0).unwrap();
            r.read_image_linear_into(40, 17, 0, &mut img).unwrap();
            black_box(view.rebuild(&img))
        })
    });
    let mut abrdf = vec![0f32; 81 * 81 * 3];
    g.bench_function("ABRDF (linear)", |b| {
        b.iter(|| {
            r.read_abrdf_linear_into(black_box(100), 57, 0, &mut abrdf)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);
