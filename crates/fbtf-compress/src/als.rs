//! Masked low-rank fitting by alternating least squares (annex FZ.5).
//!
//! For one decorrelated channel the data is a matrix `X` with one row per (view, light) pair `r`
//! and one column per flat texel `t`; only the samples whose view defines the texel (mask 1) enter
//! the fit. The model is `X ≈ A·Sᵀ` with `A` (rows × n) the angular and `S` (texels × n) the
//! spatial factors. Because the mask depends on the view only:
//!
//! - with `A` fixed, texel `t`'s factor solves `(Σ_{v sees t} G_v) s_t = Σ_{r defined} a_r x_rt`,
//!   `G_v = Σ_l a_(v,l) a_(v,l)ᵀ`, and the right-hand sides of all texels are one product
//!   `(M ⊙ X)ᵀ A`;
//! - with `S` fixed, row `r = (v, l)` solves `(Σ_{t seen by v} s_t s_tᵀ) a_r = Σ_t s_t x_rt`: one
//!   matrix per view, and the right-hand sides are one product `(M ⊙ X) S`.
//!
//! The fit starts from a range finder of `X` with each undefined sample replaced by its row's
//! masked mean (so that no fill value is read), then alternates the two solves. Every product is a
//! pass over the data in blocks of texels, multiplied by faer.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use rayon::prelude::*;

use crate::data::{Impute, Samples};

/// The factors of every channel.
pub(crate) struct Fit {
    /// Per channel, `rows × n_c` row-major.
    pub angular: Vec<Vec<f32>>,
    /// Per channel, `texels × n_c` row-major.
    pub spatial: Vec<Vec<f32>>,
    /// Per channel, the sum of squared residuals of the last spatial solve on the defined
    /// samples and their count.
    pub residual: Vec<(f64, u64)>,
}

/// What the fit reports as it goes: `(stage, done, total)`.
pub(crate) type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// Which views hide each texel and which texels each view hides.
pub(crate) struct Hidden {
    pub(crate) by_texel: Vec<Vec<u32>>,
    pub(crate) by_view: Vec<Vec<u32>>,
    /// The texels grouped by the views that hide them (each group's texels share one normal
    /// matrix in the spatial solve), in the order of each group's first texel.
    pub(crate) groups: Vec<Vec<u32>>,
}

impl Hidden {
    pub(crate) fn new(s: &Samples) -> Self {
        let mut by_texel = vec![Vec::new(); s.texels];
        let mut by_view = vec![Vec::new(); s.views];
        for v in 0..s.views {
            for t in 0..s.texels {
                if !s.defined(v, t) {
                    by_texel[t].push(v as u32);
                    by_view[v].push(t as u32);
                }
            }
        }
        let mut index: std::collections::HashMap<&[u32], usize> = std::collections::HashMap::new();
        let mut groups: Vec<Vec<u32>> = Vec::new();
        for (t, hid) in by_texel.iter().enumerate() {
            let g = *index.entry(hid.as_slice()).or_insert_with(|| {
                groups.push(Vec::new());
                groups.len() - 1
            });
            groups[g].push(t as u32);
        }
        Hidden {
            by_texel,
            by_view,
            groups,
        }
    }
}

/// Fits each channel `c` with `comps[c]` components; `iterations` alternations after the start.
pub(crate) fn fit(
    s: &Samples,
    hidden: &Hidden,
    comps: &[usize],
    iterations: usize,
    block: usize,
    seed: u64,
    progress: Progress,
) -> Fit {
    let passes = 2 + 2 * iterations;
    let mut pass = 0;
    let mut step = |what: &str| {
        progress(what, pass, passes);
        pass += 1;
    };
    step("start");
    let mut angular = start(s, hidden, comps, block, seed);
    let mut spatial: Vec<Vec<f32>> = Vec::new();
    let mut residual = Vec::new();
    for it in 0..=iterations {
        step("spatial factors");
        // Samples in shadow (a visibility below its least share) take the current model's
        // prediction: expectation–maximization, so that at convergence they take no part.
        let imp = (it > 0).then_some(Impute {
            angular: &angular,
            spatial: &spatial,
        });
        let last = it == iterations;
        (spatial, residual) = solve_spatial(s, hidden, &angular, comps, block, last, imp);
        if last {
            break;
        }
        step("angular factors");
        let imp = Some(Impute {
            angular: &angular,
            spatial: &spatial,
        });
        angular = solve_angular(s, hidden, &spatial, comps, block, imp);
    }
    progress("fitted", passes, passes);
    Fit {
        angular,
        spatial,
        residual,
    }
}

/// One pass over the data: `f(t0, t1, blocks)` per block of texels, `blocks[c]` as
/// [`Samples::block`] gives them.
pub(crate) fn for_blocks(
    s: &Samples,
    block: usize,
    impute: Option<Impute<'_>>,
    mut f: impl FnMut(usize, usize, &[Vec<f32>]),
) {
    let mut bufs: Vec<Vec<f32>> = vec![Vec::new(); s.channels];
    let mut t0 = 0;
    while t0 < s.texels {
        let t1 = (t0 + block).min(s.texels);
        s.block(t0, t1, &mut bufs, impute);
        f(t0, t1, &bufs);
        t0 = t1;
    }
}

/// `dst (m × n) += lhs (m × k) · rhs (k × n)`, all row-major slices.
pub(crate) fn gemm_acc(dst: &mut [f32], lhs: MatRef<'_, f32>, rhs: MatRef<'_, f32>) {
    let (m, n) = (lhs.nrows(), rhs.ncols());
    let d = MatMut::from_row_major_slice_mut(dst, m, n);
    matmul(d, Accum::Add, lhs, rhs, 1.0f32, Par::rayon(0));
}

/// The range finder: `Y = X̃ Ω` with `X̃` the data whose undefined samples are their row's masked
/// mean, `Ω` Gaussian; the angular start is an orthonormal basis of `Y`'s columns.
fn start(s: &Samples, hidden: &Hidden, comps: &[usize], block: usize, seed: u64) -> Vec<Vec<f32>> {
    let rows = s.rows();
    let mut rng = SplitMix(seed);
    let omega: Vec<Vec<f32>> = comps
        .iter()
        .map(|&n| (0..s.texels * n).map(|_| rng.normal()).collect())
        .collect();
    let mut y: Vec<Vec<f32>> = comps.iter().map(|&n| vec![0f32; rows * n]).collect();
    let mut row_sum: Vec<Vec<f64>> = vec![vec![0f64; rows]; s.channels];
    for_blocks(s, block, None, |t0, t1, x| {
        let tb = t1 - t0;
        for c in 0..s.channels {
            let n = comps[c];
            let xm = MatRef::from_row_major_slice(&x[c], rows, tb);
            let om = MatRef::from_row_major_slice(&omega[c][t0 * n..t1 * n], tb, n);
            gemm_acc(&mut y[c], xm, om);
            row_sum[c]
                .par_iter_mut()
                .zip(x[c].par_chunks_exact(tb))
                .for_each(|(acc, row)| *acc += row.iter().map(|&v| f64::from(v)).sum::<f64>());
        }
    });
    (0..s.channels)
        .map(|c| {
            let n = comps[c];
            for v in 0..s.views {
                let seen = s.texels - hidden.by_view[v].len();
                let mut fill = vec![0f64; n];
                for &t in &hidden.by_view[v] {
                    for (k, f) in fill.iter_mut().enumerate() {
                        *f += f64::from(omega[c][t as usize * n + k]);
                    }
                }
                for l in 0..s.lights {
                    let r = v * s.lights + l;
                    let mean = if seen > 0 {
                        row_sum[c][r] / seen as f64
                    } else {
                        0.0
                    };
                    for k in 0..n {
                        y[c][r * n + k] += (mean * fill[k]) as f32;
                    }
                }
            }
            orthonormal_columns(&y[c], rows, n)
        })
        .collect()
}

/// An orthonormal basis of the columns of a `rows × n` row-major matrix (thin QR).
fn orthonormal_columns(m: &[f32], rows: usize, n: usize) -> Vec<f32> {
    let a = Mat::<f64>::from_fn(rows, n, |i, j| f64::from(m[i * n + j]));
    let q = a.qr().compute_thin_Q();
    let mut out = vec![0f32; rows * n];
    for i in 0..rows {
        for j in 0..n {
            out[i * n + j] = q[(i, j)] as f32;
        }
    }
    out
}

/// The spatial factors for fixed angular factors, and, if `residual`, each channel's sum of
/// squared residuals on the defined samples and their count (empty otherwise: the alternations
/// do not need it, and it costs a pass over each block and an `n × n` product per texel).
#[allow(clippy::type_complexity)]
pub(crate) fn solve_spatial(
    s: &Samples,
    hidden: &Hidden,
    angular: &[Vec<f32>],
    comps: &[usize],
    block: usize,
    residual: bool,
    impute: Option<Impute<'_>>,
) -> (Vec<Vec<f32>>, Vec<(f64, u64)>) {
    let rows = s.rows();
    let mut rhs: Vec<Vec<f32>> = comps.iter().map(|&n| vec![0f32; s.texels * n]).collect();
    let mut sum_sq = vec![0f64; s.channels];
    for_blocks(s, block, impute, |t0, t1, x| {
        let tb = t1 - t0;
        for c in 0..s.channels {
            let n = comps[c];
            let xm = MatRef::from_row_major_slice(&x[c], rows, tb);
            let am = MatRef::from_row_major_slice(&angular[c], rows, n);
            gemm_acc(&mut rhs[c][t0 * n..t1 * n], xm.transpose(), am);
            if !residual {
                continue;
            }
            sum_sq[c] += x[c]
                .par_iter()
                .map(|&v| f64::from(v) * f64::from(v))
                .sum::<f64>();
        }
    });
    let defined: u64 = (0..s.views)
        .map(|v| ((s.texels - hidden.by_view[v].len()) * s.lights) as u64)
        .sum();
    let mut spatial = Vec::new();
    let mut residuals = Vec::new();
    for c in 0..s.channels {
        let n = comps[c];
        // G_v = Σ_l a a^T per view, and their sum.
        let grams: Vec<Vec<f64>> = (0..s.views)
            .into_par_iter()
            .map(|v| {
                let mut g = vec![0f64; n * n];
                for l in 0..s.lights {
                    let a = &angular[c][(v * s.lights + l) * n..][..n];
                    outer_add(&mut g, a, 1.0);
                }
                g
            })
            .collect();
        let mut total = vec![0f64; n * n];
        for g in &grams {
            total.iter_mut().zip(g).for_each(|(t, x)| *t += x);
        }
        let b = &rhs[c];
        // One normal matrix per group of texels hidden by the same views (on the converted 256²
        // bouton 18 648 groups for 65 536 texels), factored once and solved for all of them.
        let solved: Vec<(Vec<f32>, f64)> = hidden
            .groups
            .par_iter()
            .map(|g| {
                let hid = &hidden.by_texel[g[0] as usize];
                let mut h = if hid.len() * 2 <= s.views {
                    let mut h = total.clone();
                    for &v in hid {
                        h.iter_mut()
                            .zip(&grams[v as usize])
                            .for_each(|(a, g)| *a -= g);
                    }
                    h
                } else {
                    let mut h = vec![0f64; n * n];
                    for v in (0..s.views).filter(|v| !hid.contains(&(*v as u32))) {
                        h.iter_mut().zip(&grams[v]).for_each(|(a, g)| *a += g);
                    }
                    h
                };
                let m = g.len();
                let bt = Mat::<f64>::from_fn(n, m, |i, j| f64::from(b[g[j] as usize * n + i]));
                let mut sol = bt.clone();
                let hc = if residual { h.clone() } else { Vec::new() };
                if !solve_spd_many(&mut h, n, sol.as_mut()) {
                    sol.fill(0.0);
                }
                let mut out = vec![0f32; m * n];
                for j in 0..m {
                    for i in 0..n {
                        out[j * n + i] = sol[(i, j)] as f32;
                    }
                }
                if !residual {
                    return (out, 0.0);
                }
                // residual = Σx² − 2 s·b + sᵀ H s (the part of Σx² is added per channel)
                let mut r = 0.0;
                for j in 0..m {
                    let mut quad = 0.0;
                    for i in 0..n {
                        let hs: f64 = (0..n).map(|k| hc[i * n + k] * sol[(k, j)]).sum();
                        quad += sol[(i, j)] * hs;
                    }
                    let lin: f64 = (0..n).map(|i| sol[(i, j)] * bt[(i, j)]).sum();
                    r += quad - 2.0 * lin;
                }
                (out, r)
            })
            .collect();
        let mut sp = vec![0f32; s.texels * n];
        let mut res = sum_sq[c];
        for (g, (v, r)) in hidden.groups.iter().zip(solved) {
            for (j, &t) in g.iter().enumerate() {
                sp[t as usize * n..(t as usize + 1) * n].copy_from_slice(&v[j * n..(j + 1) * n]);
            }
            res += r;
        }
        spatial.push(sp);
        if residual {
            residuals.push((res.max(0.0), defined));
        }
    }
    (spatial, residuals)
}

/// The angular factors for fixed spatial factors.
pub(crate) fn solve_angular(
    s: &Samples,
    hidden: &Hidden,
    spatial: &[Vec<f32>],
    comps: &[usize],
    block: usize,
    impute: Option<Impute<'_>>,
) -> Vec<Vec<f32>> {
    let rows = s.rows();
    let mut rhs: Vec<Vec<f32>> = comps.iter().map(|&n| vec![0f32; rows * n]).collect();
    for_blocks(s, block, impute, |t0, t1, x| {
        let tb = t1 - t0;
        for c in 0..s.channels {
            let n = comps[c];
            let xm = MatRef::from_row_major_slice(&x[c], rows, tb);
            let sm = MatRef::from_row_major_slice(&spatial[c][t0 * n..t1 * n], tb, n);
            gemm_acc(&mut rhs[c], xm, sm);
        }
    });
    (0..s.channels)
        .map(|c| {
            let n = comps[c];
            let sp = &spatial[c];
            let mut total = vec![0f64; n * n];
            gram_add(
                &mut total,
                n,
                (0..s.texels).map(|t| &sp[t * n..(t + 1) * n]),
                1.0,
                Par::rayon(0),
            );
            let per_view: Vec<Vec<f32>> = (0..s.views)
                .into_par_iter()
                .map(|v| {
                    let hid = &hidden.by_view[v];
                    let mut k = if hid.len() * 2 <= s.texels {
                        let mut k = total.clone();
                        let rows = hid.iter().map(|&t| &sp[t as usize * n..][..n]);
                        gram_add(&mut k, n, rows, -1.0, Par::Seq);
                        k
                    } else {
                        let mut k = vec![0f64; n * n];
                        let rows = (0..s.texels)
                            .filter(|&t| s.defined(v, t))
                            .map(|t| &sp[t * n..][..n]);
                        gram_add(&mut k, n, rows, 1.0, Par::Seq);
                        k
                    };
                    let mut b = Mat::<f64>::from_fn(n, s.lights, |i, l| {
                        f64::from(rhs[c][(v * s.lights + l) * n + i])
                    });
                    if !solve_spd_many(&mut k, n, b.as_mut()) {
                        b.fill(0.0);
                    }
                    let mut out = vec![0f32; s.lights * n];
                    for l in 0..s.lights {
                        for i in 0..n {
                            out[l * n + i] = b[(i, l)] as f32;
                        }
                    }
                    out
                })
                .collect();
            per_view.concat()
        })
        .collect()
}

/// `g (n × n, row-major) += w · Σ r rᵀ` over the rows `r` (each of length `n`), as `f64`
/// matrix products of 1024 rows at a time.
fn gram_add<'a>(g: &mut [f64], n: usize, rows: impl Iterator<Item = &'a [f32]>, w: f64, par: Par) {
    const CHUNK: usize = 1024;
    let mut buf = Mat::<f64>::zeros(CHUNK, n);
    let mut m = 0;
    let flush = |buf: &Mat<f64>, m: usize, g: &mut [f64]| {
        if m == 0 {
            return;
        }
        let b = buf.as_ref().subrows(0, m);
        let d = MatMut::from_row_major_slice_mut(g, n, n);
        matmul(d, Accum::Add, b.transpose(), b, w, par);
    };
    for r in rows {
        for (j, &x) in r.iter().enumerate() {
            buf[(m, j)] = f64::from(x);
        }
        m += 1;
        if m == CHUNK {
            flush(&buf, m, g);
            m = 0;
        }
    }
    flush(&buf, m, g);
}

fn outer_add(g: &mut [f64], a: &[f32], w: f64) {
    let n = a.len();
    for i in 0..n {
        let ai = w * f64::from(a[i]);
        for j in 0..n {
            g[i * n + j] += ai * f64::from(a[j]);
        }
    }
}

/// Solves `H X = B` in place of `B` (`n × m`) for a symmetric positive semi-definite `n × n`
/// row-major `H` (overwritten by its factor), with a small ridge relative to its trace, so that a
/// texel seen by few views gets the minimum-norm-like answer instead of a blow-up. False when the
/// matrix is zero or not positive after the ridge (nothing defines the unknowns).
pub(crate) fn solve_spd_many(h: &mut [f64], n: usize, b: MatMut<'_, f64>) -> bool {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt;
    let trace: f64 = (0..n).map(|i| h[i * n + i]).sum();
    if trace <= 0.0 || !trace.is_finite() {
        return false;
    }
    let ridge = 1e-7 * trace / n as f64;
    for i in 0..n {
        h[i * n + i] += ridge;
    }
    let mut a = MatMut::from_row_major_slice_mut(h, n, n);
    let mut mem = MemBuffer::new(
        llt::factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()).or(
            llt::solve::solve_in_place_scratch::<f64>(n, b.ncols(), Par::Seq),
        ),
    );
    let stack = MemStack::new(&mut mem);
    if llt::factor::cholesky_in_place(
        a.as_mut(),
        Default::default(),
        Par::Seq,
        stack,
        Default::default(),
    )
    .is_err()
    {
        return false;
    }
    llt::solve::solve_in_place_with_conj(a.as_ref(), faer::Conj::No, b, Par::Seq, stack);
    true
}

/// [`solve_spd_many`] for one right-hand side.
pub(crate) fn solve_spd(h: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    let m = MatMut::from_column_major_slice_mut(b, n, 1);
    solve_spd_many(h, n, m)
}

/// A small deterministic generator (SplitMix64) for the range finder.
pub(crate) struct SplitMix(pub(crate) u64);

impl SplitMix {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    pub(crate) fn uniform(&mut self) -> f64 {
        ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// A standard normal value (Box–Muller).
    fn normal(&mut self) -> f32 {
        let (u, v) = (self.uniform(), self.uniform());
        ((-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_small_system() {
        let mut h = vec![4.0, 2.0, 2.0, 3.0];
        let mut b = vec![2.0, 1.0];
        assert!(solve_spd(&mut h, 2, &mut b));
        // 4x + 2y = 2, 2x + 3y = 1 → x = 0.5, y = 0
        assert!((b[0] - 0.5).abs() < 1e-6 && b[1].abs() < 1e-6, "{b:?}");
        let mut z = vec![0.0; 4];
        let mut b = vec![1.0, 1.0];
        assert!(!solve_spd(&mut z, 2, &mut b));
    }
}
