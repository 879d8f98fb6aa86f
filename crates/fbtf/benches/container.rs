//! Container throughput on a synthetic 256×256 × 81 × 81 × RGB u8 material (1.29 GB raw, generated
//! here), beside the physical limit measured in the same run: one `std::fs::read` plus one
//! single-threaded zstd decompression of the same bytes stored as a single blob.
//!
//! `cargo bench -p fbtf --bench container` (set `FBTF_BENCH_SIZE=64` for a quick run on a smaller
//! material). Files go to `target/fbtf-bench/`.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fbtf::*;
use rayon::prelude::*;

const V: u64 = 81;
const L: u64 = 81;

fn size() -> u64 {
    std::env::var("FBTF_BENCH_SIZE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256)
}

fn dir() -> PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/fbtf-bench");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn meta(n: u64) -> Metadata {
    let d = DirectionSet::preset("ubo2003-81").unwrap();
    Metadata::new(
        "bench",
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
        Provenance::this_tool("bench", vec![]),
    )
}

/// A photograph-like material: a textured albedo times a view/light dependent shading, with
/// shadows that move with the light, plus sensor noise.
fn raw() -> &'static [u8] {
    static RAW: OnceLock<Vec<u8>> = OnceLock::new();
    RAW.get_or_init(|| {
        let n = size() as usize;
        let dirs = preset_directions("ubo2003-81").unwrap();
        let mut data = vec![0u8; V as usize * L as usize * n * n * 3];
        data.par_chunks_mut(n * n * 3)
            .enumerate()
            .for_each(|(img, out)| {
                let (v, l) = (img / L as usize, img % L as usize);
                let (dv, dl) = (dirs[v].to_vector(), dirs[l].to_vector());
                let shade = 0.25 + 0.75 * dl[2] * (0.6 + 0.4 * dv[2]);
                let sx = (dl[0] * 9.0) as i64;
                let sy = (dl[1] * 9.0) as i64;
                let mut rng = (img as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                for y in 0..n {
                    for x in 0..n {
                        let cell = ((x / 16 + y / 16) % 2) as f64;
                        let weave =
                            (((x as f64) * 0.39).sin() * ((y as f64) * 0.41).cos() + 1.0) * 0.5;
                        let shadow = if ((x as i64 - sx).rem_euclid(32) < 6) && l > 0 {
                            0.45
                        } else {
                            1.0
                        };
                        rng ^= rng << 13;
                        rng ^= rng >> 7;
                        rng ^= rng << 17;
                        let noise = (rng % 5) as f64 - 2.0;
                        let base = (0.35 + 0.4 * weave + 0.25 * cell) * shade * shadow;
                        let o = (y * n + x) * 3;
                        let tint = [1.0, 0.8 + 0.1 * sy.signum() as f64, 0.6];
                        for c in 0..3 {
                            out[o + c] = (base * tint[c] * 230.0 + noise).clamp(0.0, 255.0) as u8;
                        }
                    }
                }
            });
        data
    })
}

fn write_file(path: &Path, chunks: [u64; 5]) {
    let n = size();
    let mut w = Writer::create(path, meta(n)).unwrap();
    let id = w
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::U8,
            &[V, L, n, n, 3],
            &chunks,
        ))
        .unwrap();
    w.write_array(id, raw()).unwrap();
    w.finish().unwrap();
}

fn grids() -> [(&'static str, [u64; 5]); 3] {
    let n = size();
    [
        (
            "default",
            layers::default_reflectance_chunks([V, L, n, n, 3]),
        ),
        ("abrdf-major", [V, L, 1, 1, 3]),
        ("image-major", [1, 1, n, n, 3]),
    ]
}

fn file(name: &str) -> PathBuf {
    let p = dir().join(format!("{name}-{}.fbtf", size()));
    if !p.exists() {
        let chunks = grids().into_iter().find(|g| g.0 == name).unwrap().1;
        write_file(&p, chunks);
    }
    p
}

fn blob() -> PathBuf {
    let p = dir().join(format!("blob-{}.zst", size()));
    if !p.exists() {
        let mut enc = zstd::bulk::Compressor::new(3).unwrap();
        enc.include_contentsize(true).unwrap();
        std::fs::write(&p, enc.compress(raw()).unwrap()).unwrap();
    }
    p
}

fn one_thread() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
}

fn throughput(c: &mut Criterion) {
    let bytes = raw().len() as u64;
    let mut g = c.benchmark_group("full");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .throughput(Throughput::Bytes(bytes));
    let out = dir().join("write.fbtf");
    let chunks = grids()[0].1;
    g.bench_function("write default grid (all cores)", |b| {
        b.iter(|| write_file(&out, chunks))
    });
    let blob = blob();
    let limit = |b: &mut criterion::Bencher| {
        b.iter(|| {
            let stored = std::fs::read(&blob).unwrap();
            let mut out = vec![0u8; bytes as usize];
            let n = zstd::bulk::Decompressor::new()
                .unwrap()
                .decompress_to_buffer(&stored, &mut out)
                .unwrap();
            assert_eq!(n, out.len());
            black_box(out);
        })
    };
    g.bench_function("limit: fs::read + zstd of one blob (1 thread)", limit);
    let path = file("default");
    for (label, threads) in [("1 thread", Some(1)), ("all cores", None)] {
        let pool = threads.map(|_| one_thread());
        let run = |f: &(dyn Fn() + Sync)| match &pool {
            Some(p) => p.install(f),
            None => f(),
        };
        g.bench_function(format!("tiled read, stream tiles ({label})"), |b| {
            b.iter(|| {
                run(&|| {
                    let r = Reader::open(&path).unwrap();
                    let id = r.array("reflectance", 0).unwrap();
                    let sum = std::sync::atomic::AtomicU64::new(0);
                    r.for_each_tile(id, |_, t| {
                        sum.fetch_add(t[0] as u64, std::sync::atomic::Ordering::Relaxed);
                    })
                    .unwrap();
                    black_box(sum);
                })
            })
        });
        g.bench_function(format!("tiled read, whole array ({label})"), |b| {
            b.iter(|| {
                run(&|| {
                    let r = Reader::open(&path).unwrap();
                    let id = r.array("reflectance", 0).unwrap();
                    black_box(r.read_array(id).unwrap());
                })
            })
        });
    }
    g.finish();
}

fn access(c: &mut Criterion) {
    let n = size();
    let mut g = c.benchmark_group("access");
    g.sample_size(30).measurement_time(Duration::from_secs(5));
    for (name, _) in grids() {
        let r = Reader::open(file(name)).unwrap();
        let mut k = 0u64;
        g.bench_function(format!("one ABRDF, {name} grid"), |b| {
            b.iter(|| {
                k = (k + 97) % (n * n);
                black_box(r.read_abrdf(k % n, k / n, 0).unwrap())
            })
        });
        g.bench_function(format!("one image, {name} grid"), |b| {
            b.iter(|| {
                k = (k + 13) % (V * L);
                black_box(r.read_image(k / L, k % L, 0).unwrap())
            })
        });
    }
    g.finish();
    let s = |p: PathBuf| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    eprintln!("\nfile sizes (raw {} bytes):", raw().len());
    for (name, _) in grids() {
        eprintln!("  {name:<12} {} bytes", s(file(name)));
    }
    eprintln!("  one blob     {} bytes", s(blob()));
}

criterion_group!(benches, throughput, access);
criterion_main!(benches);
