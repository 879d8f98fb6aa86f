//! Throughput of the analyses' inner loops on one view of a 256×256 × 81-light material
//! (generated here): CIE Lab through the cube-root table beside the exact `f64` conversion (the
//! baseline), and one view added to the coherence accumulator beside summing the same values
//! texel by texel across the light images (the layout it replaced). Run with
//! `cargo bench -p fbtf-analyze`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fbtf_analyze::coherence::{Accumulator, lab_images};
use fbtf_analyze::lab::{lab, lab_exact};

const N: usize = 256 * 256;
const L: usize = 81;

fn rgb(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed;
    (0..n * 3)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let img = rgb(N, 0x9e37_79b9_7f4a_7c15);
    let mut g = c.benchmark_group("lab, one 256x256 image, one core");
    g.throughput(Throughput::Elements(N as u64));
    let mut out = vec![[0f32; 3]; N];
    g.bench_function("exact (f64 cbrt)", |b| {
        b.iter(|| {
            for (o, p) in out.iter_mut().zip(black_box(&img).chunks_exact(3)) {
                *o = lab_exact([p[0], p[1], p[2]]);
            }
        })
    });
    g.bench_function("table", |b| {
        b.iter(|| {
            for (o, p) in out.iter_mut().zip(black_box(&img).chunks_exact(3)) {
                *o = lab([p[0], p[1], p[2]]);
            }
        })
    });
    g.finish();

    let views: Vec<Vec<f32>> = (0..L).map(|l| rgb(N, 7 + l as u64)).collect();
    let labs = lab_images(&views);
    let mut g = c.benchmark_group("coherence, one view of 81 lights x 256x256, all cores");
    g.sample_size(10);
    g.throughput(Throughput::Elements((N * L) as u64));
    g.bench_function("texel-major sums (baseline)", |b| {
        let mut sum = vec![0f64; N * L * 3];
        let mut sq = vec![0f64; N];
        b.iter(|| {
            use rayon::prelude::*;
            sum.par_chunks_mut(L * 3)
                .zip(sq.par_iter_mut())
                .enumerate()
                .for_each(|(t, (s, q))| {
                    for (l, img) in labs.iter().enumerate() {
                        for (k, &x) in img[t].iter().enumerate() {
                            let x = f64::from(x);
                            s[l * 3 + k] += x;
                            *q += x * x;
                        }
                    }
                });
            black_box(&sum);
        })
    });
    g.bench_function("Accumulator::add_view (chunked, light-major)", |b| {
        let mut acc = Accumulator::new(N, L);
        b.iter(|| acc.add_view(black_box(&labs), None))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
