//! The VDIM cast of one view from a heightfield ([`fbtf::vdim_cast`]): what a reader pays per view
//! when a file casts its offsets at load, at 128² and 256² (heightfield, reference and flat grids
//! of the same size), 1 and 2 × 2 rays per texel, with the per-vertex flat map that synthetic and
//! converted files store.
//!
//! `cargo bench -p fbtf --bench vdim_cast`

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use fbtf::Direction;
use fbtf::layers::Heightfield;
use fbtf::vdim_cast::{CastGrid, CastSurface, cast_map, cast_offsets};

/// Studs on a plane, 0.08 tile widths high: steep sides, occlusion at grazing views.
fn studs(n: usize) -> (Heightfield, Vec<[f32; 2]>) {
    let mut values = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let (x, y) = ((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
            let (dx, dy) = ((x * 4.0).fract() - 0.5, (y * 4.0).fract() - 0.5);
            let r = (dx * dx + dy * dy).sqrt();
            values.push((0.08 * (1.0 - (r / 0.35).min(1.0).powi(4)).sqrt()) as f32);
        }
    }
    let uv = (0..=n)
        .flat_map(|j| {
            (0..=n).map(move |i| [(i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32])
        })
        .collect();
    (
        Heightfield {
            width: n,
            height: n,
            values,
        },
        uv,
    )
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("vdim_cast_one_view");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for n in [128usize, 256] {
        let (hf, uv) = studs(n);
        let s = CastSurface::new(&hf, Some(&uv)).expect("a valid heightfield");
        for rays in [1u32, 2] {
            let grid = CastGrid {
                width: n,
                height: n,
                rays,
                reference_z: 0.0,
                steps: [16.0 * n as f64, 16.0 * n as f64],
            };
            let zen = cast_map(&s, Direction::new(0.0, 0.0), &grid).expect("zenith");
            g.bench_with_input(
                BenchmarkId::new(format!("{rays}x{rays}_rays"), format!("{n}x{n}_theta60")),
                &grid,
                |b, grid| {
                    b.iter(|| {
                        cast_offsets(&s, black_box(Direction::new(60.0, 45.0)), &zen, grid)
                            .expect("cast")
                    })
                },
            );
        }
        g.bench_function(BenchmarkId::new("prepare", format!("{n}x{n}")), |b| {
            b.iter(|| CastSurface::new(black_box(&hf), Some(&uv)).expect("valid"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
