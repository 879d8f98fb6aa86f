//! Throughput of the kernels and of the renderer at 800 × 800, on the device and through the CPU
//! reference in the same run. On a software adapter (lavapipe) the device numbers are CPU-bound
//! too; the adapter is named in the benchmark ids. Each device measurement includes the upload of
//! the queries, the dispatch and the read-back.
//!
//! Without an adapter only the CPU reference is measured (with a message), except under
//! `CI=true`, where a missing adapter is an error.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fbtf::Reader;
use fbtf_gpu::{GpuContext, LoadOptions, Material, Mode, RenderParams, Shape, cpu, render_cpu};
use fbtf_quant::rng::SplitMix64;
use fbtf_testkit::synthetic::{SyntheticOptions, synthetic};
use rayon::prelude::*;

fn material() -> Material {
    let o = SyntheticOptions {
        size: 64,
        flat: 64,
        ..Default::default()
    };
    let r = Reader::from_bytes(synthetic(&o).expect("synthetic")).expect("reader");
    Material::load(&r, &LoadOptions::default()).expect("load")
}

fn context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(g) => Some(g),
        Err(e) => {
            assert!(
                std::env::var("CI").map_or(true, |v| v != "true"),
                "CI=true and no GPU adapter: {e}"
            );
            eprintln!("no GPU adapter ({e}); measuring the CPU reference only");
            None
        }
    }
}

fn dir(rng: &mut SplitMix64) -> [f32; 3] {
    let t = (rng.next_f64() * 80.0).to_radians();
    let p = rng.next_f64() * std::f64::consts::TAU;
    [
        (t.sin() * p.cos()) as f32,
        (t.sin() * p.sin()) as f32,
        t.cos() as f32,
    ]
}

fn benches(c: &mut Criterion) {
    let m = material();
    let gpu = context();
    let dev = gpu.as_ref().map(|g| (g, g.upload(&m).expect("upload")));
    let tag = gpu.as_ref().map_or(String::new(), |g| {
        let name = g.describe();
        name.split(' ').next().unwrap_or("gpu").to_string()
    });
    let n = 1 << 16;
    let mut rng = SplitMix64::new(1);

    // Kernel 1: one classic image per iteration.
    let mut g1 = c.benchmark_group("reconstruct");
    g1.throughput(Throughput::Elements((m.width * m.height) as u64));
    g1.sample_size(20);
    g1.bench_function("cpu", |b| b.iter(|| black_box(cpu::reconstruct(&m, 7, 3))));
    if let Some((g, gm)) = &dev {
        g1.bench_function(format!("gpu-{tag}"), |b| {
            b.iter(|| black_box(g.reconstruct(gm, 7, 3).expect("k1")))
        });
    }
    g1.finish();

    // Kernel 2.
    let grid = m.vdim_grid.as_ref().expect("grid");
    let q2: Vec<(u32, u32, f32, f32)> = (0..n)
        .map(|_| {
            (
                (rng.next_u64() % m.width as u64) as u32,
                (rng.next_u64() % m.height as u64) as u32,
                (rng.next_f64() * 80.0) as f32,
                (rng.next_f64() * 360.0) as f32,
            )
        })
        .collect();
    let mut g2 = c.benchmark_group("vdim_grid");
    g2.throughput(Throughput::Elements(n as u64));
    g2.sample_size(20);
    g2.bench_function("cpu", |b| {
        b.iter(|| {
            let v: Vec<[f32; 2]> = q2
                .par_iter()
                .map(|&(i, j, t, p)| {
                    cpu::grid_offset(grid, m.width, m.height, i as usize, j as usize, t, p)
                })
                .collect();
            black_box(v)
        })
    });
    if let Some((g, gm)) = &dev {
        g2.bench_function(format!("gpu-buffer-{tag}"), |b| {
            b.iter(|| black_box(g.vdim_grid(gm, &q2, false).expect("k2")))
        });
        if gm.grid_texture {
            g2.bench_function(format!("gpu-texture-{tag}"), |b| {
                b.iter(|| black_box(g.vdim_grid(gm, &q2, true).expect("k2t")))
            });
        }
    }
    g2.finish();

    // Kernel 3.
    let words: Vec<u32> = (0..n)
        .map(|_| {
            fbtf_quant::pack(
                (rng.next_u64() % 98_304) as u32,
                rng.next_u64() as u16 & 0x7FFF,
            )
        })
        .collect();
    let mut g3 = c.benchmark_group("dequantize");
    g3.throughput(Throughput::Elements(n as u64));
    g3.sample_size(20);
    g3.bench_function("cpu", |b| {
        b.iter(|| black_box(cpu::dequantize(m.scheme, &words)))
    });
    if let Some((g, gm)) = &dev {
        g3.bench_function(format!("gpu-{tag}"), |b| {
            b.iter(|| black_box(g.dequantize(gm, &words).expect("k3")))
        });
    }
    g3.finish();

    // Kernel 4.
    let q4: Vec<([f32; 2], [f32; 3], [f32; 3])> = (0..n)
        .map(|_| {
            (
                [rng.next_f64() as f32, rng.next_f64() as f32],
                dir(&mut rng),
                dir(&mut rng),
            )
        })
        .collect();
    let mut g4 = c.benchmark_group("btf_sample");
    g4.throughput(Throughput::Elements(n as u64));
    g4.sample_size(10);
    g4.bench_function("cpu", |b| {
        b.iter(|| {
            let v: Vec<[f32; 3]> = q4
                .par_iter()
                .map(|(p, v, l)| cpu::btf_sample(&m, p[0], p[1], *v, *l))
                .collect();
            black_box(v)
        })
    });
    if let Some((g, gm)) = &dev {
        g4.bench_function(format!("gpu-{tag}"), |b| {
            b.iter(|| black_box(g.btf_sample(gm, &q4).expect("k4")))
        });
    }
    g4.finish();

    // The renderer: frames of 800 × 800 (throughput in frames).
    for (mode, name) in [(Mode::Phong, "phong"), (Mode::Btf, "btf")] {
        let p = RenderParams {
            width: 800,
            height: 800,
            shape: Shape::Sphere,
            mode,
            view: fbtf::Direction::new(30.0, 20.0),
            light: fbtf::Direction::new(40.0, 200.0),
            tiles: 4.0,
        };
        let mut gr = c.benchmark_group(format!("render-800x800-{name}"));
        gr.throughput(Throughput::Elements(1));
        gr.sample_size(10);
        gr.bench_function("cpu", |b| {
            b.iter(|| black_box(render_cpu(&m, &p).expect("cpu")))
        });
        if let Some((g, gm)) = &dev {
            gr.bench_function(format!("gpu-{tag}"), |b| {
                b.iter(|| black_box(g.render(gm, &p).expect("gpu")))
            });
        }
        gr.finish();
    }
}

criterion_group!(benches_group, benches);
criterion_main!(benches_group);
