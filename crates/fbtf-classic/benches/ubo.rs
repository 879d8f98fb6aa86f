//! The UBO2014 reader on a synthetic Bonn-sized DFMF (151 views × 151 lights, 400² texels,
//! 32 half-float components per channel, about 35 MB), generated at bench time: open, one
//! image, one ABRDF, one whole view, and beside the view a plain half→float conversion of the
//! same number of values (the memory-bound floor of any decoder).
//!
//! `cargo bench -p fbtf-classic --bench ubo` (`UBO_BENCH_SIDE=200` for a quicker run).

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use fbtf::Direction;
use fbtf_classic::ubo::{ColorModel, ColorTransform, UboBtf};
use fbtf_classic::ubo_write::{self, DfmfChannel, UboHeader};
use half::slice::HalfFloatSliceExt;

const K: usize = 32;

/// The UBO dome: 151 directions in 10 rings.
fn dome() -> Vec<Direction> {
    let rings = [
        (0.0, 1, 0.0),
        (11.0, 6, 15.0),
        (23.5, 12, 0.0),
        (30.0, 12, 15.0),
        (37.5, 12, 0.0),
        (45.0, 18, 0.0),
        (52.5, 18, 7.5),
        (60.0, 24, 0.0),
        (67.5, 24, 7.5),
        (75.0, 24, 0.0),
    ];
    rings
        .iter()
        .flat_map(|&(t, n, o)| {
            (0..n).map(move |k| Direction::new(t, o + 360.0 * k as f64 / n as f64))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let side: usize = std::env::var("UBO_BENCH_SIDE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(400);
    let d = dome();
    assert_eq!(d.len(), 151);
    let h = UboHeader::new(&d, &d, side, side);
    let (pairs, texels) = (h.pairs(), side * side);
    let mut state = 1u32;
    let mut rnd = move || {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5
    };
    let ch: Vec<DfmfChannel> = (0..3)
        .map(|_| DfmfChannel {
            k: K,
            s: vec![1.0; K],
            u: (0..pairs * K).map(|_| rnd()).collect(),
            sxv: (0..texels * K).map(|_| rnd()).collect(),
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic.btf");
    let t = ColorTransform {
        mean: [0.0; 3],
        matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    };
    ubo_write::write_dfmf(&path, &h, ColorModel::YlogUdivYVdivY, &t, &ch).unwrap();
    drop(ch);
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
    g.bench_function("abrdf (texel side/2, side/2)", |x| {
        x.iter(|| black_box(b.read_abrdf(side / 2, side / 2).unwrap()))
    });
    g.bench_function("view 75 (151 images)", |x| {
        x.iter(|| black_box(b.read_view(75).unwrap()))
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
