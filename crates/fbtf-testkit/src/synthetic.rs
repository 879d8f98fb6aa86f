//! A small procedural Flat-BTF for tests, benchmarks and examples: a tileable bump heightfield,
//! a sheared global parameterization, parallax offsets `Δ_v = h·tan θ·(cos φ, sin φ)`, a VDIM
//! grid of the same rule, Lambert + Phong reflectance, and quantized appearance words.

use std::f64::consts::TAU;

use fbtf::colour::linear_to_srgb8;
use fbtf::{
    ArraySpec, DType, Direction, DirectionSet, Metadata, Provenance, Resolution, SampleEncoding,
    Samples, Writer, WriterOptions, layers,
};
use fbtf_quant::AppearanceScheme;
use half::f16;

use crate::Error;

/// What [`synthetic`] builds.
#[derive(Clone, Debug)]
pub struct SyntheticOptions {
    /// Reference size (texels per side).
    pub size: u64,
    /// Flat size (texels per side).
    pub flat: u64,
    /// View directions.
    pub views: Vec<Direction>,
    /// Light directions.
    pub lights: Vec<Direction>,
    /// Sample encoding.
    pub encoding: SampleEncoding,
    /// Scheme of an `appearance_q` layer (none if `None`).
    pub scheme: Option<AppearanceScheme>,
    /// `(Gθ, Gφ)` of a `vdim_grid` layer (none if `None`), `θ_max` = 80°.
    pub grid: Option<(usize, usize)>,
    /// Whether to write `vdim_ref` and `vdim_offset`.
    pub vdim: bool,
    /// Also write level 1 of the flat and reference layers.
    pub level1: bool,
}

/// 19 directions: the zenith and rings of 6 at 25° and 12 at 55°.
pub fn small_directions() -> Vec<Direction> {
    let mut v = vec![Direction::new(0.0, 0.0)];
    for k in 0..6 {
        v.push(Direction::new(25.0, 60.0 * k as f64));
    }
    for k in 0..12 {
        v.push(Direction::new(55.0, 15.0 + 30.0 * k as f64));
    }
    v
}

impl Default for SyntheticOptions {
    fn default() -> Self {
        SyntheticOptions {
            size: 16,
            flat: 24,
            views: small_directions(),
            lights: small_directions(),
            encoding: SampleEncoding::U8Srgb,
            scheme: Some(AppearanceScheme::default()),
            grid: Some((5, 8)),
            vdim: true,
            level1: false,
        }
    }
}

/// Height (tile widths) of the bump field.
pub fn height(x: f64, y: f64) -> f64 {
    0.03 * (1.0 + (TAU * x).sin() * (TAU * 2.0 * y).cos())
}

fn normal(x: f64, y: f64) -> [f64; 3] {
    let e = 1e-4;
    let dx = (height(x + e, y) - height(x - e, y)) / (2.0 * e);
    let dy = (height(x, y + e) - height(x, y - e)) / (2.0 * e);
    let l = (dx * dx + dy * dy + 1.0).sqrt();
    [-dx / l, -dy / l, 1.0 / l]
}

fn albedo(u: f64, v: f64) -> [f64; 3] {
    let checker = if ((u * 4.0).floor() + (v * 4.0).floor()) as i64 % 2 == 0 {
        1.0
    } else {
        0.4
    };
    [
        0.7 * checker,
        0.35 + 0.3 * (TAU * u).sin().abs(),
        0.2 + 0.5 * v,
    ]
}

/// The flat coordinates of reference-plane point `(x, y)` under the sheared parameterization.
pub fn param(x: f64, y: f64) -> (f64, f64) {
    (x + 0.05 * (TAU * y).sin(), y)
}

fn wrap(v: f64) -> f64 {
    let w = v - v.floor();
    if w >= 1.0 { 0.0 } else { w }
}

/// Builds the file in memory.
pub fn synthetic(o: &SyntheticOptions) -> Result<Vec<u8>, Error> {
    let (n, nf) = (o.size, o.flat);
    let mut meta = Metadata::new(
        "synthetic-bumps",
        Resolution {
            width: n,
            height: n,
        },
        Resolution {
            width: nf,
            height: nf,
        },
        DirectionSet::from_list(o.views.clone()),
        DirectionSet::from_list(o.lights.clone()),
        Samples::rgb(o.encoding),
        Provenance::this_tool("fbtf-gpu synthetic", vec![]),
    );
    meta.material.description = Some("procedural bumps for the GPU kernels' tests".into());
    let mut w = Writer::in_memory(meta, WriterOptions::default())?;
    let levels: &[u64] = if o.level1 { &[0, 1] } else { &[0] };
    for &lv in levels {
        let (n, nf) = (layers::level_size(n, lv), layers::level_size(nf, lv));
        write_level(&mut w, o, lv, n, nf)?;
    }
    Ok(w.finish()?)
}

fn write_level(
    w: &mut Writer<std::io::Cursor<Vec<u8>>>,
    o: &SyntheticOptions,
    lv: u64,
    n: u64,
    nf: u64,
) -> Result<(), Error> {
    let (nv, nl) = (o.views.len() as u64, o.lights.len() as u64);
    let shape = [nv, nl, nf, nf, 3];
    let refl = w.add_array(ArraySpec::new(
        layers::REFLECTANCE,
        lv,
        o.encoding.dtype(),
        &shape,
        &[1, nl, nf, nf, 3],
    ))?;
    let lvec: Vec<[f64; 3]> = o.lights.iter().map(|d| d.to_vector()).collect();
    let vvec: Vec<[f64; 3]> = o.views.iter().map(|d| d.to_vector()).collect();
    let mut bytes = Vec::new();
    for vv in &vvec {
        for lvv in &lvec {
            for b in 0..nf {
                for a in 0..nf {
                    // Flat texel (a, b) is surface point (x, y) with param(x, y) = (u, v);
                    // shading uses the flat coordinates directly (the shear keeps y).
                    let (u, v) = ((a as f64 + 0.5) / nf as f64, (b as f64 + 0.5) / nf as f64);
                    let x = u - 0.05 * (TAU * v).sin();
                    let nn = normal(x, v);
                    let al = albedo(u, v);
                    let c = (nn[0] * lvv[0] + nn[1] * lvv[1] + nn[2] * lvv[2]).max(0.0);
                    let r = [0, 1, 2].map(|k| 2.0 * c * nn[k] - lvv[k]);
                    let s = (r[0] * vv[0] + r[1] * vv[1] + r[2] * vv[2])
                        .max(0.0)
                        .powi(16);
                    for al_k in al {
                        let val = 0.02 + al_k * c * 0.9 + 0.3 * s * c;
                        match o.encoding {
                            SampleEncoding::U8Srgb => bytes.push(linear_to_srgb8(val)),
                            SampleEncoding::F16Linear => {
                                bytes.extend(f16::from_f64(val).to_le_bytes())
                            }
                            SampleEncoding::F32Linear => bytes.extend((val as f32).to_le_bytes()),
                        }
                    }
                }
            }
        }
    }
    w.write_array(refl, &bytes)?;
    let centre = |i: u64| (i as f64 + 0.5) / n as f64;
    if o.vdim {
        let r = w.add_array(ArraySpec::new(
            layers::VDIM_REF,
            lv,
            DType::F32,
            &[n, n, 2],
            &[n, n, 2],
        ))?;
        let mut rb = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (u, v) = param(centre(i), centre(j));
                rb.extend((wrap(u) as f32).to_le_bytes());
                rb.extend((wrap(v) as f32).to_le_bytes());
            }
        }
        w.write_array(r, &rb)?;
        let off = w.add_array(ArraySpec::new(
            layers::VDIM_OFFSET,
            lv,
            DType::F32,
            &[nv, n, n, 2],
            &[1, n, n, 2],
        ))?;
        let mut ob = Vec::new();
        for d in &o.views {
            let (t, p) = (d.theta.to_radians(), d.phi.to_radians());
            for j in 0..n {
                for i in 0..n {
                    let m = height(centre(i), centre(j)) * t.tan();
                    ob.extend(((m * p.cos()) as f32).to_le_bytes());
                    ob.extend(((m * p.sin()) as f32).to_le_bytes());
                }
            }
        }
        w.write_array(off, &ob)?;
    }
    if let Some((gt, gp)) = o.grid {
        let g = w.add_array(
            ArraySpec::new(
                layers::VDIM_GRID,
                lv,
                DType::F32,
                &[gt as u64, gp as u64, n, n, 3],
                &[gt as u64, gp as u64, n, n, 3],
            )
            .with_attr("theta_max_deg", 80.0),
        )?;
        let mut gb = Vec::new();
        for p in 0..gt {
            let t = (p as f64 * 80.0 / (gt - 1) as f64).to_radians();
            for q in 0..gp {
                let ph = (360.0 * q as f64 / gp as f64).to_radians();
                for j in 0..n {
                    for i in 0..n {
                        // A little azimuthal variation so that δ interpolation matters.
                        let d = height(centre(i), centre(j)) * t.tan() * (1.0 + 0.2 * ph.cos());
                        let a = ph + 0.3 * (TAU * centre(i)).sin() * t.sin();
                        for x in [d, a.cos(), a.sin()] {
                            gb.extend((x as f32).to_le_bytes());
                        }
                    }
                }
            }
        }
        w.write_array(g, &gb)?;
    }
    if let Some(s) = o.scheme {
        let a = w.add_array(
            ArraySpec::new(layers::APPEARANCE_Q, lv, DType::U32, &[nf, nf], &[nf, nf])
                .with_attr("scheme", s.id()),
        )?;
        let mut ab = Vec::new();
        for b in 0..nf {
            for a in 0..nf {
                let (u, v) = ((a as f64 + 0.5) / nf as f64, (b as f64 + 0.5) / nf as f64);
                let x = u - 0.05 * (TAU * v).sin();
                let nn = normal(x, v).map(|c| c as f32);
                let word = s.encode_rgb8(nn, albedo(u, v).map(linear_to_srgb8))?;
                ab.extend(word.to_le_bytes());
            }
        }
        w.write_array(a, &ab)?;
    }
    Ok(())
}
