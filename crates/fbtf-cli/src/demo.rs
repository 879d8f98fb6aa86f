//! `fbtf demo`: a small procedural Flat-BTF built without any input, to try the tool chain.
//!
//! The material is a tileable bumpy heightfield `h(x, y)` with a procedural albedo, lit by a
//! Lambert + Phong BRDF with hard shadows, sampled on the 81 × 81 Bonn directions. The flat space is
//! the heightfield's own `(x, y)` (identity parameterization), so a flat texel is one surface point
//! in every view; VDIM offsets and visibility masks come from ray marching the heightfield.

use std::f64::consts::TAU;
use std::path::PathBuf;
use std::time::Instant;

use fbtf::{
    ArraySpec, DType, DirectionSet, Mesostructure, Metadata, Provenance, Resolution,
    SampleEncoding, Samples, Writer, layers,
};

use rayon::prelude::*;

use crate::CliResult;

/// Arguments of `fbtf demo`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  fbtf demo demo-out\n  fbtf demo --size 128 /tmp/demo")]
pub struct Args {
    /// Output folder (created); the file is `demo.fbtf` inside it.
    #[arg(default_value = "demo-out")]
    out: PathBuf,
    /// Flat and reference resolution (texels per side).
    #[arg(long, default_value_t = 64)]
    size: u64,
}

const AMP: f64 = 0.06;

fn height(x: f64, y: f64) -> f64 {
    let b = (TAU * 2.0 * x).sin() * (TAU * 2.0 * y).sin();
    AMP * (0.5 + 0.5 * b) * (0.75 + 0.25 * (TAU * x).cos())
}

fn normal(x: f64, y: f64) -> [f64; 3] {
    let e = 1e-4;
    let dx = (height(x + e, y) - height(x - e, y)) / (2.0 * e);
    let dy = (height(x, y + e) - height(x, y - e)) / (2.0 * e);
    let n = [-dx, -dy, 1.0];
    let l = (n[0] * n[0] + n[1] * n[1] + 1.0).sqrt();
    [n[0] / l, n[1] / l, n[2] / l]
}

/// March from the surface point at `(x, y)` towards `dir`; true if the heightfield blocks it.
fn blocked(x: f64, y: f64, dir: [f64; 3]) -> bool {
    if dir[2] <= 1e-6 {
        return true;
    }
    let z0 = height(x, y);
    let step = 0.004;
    let mut t = step;
    while z0 + t * dir[2] <= AMP {
        let (px, py, pz) = (x + t * dir[0], y + t * dir[1], z0 + t * dir[2]);
        if height(px, py) > pz + 1e-9 {
            return true;
        }
        t += step;
    }
    false
}

/// The surface point seen through reference-plane point `(x, y, 0)` from direction `dir`
/// (spec §9.3): the hit nearest to the viewer along the line, found by marching down from above.
fn visible_point(x: f64, y: f64, dir: [f64; 3]) -> (f64, f64) {
    if dir[2] >= 1.0 - 1e-12 {
        return (x, y);
    }
    let tmax = AMP / dir[2];
    let step = 0.002 / (dir[0].hypot(dir[1]) + 1e-3).min(1.0);
    let mut t = tmax;
    while t > 0.0 {
        let (px, py, pz) = (x + t * dir[0], y + t * dir[1], t * dir[2]);
        if height(px, py) >= pz {
            return (px, py);
        }
        t -= step.min(t).max(1e-6);
        if t <= 1e-9 {
            break;
        }
    }
    (x, y)
}

fn albedo(x: f64, y: f64) -> [f64; 3] {
    let h = height(x, y) / AMP;
    let stripe = 0.5 + 0.5 * (TAU * 4.0 * (x + y)).sin();
    [0.25 + 0.6 * h, 0.2 + 0.3 * stripe, 0.55 - 0.35 * h]
}

/// Lambert + Phong with a hard shadow, plus a little ambient light.
fn shade(x: f64, y: f64, nn: [f64; 3], alb: [f64; 3], lv: [f64; 3], view: [f64; 3]) -> [f64; 3] {
    let cos_l = nn[0] * lv[0] + nn[1] * lv[1] + nn[2] * lv[2];
    let mut c = [0.02 * alb[0], 0.02 * alb[1], 0.02 * alb[2]];
    if cos_l > 0.0 && !blocked(x, y, lv) {
        let r = [
            2.0 * cos_l * nn[0] - lv[0],
            2.0 * cos_l * nn[1] - lv[1],
            2.0 * cos_l * nn[2] - lv[2],
        ];
        let spec = (r[0] * view[0] + r[1] * view[1] + r[2] * view[2])
            .max(0.0)
            .powi(24);
        for k in 0..3 {
            c[k] += alb[k] * cos_l * 0.9 + 0.25 * spec * cos_l;
        }
    }
    c
}

fn srgb(v: f64) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

fn wrap(v: f64) -> f64 {
    v - v.floor()
}

pub fn run(args: Args) -> CliResult {
    let n = args.size.clamp(4, 1024);
    std::fs::create_dir_all(&args.out)?;
    let path = args.out.join("demo.fbtf");
    let started = Instant::now();
    let dirs = DirectionSet::preset("ubo2003-81").ok_or("missing preset")?;
    let (v_n, l_n) = (dirs.len() as u64, dirs.len() as u64);
    let mut meta = Metadata::new(
        "demo-bumps",
        Resolution {
            width: n,
            height: n,
        },
        Resolution {
            width: n,
            height: n,
        },
        dirs.clone(),
        dirs.clone(),
        Samples::rgb(SampleEncoding::U8Srgb),
        Provenance::this_tool(format!("fbtf demo --size {n}"), vec![]),
    );
    meta.material.description =
        Some("procedural bumps, Lambert + Phong, hard shadows, identity parameterization".into());
    meta.mesostructure = Some(Mesostructure {
        units: "tile_width".into(),
        max_height: Some(AMP),
        tile_size_mm: None,
        extra: Default::default(),
    });
    let mut w = Writer::create(&path, meta)?;
    let shape = [v_n, l_n, n, n, 3];
    let refl = w.add_array(ArraySpec::new(
        layers::REFLECTANCE,
        0,
        DType::U8,
        &shape,
        &layers::default_reflectance_chunks(shape),
    ))?;
    let mask_id = w.add_array(ArraySpec::new(
        layers::MASK,
        0,
        DType::Bit,
        &[v_n, n, n],
        &[1, n.min(64), n.min(64)],
    ))?;
    let vref = w.add_array(ArraySpec::new(
        layers::VDIM_REF,
        0,
        DType::F32,
        &[n, n, 2],
        &[n.min(64), n.min(64), 2],
    ))?;
    let voff = w.add_array(ArraySpec::new(
        layers::VDIM_OFFSET,
        0,
        DType::F16,
        &[v_n, n, n, 2],
        &[1, n.min(64), n.min(64), 2],
    ))?;
    let hm = w.add_array(ArraySpec::new(
        layers::MESO_HEIGHT,
        0,
        DType::F32,
        &[n, n],
        &[n.min(64), n.min(64)],
    ))?;

    let texel = |i: u64| (i as f64 + 0.5) / n as f64;
    let light_vecs: Vec<[f64; 3]> = dirs.directions.iter().map(|d| d.to_vector()).collect();
    // Reflectance, shaded per flat texel = surface point (x, y, h(x, y)).
    let mut samples = vec![0u8; (v_n * l_n * n * n * 3) as usize];
    let mut mask = vec![0u8; (v_n * n * n) as usize];
    let mut offsets = vec![0u8; (v_n * n * n * 2 * 2) as usize];
    let per_view = (l_n * n * n * 3) as usize;
    let done = std::sync::atomic::AtomicUsize::new(0);
    samples
        .par_chunks_mut(per_view)
        .zip(mask.par_chunks_mut((n * n) as usize))
        .zip(offsets.par_chunks_mut((n * n * 4) as usize))
        .zip(dirs.directions.par_iter())
        .for_each(|(((samples, mask), offsets), vd)| {
            let view = vd.to_vector();
            for b in 0..n {
                for a in 0..n {
                    let (x, y) = (texel(a), texel(b));
                    let visible = !blocked(x, y, view);
                    mask[(b * n + a) as usize] = u8::from(visible);
                    let nn = normal(x, y);
                    let alb = albedo(x, y);
                    for (l, lv) in light_vecs.iter().enumerate() {
                        let c = shade(x, y, nn, alb, *lv, view);
                        let o = (((l as u64 * n + b) * n + a) * 3) as usize;
                        for k in 0..3 {
                            samples[o + k] = srgb(c[k]);
                        }
                    }
                }
            }
            // VDIM: per reference texel, the flat coordinates of the visible point (identity
            // parameterization), minus the zenith view's (spec §9.3).
            for j in 0..n {
                for i in 0..n {
                    let (x, y) = (texel(i), texel(j));
                    let (px, py) = visible_point(x, y, view);
                    let (rx, ry) = visible_point(x, y, [0.0, 0.0, 1.0]);
                    let mut d = [wrap(px) - wrap(rx), wrap(py) - wrap(ry)];
                    for c in &mut d {
                        if *c > 0.5 {
                            *c -= 1.0;
                        } else if *c <= -0.5 {
                            *c += 1.0;
                        }
                    }
                    let o = ((j * n + i) * 4) as usize;
                    offsets[o..o + 2].copy_from_slice(&half::f16::from_f64(d[0]).to_le_bytes());
                    offsets[o + 2..o + 4].copy_from_slice(&half::f16::from_f64(d[1]).to_le_bytes());
                }
            }
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if k.is_multiple_of(27) {
                eprintln!("  {k}/{v_n} views shaded");
            }
        });
    w.write_array(refl, &samples)?;
    w.write_array(mask_id, &mask)?;
    let mut r = Vec::with_capacity((n * n * 8) as usize);
    let mut h = Vec::with_capacity((n * n * 4) as usize);
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (texel(i), texel(j));
            r.extend_from_slice(&(wrap(x) as f32).to_le_bytes());
            r.extend_from_slice(&(wrap(y) as f32).to_le_bytes());
            h.extend_from_slice(&(height(x, y) as f32).to_le_bytes());
        }
    }
    w.write_array(vref, &r)?;
    w.write_array(voff, &offsets)?;
    w.write_array(hm, &h)?;
    w.finish()?;
    eprintln!(
        "wrote {} in {:.1} s",
        path.display(),
        started.elapsed().as_secs_f64()
    );
    crate::info::run_one(&path)
}
