//! A second family of the lossy codec, measured against the global factorization: **local PCA**
//! of the texels' ABRDFs over texel clusters (after Müller, Meseth and Klein 2003, "Compression
//! and real-time rendering of measured BTFs using local PCA").
//!
//! The flat texels are split into `K` clusters; each cluster `k` has its own angular basis `A_k`
//! (rows = (view, light) pairs) per YCoCg channel, and each texel its coefficients in the basis of
//! its cluster:
//!
//! ```text
//! y_c(v, l, t) = Σ_{n < n_c} A[c, k(t), n, v, l] · S[c, n, t]
//! ```
//!
//! The fit is the masked alternating least squares of the global family (annex FZ.5), run on
//! each cluster's texels: undefined samples (mask 0) take no part in it either. The clusters
//! start from k-means on the coefficients of a small global fit, scaled by their singular values,
//! so that the distance of two texels is the distance of their ABRDFs' projections on that fit's
//! basis (a masked fit: no fill value is read). Each reassignment then moves every texel to the
//! cluster whose basis reconstructs its defined samples with the least squared error, and the
//! clusters are fitted again (Müller et al.'s iteration).
//!
//! This family is a measured alternative, not a layer of the container (annex FZ has no place for
//! it): [`LocalPca::encode`] writes the arrays it would store — `f16` angular bases and
//! coefficients, 8-bit cluster labels — through the container's own writer and codecs (shuffle,
//! zstd) into memory, as non-critical arrays of names the spec does not define, and reports
//! their stored bytes from the file's tile indexes; [`LocalPca::decoder`] decodes its flat
//! images, which `fbtf analyze rate-distortion` rebuilds through the VDIM of a file of the first
//! family.
//!
//! Memory: the samples once (as for the global family), plus one cluster's copy at a time.

use faer::MatRef;
use fbtf::factor::{FactorModel, FactorTransfer};
use fbtf::inspect::Inspect;
use fbtf::{ArraySpec, Codec, DType, Metadata, ReadAt, Reader, SampleEncoding, Writer};
use half::f16;
use rayon::prelude::*;

use crate::als::{self, Hidden, Progress, SplitMix};
use crate::data::Samples;
use crate::{Error, Options, rounded_angular, svd_basis, to_f16_finite};

/// The most clusters (the labels are stored as 8-bit values).
pub const MAX_CLUSTERS: usize = 255;

/// Names of the arrays [`LocalPca::encode`] writes (not layers of the spec: they exist only to be
/// measured).
pub mod arrays {
    /// `f16 [C, K, N, V, L]`: the angular basis of each cluster.
    pub const ANGULAR: &str = "lpca_angular";
    /// `f16 [C, N, Hf, Wf]`: each texel's coefficients in its cluster's basis.
    pub const COEFFICIENTS: &str = "lpca_coefficients";
    /// `u8 [Hf, Wf]`: each texel's cluster.
    pub const LABELS: &str = "lpca_labels";
}

/// Options of [`fit`]. Non-exhaustive: start from `LocalPcaOptions::default()`.
#[non_exhaustive]
#[derive(Debug, Clone)]
pub struct LocalPcaOptions {
    /// Clusters `K`, in `1..=MAX_CLUSTERS`.
    pub clusters: usize,
    /// Components per cluster of the luminance channel (or of every channel without YCoCg).
    pub components: usize,
    /// Components per cluster of the chroma channels (`None`: a quarter of `components`, at
    /// least 2, as in the global family).
    pub chroma_components: Option<usize>,
    /// Alternations of each cluster's least-squares fit.
    pub iterations: usize,
    /// Reassignments of the texels to the best-fitting cluster, each followed by a new fit of
    /// the clusters.
    pub reassignments: usize,
    /// Luminance components of the global fit whose coefficients the k-means clusters (chroma:
    /// a quarter, at least 2).
    pub seed_components: usize,
    /// Lloyd iterations of the k-means.
    pub kmeans_iterations: usize,
    /// The domain the factors approximate (annex FZ.2.3).
    pub transfer: FactorTransfer,
    /// Texels per block of a pass over the data.
    pub block_texels: usize,
    /// Seed of the range finders and of the k-means.
    pub seed: u64,
}

impl Default for LocalPcaOptions {
    fn default() -> Self {
        LocalPcaOptions {
            clusters: 4,
            components: 8,
            chroma_components: None,
            iterations: 6,
            reassignments: 1,
            seed_components: 8,
            kmeans_iterations: 30,
            transfer: FactorTransfer::Srgb,
            block_texels: 1024,
            seed: 0x5eed,
        }
    }
}

impl LocalPcaOptions {
    /// With `k` clusters.
    pub fn with_clusters(mut self, k: usize) -> Self {
        self.clusters = k;
        self
    }
    /// With `n` luminance components per cluster.
    pub fn with_components(mut self, n: usize) -> Self {
        self.components = n;
        self
    }
    /// With `n` chroma components per cluster.
    pub fn with_chroma_components(mut self, n: Option<usize>) -> Self {
        self.chroma_components = n;
        self
    }
    /// With `k` alternations per cluster fit.
    pub fn with_iterations(mut self, k: usize) -> Self {
        self.iterations = k;
        self
    }
    /// With `k` reassignments.
    pub fn with_reassignments(mut self, k: usize) -> Self {
        self.reassignments = k;
        self
    }
    /// With this many luminance components in the global fit that seeds the clusters.
    pub fn with_seed_components(mut self, n: usize) -> Self {
        self.seed_components = n;
        self
    }
    /// With this transfer domain.
    pub fn with_transfer(mut self, t: FactorTransfer) -> Self {
        self.transfer = t;
        self
    }

    fn components_for(&self, channels: usize) -> Vec<usize> {
        Options::default()
            .with_components(self.components)
            .with_chroma_components(self.chroma_components)
            .components_for(channels)
    }
}

/// A fitted local-PCA model of the level-0 reflectance.
#[derive(Debug, Clone)]
pub struct LocalPca {
    /// Components per channel (the most any cluster uses), colour transform, transfer domain.
    pub model: FactorModel,
    /// Clusters `K`.
    pub clusters: usize,
    /// The component axis `N` (the largest count of a channel).
    pub n: usize,
    /// Views, lights, flat width and height.
    pub shape: [usize; 4],
    /// `[C, K, N, V·L]`: the angular bases (0 beyond a cluster's own count).
    pub angular: Vec<f16>,
    /// `[C, N, Hf·Wf]`: the coefficients of each texel in its cluster's basis.
    pub coefficients: Vec<f16>,
    /// `[Hf·Wf]`: each texel's cluster.
    pub labels: Vec<u8>,
    /// Texels per cluster.
    pub cluster_sizes: Vec<usize>,
    /// Per channel, the RMS of the residual over the defined samples, in the transfer domain of
    /// the decorrelated channel (against the `f16` angular bases, before rounding the
    /// coefficients).
    pub rms: Vec<f64>,
    /// Texels that changed cluster in each reassignment.
    pub moved: Vec<usize>,
}

/// Stored bytes of the arrays of [`LocalPca::encode`].
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct StoredBytes {
    /// The angular bases.
    pub angular: u64,
    /// The coefficients.
    pub coefficients: u64,
    /// The labels.
    pub labels: u64,
    /// The bytes the three arrays add to a file: their stored tiles, each tile's alignment
    /// padding (spec §8), their tile indexes and descriptors.
    pub in_file: u64,
}

impl StoredBytes {
    /// All three.
    pub fn total(&self) -> u64 {
        self.angular + self.coefficients + self.labels
    }
}

/// Fits the level-0 reflectance of an open file (flat space, masked). `progress(stage, done,
/// total)`.
pub fn fit<S: ReadAt>(
    r: &Reader<S>,
    opts: &LocalPcaOptions,
    progress: Progress,
) -> Result<LocalPca, Error> {
    let [v, l, h, w, c] = r.reflectance_shape(0)?.map(|x| x as usize);
    let t = h * w;
    if opts.clusters == 0 || opts.clusters > MAX_CLUSTERS.min(t) {
        return Err(Error::Options(format!(
            "clusters {}: expected 1..={} (and at most the {t} texels)",
            opts.clusters, MAX_CLUSTERS
        )));
    }
    let seed_opts = Options::default()
        .with_components(opts.seed_components)
        .with_transfer(opts.transfer);
    // `load` checks the seed fit's counts against the data and the spec's limit.
    let mut s = crate::load(r, &seed_opts, progress)?;
    let comps = opts.components_for(c);
    let rows = v * l;
    if comps.contains(&0)
        || comps
            .iter()
            .any(|&n| n as u64 > fbtf::factor::MAX_COMPONENTS)
    {
        return Err(Error::Options(format!(
            "components {comps:?}: each must be in 1..={} (annex FZ.1.1)",
            fbtf::factor::MAX_COMPONENTS
        )));
    }
    let block = opts.block_texels.max(16);
    let hidden = Hidden::new(&s);

    // The seed: a small global masked fit, its coefficients scaled by the singular values.
    let seed_comps = s.model.components.clone();
    let g = als::fit(
        &s,
        &hidden,
        &seed_comps,
        2,
        block,
        opts.seed,
        &|what, d, n| progress(&format!("seed fit: {what}"), d, n),
    );
    let dim: usize = seed_comps.iter().sum();
    let mut points = vec![0f32; t * dim];
    let mut off = 0;
    for ch in 0..c {
        let n = seed_comps[ch];
        let (a, sp) = svd_basis(&g.angular[ch], &g.spatial[ch], rows, t, n);
        for k in 0..n {
            let sigma = (0..rows)
                .map(|row| f64::from(a[row * n + k]).powi(2))
                .sum::<f64>()
                .sqrt() as f32;
            for tt in 0..t {
                points[tt * dim + off + k] = sp[tt * n + k] * sigma;
            }
        }
        off += n;
    }
    drop(g);
    progress("k-means", 0, 1);
    let mut labels = kmeans(
        &points,
        dim,
        opts.clusters,
        opts.kmeans_iterations,
        opts.seed,
    );
    drop(points);
    progress("k-means", 1, 1);

    s.model.components = comps.clone();
    let mut moved = Vec::new();
    let mut bases;
    let mut pass = 0;
    loop {
        bases = fit_clusters(&s, &labels, opts, &comps, block, pass, progress);
        if pass == opts.reassignments {
            break;
        }
        progress("reassigning", pass, opts.reassignments);
        let next = reassign(&s, &hidden, &bases, &labels, block);
        moved.push(labels.iter().zip(&next).filter(|(a, b)| a != b).count());
        labels = next;
        pass += 1;
    }

    // Final coefficients against the rounded bases, cluster by cluster.
    let k_count = opts.clusters;
    let nmax = comps.iter().copied().max().unwrap_or(1);
    let mut coefficients = vec![f16::ZERO; c * nmax * t];
    let mut residual = vec![(0f64, 0u64); c];
    let mut cluster_sizes = vec![0usize; k_count];
    for (k, basis) in bases.iter().enumerate() {
        let idx: Vec<u32> = (0..t as u32)
            .filter(|&tt| usize::from(labels[tt as usize]) == k)
            .collect();
        cluster_sizes[k] = idx.len();
        if idx.is_empty() {
            continue;
        }
        progress("coefficients", k, k_count);
        let sub = s.subset(&idx);
        let hid = Hidden::new(&sub);
        let (sp, res) =
            als::solve_spatial(&sub, &hid, &basis.angular, &basis.comps, block, true, None);
        for ch in 0..c {
            let n = basis.comps[ch];
            for (j, &tt) in idx.iter().enumerate() {
                for q in 0..n {
                    coefficients[(ch * nmax + q) * t + tt as usize] =
                        to_f16_finite(sp[ch][j * n + q]);
                }
            }
            residual[ch].0 += res[ch].0;
            residual[ch].1 += res[ch].1;
        }
    }
    progress("coefficients", k_count, k_count);
    let mut angular = vec![f16::ZERO; c * k_count * nmax * rows];
    for (k, basis) in bases.iter().enumerate() {
        for ch in 0..c {
            let n = basis.comps[ch];
            for row in 0..rows {
                for q in 0..n {
                    angular[((ch * k_count + k) * nmax + q) * rows + row] =
                        f16::from_f32(basis.angular[ch][row * n + q]);
                }
            }
        }
    }
    Ok(LocalPca {
        model: s.model.clone(),
        clusters: k_count,
        n: nmax,
        shape: [v, l, w, h],
        angular,
        coefficients,
        labels,
        cluster_sizes,
        rms: residual
            .iter()
            .map(|&(ss, n)| (ss / n.max(1) as f64).sqrt())
            .collect(),
        moved,
    })
}

/// One cluster's fitted basis.
struct Basis {
    /// Components per channel (at most the cluster's texels; 0 for an empty cluster).
    comps: Vec<usize>,
    /// Per channel, `rows × comps[c]` row-major, rounded to `f16` values.
    angular: Vec<Vec<f32>>,
}

fn fit_clusters(
    s: &Samples,
    labels: &[u8],
    opts: &LocalPcaOptions,
    comps: &[usize],
    block: usize,
    pass: usize,
    progress: Progress,
) -> Vec<Basis> {
    let rows = s.rows();
    (0..opts.clusters)
        .map(|k| {
            let idx: Vec<u32> = (0..s.texels as u32)
                .filter(|&t| usize::from(labels[t as usize]) == k)
                .collect();
            progress(
                &format!("fitting clusters (pass {})", pass + 1),
                k,
                opts.clusters,
            );
            if idx.is_empty() {
                return Basis {
                    comps: vec![0; s.channels],
                    angular: vec![Vec::new(); s.channels],
                };
            }
            let sub = s.subset(&idx);
            let hid = Hidden::new(&sub);
            let ck: Vec<usize> = comps.iter().map(|&n| n.min(idx.len()).min(rows)).collect();
            let f = als::fit(
                &sub,
                &hid,
                &ck,
                opts.iterations,
                block,
                opts.seed ^ (k as u64 + 1),
                &|_, _, _| {},
            );
            let angular = (0..s.channels)
                .map(|ch| {
                    rounded_angular(&f.angular[ch], &f.spatial[ch], rows, idx.len(), ck[ch], 0.0)
                })
                .collect();
            Basis { comps: ck, angular }
        })
        .collect()
}

/// One channel of one cluster: the `n × n` Gram matrix of each view's angular rows, and their
/// sum.
type Grams = (Vec<Vec<f64>>, Vec<f64>);

/// Each texel to the cluster whose basis fits its defined samples best: the least squared
/// residual `Σx² − bᵀH⁻¹b` (`b = Aᵀx`, `H = AᵀA`, both over the views that define the texel),
/// i.e. the largest `bᵀH⁻¹b` summed over the channels.
fn reassign(s: &Samples, hidden: &Hidden, bases: &[Basis], labels: &[u8], block: usize) -> Vec<u8> {
    let rows = s.rows();
    // Per cluster and channel: the Gram matrix of each view and their sum.
    let grams: Vec<Vec<Grams>> = bases
        .iter()
        .map(|b| {
            (0..s.channels)
                .map(|ch| {
                    let n = b.comps[ch];
                    let per_view: Vec<Vec<f64>> = (0..s.views)
                        .map(|v| {
                            let mut g = vec![0f64; n * n];
                            for l in 0..s.lights {
                                let a = &b.angular[ch][(v * s.lights + l) * n..][..n];
                                for i in 0..n {
                                    for j in 0..n {
                                        g[i * n + j] += f64::from(a[i]) * f64::from(a[j]);
                                    }
                                }
                            }
                            g
                        })
                        .collect();
                    let mut total = vec![0f64; n * n];
                    for g in &per_view {
                        total.iter_mut().zip(g).for_each(|(t, x)| *t += x);
                    }
                    (per_view, total)
                })
                .collect()
        })
        .collect();
    let mut out = labels.to_vec();
    als::for_blocks(s, block, None, |t0, t1, x| {
        let tb = t1 - t0;
        // b[k][ch]: tb × n_k,ch
        let rhs: Vec<Vec<Vec<f32>>> = bases
            .iter()
            .map(|b| {
                (0..s.channels)
                    .map(|ch| {
                        let n = b.comps[ch];
                        let mut d = vec![0f32; tb * n];
                        if n > 0 {
                            let xm = MatRef::from_row_major_slice(&x[ch], rows, tb);
                            let am = MatRef::from_row_major_slice(&b.angular[ch], rows, n);
                            als::gemm_acc(&mut d, xm.transpose(), am);
                        }
                        d
                    })
                    .collect()
            })
            .collect();
        out[t0..t1].par_iter_mut().enumerate().for_each(|(j, lab)| {
            let t = t0 + j;
            let hid = &hidden.by_texel[t];
            let mut best = (f64::NEG_INFINITY, *lab);
            for (k, b) in bases.iter().enumerate() {
                if b.comps.iter().all(|&n| n == 0) {
                    continue;
                }
                let mut score = 0.0;
                for ch in 0..s.channels {
                    let n = b.comps[ch];
                    let (per_view, total) = &grams[k][ch];
                    let mut h = total.clone();
                    for &v in hid {
                        h.iter_mut()
                            .zip(&per_view[v as usize])
                            .for_each(|(a, g)| *a -= g);
                    }
                    let bt: Vec<f64> = rhs[k][ch][j * n..(j + 1) * n]
                        .iter()
                        .map(|&v| f64::from(v))
                        .collect();
                    let mut sol = bt.clone();
                    if als::solve_spd(&mut h, n, &mut sol) {
                        score += sol.iter().zip(&bt).map(|(a, b)| a * b).sum::<f64>();
                    }
                }
                if score > best.0 {
                    best = (score, k as u8);
                }
            }
            *lab = best.1;
        });
    });
    out
}

/// Lloyd's k-means of `points` (`count × dim` row-major) into `k` clusters from a k-means++
/// start; an emptied cluster restarts at the point farthest from its centre.
fn kmeans(points: &[f32], dim: usize, k: usize, iterations: usize, seed: u64) -> Vec<u8> {
    let count = points.len() / dim.max(1);
    let mut rng = SplitMix(seed ^ 0x6b6d);
    let pt = |i: usize| &points[i * dim..(i + 1) * dim];
    let dist = |a: &[f32], b: &[f32]| -> f64 {
        a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum()
    };
    let mut centres: Vec<Vec<f32>> = Vec::with_capacity(k);
    centres.push(pt((rng.next() % count as u64) as usize).to_vec());
    let mut near: Vec<f64> = (0..count).map(|i| dist(pt(i), &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = near.iter().sum();
        let pick = if total > 0.0 {
            let mut u = rng.uniform() * total;
            let mut pick = count - 1;
            for (i, &d) in near.iter().enumerate() {
                if u < d {
                    pick = i;
                    break;
                }
                u -= d;
            }
            pick
        } else {
            (rng.next() % count as u64) as usize
        };
        let c = pt(pick).to_vec();
        near.par_iter_mut()
            .enumerate()
            .for_each(|(i, d)| *d = d.min(dist(pt(i), &c)));
        centres.push(c);
    }
    let mut labels = vec![0u8; count];
    for _ in 0..iterations.max(1) {
        let next: Vec<(u8, f64)> = (0..count)
            .into_par_iter()
            .map(|i| {
                let p = pt(i);
                let mut best = (0u8, f64::INFINITY);
                for (c, centre) in centres.iter().enumerate() {
                    let d = dist(p, centre);
                    if d < best.1 {
                        best = (c as u8, d);
                    }
                }
                best
            })
            .collect();
        let changed = next.iter().zip(&labels).any(|(a, b)| a.0 != *b);
        for (l, n) in labels.iter_mut().zip(&next) {
            *l = n.0;
        }
        let mut sums = vec![vec![0f64; dim]; k];
        let mut sizes = vec![0usize; k];
        for i in 0..count {
            let c = usize::from(labels[i]);
            sizes[c] += 1;
            for (s, &x) in sums[c].iter_mut().zip(pt(i)) {
                *s += f64::from(x);
            }
        }
        for c in 0..k {
            if sizes[c] == 0 {
                // the point worst served by its centre
                let far = (0..count)
                    .max_by(|&a, &b| next[a].1.total_cmp(&next[b].1))
                    .unwrap_or(0);
                centres[c] = pt(far).to_vec();
                continue;
            }
            for (x, s) in centres[c].iter_mut().zip(&sums[c]) {
                *x = (s / sizes[c] as f64) as f32;
            }
        }
        if !changed && sizes.iter().all(|&n| n > 0) {
            break;
        }
    }
    labels
}

impl LocalPca {
    /// The arrays this family would store, written through the container's writer with the
    /// codecs of the global family's factors (shuffle, then zstd at `zstd_level`; the labels,
    /// one byte each, through zstd only) into a file in memory with `meta` (its arrays list is
    /// ignored): the file's bytes and the stored bytes of each array.
    pub fn encode(
        &self,
        meta: &Metadata,
        zstd_level: i32,
    ) -> Result<(Vec<u8>, StoredBytes), Error> {
        let [v, l, w, h] = self.shape.map(|x| x as u64);
        let (c, k, n) = (
            self.model.components.len() as u64,
            self.clusters as u64,
            self.n as u64,
        );
        let codecs = vec![Codec::Shuffle, Codec::Zstd { level: zstd_level }];
        // The writer wants a reflectance in every file: one is declared and left without
        // tiles (it stores nothing and is not counted).
        let dtype = match meta.samples.encoding {
            SampleEncoding::U8Srgb => DType::U8,
            SampleEncoding::F16Linear => DType::F16,
            SampleEncoding::F32Linear => DType::F32,
        };
        let start = || -> Result<_, Error> {
            let mut wr = Writer::in_memory(
                meta.clone(),
                fbtf::WriterOptions::default().with_allow_missing_tiles(true),
            )?;
            wr.add_array(ArraySpec::new(
                fbtf::layers::REFLECTANCE,
                0,
                dtype,
                &[v, l, h, w, c],
                &[1, 1, h, w, c],
            ))?;
            Ok(wr)
        };
        let empty = start()?.finish()?.len() as u64;
        let mut wr = start()?;
        // Not layers of the spec: non-critical, so that any reader may skip them.
        let extra = |mut spec: ArraySpec| {
            spec.critical = false;
            spec
        };
        let id = wr.add_array(extra(
            ArraySpec::new(
                arrays::ANGULAR,
                0,
                DType::F16,
                &[c, k, n, v, l],
                &[1, 1, n, v, l],
            )
            .with_codecs(codecs.clone()),
        ))?;
        wr.write_array(id, bytemuck::cast_slice(&self.angular))?;
        let id = wr.add_array(extra(
            ArraySpec::new(
                arrays::COEFFICIENTS,
                0,
                DType::F16,
                &[c, n, h, w],
                &[1, n, h.min(64), w.min(64)],
            )
            .with_codecs(codecs),
        ))?;
        wr.write_array(id, bytemuck::cast_slice(&self.coefficients))?;
        let id = wr.add_array(extra(
            ArraySpec::new(arrays::LABELS, 0, DType::U8, &[h, w], &[h, w])
                .with_codecs(vec![Codec::Zstd { level: zstd_level }]),
        ))?;
        wr.write_array(id, &self.labels)?;
        let bytes = wr.finish()?;
        // A reader skips these arrays (unknown, non-critical names) but keeps their tile
        // indexes: the stored bytes are the sum of their tiles' stored lengths.
        let r = Reader::from_bytes(bytes.clone())?;
        let mut stored = StoredBytes {
            in_file: bytes.len() as u64 - empty,
            ..StoredBytes::default()
        };
        for a in r.skipped_arrays() {
            let b: u64 = a.tiles.iter().map(|t| t.stored_length).sum();
            match a.descriptor.name.as_str() {
                arrays::ANGULAR => stored.angular += b,
                arrays::COEFFICIENTS => stored.coefficients += b,
                arrays::LABELS => stored.labels += b,
                _ => {}
            }
        }
        Ok((bytes, stored))
    }

    /// A decoder of the flat images (the factors converted to `f32` once).
    pub fn decoder(&self) -> Decoder<'_> {
        Decoder {
            m: self,
            angular: self.angular.iter().map(|x| x.to_f32()).collect(),
            coefficients: self.coefficients.iter().map(|x| x.to_f32()).collect(),
        }
    }
}

/// Decodes the flat images of a [`LocalPca`].
pub struct Decoder<'a> {
    m: &'a LocalPca,
    angular: Vec<f32>,
    coefficients: Vec<f32>,
}

impl Decoder<'_> {
    /// The stored-channel values (transfer domain, annex FZ.2.1–2.2) of image `(v, l)`:
    /// `[Hf·Wf][C]`.
    pub fn image(&self, v: usize, l: usize) -> Vec<f32> {
        let m = self.m;
        let [_, lights, w, h] = m.shape;
        let (t, c, k, n) = (w * h, m.model.components.len(), m.clusters, m.n);
        let rows = m.shape[0] * lights;
        let row = v * lights + l;
        let mut out = vec![0f32; t * c];
        for (tt, px) in out.chunks_exact_mut(c).enumerate() {
            let kk = usize::from(m.labels[tt]);
            for (ch, p) in px.iter_mut().enumerate() {
                let mut y = 0f32;
                for q in 0..m.model.components[ch] {
                    let a = self.angular[((ch * k + kk) * n + q) * rows + row];
                    y += a * self.coefficients[(ch * n + q) * t + tt];
                }
                *p = y;
            }
            m.model.correlate(px);
        }
        out
    }

    /// The linear values a reader of a file with samples in `encoding` would see for image
    /// `(v, l)` (through the 8-bit code for `u8_srgb`, as `fbtf::factor::Factors::linearize`).
    pub fn image_linear(&self, v: usize, l: usize, encoding: SampleEncoding) -> Vec<f32> {
        let model = &self.m.model;
        let mut x = self.image(v, l);
        for p in x.iter_mut() {
            *p = match encoding {
                SampleEncoding::U8Srgb => {
                    fbtf::colour::srgb8_table()[usize::from(model.to_srgb8(*p))]
                }
                SampleEncoding::F16Linear => f16::from_f32(model.to_linear(*p)).to_f32(),
                SampleEncoding::F32Linear => model.to_linear(*p),
            };
        }
        x
    }

    /// Every light's image of view `v`, linear ([`Decoder::image_linear`]).
    pub fn view_linear(&self, v: usize, encoding: SampleEncoding) -> Vec<Vec<f32>> {
        (0..self.m.shape[1])
            .into_par_iter()
            .map(|l| self.image_linear(v, l, encoding))
            .collect()
    }
}

/// What a file of another family carries besides its reflectance model: a file of the first
/// family (spec §9.11) written from `input` with every factor zero (one component per channel,
/// stored as empty tiles) and everything else as [`crate::compress_file`] writes it — the VDIM
/// offsets on their grid, the masks, the other layers. The bytes of a local-PCA file are this
/// file's, less its factors, plus [`LocalPca::encode`]'s; its classic images are rebuilt through
/// this file's VDIM.
pub fn write_carrier(
    input: &std::path::Path,
    output: &std::path::Path,
    zstd_level: i32,
) -> Result<crate::Report, Error> {
    let r: Reader<fbtf::FileSource> = Reader::open(input)?;
    let [v, l, h, w, c] = r.reflectance_shape(0)?.map(|x| x as usize);
    let model = FactorModel {
        components: vec![1; c],
        colour: if c == 3 {
            fbtf::factor::FactorColour::YCoCg
        } else {
            fbtf::factor::FactorColour::Identity
        },
        transfer: FactorTransfer::Srgb,
    };
    let f = crate::Factorized {
        space: crate::Space::Flat,
        render_layers_only: false,
        keep_vdim_grid: false,
        vdim_cast: Vec::new(),
        model: model.clone(),
        n: 1,
        angular: vec![f16::ZERO; c * v * l],
        spatial: vec![(0, vec![f16::ZERO; c * h * w])],
        visibility: Vec::new(),
        rms: vec![0.0; c],
    };
    let meta = crate::output_meta(&r, &f);
    let mut wr = Writer::create_with(output, meta, fbtf::WriterOptions::default())?;
    crate::write_factorized(&r, &f, &mut wr, zstd_level)?;
    wr.finish()?;
    let out = Reader::open(output)?;
    let size = |p: &std::path::Path| {
        std::fs::metadata(p)
            .map(|m| m.len())
            .map_err(|source| Error::Io {
                path: p.to_path_buf(),
                source,
            })
    };
    let (input_bytes, output_bytes) = (size(input)?, size(output)?);
    let [factor, vdim, mask, other] = crate::stored_by_kind(&out);
    Ok(crate::Report {
        components: model.components,
        input_bytes,
        output_bytes,
        raw8_classic_bytes: crate::raw8_classic_bytes(out.meta()),
        factor_bytes: factor,
        visibility_bytes: 0,
        vdim_bytes: vdim,
        mask_bytes: mask,
        other_bytes: other,
        rms: Vec::new(),
        quantization: 0.0,
        zstd_level,
        seconds: crate::Stages::default(),
        vdim_cast: Vec::new(),
    })
}
