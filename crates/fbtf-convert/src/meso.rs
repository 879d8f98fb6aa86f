//! Mesostructures for conversion: height maps, OBJ meshes, and heights estimated from the BTF.
//!
//! * **Height map** (`--height`): exact where the map is right; the usual choice when a scan or
//!   the synthesis gives the relief. 8/16-bit PNG (scaled by `--height-scale`) or float EXR in
//!   tile widths: its only channel, else `Y` (as `fbtf synth` writes `height.exr`), else `R`.
//! * **Mesh** (`--mesh`, OBJ with UVs): for relief that folds over (not a heightfield); its UVs are
//!   the parameterization, so flat space is whatever the modeller chose.
//! * **Ambient-occlusion estimate** ([`estimate_height_ao`], thesis §4.2.1 eq. 4.3): per texel of
//!   the zenith view, `A = Σ_i L_i / (K · max_i L_i)` over the `K` lights, `L` the CIE L* of each
//!   image; cavities are lit by fewer lights and come out low. Good for fabrics, sponges, knits
//!   whose cavities are dark; it fails where albedo or specular highlights vary independently of
//!   the relief (printed patterns, shiny bumps read as holes) and gives only relative heights, so
//!   the scale must be given.
//! * **Photometric estimate** ([`estimate_height_photometric`]): Lambertian normals by least
//!   squares over the zenith view's lights (θ ≤ 60°, shadowed samples left out), integrated by
//!   Frankot–Chellappa (projection of the gradient field onto integrable periodic surfaces with a
//!   2D FFT). Gives absolute heights for matte relief; fails on specular or strongly
//!   inter-reflecting materials, and under-estimates steep relief whose sides are in shadow for
//!   most lights. Low frequencies are reliable, single-texel detail is not.

use glam::{DVec2, DVec3};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex64;

use fbtf_meso::{Heightfield, TileMesh};

use fbtf::Direction;
use fbtf_classic::Image;

/// Why a mesostructure cannot be made: the input is out of range or malformed (OBJ errors name
/// the line).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct MesoError(pub String);

impl From<String> for MesoError {
    fn from(s: String) -> Self {
        MesoError(s)
    }
}

impl From<&str> for MesoError {
    fn from(s: &str) -> Self {
        MesoError(s.to_string())
    }
}

/// Most vertices or faces accepted from an OBJ file.
pub const MAX_OBJ_ELEMENTS: usize = 4_000_000;

/// A heightfield from a grey map in texel order: a pixel of value `full` (the largest value the
/// format holds: 255, 65535, or 1 for float formats) is `scale` tile widths high, 0 is the
/// reference plane. So a float map already in tile widths takes `scale = 1`.
pub fn height_from_map(
    w: usize,
    h: usize,
    values: &[f64],
    full: f64,
    scale: f64,
) -> Result<Heightfield, MesoError> {
    if !(scale.is_finite() && scale > 0.0 && scale <= 10.0) {
        return Err(format!("height scale {scale} is outside (0, 10]").into());
    }
    if values.iter().any(|v| *v < 0.0) {
        return Err("height map holds negative values".into());
    }
    let hs: Vec<f64> = values.iter().map(|v| v / full * scale).collect();
    if hs.iter().any(|v| *v > 1.0) {
        return Err("heights above one tile width: check --height-scale".into());
    }
    Ok(Heightfield::new(w, h, hs))
}

/// Reads a Wavefront OBJ mesh of one tile (`v x y z` in tile widths, `vt u v` flat coordinates,
/// `f` faces whose vertices all carry a `vt`; polygons are split into fans; negative indices are
/// relative). Returns the mesh (one vertex per distinct position/UV pair) and its per-vertex UVs.
pub fn parse_obj(bytes: &[u8]) -> Result<(TileMesh, Vec<DVec2>), MesoError> {
    obj(bytes).map_err(MesoError)
}

fn obj(bytes: &[u8]) -> Result<(TileMesh, Vec<DVec2>), String> {
    let text = std::str::from_utf8(bytes).map_err(|_| "OBJ file is not UTF-8".to_string())?;
    let mut pos: Vec<DVec3> = Vec::new();
    let mut tex: Vec<DVec2> = Vec::new();
    let mut verts: Vec<(usize, usize)> = Vec::new();
    let mut lookup = std::collections::HashMap::new();
    let mut tris: Vec<[u32; 3]> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let ln = k + 1;
        let mut it = line.split_ascii_whitespace();
        let nums = |it: std::str::SplitAsciiWhitespace<'_>, n: usize| -> Result<Vec<f64>, String> {
            let v: Vec<f64> = it
                .take(n)
                .map(|s| s.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| format!("OBJ line {ln}: bad number"))?;
            if v.len() < n || v.iter().any(|x| !x.is_finite()) {
                return Err(format!("OBJ line {ln}: expected {n} finite numbers"));
            }
            Ok(v)
        };
        match it.next() {
            Some("v") => {
                let v = nums(it, 3)?;
                pos.push(DVec3::new(v[0], v[1], v[2]));
            }
            Some("vt") => {
                let v = nums(it, 2)?;
                tex.push(DVec2::new(v[0], v[1]));
            }
            Some("f") => {
                let mut face = Vec::new();
                for tok in it {
                    let mut parts = tok.split('/');
                    let idx = |s: Option<&str>, n: usize| -> Result<usize, String> {
                        let i: i64 = s
                            .filter(|s| !s.is_empty())
                            .ok_or(format!(
                                "OBJ line {ln}: face vertex {tok:?} needs a texture coordinate"
                            ))?
                            .parse()
                            .map_err(|_| format!("OBJ line {ln}: bad index in {tok:?}"))?;
                        let r = if i < 0 { n as i64 + i } else { i - 1 };
                        if r < 0 || r as usize >= n {
                            return Err(format!("OBJ line {ln}: index {i} out of range"));
                        }
                        Ok(r as usize)
                    };
                    let p = idx(parts.next(), pos.len())?;
                    let t = idx(parts.next(), tex.len())?;
                    let id = *lookup.entry((p, t)).or_insert_with(|| {
                        verts.push((p, t));
                        verts.len() - 1
                    });
                    face.push(id as u32);
                }
                if face.len() < 3 {
                    return Err(format!("OBJ line {ln}: face with fewer than 3 vertices"));
                }
                for k in 1..face.len() - 1 {
                    tris.push([face[0], face[k], face[k + 1]]);
                }
            }
            _ => {}
        }
        if pos.len() > MAX_OBJ_ELEMENTS
            || tex.len() > MAX_OBJ_ELEMENTS
            || tris.len() > MAX_OBJ_ELEMENTS
        {
            return Err("OBJ file is larger than the limit".into());
        }
    }
    if tris.is_empty() {
        return Err("OBJ file has no faces".into());
    }
    let positions: Vec<DVec3> = verts.iter().map(|&(p, _)| pos[p]).collect();
    let uvs: Vec<DVec2> = verts.iter().map(|&(_, t)| tex[t]).collect();
    let corner = |c: DVec2| {
        (0..uvs.len())
            .min_by(|&a, &b| uvs[a].distance(c).total_cmp(&uvs[b].distance(c)))
            .unwrap_or(0) as u32
    };
    let mesh = TileMesh {
        positions,
        triangles: tris,
        corners: [
            corner(DVec2::new(0.0, 0.0)),
            corner(DVec2::new(1.0, 0.0)),
            corner(DVec2::new(1.0, 1.0)),
            corner(DVec2::new(0.0, 1.0)),
        ],
        origin: DVec2::ZERO,
    };
    Ok((mesh, uvs))
}

fn luminance(p: &[f32]) -> f64 {
    0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2])
}

fn lab_l(y: f64) -> f64 {
    let f = if y > 216.0 / 24389.0 {
        y.cbrt()
    } else {
        (24389.0 / 27.0 * y + 16.0) / 116.0
    };
    116.0 * f - 16.0
}

/// CIE L\* of a linear sRGB texel (`[r, g, b]`) as the ambient-occlusion estimate uses it: the
/// Rec. 709 luminance `Y`, negative values taken as 0, white `Y = 1` at 100 (HDR values above
/// white go above 100).
pub fn texel_lightness(rgb: &[f32]) -> f64 {
    lab_l(luminance(rgb).max(0.0))
}

/// The thesis's ambient-occlusion estimate (eq. 4.3) per texel of one view's images (one per
/// light, texel order, linear RGB): `A = Σ L* / (K · max L*)`, the maximum over the `K` lights
/// of that texel, 0 where every light gives L\* = 0. Values lie in `[1/K, 1]` elsewhere. Errors if
/// there are no images or their sizes differ.
pub fn ao_per_texel(images: &[Image]) -> Result<Vec<f64>, MesoError> {
    let first = images.first().ok_or("no images")?;
    let (w, h) = (first.width, first.height);
    if let Some(k) = images
        .iter()
        .position(|i| (i.width, i.height) != (w, h) || i.rgb.len() != w * h * 3)
    {
        return Err(format!(
            "image {k} is {}x{}, the first {w}x{h}",
            images[k].width, images[k].height
        )
        .into());
    }
    let k = images.len() as f64;
    let mut a = vec![0f64; w * h];
    for (t, out) in a.iter_mut().enumerate() {
        let (mut sum, mut max) = (0.0, 0.0f64);
        for img in images {
            let l = texel_lightness(&img.rgb[t * 3..t * 3 + 3]);
            sum += l;
            max = max.max(l);
        }
        *out = if max > 0.0 { sum / (k * max) } else { 0.0 };
    }
    Ok(a)
}

/// The thesis's ambient-occlusion estimate (eq. 4.3) from the zenith view's images (one per
/// light, texel order, linear RGB): [`ao_per_texel`], rescaled so that the lowest texel is at 0
/// and the highest at `scale` tile widths.
pub fn estimate_height_ao(images: &[Image], scale: f64) -> Result<Heightfield, MesoError> {
    let first = images.first().ok_or("no zenith images")?;
    let (w, h) = (first.width, first.height);
    let a = ao_per_texel(images)?;
    Ok(rescale(w, h, a, Some(scale)))
}

fn rescale(w: usize, h: usize, mut v: Vec<f64>, scale: Option<f64>) -> Heightfield {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for x in &mut v {
        *x = if hi > lo {
            match scale {
                Some(s) => (*x - lo) / (hi - lo) * s,
                None => *x - lo,
            }
        } else {
            0.0
        };
    }
    Heightfield::new(w, h, v)
}

/// Photometric-stereo estimate from the zenith view's images and their light directions:
/// Lambertian normals by least squares, integrated by Frankot–Chellappa on the periodic grid.
/// Heights come out in tile widths; `scale`, if given, rescales the highest to that value.
pub fn estimate_height_photometric(
    images: &[Image],
    lights: &[Direction],
    scale: Option<f64>,
) -> Result<Heightfield, MesoError> {
    let first = images.first().ok_or("no zenith images")?;
    let (w, h) = (first.width, first.height);
    let use_l: Vec<(usize, [f64; 3])> = lights
        .iter()
        .enumerate()
        .filter(|(_, d)| d.theta <= 60.0)
        .map(|(k, d)| {
            let (t, p) = (d.theta.to_radians(), d.phi.to_radians());
            (k, [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()])
        })
        .collect();
    if use_l.len() < 3 {
        return Err(
            "photometric estimation needs at least 3 lights with θ ≤ 60° in the zenith view".into(),
        );
    }
    let mut p = vec![0f64; w * h];
    let mut q = vec![0f64; w * h];
    for t in 0..w * h {
        let ys: Vec<f64> = use_l
            .iter()
            .map(|(k, _)| luminance(&images[*k].rgb[t * 3..t * 3 + 3]))
            .collect();
        let ymax = ys.iter().copied().fold(0.0, f64::max);
        let mut m = [[0f64; 3]; 3];
        let mut b = [0f64; 3];
        for ((_, l), &y) in use_l.iter().zip(&ys) {
            if y < 0.1 * ymax {
                continue; // in shadow
            }
            for r in 0..3 {
                b[r] += l[r] * y;
                for c in 0..3 {
                    m[r][c] += l[r] * l[c];
                }
            }
        }
        let g = solve3(m, b).unwrap_or([0.0, 0.0, 1.0]);
        let nz = g[2].max(0.1 * g[0].hypot(g[1])).max(1e-9);
        p[t] = (-g[0] / nz).clamp(-10.0, 10.0);
        q[t] = (-g[1] / nz).clamp(-10.0, 10.0);
    }
    let heights = frankot_chellappa(w, h, &p, &q);
    Ok(rescale(w, h, heights, scale))
}

fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    if d.abs() < 1e-12 {
        return None;
    }
    let mut x = [0.0; 3];
    for (c, xc) in x.iter_mut().enumerate() {
        let mut a = m;
        for r in 0..3 {
            a[r][c] = b[r];
        }
        *xc = det(a) / d;
    }
    Some(x)
}

/// Frankot–Chellappa integration of the gradients `p = ∂h/∂x`, `q = ∂h/∂y` (x, y in tile widths)
/// on a periodic `w × h` grid, row `j = 0` first. Returns heights with mean 0.
pub fn frankot_chellappa(w: usize, h: usize, p: &[f64], q: &[f64]) -> Vec<f64> {
    let mut planner = FftPlanner::<f64>::new();
    let fft2 = |data: &mut Vec<Complex64>, planner: &mut FftPlanner<f64>, inverse: bool| {
        let (fr, fc) = if inverse {
            (planner.plan_fft_inverse(w), planner.plan_fft_inverse(h))
        } else {
            (planner.plan_fft_forward(w), planner.plan_fft_forward(h))
        };
        for row in data.chunks_mut(w) {
            fr.process(row);
        }
        let mut col = vec![Complex64::new(0.0, 0.0); h];
        for i in 0..w {
            for j in 0..h {
                col[j] = data[j * w + i];
            }
            fc.process(&mut col);
            for j in 0..h {
                data[j * w + i] = col[j];
            }
        }
    };
    let mut pf: Vec<Complex64> = p.iter().map(|&v| Complex64::new(v, 0.0)).collect();
    let mut qf: Vec<Complex64> = q.iter().map(|&v| Complex64::new(v, 0.0)).collect();
    fft2(&mut pf, &mut planner, false);
    fft2(&mut qf, &mut planner, false);
    let freq = |k: usize, n: usize| {
        let k = k as f64;
        let n_f = n as f64;
        std::f64::consts::TAU * if k > n_f / 2.0 { k - n_f } else { k }
    };
    let mut z = vec![Complex64::new(0.0, 0.0); w * h];
    for j in 0..h {
        for i in 0..w {
            let (wx, wy) = (freq(i, w), freq(j, h));
            let d = wx * wx + wy * wy;
            if d > 0.0 {
                let t = j * w + i;
                let i_unit = Complex64::new(0.0, 1.0);
                z[t] = (-i_unit * wx * pf[t] - i_unit * wy * qf[t]) / d;
            }
        }
    }
    fft2(&mut z, &mut planner, true);
    let n = (w * h) as f64;
    z.iter().map(|c| c.re / n).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    #[test]
    fn frankot_chellappa_recovers_a_periodic_surface() {
        let (w, h) = (32, 16);
        let f = |x: f64, y: f64| 0.03 * (TAU * x).sin() + 0.02 * (TAU * 2.0 * y).cos();
        let mut p = Vec::new();
        let mut q = Vec::new();
        let mut truth = Vec::new();
        for j in 0..h {
            for i in 0..w {
                let (x, y) = ((i as f64 + 0.5) / w as f64, (j as f64 + 0.5) / h as f64);
                p.push(0.03 * TAU * (TAU * x).cos());
                q.push(-0.02 * 2.0 * TAU * (TAU * 2.0 * y).sin());
                truth.push(f(x, y));
            }
        }
        let z = frankot_chellappa(w, h, &p, &q);
        for (a, b) in z.iter().zip(&truth) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }

    #[test]
    fn obj_reader() {
        let obj = b"v 0 0 0\nv 1 0 0\nv 1 1 0.1\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n";
        let (mesh, uvs) = parse_obj(obj).unwrap();
        assert_eq!(mesh.triangles.len(), 2);
        assert_eq!(uvs.len(), 4);
        assert_eq!(mesh.corners, [0, 1, 2, 3]);
        assert!(parse_obj(b"v 0 0 0\nf 1 1 1\n").is_err());
        assert!(parse_obj(b"v 0 0 0\nvt 0 0\nf 1/1 2/1 1/1\n").is_err());
        assert!(parse_obj(b"v nan 0 0\n").is_err());
        assert!(parse_obj(b"").is_err());
    }
}
