//! Heights from the parallax between views, and the `auto` estimate that combines them with
//! photometric normals.
//!
//! A surface point at height `z` is seen in view `v` at the reference position `p − (z − r)·s_v`
//! (`r` the reference plane, `s_v` the view's shift per unit height, `tan θ` long, along the
//! view's azimuth: taken from the VDIM tracer on a flat relief, so the convention is the
//! converter's own). [`parallax_heights`] sweeps candidate heights (a plane sweep with one
//! baseline per oblique view): for each texel and height it samples every view's images (a few
//! lights) where that point would appear and keeps the height at which the views agree best
//! (least variance across views, summed over a 3×3 window). This measures absolute heights,
//! but coarsely (at most 64² texels, steps of half a texel of shift); [`estimate_height_auto`]
//! therefore takes the *shape* from the photometric estimate and fits its scale and offset to
//! the parallax heights by weighted least squares (weights: how clearly each texel's sweep has a
//! minimum). Where the fit fails (no positive scale) the parallax heights themselves are used.

use glam::DVec2;
use rayon::prelude::*;

use fbtf::Direction;
use fbtf_classic::Image;
use fbtf_meso::{Direction as MDir, Heightfield, HeightfieldTracer, VdimOptions, vdim_map};

use crate::meso::MesoError;

/// Largest side of the grid the sweep runs on.
pub const SWEEP_SIDE: usize = 64;

/// The parallax heights of a sweep on a coarse grid.
#[derive(Clone, Debug)]
pub struct ParallaxHeights {
    /// Grid width.
    pub width: usize,
    /// Grid height.
    pub height: usize,
    /// Heights in tile widths, texel order.
    pub heights: Vec<f64>,
    /// Per texel, how clearly the sweep found a minimum: `1 − min cost / mean cost`, in [0, 1].
    pub confidence: Vec<f64>,
}

/// The shift per unit height (tile widths) of view `view`, from the VDIM of a flat relief.
fn shift_per_height(view: Direction, reference_z: f64) -> DVec2 {
    let dz = 0.1;
    let t = HeightfieldTracer::new(Heightfield::flat(4, 4, reference_z + dz));
    let mut o = VdimOptions::new(4, 4);
    o.reference_z = reference_z;
    let map = vdim_map(&t, MDir::new(view.theta, view.phi), &o).0;
    let centre = DVec2::new(0.125, 0.125);
    // The tracer sees the plane at p = x + (z − r)·s: a ray from x towards the viewer.
    (map[0] - centre) / dz
}

/// Box-reduces a linear RGB image by `f` per axis, to `sqrt` (a perceptually flatter scale for
/// the comparison).
fn reduce(img: &Image, f: usize) -> Vec<f32> {
    let (w, h) = (img.width / f, img.height / f);
    let mut out = vec![0f32; w * h * 3];
    let n = (f * f) as f32;
    for j in 0..h {
        for i in 0..w {
            for c in 0..3 {
                let mut s = 0.0;
                for b in 0..f {
                    for a in 0..f {
                        s += img.rgb[((j * f + b) * img.width + i * f + a) * 3 + c].max(0.0);
                    }
                }
                out[(j * w + i) * 3 + c] = (s / n).sqrt();
            }
        }
    }
    out
}

/// Bilinear, periodic sample of a `w × h` RGB image at texel coordinates `(x, y)` (texel
/// centres at integers).
fn sample(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> [f32; 3] {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let (wi, hi) = (w as i64, h as i64);
    let at = |i: i64, j: i64| {
        let k = (j.rem_euclid(hi) * wi + i.rem_euclid(wi)) as usize * 3;
        [img[k], img[k + 1], img[k + 2]]
    };
    let (i0, j0) = (x0 as i64, y0 as i64);
    let (a, b, c, d) = (
        at(i0, j0),
        at(i0 + 1, j0),
        at(i0, j0 + 1),
        at(i0 + 1, j0 + 1),
    );
    let mut out = [0f32; 3];
    for k in 0..3 {
        let top = a[k] + (b[k] - a[k]) * fx;
        let bottom = c[k] + (d[k] - c[k]) * fx;
        out[k] = top + (bottom - top) * fy;
    }
    out
}

/// Plane-sweep heights from `views` (each a view direction in the spec's frame and its images
/// for the same lights, all of one size), searched in `[0, max_height]` tile widths, `reference_z`
/// the height of the plane the images are registered to.
///
/// Errors when fewer than two views have θ > 0 or the images differ in size.
pub fn parallax_heights(
    views: &[(Direction, Vec<Image>)],
    reference_z: f64,
    max_height: f64,
) -> Result<ParallaxHeights, MesoError> {
    let first = views
        .first()
        .and_then(|(_, imgs)| imgs.first())
        .ok_or("no images for the parallax estimate")?;
    let (w, h) = (first.width, first.height);
    if views.iter().filter(|(d, _)| d.theta > 0.0).count() < 2 {
        return Err("the parallax estimate needs at least two oblique views".into());
    }
    if views
        .iter()
        .flat_map(|(_, imgs)| imgs)
        .any(|i| (i.width, i.height) != (w, h) || i.rgb.len() != w * h * 3)
    {
        return Err("the parallax estimate needs images of one size".into());
    }
    if !(max_height.is_finite() && max_height > 0.0) {
        return Err(format!("parallax search range {max_height} is not positive").into());
    }
    // One box factor for both axes, no larger than either side.
    let f = w.max(h).div_ceil(SWEEP_SIDE).clamp(1, w.min(h).max(1));
    let (gw, gh) = (w / f, h / f);
    // Per view: its shift per unit height in grid texels, and its reduced images.
    let prepared: Vec<(DVec2, Vec<Vec<f32>>)> = views
        .par_iter()
        .map(|(d, imgs)| {
            let s = shift_per_height(*d, reference_z);
            (
                DVec2::new(s.x * gw as f64, s.y * gh as f64),
                imgs.iter().map(|i| reduce(i, f)).collect(),
            )
        })
        .collect();
    let max_shift = prepared
        .iter()
        .map(|(s, _)| s.length())
        .fold(0.0, f64::max)
        .max(1e-9);
    // Steps of half a grid texel of the largest shift, at most 256.
    let steps = ((max_height * max_shift / 0.5).ceil() as usize).clamp(8, 256);
    let dz = max_height / steps as f64;
    let nl = prepared[0].1.len();
    let texels = gw * gh;
    // cost[k][t]: variance across views at height k·dz, summed over lights and channels.
    let raw: Vec<Vec<f32>> = (0..=steps)
        .into_par_iter()
        .map(|k| {
            let off = k as f64 * dz - reference_z;
            let mut cost = vec![0f32; texels];
            for (t, c) in cost.iter_mut().enumerate() {
                let (i, j) = ((t % gw) as f64, (t / gw) as f64);
                let mut total = 0f32;
                for l in 0..nl {
                    let (mut s, mut s2) = ([0f32; 3], 0f32);
                    for (sh, imgs) in &prepared {
                        let px = sample(&imgs[l], gw, gh, i - off * sh.x, j - off * sh.y);
                        for ch in 0..3 {
                            s[ch] += px[ch];
                            s2 += px[ch] * px[ch];
                        }
                    }
                    let n = prepared.len() as f32;
                    total += s2 / n - s.iter().map(|x| (x / n) * (x / n)).sum::<f32>();
                }
                *c = total.max(0.0);
            }
            box3(&cost, gw, gh)
        })
        .collect();
    let mut heights = vec![0f64; texels];
    let mut confidence = vec![0f64; texels];
    for t in 0..texels {
        let (mut best, mut bk, mut mean) = (f32::INFINITY, 0usize, 0f64);
        for (k, c) in raw.iter().enumerate() {
            mean += f64::from(c[t]);
            if c[t] < best {
                best = c[t];
                bk = k;
            }
        }
        mean /= raw.len() as f64;
        // Parabolic refinement between the neighbours.
        let mut z = bk as f64;
        if bk > 0 && bk < steps {
            let (a, b, c) = (
                f64::from(raw[bk - 1][t]),
                f64::from(best),
                f64::from(raw[bk + 1][t]),
            );
            let den = a - 2.0 * b + c;
            if den > 0.0 {
                z += (0.5 * (a - c) / den).clamp(-0.5, 0.5);
            }
        }
        heights[t] = z * dz;
        confidence[t] = if mean > 0.0 {
            (1.0 - f64::from(best) / mean).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    Ok(ParallaxHeights {
        width: gw,
        height: gh,
        heights,
        confidence,
    })
}

/// 3×3 periodic box sum.
fn box3(v: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![0f32; v.len()];
    let (wi, hi) = (w as i64, h as i64);
    for j in 0..hi {
        for i in 0..wi {
            let mut s = 0.0;
            for b in -1..=1 {
                for a in -1..=1 {
                    s += v[((j + b).rem_euclid(hi) * wi + (i + a).rem_euclid(wi)) as usize];
                }
            }
            out[(j * wi + i) as usize] = s;
        }
    }
    out
}

/// What [`estimate_height_auto`] found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AutoFit {
    /// Tile widths per unit of the photometric shape (normalized to [0, 1]).
    pub scale: f64,
    /// Height of the shape's lowest point, tile widths.
    pub offset: f64,
    /// Weighted R² of the fit of the parallax heights by the shape.
    pub r2: f64,
    /// Whether the parallax heights were used alone (the fit found no positive scale).
    pub parallax_only: bool,
    /// Lowest and highest estimated height, tile widths.
    pub range: [f64; 2],
    /// The sweep's grid.
    pub sweep_grid: [usize; 2],
}

/// The `auto` relief: the photometric shape `shape` (`w × h`, any offset and scale) fitted to
/// the parallax heights `ph` (`shape ≈ (z − offset) / scale`, weighted by confidence). Heights
/// below 0 are clamped to 0.
pub fn estimate_height_auto(
    w: usize,
    h: usize,
    shape: &[f64],
    ph: &ParallaxHeights,
) -> Result<(Heightfield, AutoFit), MesoError> {
    if shape.len() != w * h || w == 0 || h == 0 {
        return Err("photometric shape of the wrong size".into());
    }
    let lo = shape.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = shape.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let norm: Vec<f64> = if hi > lo {
        shape.iter().map(|x| (x - lo) / (hi - lo)).collect()
    } else {
        vec![0.0; shape.len()]
    };
    // The shape on the sweep grid (box means).
    let (gw, gh) = (ph.width, ph.height);
    if gw == 0 || gh == 0 || ph.heights.len() != gw * gh || ph.confidence.len() != gw * gh {
        return Err(format!(
            "parallax heights of {} values and {} weights for a {gw}×{gh} grid",
            ph.heights.len(),
            ph.confidence.len()
        )
        .into());
    }
    let (fx, fy) = (w / gw, h / gh);
    let coarse: Vec<f64> = (0..gw * gh)
        .map(|t| {
            let (i, j) = (t % gw, t / gw);
            let mut s = 0.0;
            for b in 0..fy.max(1) {
                for a in 0..fx.max(1) {
                    s += norm[((j * fy + b) % h) * w + (i * fx + a) % w];
                }
            }
            s / (fx.max(1) * fy.max(1)) as f64
        })
        .collect();
    // Weighted least squares z = scale·x + offset.
    let (mut sw, mut sx, mut sz, mut sxx, mut sxz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for ((&x, &z), &wt) in coarse.iter().zip(&ph.heights).zip(&ph.confidence) {
        sw += wt;
        sx += wt * x;
        sz += wt * z;
        sxx += wt * x * x;
        sxz += wt * x * z;
    }
    let den = sw * sxx - sx * sx;
    let (scale, offset) = if sw > 0.0 && den > 1e-12 * sw * sw {
        let s = (sw * sxz - sx * sz) / den;
        (s, (sz - s * sx) / sw)
    } else {
        (0.0, 0.0)
    };
    let mean_z = if sw > 0.0 { sz / sw } else { 0.0 };
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for ((&x, &z), &wt) in coarse.iter().zip(&ph.heights).zip(&ph.confidence) {
        ss_res += wt * (z - scale * x - offset).powi(2);
        ss_tot += wt * (z - mean_z).powi(2);
    }
    let r2 = if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else {
        0.0
    };
    let parallax_only = !(scale > 0.0 && scale.is_finite());
    let heights: Vec<f64> = if parallax_only {
        // Bilinear upsampling of the sweep's heights.
        let one: Vec<f32> = ph
            .heights
            .iter()
            .flat_map(|&z| [z as f32, 0.0, 0.0])
            .collect();
        (0..w * h)
            .map(|t| {
                let (i, j) = (t % w, t / w);
                let x = (i as f64 + 0.5) / w as f64 * gw as f64 - 0.5;
                let y = (j as f64 + 0.5) / h as f64 * gh as f64 - 0.5;
                f64::from(sample(&one, gw, gh, x, y)[0])
            })
            .collect()
    } else {
        norm.iter()
            .map(|&x| (scale * x + offset).max(0.0))
            .collect()
    };
    let heights: Vec<f64> = heights.into_iter().map(|z| z.clamp(0.0, 1.0)).collect();
    let range = [
        heights.iter().copied().fold(f64::INFINITY, f64::min),
        heights.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ];
    Ok((
        Heightfield::new(w, h, heights),
        AutoFit {
            scale: if parallax_only { 0.0 } else { scale },
            offset: if parallax_only { 0.0 } else { offset },
            r2,
            parallax_only,
            range,
            sweep_grid: [gw, gh],
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fbtf_meso::Sine;

    /// Views of a textured plane at height `z0` (the texture at the surface point each
    /// reference texel sees).
    fn views_of(hf: &Heightfield, n: usize) -> Vec<(Direction, Vec<Image>)> {
        let t = HeightfieldTracer::new(hf.clone());
        let o = VdimOptions::new(n, n);
        let tex = |p: DVec2, l: usize| {
            let a = (std::f64::consts::TAU * 3.0 * p.x).sin()
                * (std::f64::consts::TAU * 2.0 * p.y).cos();
            let v = (0.4 + 0.3 * a) * (1.0 - 0.1 * l as f64);
            [v as f32, (0.5 * v) as f32, 0.3]
        };
        [
            (0.0, 0.0),
            (45.0, 0.0),
            (45.0, 90.0),
            (45.0, 180.0),
            (45.0, 270.0),
        ]
        .iter()
        .map(|&(th, ph)| {
            let map = vdim_map(&t, MDir::new(th, ph), &o).0;
            let imgs = (0..2)
                .map(|l| Image {
                    width: n,
                    height: n,
                    rgb: map.iter().flat_map(|p| tex(*p, l)).collect(),
                })
                .collect();
            (Direction::new(th, ph), imgs)
        })
        .collect()
    }

    #[test]
    fn a_plane_at_a_known_height_is_found() {
        let views = views_of(&Heightfield::flat(32, 32, 0.06), 32);
        let ph = parallax_heights(&views, 0.0, 0.2).unwrap();
        let mean = ph.heights.iter().sum::<f64>() / ph.heights.len() as f64;
        assert!((mean - 0.06).abs() < 0.005, "mean {mean}");
    }

    #[test]
    fn the_fit_recovers_the_scale_of_a_shape() {
        let n = 32;
        let hf = Heightfield::sines(
            n,
            n,
            0.05,
            &[Sine {
                kx: 1,
                ky: 0,
                amplitude: 0.03,
                phase: 0.0,
            }],
        );
        let views = views_of(&hf, n);
        let ph = parallax_heights(&views, 0.0, 0.2).unwrap();
        // The shape up to scale and offset: the true heights times 7 plus 3.
        let shape: Vec<f64> = hf.heights().iter().map(|z| 7.0 * z + 3.0).collect();
        let (est, fit) = estimate_height_auto(n, n, &shape, &ph).unwrap();
        let rms = (est
            .heights()
            .iter()
            .zip(hf.heights())
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / (n * n) as f64)
            .sqrt();
        assert!(rms < 0.008, "rms {rms}, {fit:?}");
        assert!(!fit.parallax_only);
    }

    #[test]
    fn too_few_views_are_refused() {
        let views = views_of(&Heightfield::flat(8, 8, 0.0), 8);
        assert!(parallax_heights(&views[..2], 0.0, 0.2).is_err());
        assert!(parallax_heights(&[], 0.0, 0.2).is_err());
        assert!(parallax_heights(&views, 0.0, f64::NAN).is_err());
    }
}
