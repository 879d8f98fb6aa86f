//! Appearance coherence across views (thesis §7.2, Table 7.1, Fig. 7.2).
//!
//! For a texel `t` and a view `k`, `L_k(t)` is the vector of the texel's colours over the `L`
//! lights, each in CIE L\*a\*b\*. The thesis measures "the variance of this vector" across views,
//! "in Lab distance", and tabulates its mean and maximum over texels. We compute, for each texel,
//!
//! ```text
//! μ_l(t)  = (1/|K|) Σ_{k∈K} Lab_{k,l}(t)                              (mean over views, per light)
//! σ²(t)   = (1/|K|) Σ_{k∈K} (1/L) Σ_l ‖Lab_{k,l}(t) − μ_l(t)‖²         (ΔE76², per light averaged)
//! σ(t)    = √σ²(t)                                                    (ΔE76 units)
//! ```
//!
//! and report the mean and maximum of `σ(t)` over texels as *the* coherence figures, with the
//! variance `σ²` beside them. `K` is every view for a classic BTF and for a Flat-BTF with its
//! undefined samples filled (thesis "(1)"); with undefined samples ignored ("(2)") `K` is the set
//! of views whose mask defines the texel, and texels defined in fewer than two views have no
//! figure (they are counted, not averaged).
//!
//! Where the thesis is ambiguous: it does not say whether the vector's "Lab distance" is taken per
//! light and averaged (ours), or as one Euclidean norm over all `3L` components (which is `√L`
//! times ours), nor whether its table holds the variance (ΔE²) or its square root. Its figures
//! (means 1.4–40 with maxima 10–42) are read here as ΔE units, so we tabulate `σ`; the ratios
//! Flat/classic the thesis's claims are about are then conservative (the ratio of variances is
//! the square of ours). This choice was made before any result was seen and is not tuned.

use rayon::prelude::*;

use crate::Error;
use crate::lab::lab_image;

/// Texels per chunk of the accumulator's sums.
const CHUNK: usize = 512;

/// Accumulates per-texel sums over views; feed it one view at a time.
#[derive(Clone, Debug)]
pub struct Accumulator {
    texels: usize,
    lights: usize,
    /// `Σ_k Lab_{k,l}(t)`, in chunks of [`CHUNK`] texels, light-major inside a chunk: texel
    /// `t = c·CHUNK + k` of a chunk of `n` texels at `c·CHUNK·L·3 + (l·n + k)·3`.
    sum: Vec<f64>,
    /// `Σ_k Σ_l ‖Lab_{k,l}(t)‖²`.
    sumsq: Vec<f64>,
    /// `|K(t)|`.
    count: Vec<u32>,
}

/// Coherence figures of one BTF or Flat-BTF variant.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Figures {
    /// Mean of `σ(t)` over the texels that have a figure (ΔE76).
    pub mean: f64,
    /// Maximum of `σ(t)` (ΔE76).
    pub max: f64,
    /// Mean of `σ²(t)` (ΔE76²).
    pub mean_variance: f64,
    /// Maximum of `σ²(t)` (ΔE76²).
    pub max_variance: f64,
    /// Texels with a figure.
    pub texels: usize,
    /// Texels defined in fewer than two views (ignored mode only), without a figure.
    pub texels_without_figure: usize,
}

impl Accumulator {
    /// An empty accumulator for `texels` texels and `lights` lights.
    pub fn new(texels: usize, lights: usize) -> Self {
        Accumulator {
            texels,
            lights,
            sum: vec![0.0; texels * lights * 3],
            sumsq: vec![0.0; texels],
            count: vec![0; texels],
        }
    }

    /// Adds one view: `lab[l][t]` are the L\*a\*b\* colours of texel `t` under light `l`; with a
    /// mask, only texels with `mask[t] == 1` take part.
    ///
    /// # Panics
    /// If the sizes differ from the accumulator's.
    pub fn add_view(&mut self, lab: &[Vec<[f32; 3]>], mask: Option<&[u8]>) {
        assert_eq!(lab.len(), self.lights, "lights");
        assert!(lab.iter().all(|img| img.len() == self.texels), "texels");
        if let Some(m) = mask {
            assert_eq!(m.len(), self.texels, "mask");
        }
        let l_n = self.lights;
        // Texels in chunks, lights inside: each light's image is read and its sums written
        // sequentially.
        self.sum
            .par_chunks_mut(CHUNK * l_n * 3)
            .zip(self.sumsq.par_chunks_mut(CHUNK))
            .zip(self.count.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, ((sum, sq), count))| {
                let t0 = c * CHUNK;
                let n = count.len();
                let on = |k: usize| mask.is_none_or(|m| m[t0 + k] == 1);
                for (k, cnt) in count.iter_mut().enumerate() {
                    if on(k) {
                        *cnt += 1;
                    }
                }
                for (l, img) in lab.iter().enumerate() {
                    for (k, px) in img[t0..t0 + n].iter().enumerate() {
                        if !on(k) {
                            continue;
                        }
                        let base = (l * n + k) * 3;
                        let mut q = 0.0;
                        for (ch, &x) in px.iter().enumerate() {
                            let x = f64::from(x);
                            sum[base + ch] += x;
                            q += x * x;
                        }
                        sq[k] += q;
                    }
                }
            });
    }

    /// `σ²(t)` per texel (`None` where fewer than two views took part).
    pub fn variances(&self) -> Vec<Option<f64>> {
        let l_n = self.lights;
        let mut out = Vec::with_capacity(self.texels);
        for ((sum, sq), count) in self
            .sum
            .chunks(CHUNK * l_n * 3)
            .zip(self.sumsq.chunks(CHUNK))
            .zip(self.count.chunks(CHUNK))
        {
            let n = count.len();
            out.par_extend((0..n).into_par_iter().map(|k| {
                if count[k] < 2 {
                    return None;
                }
                let c = f64::from(count[k]);
                let mean_sq: f64 = (0..l_n)
                    .map(|l| {
                        let b = (l * n + k) * 3;
                        (0..3).map(|ch| (sum[b + ch] / c).powi(2)).sum::<f64>()
                    })
                    .sum();
                Some((sq[k] / (c * l_n as f64) - mean_sq / l_n as f64).max(0.0))
            }));
        }
        out
    }

    /// The figures over texels.
    pub fn figures(&self) -> Figures {
        figures(&self.variances())
    }
}

/// Mean and max of `σ` and `σ²` over the texels that have a variance.
pub fn figures(var: &[Option<f64>]) -> Figures {
    let (mut n, mut s, mut s2, mut mx, mut mx2) = (0usize, 0.0, 0.0, 0f64, 0f64);
    for v in var.iter().flatten() {
        n += 1;
        s += v.sqrt();
        s2 += v;
        mx = mx.max(v.sqrt());
        mx2 = mx2.max(*v);
    }
    let d = n.max(1) as f64;
    Figures {
        mean: s / d,
        max: mx,
        mean_variance: s2 / d,
        max_variance: mx2,
        texels: n,
        texels_without_figure: var.len() - n,
    }
}

/// Linear RGB images (`[..][3]` each) as L\*a\*b\* colours, in parallel.
pub fn lab_images(images: &[Vec<f32>]) -> Vec<Vec<[f32; 3]>> {
    images.par_iter().map(|img| lab_image(img)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(l: f32, n: usize) -> Vec<[f32; 3]> {
        vec![[l, 0.0, 0.0]; n]
    }

    #[test]
    fn constant_btf_has_zero_variance() {
        let mut a = Accumulator::new(4, 3);
        for _ in 0..5 {
            a.add_view(&[grey(50.0, 4), grey(20.0, 4), grey(70.0, 4)], None);
        }
        let f = a.figures();
        assert_eq!((f.mean, f.max, f.texels), (0.0, 0.0, 4));
    }

    #[test]
    fn two_views_apart_by_a_known_distance() {
        // one light, two views: L* 40 and 60 → μ = 50, each 10 away: σ² = 100, σ = 10
        let mut a = Accumulator::new(1, 1);
        a.add_view(&[grey(40.0, 1)], None);
        a.add_view(&[grey(60.0, 1)], None);
        let f = a.figures();
        assert!((f.mean - 10.0).abs() < 1e-9 && (f.max_variance - 100.0).abs() < 1e-9);
        // two lights, only one differs: σ² = (100 + 0)/2 = 50 (per-light average)
        let mut a = Accumulator::new(1, 2);
        a.add_view(&[grey(40.0, 1), grey(10.0, 1)], None);
        a.add_view(&[grey(60.0, 1), grey(10.0, 1)], None);
        assert!((a.figures().mean_variance - 50.0).abs() < 1e-9);
        // a* and b* count like L*: distances (0, 3, 4) → 5 away from the mean of two views
        let mut a = Accumulator::new(1, 1);
        a.add_view(&[vec![[50.0, 3.0, 4.0]]], None);
        a.add_view(&[vec![[50.0, -3.0, -4.0]]], None);
        assert!((a.figures().mean - 5.0).abs() < 1e-6);
    }

    #[test]
    fn masks_drop_views_and_texels_without_two_views() {
        // texel 0 defined in views 0 and 2 (same colour) but view 1 differs; texel 1 only in one
        let mut a = Accumulator::new(2, 1);
        a.add_view(&[vec![[30.0, 0.0, 0.0], [10.0, 0.0, 0.0]]], Some(&[1, 1]));
        a.add_view(&[vec![[90.0, 0.0, 0.0], [20.0, 0.0, 0.0]]], Some(&[0, 0]));
        a.add_view(&[vec![[30.0, 0.0, 0.0], [30.0, 0.0, 0.0]]], Some(&[1, 0]));
        let v = a.variances();
        assert_eq!(v, vec![Some(0.0), None]);
        let f = a.figures();
        assert_eq!((f.texels, f.texels_without_figure), (1, 1));
    }

    #[test]
    fn chunked_sums_match_a_direct_computation() {
        // more texels than one chunk, a partial last chunk, a mask, three lights, five views
        let (texels, lights, views) = (2 * CHUNK + 77, 3, 5);
        let val = |v: usize, l: usize, t: usize| -> [f32; 3] {
            let h = (v * 7919 + l * 104_729 + t * 1_299_709) % 1000;
            [h as f32 / 10.0, (h % 37) as f32 - 18.0, (h % 11) as f32]
        };
        let defined = |v: usize, t: usize| !(v + t).is_multiple_of(4);
        let mut acc = Accumulator::new(texels, lights);
        for v in 0..views {
            let lab: Vec<Vec<[f32; 3]>> = (0..lights)
                .map(|l| (0..texels).map(|t| val(v, l, t)).collect())
                .collect();
            let mask: Vec<u8> = (0..texels).map(|t| u8::from(defined(v, t))).collect();
            acc.add_view(&lab, Some(&mask));
        }
        let got = acc.variances();
        for (t, g) in got.iter().enumerate() {
            let ks: Vec<usize> = (0..views).filter(|&v| defined(v, t)).collect();
            let n = ks.len() as f64;
            let mut var = 0.0;
            for l in 0..lights {
                let mu: [f64; 3] = std::array::from_fn(|c| {
                    ks.iter().map(|&v| f64::from(val(v, l, t)[c])).sum::<f64>() / n
                });
                for &v in &ks {
                    let x = val(v, l, t);
                    var += (0..3)
                        .map(|c| (f64::from(x[c]) - mu[c]).powi(2))
                        .sum::<f64>();
                }
            }
            let want = var / (n * lights as f64);
            let g = g.expect("defined in at least three views");
            assert!(
                (g - want).abs() < 1e-6 * want.max(1.0),
                "texel {t}: {g} vs {want}"
            );
        }
    }

    #[test]
    fn a_shifted_texture_is_less_coherent_than_the_same_texture() {
        // classic: the texture moves by one texel from view to view; flat: it stays put
        let tex = |t: usize| [(t % 4) as f32 * 20.0, 0.0, 0.0];
        let (mut classic, mut flat) = (Accumulator::new(4, 1), Accumulator::new(4, 1));
        for k in 0..4 {
            classic.add_view(&[(0..4).map(|t| tex(t + k)).collect()], None);
            flat.add_view(&[(0..4).map(tex).collect()], None);
        }
        // each texel sees 0, 20, 40, 60 across views: μ = 30, σ² = (900+100+100+900)/4 = 500
        let c = classic.figures();
        assert!((c.mean_variance - 500.0).abs() < 1e-9, "{c:?}");
        assert_eq!(flat.figures().max, 0.0);
    }
}

/// The three variants of Table 7.1 for one material.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Coherence {
    /// The classic BTF.
    pub classic: Figures,
    /// The Flat-BTF with its undefined samples as stored (filled, e.g. by push-pull).
    pub flat_filled: Figures,
    /// The Flat-BTF with its undefined samples ignored (masks).
    pub flat_ignored: Figures,
    /// Flat/classic ratio of the mean σ, filled.
    pub ratio_mean_filled: f64,
    /// Flat/classic ratio of the mean σ, ignored.
    pub ratio_mean_ignored: f64,
    /// Flat/classic ratio of the max σ, filled.
    pub ratio_max_filled: f64,
    /// Flat/classic ratio of the max σ, ignored.
    pub ratio_max_ignored: f64,
    /// Where the classic BTF came from.
    pub classic_source: String,
    /// Views and lights used.
    pub views: usize,
    /// Lights used.
    pub lights: usize,
    /// Whether the Flat-BTF has masks (without, "ignored" equals "filled").
    pub masks: bool,
}

/// Per-texel `σ` images of the three variants (`None` = no figure), for Fig. 7.2.
#[derive(Clone, Debug)]
pub struct Maps {
    /// Classic, `[H][W]`.
    pub classic: Vec<Option<f64>>,
    /// Classic grid size.
    pub classic_size: (usize, usize),
    /// Flat, filled, `[Hf][Wf]`.
    pub flat_filled: Vec<Option<f64>>,
    /// Flat, ignored.
    pub flat_ignored: Vec<Option<f64>>,
    /// Flat grid size.
    pub flat_size: (usize, usize),
}

/// Grey levels for `σ` on a shared scale (white = `scale`), texels without a figure in dark red;
/// RGB in texel order.
pub fn sigma_pixels(var: &[Option<f64>], scale: f64) -> Vec<u8> {
    var.iter()
        .flat_map(|v| match v {
            Some(v) => {
                let g = (v.sqrt() / scale * 255.0).round().clamp(0.0, 255.0) as u8;
                [g, g, g]
            }
            None => [110, 0, 0],
        })
        .collect()
}

impl Maps {
    /// Writes `sigma-classic.png`, `sigma-flat-filled.png` and `sigma-flat-ignored.png` into
    /// `dir` with one grey scale (white = the largest `σ` of the three), top row = texel row
    /// `H − 1`; returns the paths.
    pub fn write_pngs(&self, dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>, Error> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let scale = self
            .classic
            .iter()
            .chain(&self.flat_filled)
            .chain(&self.flat_ignored)
            .flatten()
            .fold(1e-9f64, |a, &v| a.max(v.sqrt()));
        let mut out = Vec::new();
        for (name, var, size) in [
            ("sigma-classic.png", &self.classic, self.classic_size),
            ("sigma-flat-filled.png", &self.flat_filled, self.flat_size),
            ("sigma-flat-ignored.png", &self.flat_ignored, self.flat_size),
        ] {
            let path = dir.join(name);
            write_sigma_png(&path, var, size, scale)?;
            out.push(path);
        }
        Ok(out)
    }
}

/// Writes one `σ` image ([`sigma_pixels`], white = `scale`) of a `w × h` grid as a PNG, top row
/// = texel row `h − 1`.
pub fn write_sigma_png(
    path: &std::path::Path,
    var: &[Option<f64>],
    (w, h): (usize, usize),
    scale: f64,
) -> Result<(), Error> {
    let top = fbtf_classic::image_io::flip_rows(&sigma_pixels(var, scale), w * 3, h);
    image::RgbImage::from_raw(w as u32, h as u32, top)
        .ok_or_else(|| Error::options("sigma image size"))?
        .save(path)
        .map_err(|source| Error::Image {
            what: path.display().to_string(),
            source,
        })
}

/// `σ²` per texel of a classic BTF alone (every view, no masks). `progress(done, total)` per
/// view.
pub fn classic_variances(
    classic: &crate::source::Classic,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Option<f64>>, Error> {
    let (w, h) = classic.size();
    let n = classic.views().len();
    let mut acc = Accumulator::new(w * h, classic.lights().len());
    for v in 0..n {
        progress(v, n);
        acc.add_view(&lab_images(&classic.read_view(v)?), None);
    }
    progress(n, n);
    Ok(acc.variances())
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { f64::NAN }
}

/// Measures the coherence of a classic BTF and of a Flat-BTF over the Flat-BTF's views and lights
/// (the classic BTF must have them; matched by angle). When `classic` is rebuilt from the same
/// file as `flat`, each view's flat images are read once. `progress(done, total)` per view.
pub fn coherence(
    classic: &crate::source::Classic,
    flat: &crate::source::Flat,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Coherence, Maps), Error> {
    use crate::source::{Classic, match_dirs};
    let (views, lights) = (flat.views(), flat.lights());
    let vmap = match_dirs(&views, &classic.views(), "view")?;
    let lmap = match_dirs(&lights, &classic.lights(), "light")?;
    let (w, h) = classic.size();
    let (wf, hf) = flat.size();
    let shared = match classic {
        Classic::Rebuilt { path, .. } => path == &flat.path,
        Classic::Images { .. } => false,
    };
    let nl = lights.len();
    let mut acc_c = Accumulator::new(w * h, nl);
    let mut acc_f = Accumulator::new(wf * hf, nl);
    let mut acc_i = Accumulator::new(wf * hf, nl);
    for (v, &cv) in vmap.iter().enumerate() {
        progress(v, views.len());
        let flat_imgs = flat.read_view(v)?;
        let classic_imgs: Vec<Vec<f32>> = if shared {
            let view = flat
                .reader
                .classic_view(v as u64, 0)
                .map_err(|e| Error::in_file(&flat.path, e))?;
            flat_imgs.par_iter().map(|f| view.rebuild(f)).collect()
        } else {
            let all = classic.read_view(cv)?;
            lmap.iter().map(|&l| all[l].clone()).collect()
        };
        acc_c.add_view(&lab_images(&classic_imgs), None);
        drop(classic_imgs);
        let lab_f = lab_images(&flat_imgs);
        drop(flat_imgs);
        acc_f.add_view(&lab_f, None);
        let mask = flat.read_mask(v)?;
        acc_i.add_view(&lab_f, Some(&mask));
    }
    progress(views.len(), views.len());
    let maps = Maps {
        classic: acc_c.variances(),
        classic_size: (w, h),
        flat_filled: acc_f.variances(),
        flat_ignored: acc_i.variances(),
        flat_size: (wf, hf),
    };
    let (c, f, i) = (
        figures(&maps.classic),
        figures(&maps.flat_filled),
        figures(&maps.flat_ignored),
    );
    Ok((
        Coherence {
            ratio_mean_filled: ratio(f.mean, c.mean),
            ratio_mean_ignored: ratio(i.mean, c.mean),
            ratio_max_filled: ratio(f.max, c.max),
            ratio_max_ignored: ratio(i.max, c.max),
            classic: c,
            flat_filled: f,
            flat_ignored: i,
            classic_source: classic.describe(),
            views: views.len(),
            lights: nl,
            masks: flat.has_masks(),
        },
        maps,
    ))
}
