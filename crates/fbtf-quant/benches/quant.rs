//! Single-core encode and decode throughput of every scheme, beside a plain copy of the same
//! bytes (the memory-bandwidth reference). Run with `cargo bench -p fbtf-quant`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fbtf_quant::rng::SplitMix64;
use fbtf_quant::{AppearanceScheme, ColourDecode, NormalEncoder, NormalScheme};

const N: usize = 1 << 20;

fn inputs() -> (Vec<[f32; 3]>, Vec<[u8; 3]>) {
    let mut r = SplitMix64::new(42);
    let normals = (0..N)
        .map(|_| {
            let p = r.unit_vector();
            [p[0] as f32, p[1] as f32, p[2] as f32]
        })
        .collect();
    let colours = (0..N)
        .map(|_| {
            let v = r.next_u64();
            [v as u8, (v >> 8) as u8, (v >> 16) as u8]
        })
        .collect();
    (normals, colours)
}

fn bench(c: &mut Criterion) {
    // Single core: the library's own parallel code is not used here.
    let (normals, colours) = inputs();
    for s in NormalScheme::ALL {
        s.warm_up();
    }

    let mut g = c.benchmark_group("copy");
    g.throughput(Throughput::Elements(N as u64));
    let mut dst = vec![[0f32; 3]; N];
    g.bench_function("memcpy 12 B/normal", |b| {
        b.iter(|| dst.copy_from_slice(black_box(&normals)))
    });
    let mut cdst = vec![[0u8; 3]; N];
    g.bench_function("memcpy 3 B/colour", |b| {
        b.iter(|| cdst.copy_from_slice(black_box(&colours)))
    });
    g.finish();

    let mut g = c.benchmark_group("normal encode");
    g.throughput(Throughput::Elements(N as u64));
    let mut codes = vec![0u32; N];
    for e in NormalEncoder::ALL {
        g.bench_function(format!("{} {}", e.scheme().id(), e.name()), |b| {
            b.iter(|| e.encode_slice(black_box(&normals), &mut codes))
        });
    }
    // The direct encoder's reference path (library atan, f64 dot products) per normal, as the
    // fast path's baseline.
    g.bench_function("cube17 direct-reference", |b| {
        b.iter(|| {
            for (o, &n) in codes.iter_mut().zip(black_box(&normals)) {
                *o = fbtf_quant::prepare_normal(n)
                    .map(fbtf_quant::normal::cube::encode_direct_reference)
                    .unwrap_or(0);
            }
        })
    });
    g.finish();

    let mut g = c.benchmark_group("normal decode");
    g.throughput(Throughput::Elements(N as u64));
    for s in NormalScheme::ALL {
        let enc = s.default_encoder();
        let codes: Vec<u32> = normals
            .iter()
            .map(|&n| enc.encode(n).unwrap_or(0))
            .collect();
        g.bench_function(s.id(), |b| {
            b.iter(|| s.decode_slice(black_box(&codes), &mut dst))
        });
    }
    let oct_codes: Vec<u32> = normals
        .iter()
        .map(|&n| NormalEncoder::OctNearest.encode(n).unwrap_or(0))
        .collect();
    g.bench_function("oct17 computed (no table)", |b| {
        b.iter(|| {
            for (o, &c) in dst.iter_mut().zip(black_box(&oct_codes)) {
                *o = fbtf_quant::normal::oct::decode_computed(c).unwrap_or([0.0; 3]);
            }
        })
    });
    g.finish();

    let mut g = c.benchmark_group("colour");
    g.throughput(Throughput::Elements(N as u64));
    let mut q = vec![0u16; N];
    for r in ColourDecode::ALL {
        g.bench_function(format!("encode {}", r.id()), |b| {
            b.iter(|| {
                for (o, &c) in q.iter_mut().zip(black_box(&colours)) {
                    *o = r.encode_rgb8(c);
                }
            })
        });
        g.bench_function(format!("decode {}", r.id()), |b| {
            b.iter(|| {
                for (o, &c) in cdst.iter_mut().zip(black_box(&q)) {
                    *o = r.decode_rgb8(c);
                }
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("word");
    g.throughput(Throughput::Elements(N as u64));
    let s = AppearanceScheme::default();
    let mut words = vec![0u32; N];
    g.bench_function("encode cube17-rgb555-rep", |b| {
        b.iter(|| s.encode_slice(black_box(&normals), &colours, &mut words))
    });
    g.bench_function("decode cube17-rgb555-rep", |b| {
        b.iter(|| s.decode_slice(black_box(&words), &mut dst, &mut cdst))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
