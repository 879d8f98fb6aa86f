//! The lossy factorized Flat-BTF codec (spec §9.11, annex FZ).
//!
//! [`compress_file`] reads a `.fbtf` (stored or already factorized reflectance), fits, per channel of
//! a decorrelated colour space, a low-rank model `X ≈ A·Sᵀ` of the level-0 reflectance (rows =
//! (view, light) pairs, columns = flat texels) by masked alternating least squares — undefined
//! samples (mask 0) carry no measurement and take no part in the fit — and writes a file whose
//! reflectance is `factor_angular` + `factor_spatial` (every level), with the masks, the VDIM
//! (offsets as `f16`) and the other layers kept.
//!
//! ```no_run
//! let opts = fbtf_compress::Options::default().with_components(16);
//! let report = fbtf_compress::compress_file(
//!     "material.fbtf".as_ref(),
//!     "material-c16.fbtf".as_ref(),
//!     &opts,
//!     |meta| meta.provenance.command = "example".into(),
//!     &|_, _, _| {},
//! )?;
//! println!("{} bytes, {:.1}:1", report.output_bytes, report.ratio_raw8());
//! # Ok::<(), fbtf_compress::Error>(())
//! ```

#![forbid(unsafe_code)]
// The fit indexes several parallel arrays (angular, spatial, right-hand sides) by the same
// channel, component, view and texel: index loops say that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

mod als;
pub mod cast;
mod data;
pub mod local_pca;

use std::path::Path;
use std::time::Instant;

use faer::Mat;
use fbtf::factor::{FactorColour, FactorModel, FactorTransfer, MAX_COMPONENTS};
use fbtf::inspect::Inspect;
use fbtf::{
    ArraySpec, DType, FileSource, Metadata, ReadAt, Reader, SampleEncoding, Writer, WriterOptions,
    layers,
};
use half::f16;
use rayon::prelude::*;

use crate::data::{Samples, Store};

/// Errors of the codec.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The container refused (reading the input or writing the output; its code and location
    /// are in the source).
    #[error("{0}")]
    Fbtf(#[from] fbtf::Error),
    /// A file's size could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Options that cannot be used with this input.
    #[error("{0}")]
    Options(String),
}

/// Options of [`compress_file`]. Non-exhaustive: start from `Options::default()`.
#[non_exhaustive]
#[derive(Debug, Clone)]
pub struct Options {
    /// Components of the first (luminance) channel, or of every channel without YCoCg.
    pub components: usize,
    /// Components of the two chroma channels of YCoCg (`None`: a quarter of `components`, at
    /// least 2).
    pub chroma_components: Option<usize>,
    /// Alternations of the least-squares solves after the start.
    pub iterations: usize,
    /// The domain the factors approximate (annex FZ.2.3).
    pub transfer: FactorTransfer,
    /// Texels per block of a pass over the data (memory of a pass: rows × block × channels × 4).
    pub block_texels: usize,
    /// Seed of the range finder.
    pub seed: u64,
    /// zstd level of the factor and VDIM arrays.
    pub zstd_level: i32,
    /// Fit every sample, the fill of undefined ones included (for comparison with the masked
    /// fit; the default fits only the defined samples).
    pub fit_fill: bool,
    /// Leave out the layers a BTF renderer does not read: the mesostructure (`meso_*`) and the
    /// geometry images (`geom_*`), which are derived from it (spec §9.5, §9.6).
    pub render_layers_only: bool,
    /// Where the factorization runs: flat space (the Flat-BTF as stored) or classic space (the
    /// classic BTF rebuilt through the VDIM, as `fbtf export` writes it; the output then has an
    /// identity VDIM and no masks).
    pub space: Space,
    /// Leave the offsets out and store `vdim_cast` instead (spec §9.12, annex VC): a reader
    /// casts them from `meso_height`. Checked first ([`cast::check_cast`]).
    pub vdim_cast: bool,
    /// Keep `vdim_grid` (§9.4), the indirection on a view grid for interpolation between views.
    /// Left out by default: as `f32` it is larger than every other layer of a compressed file
    /// together (130 MiB at 256² on an 8 × 32 grid), and the VDIM of the file's own views stays.
    pub keep_vdim_grid: bool,
    /// Whether `factor_visibility` is stored (annex FZ.1.7, flat space only): which lights reach
    /// each flat texel, found from the samples ([`SHADOW_THRESHOLD`]), so that the factors model
    /// the unshadowed reflectance and the decoder multiplies the shadows back in.
    pub shadows: Shadows,
    /// Rounding of the angular and of the spatial factors (annex FZ.5): each component to a
    /// power-of-two step whose noise adds at most this fraction of the fit's residual variance,
    /// split equally over the components, so that their low significand bits are zero and cost
    /// little after `shuffle` and `zstd`. 0 keeps every factor as its nearest `f16`.
    pub quantization: f64,
}

/// When [`compress_file`] stores `factor_visibility` (annex FZ.1.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Shadows {
    /// In flat space, where the samples show a shadow (some texel unlit by some light, as
    /// [`SHADOW_THRESHOLD`] finds it): a file without one keeps its minor version. Classic
    /// space: never.
    Auto,
    /// In flat space, always (refused in classic space).
    On,
    /// Never.
    Off,
}

impl std::str::FromStr for Shadows {
    type Err = String;

    /// `auto`, `on` or `off`; the error quotes what was given and what is expected.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Shadows::Auto),
            "on" => Ok(Shadows::On),
            "off" => Ok(Shadows::Off),
            v => Err(format!("{v:?}: expected auto, on or off")),
        }
    }
}

/// The space the reflectance is factorized in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Space {
    /// The Flat-BTF: parallax removed, masked.
    Flat,
    /// The classic BTF rebuilt through the VDIM: parallax kept, no masks.
    Classic,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            components: 16,
            chroma_components: None,
            iterations: 6,
            transfer: FactorTransfer::Srgb,
            block_texels: 1024,
            seed: 0x5eed,
            zstd_level: DEFAULT_ZSTD_LEVEL,
            fit_fill: false,
            render_layers_only: false,
            space: Space::Flat,
            vdim_cast: false,
            keep_vdim_grid: false,
            shadows: Shadows::Auto,
            quantization: DEFAULT_QUANTIZATION,
        }
    }
}

/// The default [`Options::zstd_level`] of the factor arrays.
pub const DEFAULT_ZSTD_LEVEL: i32 = 19;

/// The default [`Options::quantization`]: each of the two roundings (angular, spatial) adds at
/// most 2 % of the fit's residual variance (about 1 % of its RMS error).
pub const DEFAULT_QUANTIZATION: f64 = 0.02;

impl Options {
    /// With zstd at this level for the factor arrays (1 to 22).
    pub fn with_zstd_level(mut self, level: i32) -> Self {
        self.zstd_level = level;
        self
    }
    /// With `n` luminance components.
    pub fn with_components(mut self, n: usize) -> Self {
        self.components = n;
        self
    }
    /// With `n` components per chroma channel.
    pub fn with_chroma_components(mut self, n: Option<usize>) -> Self {
        self.chroma_components = n;
        self
    }
    /// With `k` alternations.
    pub fn with_iterations(mut self, k: usize) -> Self {
        self.iterations = k;
        self
    }
    /// In this space.
    pub fn with_space(mut self, space: Space) -> Self {
        self.space = space;
        self
    }
    /// Whether the offsets are cast at read time instead of stored (spec §9.12).
    pub fn with_vdim_cast(mut self, on: bool) -> Self {
        self.vdim_cast = on;
        self
    }
    /// Whether `vdim_grid` is kept (left out by default).
    pub fn with_keep_vdim_grid(mut self, on: bool) -> Self {
        self.keep_vdim_grid = on;
        self
    }
    /// Whether the mesostructure and geometry images are left out.
    pub fn with_render_layers_only(mut self, on: bool) -> Self {
        self.render_layers_only = on;
        self
    }
    /// The rounding of the spatial factors ([`Options::quantization`]): a fraction of the
    /// residual variance, 0 for none.
    pub fn with_quantization(mut self, fraction: f64) -> Self {
        self.quantization = fraction;
        self
    }

    /// Whether `factor_visibility` is found and stored (flat space only): `true` is
    /// [`Shadows::On`], `false` [`Shadows::Off`].
    pub fn with_shadows(mut self, on: bool) -> Self {
        self.shadows = if on { Shadows::On } else { Shadows::Off };
        self
    }
    /// When `factor_visibility` is stored.
    pub fn with_shadows_mode(mut self, mode: Shadows) -> Self {
        self.shadows = mode;
        self
    }
    /// Whether the fill of undefined samples is fitted too.
    pub fn with_fit_fill(mut self, on: bool) -> Self {
        self.fit_fill = on;
        self
    }
    /// With this transfer domain.
    pub fn with_transfer(mut self, t: FactorTransfer) -> Self {
        self.transfer = t;
        self
    }

    /// Components per channel for `channels` channels.
    pub fn components_for(&self, channels: usize) -> Vec<usize> {
        if channels == 3 {
            let chroma = self
                .chroma_components
                .unwrap_or((self.components / 4).max(2));
            vec![self.components, chroma, chroma]
        } else {
            vec![self.components; channels]
        }
    }
}

/// What [`compress_file`] did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Report {
    /// Components per decorrelated channel.
    pub components: Vec<usize>,
    /// Bytes of the input file.
    pub input_bytes: u64,
    /// Bytes of the output file.
    pub output_bytes: u64,
    /// `V·L·W·H·C` at the reference size: the 8-bit raw classic reflectance.
    pub raw8_classic_bytes: u64,
    /// Stored bytes of the factor arrays (all levels), `factor_visibility` included.
    pub factor_bytes: u64,
    /// Stored bytes of `factor_visibility` (all levels; 0 where the output has none, annex
    /// FZ.1.7).
    pub visibility_bytes: u64,
    /// Stored bytes of `vdim_ref`, `vdim_offset`, `vdim_grid`.
    pub vdim_bytes: u64,
    /// Stored bytes of the masks.
    pub mask_bytes: u64,
    /// Stored bytes of every other array.
    pub other_bytes: u64,
    /// Per channel, the RMS of the fit's residual over the defined samples, in the transfer
    /// domain of the decorrelated channel (after rounding the angular factors, before rounding
    /// the spatial factors).
    pub rms: Vec<f64>,
    /// The factors' rounding ([`Options::quantization`]; 0: the nearest `f16`).
    pub quantization: f64,
    /// The zstd level of the factor arrays ([`Options::zstd_level`]).
    pub zstd_level: i32,
    /// Seconds reading the samples, fitting, writing.
    pub seconds: Stages,
    /// Per level whose offsets are cast (`--vdim cast`), how the cast compares with the stored
    /// offsets; empty where they are stored.
    pub vdim_cast: Vec<cast::CastCheck>,
}

/// Stage times in seconds.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Stages {
    /// Reading and converting the samples.
    pub read: f64,
    /// The fit.
    pub fit: f64,
    /// Writing the output.
    pub write: f64,
}

impl Report {
    /// The compression ratio against the 8-bit raw classic reflectance.
    pub fn ratio_raw8(&self) -> f64 {
        self.raw8_classic_bytes as f64 / self.output_bytes.max(1) as f64
    }
}

/// A factorized reflectance ready to write: the model and, per level, the spatial factors.
pub struct Factorized {
    /// The space it was fitted in.
    pub space: Space,
    /// Whether [`write_factorized`] leaves out the mesostructure and geometry images.
    pub render_layers_only: bool,
    /// Whether [`write_factorized`] keeps `vdim_grid`.
    pub keep_vdim_grid: bool,
    /// The levels whose offsets [`write_factorized`] replaces by `vdim_cast` (from
    /// [`cast::check_cast`]); empty: stored.
    pub vdim_cast: Vec<cast::CastCheck>,
    /// The model (attributes of `factor_angular`).
    pub model: FactorModel,
    /// The component axis `N` (the largest count of a channel).
    pub n: usize,
    /// `factor_angular` `[C, N, V, L]`.
    pub angular: Vec<f16>,
    /// `(level, [C, N, Hf_l, Wf_l])` for each level to write.
    pub spatial: Vec<(u64, Vec<f16>)>,
    /// `(level, [L, Hf_l, Wf_l])`: the `factor_visibility` codes of each level (annex FZ.1.7),
    /// empty without.
    pub visibility: Vec<(u64, Vec<u8>)>,
    /// Per channel RMS of the residual over the defined samples.
    pub rms: Vec<f64>,
}

/// Fits the reflectance of an open file (annex FZ.5). `progress(stage, done, total)`.
pub fn factorize<S: ReadAt>(
    r: &Reader<S>,
    opts: &Options,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Factorized, Error> {
    let samples = load(r, opts, progress)?;
    fit_samples(r, &samples, opts, progress)
}

fn load<S: ReadAt>(
    r: &Reader<S>,
    opts: &Options,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Samples, Error> {
    let meta = r.meta();
    if !(0.0..=1.0).contains(&opts.quantization) {
        return Err(Error::Options(format!(
            "quantization {}: expected a fraction of the residual variance from 0 to 1",
            opts.quantization
        )));
    }
    if !(1..=22).contains(&opts.zstd_level) {
        return Err(Error::Options(format!(
            "zstd level {}: expected 1 to 22",
            opts.zstd_level
        )));
    }
    let [v, l, h, w, c] = r.reflectance_shape(0)?.map(|x| x as usize);
    let comps = opts.components_for(c);
    let max = comps.iter().copied().max().unwrap_or(1);
    if comps.contains(&0) || max as u64 > MAX_COMPONENTS || max > (v * l).min(h * w) {
        return Err(Error::Options(format!(
            "components {comps:?}: each must be in 1..={} (annex FZ.1.1) and at most the {} \
             (view, light) rows and the {} texels",
            MAX_COMPONENTS,
            v * l,
            h * w
        )));
    }
    let model = FactorModel {
        components: comps,
        colour: if c == 3 {
            FactorColour::YCoCg
        } else {
            FactorColour::Identity
        },
        transfer: opts.transfer,
    };
    if opts.space == Space::Classic {
        if opts.shadows == Shadows::On {
            return Err(Error::Options(
                "shadows in classic space: a classic texel shows other surface points from each \
                 view, so its shadows are not one map per light (annex FZ.1.7)"
                    .into(),
            ));
        }
        return load_classic(r, model, progress);
    }
    let per_view = l * h * w * c;
    let store = match meta.samples.encoding {
        SampleEncoding::U8Srgb => {
            let table = code_table(opts.transfer);
            let mut codes = vec![0u8; v * per_view];
            for (k, chunk) in codes.chunks_exact_mut(per_view).enumerate() {
                progress("reading", k, v);
                r.read_reflectance_region_into(
                    0,
                    &[k as u64, 0, 0, 0, 0],
                    &[1, l as u64, h as u64, w as u64, c as u64],
                    chunk,
                )?;
            }
            Store::U8(codes, Box::new(table))
        }
        SampleEncoding::F16Linear | SampleEncoding::F32Linear => {
            let mut vals = Vec::with_capacity(v * per_view);
            let mut buf = vec![0f32; per_view];
            for k in 0..v {
                progress("reading", k, v);
                r.read_reflectance_linear_into(
                    0,
                    &[k as u64, 0, 0, 0, 0],
                    &[1, l as u64, h as u64, w as u64, c as u64],
                    &mut buf,
                )?;
                vals.extend(buf.iter().map(|&x| f16::from_f32(model.from_linear(x))));
            }
            Store::F16(vals)
        }
    };
    progress("reading", v, v);
    let mut mask = Vec::with_capacity(v * h * w);
    for k in 0..v {
        mask.extend(r.read_mask(k as u64, 0)?);
    }
    let mut samples = Samples {
        store,
        views: v,
        lights: l,
        texels: h * w,
        channels: c,
        mask,
        model,
        visibility: None,
    };
    if opts.shadows != Shadows::Off {
        // from the samples the masks define, also where the fill is fitted
        let q = visibility_from_samples(&samples);
        if opts.shadows == Shadows::On || q.iter().any(|&x| x != 255) {
            samples.visibility = Some(q);
        }
    }
    if opts.fit_fill {
        samples.mask.fill(1);
    }
    Ok(samples)
}

/// The classic BTF of `r` (every image rebuilt through the VDIM, spec §9.3), as `fbtf export`
/// writes it: 8-bit codes for `u8_srgb` files, else linear values; no masks.
fn load_classic<S: ReadAt>(
    r: &Reader<S>,
    model: FactorModel,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Samples, Error> {
    let m = r.meta();
    let (v, l, c) = (m.views.len(), m.lights.len(), m.samples.channels.len());
    let (w, h) = (m.reference.width as usize, m.reference.height as usize);
    let u8_codes = m.samples.encoding == SampleEncoding::U8Srgb;
    let mut codes = Vec::new();
    let mut vals = Vec::new();
    for k in 0..v {
        progress("rebuilding", k, v);
        let view = r.classic_view(k as u64, 0)?;
        for flat in r.read_view_linear(k as u64, 0)? {
            let img = view.rebuild(&flat);
            if u8_codes {
                codes.extend(img.iter().map(|&x| fbtf::colour::linear_f32_to_srgb8(x)));
            } else {
                vals.extend(img.iter().map(|&x| f16::from_f32(model.from_linear(x))));
            }
        }
    }
    progress("rebuilding", v, v);
    let store = if u8_codes {
        Store::U8(codes, Box::new(code_table(model.transfer)))
    } else {
        Store::F16(vals)
    };
    Ok(Samples {
        store,
        views: v,
        lights: l,
        texels: w * h,
        channels: c,
        mask: vec![1; v * w * h],
        model,
        visibility: None,
    })
}

/// Luminance `(x_0 + 2x_1 + x_2)/4` of the transfer domain (8-bit codes over 255 for `"srgb"`)
/// at or under which a sample counts as unlit: 1.5/255, between the codes 1 and 2.
pub const SHADOW_THRESHOLD: f32 = 1.5 / 255.0;

/// `factor_visibility` codes `[L][T]` found from the samples (annex FZ.5): 255 where at least
/// 9 in 10 of the views that see the texel (the masks, `s.mask`) show it lit under the
/// light — a luminance above [`SHADOW_THRESHOLD`] in the `"srgb"` transfer domain (its linear
/// value in the `"linear"` one) — else 0 (in shadow, or facing away). One channel: its value.
fn visibility_from_samples(s: &Samples) -> Vec<u8> {
    let (t, c, lights) = (s.texels, s.channels, s.lights);
    let thr = match s.model.transfer {
        FactorTransfer::Srgb => SHADOW_THRESHOLD,
        FactorTransfer::Linear => fbtf::colour::srgb_to_linear_f32(SHADOW_THRESHOLD),
    };
    let value = |r: usize, tt: usize, k: usize| s.stored(r, tt, k);
    let mut out = vec![0u8; lights * t];
    out.par_chunks_exact_mut(t)
        .enumerate()
        .for_each(|(l, row)| {
            for (tt, q) in row.iter_mut().enumerate() {
                let (mut seen_n, mut lit_n) = (0usize, 0usize);
                for v in (0..s.views).filter(|&v| s.defined(v, tt)) {
                    let r = v * lights + l;
                    let y = if c == 3 {
                        0.25 * (value(r, tt, 0) + 2.0 * value(r, tt, 1) + value(r, tt, 2))
                    } else {
                        value(r, tt, 0)
                    };
                    seen_n += 1;
                    lit_n += usize::from(y > thr);
                }
                // lit in at least 9 of 10 views that see it: a texel near a shadow edge,
                // resampled from the classic images, is lit in some views and dark in others,
                // and fitting it as lit costs more than imputing it (converted 128² bouton, 32
                // components: 10.99 with "some view", 9.99 with half, 9.46 with 3/4, 8.94 with
                // 9/10, 13.26 with every view; the ground truth is 6.81 with each)
                let lit = seen_n > 0 && 10 * lit_n >= 9 * seen_n;
                *q = if lit { 255 } else { 0 };
            }
        });
    out
}

/// The transfer-domain value of each 8-bit sRGB code (annex FZ.2.3: the code over 255 in the
/// sRGB domain, its linear value in the linear one).
fn code_table(transfer: FactorTransfer) -> [f32; 256] {
    match transfer {
        FactorTransfer::Srgb => std::array::from_fn(|k| k as f32 / 255.0),
        FactorTransfer::Linear => *fbtf::colour::srgb8_table(),
    }
}

/// `V·L·W·H·C` at the reference size: the bytes of the 8-bit raw classic reflectance, the
/// baseline of the compression ratios.
pub fn raw8_classic_bytes(m: &Metadata) -> u64 {
    m.views.len() as u64
        * m.lights.len() as u64
        * m.reference.width
        * m.reference.height
        * m.samples.channels.len() as u64
}

fn fit_samples<S: ReadAt>(
    r: &Reader<S>,
    s: &Samples,
    opts: &Options,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Factorized, Error> {
    let comps = s.model.components.clone();
    let hidden = als::Hidden::new(s);
    let block = opts.block_texels.max(16);
    let fit = als::fit(
        s,
        &hidden,
        &comps,
        opts.iterations,
        block,
        opts.seed,
        progress,
    );
    let (rows, texels) = (s.rows(), s.texels);
    // Per channel: rotate to the SVD basis (components by decreasing energy), scale each spatial
    // factor to a maximum magnitude of 1, round the angular factors to f16, then solve the
    // spatial factors once more against the rounded angular factors.
    let angular_q: Vec<Vec<f32>> = (0..s.channels)
        .map(|c| {
            let (ss, count) = fit.residual[c];
            let noise = opts.quantization * ss / count.max(1) as f64 / comps[c].max(1) as f64;
            rounded_angular(
                &fit.angular[c],
                &fit.spatial[c],
                rows,
                texels,
                comps[c],
                noise,
            )
        })
        .collect();
    progress("rounding", 0, 1);
    let imp = data::Impute {
        angular: &fit.angular,
        spatial: &fit.spatial,
    };
    let (spatial, residual) =
        als::solve_spatial(s, &hidden, &angular_q, &comps, block, true, Some(imp));
    progress("rounding", 1, 1);
    let rms = residual
        .iter()
        .map(|&(ss, n)| (ss / n.max(1) as f64).sqrt())
        .collect();
    let nmax = comps.iter().copied().max().unwrap_or(1);
    let (v, l) = (s.views, s.lights);
    let mut angular = vec![f16::ZERO; s.channels * nmax * v * l];
    for c in 0..s.channels {
        let n = comps[c];
        for row in 0..rows {
            for k in 0..n {
                angular[(c * nmax + k) * rows + row] = f16::from_f32(angular_q[c][row * n + k]);
            }
        }
    }
    let m = r.meta();
    let (w, h) = match opts.space {
        Space::Flat => (m.flat.width as usize, m.flat.height as usize),
        Space::Classic => (m.reference.width as usize, m.reference.height as usize),
    };
    let mut level0 = vec![0f32; s.channels * nmax * texels];
    for c in 0..s.channels {
        let n = comps[c];
        for t in 0..texels {
            for k in 0..n {
                level0[(c * nmax + k) * texels + t] = spatial[c][t * n + k];
            }
        }
    }
    let mut levels = vec![(0u64, level0.clone())];
    // Classic space has no levels: the classic BTF is rebuilt at level 0 only.
    let top = if opts.space == Space::Classic {
        0
    } else {
        r.arrays()
            .filter(|(_, a)| {
                a.spec.name == layers::REFLECTANCE || a.spec.name == layers::FACTOR_SPATIAL
            })
            .map(|(_, a)| a.spec.level)
            .max()
            .unwrap_or(0)
    };
    let mut visibility = Vec::new();
    if let Some(q) = &s.visibility {
        visibility.push((0u64, q.clone()));
    }
    let (mut cur, mut cw, mut ch) = (level0, w, h);
    let mut vis: Option<Vec<f32>> = s
        .visibility
        .as_ref()
        .map(|q| q.iter().map(|&x| f32::from(x)).collect());
    for lv in 1..=top {
        let (nw, nh) = (
            layers::level_size(w as u64, lv) as usize,
            layers::level_size(h as u64, lv) as usize,
        );
        let next = box_down(&cur, s.channels * nmax, (cw, ch), (nw, nh));
        let next_vis = vis
            .as_ref()
            .map(|q| box_down(q, s.lights, (cw, ch), (nw, nh)));
        if r.reflectance_shape(lv).is_ok() {
            levels.push((lv, next.clone()));
            if let Some(q) = &next_vis {
                visibility.push((lv, q.iter().map(|&x| x.round() as u8).collect()));
            }
        }
        (cur, cw, ch) = (next, nw, nh);
        vis = next_vis;
    }
    if opts.quantization > 0.0 {
        let steps = spatial_steps(&angular_q, &residual, &comps, nmax, rows, opts.quantization);
        for (_, plane) in levels.iter_mut() {
            quantize_planes(plane, &steps);
        }
    }
    Ok(Factorized {
        space: opts.space,
        render_layers_only: opts.render_layers_only,
        keep_vdim_grid: opts.keep_vdim_grid,
        vdim_cast: Vec::new(),
        model: s.model.clone(),
        n: nmax,
        angular,
        spatial: levels
            .into_iter()
            .map(|(lv, v)| (lv, v.into_iter().map(to_f16_finite).collect()))
            .collect(),
        visibility,
        rms,
    })
}

impl Factorized {
    /// The same factors with only the first `comps[c]` components of each channel (components
    /// are in SVD order, so this is the best truncation of the fitted model, not a new fit); the
    /// component axis shrinks to the largest count.
    pub fn truncated(&self, comps: &[usize]) -> Result<Factorized, Error> {
        let c = self.model.components.len();
        if comps.len() != c
            || comps
                .iter()
                .zip(&self.model.components)
                .any(|(&k, &n)| k == 0 || k > n)
        {
            return Err(Error::Options(format!(
                "components {comps:?}: each must be in 1..= the fitted {:?}",
                self.model.components
            )));
        }
        let n2 = comps.iter().copied().max().unwrap_or(1);
        let cut = |v: &[f16], plane: usize| -> Vec<f16> {
            let mut out = vec![f16::ZERO; c * n2 * plane];
            for ch in 0..c {
                for k in 0..comps[ch] {
                    let src = (ch * self.n + k) * plane;
                    let dst = (ch * n2 + k) * plane;
                    out[dst..dst + plane].copy_from_slice(&v[src..src + plane]);
                }
            }
            out
        };
        let rows = self.angular.len() / (c * self.n);
        Ok(Factorized {
            space: self.space,
            render_layers_only: self.render_layers_only,
            keep_vdim_grid: self.keep_vdim_grid,
            vdim_cast: self.vdim_cast.clone(),
            model: FactorModel {
                components: comps.to_vec(),
                ..self.model.clone()
            },
            n: n2,
            angular: cut(&self.angular, rows),
            spatial: self
                .spatial
                .iter()
                .map(|(lv, sp)| (*lv, cut(sp, sp.len() / (c * self.n))))
                .collect(),
            visibility: self.visibility.clone(),
            rms: self.rms.clone(),
        })
    }
}

/// Per channel `c` and component `k` (`steps[c·nmax + k]`, 0 for unused components): the step
/// the spatial factor is rounded to (annex FZ.5), a power of two (so that every multiple the
/// factors take is an `f16` value) at most the one whose rounding noise, `step²/12` per texel
/// times the mean square of the component's angular factor, is `fraction / n_c` of the fit's
/// residual variance of the channel: the rounding adds at most `fraction` of that variance,
/// split equally over the components.
fn spatial_steps(
    angular: &[Vec<f32>],
    residual: &[(f64, u64)],
    comps: &[usize],
    nmax: usize,
    rows: usize,
    fraction: f64,
) -> Vec<f32> {
    let mut steps = vec![0f32; comps.len() * nmax];
    for (c, &n) in comps.iter().enumerate() {
        let (ss, count) = residual[c];
        let variance = ss / count.max(1) as f64;
        let per_component = fraction * variance / n.max(1) as f64;
        for k in 0..n {
            let mean_sq = (0..rows)
                .map(|row| f64::from(angular[c][row * n + k]).powi(2))
                .sum::<f64>()
                / rows.max(1) as f64;
            // 0 (no rounding) when the fit is exact; 1 (the factor's magnitude) when the angular
            // factor is zero
            steps[c * nmax + k] = pow2_step(per_component, mean_sq, 0);
        }
    }
    steps
}

/// Rounds each plane (`[C·nmax][texels]`) of a level's spatial factors to its step.
fn quantize_planes(planes: &mut [f32], steps: &[f32]) {
    let texels = planes.len() / steps.len().max(1);
    for (plane, &step) in planes.chunks_exact_mut(texels.max(1)).zip(steps) {
        if step > 0.0 {
            plane
                .iter_mut()
                .for_each(|x| *x = (*x / step).round() * step);
        }
    }
}

fn to_f16_finite(x: f32) -> f16 {
    let h = f16::from_f32(x.clamp(-65504.0, 65504.0));
    if h.is_finite() { h } else { f16::ZERO }
}

/// `planes` planes of `w × h` to `nw × nh`: texel `(a, b)` averages the texels `2a, 2a + 1` and
/// `2b, 2b + 1` of the finer level, clamped to its last row and column (annex FZ.3).
fn box_down(
    src: &[f32],
    planes: usize,
    (w, h): (usize, usize),
    (nw, nh): (usize, usize),
) -> Vec<f32> {
    let mut out = vec![0f32; planes * nw * nh];
    for p in 0..planes {
        let s = &src[p * w * h..(p + 1) * w * h];
        for b in 0..nh {
            for a in 0..nw {
                let (a0, a1) = ((2 * a).min(w - 1), (2 * a + 1).min(w - 1));
                let (b0, b1) = ((2 * b).min(h - 1), (2 * b + 1).min(h - 1));
                out[p * nw * nh + b * nw + a] =
                    0.25 * (s[b0 * w + a0] + s[b0 * w + a1] + s[b1 * w + a0] + s[b1 * w + a1]);
            }
        }
    }
    out
}

/// The angular factors to store for a fit `A·Sᵀ` (`rows × n`, `texels × n`): rotated to the SVD
/// basis (components by decreasing energy), each multiplied by the largest magnitude of its
/// spatial factor (so that the spatial factors solved against it are at most about 1), rounded
/// to a power-of-two step (annex FZ.5) whose noise, `step²/12` per row times the mean square of
/// the component's spatial factor, is at most `noise` (0: no rounding), and rounded to `f16`.
/// The spatial factors are solved again against the result, which takes up part of the noise.
pub(crate) fn rounded_angular(
    a: &[f32],
    s: &[f32],
    rows: usize,
    texels: usize,
    n: usize,
    noise: f64,
) -> Vec<f32> {
    let (mut a, sp) = svd_basis(a, s, rows, texels, n);
    for k in 0..n {
        let m = (0..texels)
            .map(|t| sp[t * n + k].abs())
            .fold(0f32, f32::max);
        if m <= 0.0 {
            continue;
        }
        // the spatial factor divided by m, as it will be solved
        let mean_sq = (0..texels)
            .map(|t| (f64::from(sp[t * n + k]) / f64::from(m)).powi(2))
            .sum::<f64>()
            / texels.max(1) as f64;
        let step = pow2_step(noise, mean_sq, 8);
        for row in 0..rows {
            let x = a[row * n + k] * m;
            let x = if step > 0.0 {
                (x / step).round() * step
            } else {
                x
            };
            a[row * n + k] = f16::from_f32(x).to_f32();
        }
    }
    a
}

/// The power of two at most `sqrt(12 · noise / mean_sq)`: the rounding step whose noise
/// (`step²/12` times a mean square of `mean_sq` it is multiplied by) is at most `noise`, between
/// 2^−24 (the least `f16` step) and `2^max_exp`; 0 when `noise` is 0.
fn pow2_step(noise: f64, mean_sq: f64, max_exp: i32) -> f32 {
    if noise <= 0.0 {
        return 0.0;
    }
    let step = (12.0 * noise / mean_sq.max(f64::MIN_POSITIVE)).sqrt();
    let e = if step.is_finite() {
        step.log2().floor().clamp(-24.0, f64::from(max_exp))
    } else {
        f64::from(max_exp)
    };
    2f32.powi(e as i32)
}

/// `A Sᵀ` in the basis of its singular vectors: `A' = Qa U Σ`, `S' = Qs V` from `A = Qa Ra`,
/// `S = Qs Rs` and `Ra Rsᵀ = U Σ Vᵀ` (both `rows × n` / `texels × n`, row-major).
fn svd_basis(a: &[f32], s: &[f32], rows: usize, texels: usize, n: usize) -> (Vec<f32>, Vec<f32>) {
    let am = Mat::<f64>::from_fn(rows, n, |i, j| f64::from(a[i * n + j]));
    let sm = Mat::<f64>::from_fn(texels, n, |i, j| f64::from(s[i * n + j]));
    let qa = am.qr().compute_thin_Q();
    let qs = sm.qr().compute_thin_Q();
    let ra = qa.transpose() * &am;
    let rs = qs.transpose() * &sm;
    let m = &ra * rs.transpose();
    let Ok(svd) = m.svd() else {
        return (a.to_vec(), s.to_vec());
    };
    let sigma = svd.S().column_vector();
    let a2 = &qa * svd.U();
    let s2 = &qs * svd.V();
    let mut ao = vec![0f32; rows * n];
    let mut so = vec![0f32; texels * n];
    for i in 0..rows {
        for j in 0..n {
            ao[i * n + j] = (a2[(i, j)] * sigma[j]) as f32;
        }
    }
    for i in 0..texels {
        for j in 0..n {
            so[i * n + j] = s2[(i, j)] as f32;
        }
    }
    (ao, so)
}

/// Grid steps per flat texel of the stored VDIM offsets: the rounding moves a lookup by at most
/// 1/32 texel per axis (plus the `f16` rounding, below 2^−13 for offsets under ¼).
pub const VDIM_STEPS: u64 = 16;

/// Writes `f` and every layer of `r` but its reflectance into `w` (VDIM offsets as `f16` on a
/// grid of 1/[`VDIM_STEPS`] flat texel).
pub fn write_factorized<S: ReadAt, W: std::io::Write + std::io::Seek>(
    r: &Reader<S>,
    f: &Factorized,
    w: &mut Writer<W>,
    zstd_level: i32,
) -> Result<(), Error> {
    let meta = r.meta();
    let drop_geometry = f.render_layers_only;
    let (v, l, c) = (
        meta.views.len() as u64,
        meta.lights.len() as u64,
        meta.samples.channels.len() as u64,
    );
    let n = f.n as u64;
    let codecs = vec![
        fbtf::Codec::Shuffle,
        fbtf::Codec::Zstd { level: zstd_level },
    ];
    let mut spec = ArraySpec::new(
        layers::FACTOR_ANGULAR,
        0,
        DType::F16,
        &[c, n, v, l],
        &[1, n, v, l],
    )
    .with_codecs(codecs.clone());
    for (k, val) in f.model.attrs() {
        spec = spec.with_attr(k, val);
    }
    let id = w.add_array(spec)?;
    w.write_array(id, bytemuck_f16(&f.angular))?;
    for (lv, sp) in &f.spatial {
        let (wd, h) = match f.space {
            Space::Flat => (
                layers::level_size(meta.flat.width, *lv),
                layers::level_size(meta.flat.height, *lv),
            ),
            Space::Classic => (meta.reference.width, meta.reference.height),
        };
        let id = w.add_array(
            ArraySpec::new(
                layers::FACTOR_SPATIAL,
                *lv,
                DType::F16,
                &[c, n, h, wd],
                &[1, n, h.min(64), wd.min(64)],
            )
            .with_codecs(codecs.clone()),
        )?;
        w.write_array(id, bytemuck_f16(sp))?;
    }
    for (lv, q) in &f.visibility {
        let (wd, h) = (
            layers::level_size(meta.flat.width, *lv),
            layers::level_size(meta.flat.height, *lv),
        );
        let id = w.add_array(
            ArraySpec::new(
                layers::FACTOR_VISIBILITY,
                *lv,
                DType::U8,
                &[l, h, wd],
                &[l, h.min(64), wd.min(64)],
            )
            .with_codecs(vec![fbtf::Codec::Zstd { level: zstd_level }]),
        )?;
        w.write_array(id, q)?;
    }
    if f.space == Space::Classic {
        return write_identity_vdim(w, meta, &codecs);
    }
    for (id, a) in r.arrays() {
        match a.spec.name.as_str() {
            layers::REFLECTANCE
            | layers::FACTOR_ANGULAR
            | layers::FACTOR_SPATIAL
            | layers::FACTOR_VISIBILITY => {}
            layers::VDIM_GRID if !f.keep_vdim_grid => {}
            layers::VDIM_OFFSET
                if let Some(c) = f.vdim_cast.iter().find(|c| c.level == a.spec.level) =>
            {
                // spec §9.12: the offsets are cast by the reader; each element 1 (annex VC.1.1)
                let mut spec = c
                    .attrs()
                    .spec(a.spec.level, v)
                    .with_codecs(vec![fbtf::Codec::Zstd { level: zstd_level }]);
                spec.name = c.layer().to_string();
                let nid = w.add_array(spec)?;
                w.write_array(nid, &vec![1u8; v as usize])?;
            }
            layers::VDIM_OFFSET => {
                // Rounded to a grid of 1/VDIM_STEPS flat texel per axis, then to f16 (§9.3
                // allows f16): the grid zeroes low significand bits, which zstd then removes.
                let lv = a.spec.level;
                let m = r.meta();
                let steps = [
                    (VDIM_STEPS * layers::level_size(m.flat.width, lv)) as f32,
                    (VDIM_STEPS * layers::level_size(m.flat.height, lv)) as f32,
                ];
                let vals = fbtf::to_f32(a.spec.dtype, &r.read_array(id)?);
                let halves: Vec<f16> = vals
                    .iter()
                    .enumerate()
                    .map(|(k, &x)| {
                        let q = steps[k % 2];
                        f16::from_f32((x * q).round() / q)
                    })
                    .collect();
                let mut spec = a.spec.clone();
                spec.dtype = DType::F16;
                spec.codecs = codecs.clone();
                let nid = w.add_array(spec)?;
                w.write_array(nid, bytemuck_f16(&halves))?;
            }
            // a cast needs the heightfield, and its mesh for "meso_uv" or the mesh cast (annex
            // VC.1.4)
            layers::MESO_HEIGHT if f.vdim_cast.iter().any(|c| c.surface == "heightfield") => {
                rewrite_compact(w, r, id)?;
            }
            layers::MESO_VERTICES | layers::MESO_UV | layers::MESO_TRIANGLES
                if f.vdim_cast.iter().any(|c| c.needs_mesh()) =>
            {
                rewrite_compact(w, r, id)?;
            }
            name if drop_geometry && (name.starts_with("meso_") || name.starts_with("geom_")) => {}
            layers::MASK | layers::VDIM_REF | layers::MESO_HEIGHT => {
                rewrite_compact(w, r, id)?;
            }
            _ => {
                w.copy_array(r, id)?;
            }
        }
    }
    for k in 0..r.skipped_arrays().len() {
        w.copy_skipped_array(r, k)?;
    }
    Ok(())
}

/// zstd level of the small layers a compressed file keeps and writes again (the mask, `vdim_ref`,
/// the mesostructure; annex FZ.5).
pub const SMALL_LAYER_ZSTD: i32 = 19;

/// Largest raw bytes of one tile of a layer written by [`rewrite_compact`].
const COMPACT_TILE_BYTES: u64 = 4 << 20;

/// Writes array `id` of `r` again, with the same values, in as few tiles as fit
/// [`COMPACT_TILE_BYTES`] (whole along every axis but the first) and zstd at
/// [`SMALL_LAYER_ZSTD`], after `shuffle` where that makes the whole array smaller: the mask, `vdim_ref` and the mesostructure of a
/// converted file come in small tiles at a fast level, which at 128² cost twice the bytes
/// (spec §8.3 lets the writer choose the grid and §8.4 the codecs).
fn rewrite_compact<S: ReadAt, W: std::io::Write + std::io::Seek>(
    w: &mut Writer<W>,
    r: &Reader<S>,
    id: fbtf::ArrayId,
) -> Result<(), Error> {
    let a = r.info(id);
    let shape = a.spec.shape.clone();
    let mut chunk = shape.clone();
    if let Some(first) = chunk.first_mut() {
        // raw bytes of one index of the first axis (bits packed, spec §8.2)
        let inner = a
            .spec
            .dtype
            .raw_len(shape[1..].iter().product::<u64>())
            .unwrap_or(u64::MAX);
        *first = (COMPACT_TILE_BYTES / inner.max(1)).clamp(1, shape[0].max(1));
    }
    let data = r.read_array(id)?;
    // shuffle helps values whose high bytes repeat (the factors); smooth f32 fields such as
    // vdim_ref and meso_height compress better without it: keep whichever is smaller
    let size = a.spec.dtype.size();
    let zstd_len =
        |b: &[u8]| zstd::bulk::compress(b, SMALL_LAYER_ZSTD).map_or(usize::MAX, |z| z.len());
    let shuffle = size >= 2 && {
        let mut shuffled = vec![0u8; data.len()];
        fbtf::shuffle::shuffle(&data, size, &mut shuffled);
        zstd_len(&shuffled) < zstd_len(&data)
    };
    let mut codecs = Vec::new();
    if shuffle {
        codecs.push(fbtf::Codec::Shuffle);
    }
    codecs.push(fbtf::Codec::Zstd {
        level: SMALL_LAYER_ZSTD,
    });
    let mut spec = a.spec.clone();
    spec.chunk_shape = chunk;
    spec.codecs = codecs;
    let nid = w.add_array(spec)?;
    w.write_array(nid, &data)?;
    Ok(())
}

/// The VDIM of a classic-space file: each reference texel looks up itself (`vdim_ref` at the
/// texel centres, offsets 0), so that the classic images rebuild exactly from the samples.
fn write_identity_vdim<W: std::io::Write + std::io::Seek>(
    w: &mut Writer<W>,
    meta: &Metadata,
    codecs: &[fbtf::Codec],
) -> Result<(), Error> {
    let (rw, rh, v) = (
        meta.reference.width,
        meta.reference.height,
        meta.views.len() as u64,
    );
    let mut refs = Vec::with_capacity((rw * rh * 2) as usize);
    for j in 0..rh {
        for i in 0..rw {
            refs.push((i as f32 + 0.5) / rw as f32);
            refs.push((j as f32 + 0.5) / rh as f32);
        }
    }
    let id = w.add_array(
        ArraySpec::new(layers::VDIM_REF, 0, DType::F32, &[rh, rw, 2], &[rh, rw, 2])
            .with_codecs(codecs.to_vec()),
    )?;
    let bytes: Vec<u8> = refs.iter().flat_map(|x| x.to_le_bytes()).collect();
    w.write_array(id, &bytes)?;
    let id = w.add_array(
        ArraySpec::new(
            layers::VDIM_OFFSET,
            0,
            DType::F16,
            &[v, rh, rw, 2],
            &[1, rh, rw, 2],
        )
        .with_codecs(codecs.to_vec()),
    )?;
    w.write_array(id, &vec![0u8; (v * rh * rw * 4) as usize])?;
    Ok(())
}

/// The metadata of the output of [`write_factorized`]: the input's, without its array list,
/// with the flat grid equal to the reference grid in classic space.
pub fn output_meta<S: ReadAt>(r: &Reader<S>, f: &Factorized) -> Metadata {
    let mut m = r.meta().clone();
    m.arrays.clear();
    if f.space == Space::Classic {
        m.flat = m.reference;
        m.mesostructure = None;
    }
    m
}

fn bytemuck_f16(v: &[f16]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// Compresses `input` into `output` (atomically): [`factorize`] then [`write_factorized`].
/// `edit_meta` adjusts the output's metadata (e.g. its provenance).
pub fn compress_file(
    input: &Path,
    output: &Path,
    opts: &Options,
    edit_meta: impl FnOnce(&mut Metadata),
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> Result<Report, Error> {
    let t = Instant::now();
    let r: Reader<FileSource> = Reader::open(input)?;
    let size = |p: &Path| {
        std::fs::metadata(p)
            .map(|m| m.len())
            .map_err(|source| Error::Io {
                path: p.to_path_buf(),
                source,
            })
    };
    let input_bytes = size(input)?;
    let samples = load(&r, opts, progress)?;
    let read = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut f = fit_samples(&r, &samples, opts, progress)?;
    drop(samples);
    let fit = t.elapsed().as_secs_f64();
    if opts.vdim_cast {
        if f.space == Space::Classic {
            return Err(Error::Options(
                "--vdim cast: a classic-space file has an identity VDIM and nothing to cast".into(),
            ));
        }
        progress("cast", 0, 1);
        f.vdim_cast = cast::check_cast(&r)?;
        progress("cast", 1, 1);
    }
    let t = Instant::now();
    let mut meta = output_meta(&r, &f);
    edit_meta(&mut meta);
    let mut w = Writer::create_with(output, meta, WriterOptions::default())?;
    write_factorized(&r, &f, &mut w, opts.zstd_level)?;
    w.finish()?;
    let write = t.elapsed().as_secs_f64();
    let out = Reader::open(output)?;
    let output_bytes = size(output)?;
    let m = out.meta();
    let raw8 = raw8_classic_bytes(m);
    let [factor, vdim, mask, other] = stored_by_kind(&out);
    Ok(Report {
        components: f.model.components.clone(),
        input_bytes,
        output_bytes,
        raw8_classic_bytes: raw8,
        factor_bytes: factor,
        visibility_bytes: visibility_bytes(&out),
        vdim_bytes: vdim,
        mask_bytes: mask,
        other_bytes: other,
        rms: f.rms,
        quantization: opts.quantization,
        zstd_level: opts.zstd_level,
        seconds: Stages { read, fit, write },
        vdim_cast: f.vdim_cast,
    })
}

/// Stored bytes of a file's `factor_visibility` arrays.
pub(crate) fn visibility_bytes<S: ReadAt>(r: &Reader<S>) -> u64 {
    r.arrays()
        .filter(|(_, a)| a.spec.name == layers::FACTOR_VISIBILITY)
        .map(|(_, a)| a.stored_bytes)
        .sum()
}

/// Stored bytes of a file's arrays by kind: factors, VDIM (`vdim_ref`, `vdim_offset`,
/// `vdim_grid`), masks, every other array.
pub(crate) fn stored_by_kind<S: ReadAt>(r: &Reader<S>) -> [u64; 4] {
    let mut k = [0u64; 4];
    for (_, a) in r.arrays() {
        let b = a.stored_bytes;
        match a.spec.name.as_str() {
            layers::FACTOR_ANGULAR | layers::FACTOR_SPATIAL | layers::FACTOR_VISIBILITY => {
                k[0] += b
            }
            layers::VDIM_REF | layers::VDIM_OFFSET | layers::VDIM_GRID => k[1] += b,
            layers::MASK => k[2] += b,
            _ => k[3] += b,
        }
    }
    k
}
