//! The UBO2014 reader on a synthetic Bonn-sized DFMF (151 views × 151 lights, 400² texels,
//! 32 half-float components per channel, about 35 MB; `examples/ubo_synthetic` writes the same
//! file), generated at bench time: open, one image (factor cache warm, cold after open, and off),
//! one ABRDF, one whole view (cache on and off), and beside the view a plain half→float
//! conversion of the same number of values (the memory-bound floor of any decoder).
//!
//! `cargo bench -p fbtf-classic --bench ubo` (`UBO_BENCH_SIDE=200` for a quicker run).

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use fbtf_classic::ubo::UboBtf;
use half::slice::HalfFloatSliceExt;

#[path = "../examples/ubo_synthetic/synthetic.rs"]
mod synthetic;

const K: usize = 32;

fn bench(c: &mut Criterion) {
    let side: usize = std::env::var("UBO_BENCH_SIDE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(400);
    let texels = side * side;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic.btf");
    synthetic::write(&path, side, K).unwrap();
    eprintln!(
        "synthetic DFMF: {} MB, 151×151 directions, {side}² texels, {K} components",
        std::fs::metadata(&path).unwrap().len() >> 20
    );
    let b = UboBtf::open(&path).unwrap();
    let mut g = c.benchmark_group("ubo");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function("open", |x| {
        x.iter(|| black_box(UboBtf::open(&path).unwrap()))
    });
    g.bench_function("image (view 75, light 75)", |x| {
        x.iter(|| black_box(b.read_image(75, 75).unwrap()))
    });
    g.bench_function("open + first image (factors decoded)", |x| {
        x.iter(|| black_box(UboBtf::open(&path).unwrap().read_image(75, 75).unwrap()))
    });
    let uncached = UboBtf::open(&path).unwrap();
    uncached.set_factor_cache(false);
    g.bench_function("image, factor cache off", |x| {
        x.iter(|| black_box(uncached.read_image(75, 75).unwrap()))
    });
    g.bench_function("abrdf (texel side/2, side/2)", |x| {
        x.iter(|| black_box(b.read_abrdf(side / 2, side / 2).unwrap()))
    });
    g.bench_function("view 75 (151 images)", |x| {
        x.iter(|| black_box(b.read_view(75).unwrap()))
    });
    g.bench_function("view 75, factor cache off", |x| {
        x.iter(|| black_box(uncached.read_view(75).unwrap()))
    });
    let n = 151 * texels * 3;
    let halves: Vec<half::f16> = (0..n)
        .map(|i| half::f16::from_f32((i % 1000) as f32))
        .collect();
    let mut out = vec![0.0f32; n];
    g.bench_function("baseline: half→f32 of one view's values", |x| {
        x.iter(|| {
            halves.convert_to_f32_slice(&mut out);
            black_box(&out);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
