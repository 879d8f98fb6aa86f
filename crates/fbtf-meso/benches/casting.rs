//! Ray casting throughput (heightfield and mesh, primary and shadow rays) and VDIM build time.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fbtf_meso::{
    Direction, DirectionVec, Heightfield, HeightfieldTracer, MeshTracer, Mesostructure, Ray,
    SplitMix64, TileMesh, VdimOptions, build_vdim, wrap01,
};
use glam::DVec3;

const N_RAYS: usize = 20_000;

fn primary_rays(seed: u64) -> Vec<Ray> {
    let mut rng = SplitMix64(seed);
    (0..N_RAYS)
        .map(|_| {
            let v = Direction::new(rng.range(0.0, 80.0), rng.range(0.0, 360.0)).to_dvec3();
            Ray::from_viewer(rng.next_f64(), rng.next_f64(), v, 0.101)
        })
        .collect()
}

/// Rays from surface points towards random lights (found by primary rays first).
fn shadow_rays(surface: &impl Mesostructure, seed: u64) -> Vec<Ray> {
    let mut rng = SplitMix64(seed);
    primary_rays(seed ^ 1)
        .iter()
        .filter_map(|r| surface.intersect(r, 0.0, f64::INFINITY))
        .map(|h| {
            let l = Direction::new(rng.range(0.0, 80.0), rng.range(0.0, 360.0)).to_dvec3();
            Ray::new(h.position + h.normal * 1e-7, l)
        })
        .collect()
}

fn folded() -> TileMesh {
    TileMesh::sheared_heightfield(256, 256, 1.5, |x, y| {
        let r = wrap01(x - 0.5).min(wrap01(0.5 - x));
        0.02 + 0.08 * (-(r / 0.06).powi(2)).exp() * (1.0 + 0.3 * (std::f64::consts::TAU * y).sin())
    })
}

fn casting(c: &mut Criterion) {
    let hf = Heightfield::random_sines(256, 256, 12, 8, 0.1, 1);
    let ht = HeightfieldTracer::new(hf.clone());
    let mt = MeshTracer::new(hf.to_mesh(), None);
    let ft = MeshTracer::new(folded(), None);
    let prim = primary_rays(7);
    let mut g = c.benchmark_group("rays");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(prim.len() as u64));
    g.bench_function("heightfield_256_primary", |b| {
        b.iter(|| {
            prim.iter()
                .filter(|r| ht.intersect(r, 0.0, f64::INFINITY).is_some())
                .count()
        })
    });
    g.bench_function("heightfield_mesh_131k_tris_primary", |b| {
        b.iter(|| {
            prim.iter()
                .filter(|r| mt.intersect(r, 0.0, f64::INFINITY).is_some())
                .count()
        })
    });
    g.bench_function("folded_mesh_131k_tris_primary", |b| {
        b.iter(|| {
            prim.iter()
                .filter(|r| ft.intersect(r, 0.0, f64::INFINITY).is_some())
                .count()
        })
    });
    let sh = shadow_rays(&ht, 3);
    g.throughput(Throughput::Elements(sh.len() as u64));
    g.bench_function("heightfield_256_shadow", |b| {
        b.iter(|| {
            sh.iter()
                .filter(|r| ht.occluded(r, 0.0, f64::INFINITY))
                .count()
        })
    });
    g.bench_function("heightfield_mesh_131k_tris_shadow", |b| {
        b.iter(|| {
            sh.iter()
                .filter(|r| mt.occluded(r, 0.0, f64::INFINITY))
                .count()
        })
    });
    let shf = shadow_rays(&ft, 3);
    g.throughput(Throughput::Elements(shf.len() as u64));
    g.bench_function("folded_mesh_131k_tris_shadow", |b| {
        b.iter(|| {
            shf.iter()
                .filter(|r| ft.occluded(r, 0.0, f64::INFINITY))
                .count()
        })
    });
    g.finish();
    let _ = black_box(DVec3::ZERO);
}

fn vdim(c: &mut Criterion) {
    let hf = Heightfield::random_sines(256, 256, 12, 8, 0.1, 1);
    let ht = HeightfieldTracer::new(hf);
    let views = fbtf::preset_directions("ubo2003-81").expect("the Bonn preset");
    let opts = VdimOptions::new(256, 256);
    let mut g = c.benchmark_group("vdim");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("heightfield_256_81_views_4_rays", |b| {
        b.iter(|| build_vdim(&ht, black_box(&views), &opts).misses)
    });
    g.finish();
}

criterion_group!(benches, casting, vdim);
criterion_main!(benches);
