//! Reconstruction error (thesis §7.3, Table 7.3): CIE76 ΔE between reference classic images and
//! the classic images rebuilt from the Flat-BTF through its VDIM (eq. 5.1).
//!
//! The thesis gives a mean, a maximum and a variance "of the texels' differences", the mean
//! "over all texels of the textures and all view and light directions". Its maxima (8–15) are
//! far below what single samples reach at shadow edges, and its variances (0.3–2.4) far below
//! the spread of per-sample errors, so the table is read here as statistics of the **per-image
//! mean errors** (one value per (view, light) image): their mean (which equals the mean over
//! all samples), maximum and variance. We report those as `per_image` and the per-sample
//! statistics (mean, max, variance, percentiles) as `samples`; the comparison with the thesis
//! uses `per_image`.

use rayon::prelude::*;

use crate::Error;
use crate::lab::{delta_e, lab};
use crate::source::{Classic, Dir, match_dirs};

/// Histogram resolution for percentiles: bins of 0.01 ΔE up to 200.
const BINS: usize = 20_000;
const BIN: f64 = 0.01;

/// Running statistics of ΔE values.
#[derive(Clone, Debug)]
pub struct Running {
    n: u64,
    sum: f64,
    sumsq: f64,
    max: f64,
    hist: Vec<u64>,
}

impl Default for Running {
    fn default() -> Self {
        Running {
            n: 0,
            sum: 0.0,
            sumsq: 0.0,
            max: 0.0,
            hist: vec![0; BINS + 1],
        }
    }
}

impl Running {
    /// Adds a value.
    pub fn push(&mut self, d: f64) {
        self.n += 1;
        self.sum += d;
        self.sumsq += d * d;
        self.max = self.max.max(d);
        self.hist[((d / BIN) as usize).min(BINS)] += 1;
    }

    /// Merges another running statistic.
    pub fn merge(&mut self, o: &Running) {
        self.n += o.n;
        self.sum += o.sum;
        self.sumsq += o.sumsq;
        self.max = self.max.max(o.max);
        for (a, b) in self.hist.iter_mut().zip(&o.hist) {
            *a += b;
        }
    }

    /// Mean (0 when empty).
    pub fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }

    /// Population variance.
    pub fn variance(&self) -> f64 {
        let m = self.mean();
        (self.sumsq / self.n.max(1) as f64 - m * m).max(0.0)
    }

    /// The `q`-quantile (upper edge of its 0.01-wide bin).
    pub fn quantile(&self, q: f64) -> f64 {
        let target = (q * self.n as f64).ceil() as u64;
        let mut acc = 0;
        for (k, &c) in self.hist.iter().enumerate() {
            acc += c;
            if acc >= target.max(1) {
                return ((k + 1) as f64 * BIN).min(self.max);
            }
        }
        self.max
    }

    /// The statistics as figures.
    pub fn figures(&self) -> SampleFigures {
        SampleFigures {
            count: self.n,
            mean: self.mean(),
            max: self.max,
            variance: self.variance(),
            p50: self.quantile(0.5),
            p95: self.quantile(0.95),
            p99: self.quantile(0.99),
        }
    }
}

/// Statistics of per-sample ΔE.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SampleFigures {
    /// Samples.
    pub count: u64,
    /// Mean ΔE.
    pub mean: f64,
    /// Max ΔE.
    pub max: f64,
    /// Variance of ΔE.
    pub variance: f64,
    /// Median (±0.01).
    pub p50: f64,
    /// 95th percentile (±0.01).
    pub p95: f64,
    /// 99th percentile (±0.01).
    pub p99: f64,
}

/// Statistics of the per-image mean ΔE (the thesis's Table 7.3, as read here).
#[derive(Clone, Debug, serde::Serialize)]
pub struct ImageFigures {
    /// Images.
    pub images: usize,
    /// Mean of the per-image means.
    pub mean: f64,
    /// Largest per-image mean.
    pub max: f64,
    /// Variance of the per-image means.
    pub variance: f64,
}

/// One view's errors.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ViewFigures {
    /// θ of the view (degrees).
    pub theta: f64,
    /// φ of the view (degrees).
    pub phi: f64,
    /// Mean ΔE over the view's images.
    pub mean: f64,
    /// Max ΔE over the view's samples.
    pub max: f64,
}

/// The result of [`reconstruction`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct Reconstruction {
    /// Per-sample statistics over every (view, light, texel).
    pub samples: SampleFigures,
    /// Statistics of the per-image means.
    pub per_image: ImageFigures,
    /// Per view, in the rebuilt BTF's order.
    pub per_view: Vec<ViewFigures>,
    /// Mean per view elevation: `(θ, mean ΔE)`.
    pub per_theta: Vec<(f64, f64)>,
}

/// ΔE per texel between two linear RGB images (`[..][3]`).
pub fn image_delta_e(a: &[f32], b: &[f32]) -> Vec<f64> {
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| delta_e(lab([p[0], p[1], p[2]]), lab([q[0], q[1], q[2]])))
        .collect()
}

/// Compares every image of `rebuilt` with the image of `reference` for the same directions
/// (matched by angle; `reference` may hold more). `progress(done, total)` is called per view.
pub fn reconstruction(
    reference: &Classic,
    rebuilt: &Classic,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Reconstruction, Error> {
    reconstruction_of(
        reference,
        &Rebuilt {
            views: rebuilt.views(),
            lights: rebuilt.lights(),
            size: rebuilt.size(),
            read_view: &|v| rebuilt.read_view(v),
        },
        progress,
    )
}

/// Classic images to compare with a reference, from any source (e.g. decoded from a model that
/// is not stored in a file, and rebuilt through a file's VDIM).
pub struct Rebuilt<'a> {
    /// View directions, in the order `read_view` takes.
    pub views: Vec<Dir>,
    /// Light directions, in the order of `read_view`'s images.
    pub lights: Vec<Dir>,
    /// Image size `(W, H)`.
    pub size: (usize, usize),
    /// The images of view `v` for every light, linear RGB `[H][W][3]`.
    pub read_view: &'a (dyn Fn(usize) -> Result<Vec<Vec<f32>>, Error> + Sync),
}

/// [`reconstruction`] of images from any source.
pub fn reconstruction_of(
    reference: &Classic,
    rebuilt: &Rebuilt<'_>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Reconstruction, Error> {
    if reference.size() != rebuilt.size {
        return Err(Error::input(format!(
            "the reference images are {}x{}, the rebuilt ones {}x{}",
            reference.size().0,
            reference.size().1,
            rebuilt.size.0,
            rebuilt.size.1
        )));
    }
    let (views, lights): (&[Dir], &[Dir]) = (&rebuilt.views, &rebuilt.lights);
    let vmap = match_dirs(views, &reference.views(), "view")?;
    let lmap = match_dirs(lights, &reference.lights(), "light")?;
    let mut all = Running::default();
    let mut image_means = Vec::new();
    let mut per_view = Vec::new();
    for (v, &Dir { theta, phi }) in views.iter().enumerate() {
        progress(v, views.len());
        // the two sides decoded at the same time (each is serial in part: a view's VDIM)
        let (got, want) = rayon::join(|| (rebuilt.read_view)(v), || reference.read_view(vmap[v]));
        let (got, want) = (got?, want?);
        let stats: Vec<Running> = got
            .par_iter()
            .enumerate()
            .map(|(l, img)| {
                let mut r = Running::default();
                for d in image_delta_e(&want[lmap[l]], img) {
                    r.push(d);
                }
                r
            })
            .collect();
        let mut view = Running::default();
        for s in &stats {
            image_means.push(s.mean());
            view.merge(s);
        }
        per_view.push(ViewFigures {
            theta,
            phi,
            mean: view.mean(),
            max: view.max,
        });
        all.merge(&view);
    }
    progress(views.len(), views.len());
    let n = image_means.len().max(1) as f64;
    let m = image_means.iter().sum::<f64>() / n;
    let per_image = ImageFigures {
        images: image_means.len(),
        mean: m,
        max: image_means.iter().copied().fold(0.0, f64::max),
        variance: image_means.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n,
    };
    let mut per_theta: Vec<(f64, f64, usize)> = Vec::new();
    for v in &per_view {
        match per_theta.iter_mut().find(|t| (t.0 - v.theta).abs() < 0.01) {
            Some(t) => {
                t.1 += v.mean;
                t.2 += 1;
            }
            None => per_theta.push((v.theta, v.mean, 1)),
        }
    }
    per_theta.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(Reconstruction {
        samples: all.figures(),
        per_image,
        per_view,
        per_theta: per_theta
            .into_iter()
            .map(|(t, s, c)| (t, s / c as f64))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_statistics() {
        let mut r = Running::default();
        for d in [1.0, 2.0, 3.0, 6.0] {
            r.push(d);
        }
        assert_eq!(r.mean(), 3.0);
        assert_eq!(r.variance(), 3.5);
        assert_eq!(r.max, 6.0);
        assert!(
            (r.quantile(0.5) - 2.0).abs() <= 0.011,
            "{}",
            r.quantile(0.5)
        );
        assert_eq!(r.quantile(1.0), 6.0);
    }

    #[test]
    fn a_pure_shift_gives_the_known_error() {
        // black and white texels alternate; the rebuilt image is shifted by one texel, so every
        // texel is black against white: ΔE = 100 everywhere
        let a: Vec<f32> = (0..8).flat_map(|t| [(t % 2) as f32; 3]).collect();
        let b: Vec<f32> = (0..8).flat_map(|t| [((t + 1) % 2) as f32; 3]).collect();
        let d = image_delta_e(&a, &b);
        assert!(d.iter().all(|&x| (x - 100.0).abs() < 1e-3), "{d:?}");
        assert!(image_delta_e(&a, &a).iter().all(|&x| x == 0.0));
    }
}
