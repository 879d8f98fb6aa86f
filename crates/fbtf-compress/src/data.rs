//! The samples being fitted: the reflectance of one level held once in memory, in a compact form,
//! and handed to the fit as per-channel blocks of texels (rows = (view, light) pairs, columns =
//! texels), in the transfer domain and decorrelated (annex FZ.2.2–2.3), undefined samples zeroed.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use fbtf::factor::FactorModel;
use half::f16;
use rayon::prelude::*;

/// The samples of one level: `[V·L rows][T texels][C]`.
pub(crate) enum Store {
    /// 8-bit codes and the transfer-domain value of each code.
    U8(Vec<u8>, Box<[f32; 256]>),
    /// Transfer-domain values as `f16` (converted once from linear samples).
    F16(Vec<f16>),
}

/// Everything the fit reads.
pub(crate) struct Samples {
    pub store: Store,
    pub views: usize,
    pub lights: usize,
    pub texels: usize,
    pub channels: usize,
    /// `[V][T]`: 1 where the view defines the texel's samples (spec §9.2).
    pub mask: Vec<u8>,
    pub model: FactorModel,
    /// `[L][T]`: the `factor_visibility` codes the decoded samples will be multiplied by (annex
    /// FZ.1.7, FZ.2.2a), `None` without. The fit approximates the samples divided by the share;
    /// a sample whose share is below [`MIN_SHARE`] (in shadow) carries nothing of the unshadowed
    /// reflectance and is imputed by the model being fitted.
    pub visibility: Option<Vec<u8>>,
}

/// The share under which a sample is imputed rather than divided by it.
pub(crate) const MIN_SHARE: f32 = 0.25;

/// The current model's predictions, which [`Samples::block`] gives for the samples in shadow:
/// per channel the angular (`rows × n`) and spatial (`texels × n`) factors.
#[derive(Clone, Copy)]
pub(crate) struct Impute<'a> {
    pub angular: &'a [Vec<f32>],
    pub spatial: &'a [Vec<f32>],
}

impl Samples {
    pub fn rows(&self) -> usize {
        self.views * self.lights
    }

    /// The samples of the texels `idx` only (in that order), copied: a texel cluster of the
    /// local-PCA family, fitted by the same least-squares code as the whole.
    pub fn subset(&self, idx: &[u32]) -> Samples {
        let (rows, c, t) = (self.rows(), self.channels, self.texels);
        let gather = |src: &[u8]| -> Vec<u8> {
            let mut out = Vec::with_capacity(rows * idx.len() * c);
            for r in 0..rows {
                for &tt in idx {
                    let base = (r * t + tt as usize) * c;
                    out.extend_from_slice(&src[base..base + c]);
                }
            }
            out
        };
        let store = match &self.store {
            Store::U8(codes, table) => Store::U8(gather(codes), table.clone()),
            Store::F16(vals) => {
                let mut out = Vec::with_capacity(rows * idx.len() * c);
                for r in 0..rows {
                    for &tt in idx {
                        let base = (r * t + tt as usize) * c;
                        out.extend_from_slice(&vals[base..base + c]);
                    }
                }
                Store::F16(out)
            }
        };
        let mut mask = Vec::with_capacity(self.views * idx.len());
        for v in 0..self.views {
            mask.extend(idx.iter().map(|&tt| self.mask[v * t + tt as usize]));
        }
        let visibility = self.visibility.as_ref().map(|q| {
            let mut out = Vec::with_capacity(self.lights * idx.len());
            for l in 0..self.lights {
                out.extend(idx.iter().map(|&tt| q[l * t + tt as usize]));
            }
            out
        });
        Samples {
            store,
            views: self.views,
            lights: self.lights,
            texels: idx.len(),
            channels: c,
            mask,
            model: self.model.clone(),
            visibility,
        }
    }

    /// The stored transfer-domain value of row `r`, texel `tt`, channel `k` (not decorrelated).
    #[inline]
    pub fn stored(&self, r: usize, tt: usize, k: usize) -> f32 {
        let i = (r * self.texels + tt) * self.channels + k;
        match &self.store {
            Store::U8(codes, table) => table[usize::from(codes[i])],
            Store::F16(vals) => vals[i].to_f32(),
        }
    }

    /// Whether view `v` defines texel `t`.
    #[inline]
    pub fn defined(&self, v: usize, t: usize) -> bool {
        self.mask[v * self.texels + t] != 0
    }

    /// The texels `t0..t1` of every row, per channel: `out[c]` is `rows × (t1 − t0)` row-major,
    /// decorrelated transfer-domain values, 0 where undefined. With a visibility, each sample is
    /// divided by its share, and a sample in shadow is `impute`'s prediction (0 without one).
    pub fn block(&self, t0: usize, t1: usize, out: &mut [Vec<f32>], impute: Option<Impute<'_>>) {
        let (tb, c, t) = (t1 - t0, self.channels, self.texels);
        let rows = self.rows();
        for o in out.iter_mut() {
            o.resize(rows * tb, 0.0);
        }
        // With a model, every sample starts as its prediction (one product per channel); the
        // samples in shadow keep it, the others are overwritten below.
        if let Some(m) = impute {
            for (k, o) in out.iter_mut().enumerate() {
                let n = m.angular[k].len() / rows;
                let a = MatRef::from_row_major_slice(&m.angular[k], rows, n);
                let sp = MatRef::from_row_major_slice(&m.spatial[k][t0 * n..t1 * n], tb, n);
                let d = MatMut::from_row_major_slice_mut(o, rows, tb);
                matmul(d, Accum::Replace, a, sp.transpose(), 1.0f32, Par::rayon(0));
            }
        }
        // Split every channel's output by rows, in parallel over rows.
        let mut per_row: Vec<Vec<&mut [f32]>> = (0..rows).map(|_| Vec::with_capacity(c)).collect();
        for o in out.iter_mut() {
            for (r, chunk) in o.chunks_exact_mut(tb).enumerate() {
                per_row[r].push(chunk);
            }
        }
        let decorrelate = |px: &mut [f32]| self.model.decorrelate(px);
        per_row.par_iter_mut().enumerate().for_each(|(r, outs)| {
            let (v, l) = (r / self.lights, r % self.lights);
            let mask = &self.mask[v * t + t0..v * t + t1];
            let shares = self.visibility.as_ref().map(|q| &q[l * t + t0..l * t + t1]);
            let range = (r * t + t0) * c..(r * t + t1) * c;
            match &self.store {
                Store::U8(codes, table) => fill_row(
                    outs,
                    mask,
                    shares,
                    impute.is_none(),
                    c,
                    codes[range].chunks_exact(c),
                    |code: &[u8], px: &mut [f32]| {
                        for (p, &q) in px.iter_mut().zip(code) {
                            *p = table[usize::from(q)];
                        }
                    },
                    decorrelate,
                ),
                Store::F16(vals) => fill_row(
                    outs,
                    mask,
                    shares,
                    impute.is_none(),
                    c,
                    vals[range].chunks_exact(c),
                    |x: &[f16], px: &mut [f32]| {
                        for (p, &q) in px.iter_mut().zip(x) {
                            *p = q.to_f32();
                        }
                    },
                    decorrelate,
                ),
            }
        });
    }
}

/// One row of [`Samples::block`]: `outs[k][j]` for the texels `t0 + j`, from each texel's stored
/// channels (`src`, read by `fetch`), decorrelated; 0 where undefined; divided by the share where
/// lit; where in shadow, left as it is (the model's prediction) or, with `zero_shadow`, 0.
#[allow(clippy::too_many_arguments)]
#[inline]
fn fill_row<'s, T: 's>(
    outs: &mut [&mut [f32]],
    mask: &[u8],
    shares: Option<&[u8]>,
    zero_shadow: bool,
    c: usize,
    src: impl Iterator<Item = &'s [T]>,
    fetch: impl Fn(&[T], &mut [f32]),
    decorrelate: impl Fn(&mut [f32]),
) {
    let mut px = [0f32; 4];
    let mut big = vec![0f32; if c > 4 { c } else { 0 }];
    let px: &mut [f32] = if c <= 4 { &mut px[..c] } else { &mut big };
    for (j, (cell, &m)) in src.zip(mask).enumerate() {
        if m == 0 {
            for o in outs.iter_mut() {
                o[j] = 0.0;
            }
            continue;
        }
        let share = shares.map_or(1.0, |q| fbtf::factor::visibility_share(q[j]));
        if share < MIN_SHARE {
            // in shadow: the stored value is not read
            if zero_shadow {
                for o in outs.iter_mut() {
                    o[j] = 0.0;
                }
            }
            continue;
        }
        fetch(cell, px);
        decorrelate(px);
        if share < 1.0 {
            px.iter_mut().for_each(|p| *p /= share);
        }
        for (o, &p) in outs.iter_mut().zip(px.iter()) {
            o[j] = p;
        }
    }
}
