//! Compares a file's stored VDIM offsets with the offsets cast from its heightfield
//! ([`fbtf::vdim_cast`]), and times the cast per view.
//!
//! `cargo run --release -p fbtf --example vdim_cast_check -- FILE.fbtf [RAYS]`
//!
//! The flat map is the file's `meso_uv` when its mesh has the heightfield's `(Wm+1)·(Hm+1)`
//! vertices, the identity otherwise. Differences are in reference texels, per axis component;
//! "beyond the grid" counts components that differ by more than half a grid step (1/32 texel)
//! plus 1e-4 texel, the most that rounding the stored offset alone can explain.

use std::time::Instant;

use fbtf::Reader;
use fbtf::vdim_cast::{CastGrid, CastSurface, GRID_STEPS, cast_map, cast_offsets, round_to_grid};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or("usage: vdim_cast_check FILE.fbtf [RAYS]")?;
    let rays: u32 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let r = Reader::open(path)?;
    let hf = r.read_height(0)?.ok_or("the file has no meso_height")?;
    let mesh = r.read_mesh()?;
    let uv = mesh
        .as_ref()
        .filter(|m| m.uv.len() == (hf.width + 1) * (hf.height + 1))
        .map(|m| m.uv.as_slice());
    let t0 = Instant::now();
    let surface = CastSurface::new(&hf, uv)?;
    let prep = t0.elapsed().as_secs_f64();
    let grid = CastGrid::for_level(r.meta(), 0, rays);
    let (w, h) = (grid.width as f64, grid.height as f64);
    let t0 = Instant::now();
    let zenith = cast_map(&surface, fbtf::Direction::new(0.0, 0.0), &grid)?;
    let zen_s = t0.elapsed().as_secs_f64();
    let views = r.meta().views.directions.clone();
    let (mut max_d, mut sum_d, mut n, mut beyond, mut differ) = (0f64, 0f64, 0u64, 0u64, 0u64);
    let mut cast_s = 0.0;
    let tol = 0.5 / f64::from(GRID_STEPS) + 1e-4;
    for (v, dir) in views.iter().enumerate() {
        let stored = r.read_vdim_offset(v as u64, 0)?;
        let t0 = Instant::now();
        let cast = cast_offsets(&surface, *dir, &zenith, &grid)?;
        cast_s += t0.elapsed().as_secs_f64();
        for (k, (s, c)) in stored.iter().zip(&cast).enumerate() {
            let texels = if k % 2 == 0 { w } else { h };
            let d = (f64::from(*s) - f64::from(*c)).abs() * texels;
            max_d = max_d.max(d);
            sum_d += d;
            n += 1;
            if d > tol {
                beyond += 1;
            }
            let steps = grid.steps[k % 2];
            if round_to_grid(f64::from(*s), steps) as f32 != *c {
                differ += 1;
            }
        }
    }
    let nv = views.len() as f64;
    println!("file                         {path}");
    println!(
        "heightfield                  {} × {}, flat map {}",
        hf.width,
        hf.height,
        if uv.is_some() { "meso_uv" } else { "identity" }
    );
    println!(
        "grid                         {} × {}, {rays}² rays per texel, {} views",
        grid.width,
        grid.height,
        views.len()
    );
    println!("| quantity | value |");
    println!("|---|---|");
    println!("| max difference (texels) | {max_d:.5} |");
    println!("| mean difference (texels) | {:.6} |", sum_d / n as f64);
    println!(
        "| components beyond the grid (> 1/32 texel) | {beyond} of {n} ({:.4} %) |",
        100.0 * beyond as f64 / n as f64
    );
    println!(
        "| components where the stored offset rounded to the grid differs from the cast | {differ} ({:.4} %) |",
        100.0 * differ as f64 / n as f64
    );
    println!("| hierarchy build (s) | {prep:.4} |");
    println!("| zenith map (s) | {zen_s:.4} |");
    println!("| cast per view, mean (s) | {:.4} |", cast_s / nv);
    Ok(())
}
