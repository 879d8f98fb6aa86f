//! `rate-distortion` (beyond the thesis, issue of the factorized codec): the stored bytes of a
//! compressed file — everything a renderer needs: factors, VDIM, masks, the rest — against the
//! error of all its rebuilt classic images versus the reference classic images, for the
//! factorization in flat space and in classic space, at several component counts.
//!
//! The two spaces run the same code ([`fbtf_compress`]) on the same reflectance: in flat space
//! the Flat-BTF with its masks, in classic space the classic BTF that the lossless Flat-BTF
//! rebuilds through its VDIM (what `fbtf export` writes). Both are compared with the same
//! reference images, so the lossless file's own rebuild error is part of both.
//!
//! A second family can be measured against the first in the same run ([`Family::LocalPca`],
//! flat space only): local PCA over texel clusters ([`fbtf_compress::local_pca`]). It is not a
//! layer of the container, so no file of it is written: its bytes are those of its arrays as the
//! container's writer encodes them (`f16`, shuffle + zstd, as the first family's factors), plus
//! everything else a renderer needs, taken from a file of the first family with zero factors
//! ([`fbtf_compress::local_pca::write_carrier`]: the same VDIM, masks and other layers); its
//! classic images are its decoded flat images rebuilt through that file's VDIM, and measured by
//! the same code ([`reconstruction_of`]).

use std::path::Path;
use std::time::Instant;

use fbtf_compress::local_pca::{self, LocalPcaOptions};
use fbtf_compress::{Options, Space};
use rayon::prelude::*;

use crate::Error;
use crate::plot::{LinePlot, Series, palette};
use crate::reconstruction::{Rebuilt, Reconstruction, reconstruction, reconstruction_of};
use crate::source::Classic;

/// A family of the lossy codec.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// One low-rank factorization of all texels per channel (spec §9.11, annex FZ).
    Global,
    /// Local PCA: texel clusters, each with its own angular basis (not a layer of the spec).
    LocalPca,
}

impl Family {
    /// Its name on the command line and in the table.
    pub fn name(self) -> &'static str {
        match self {
            Family::Global => "global",
            Family::LocalPca => "local-pca",
        }
    }
}

/// What [`rate_distortion_with`] measures.
#[derive(Clone, Debug)]
pub struct RdOptions {
    /// Spaces of the global family.
    pub spaces: Vec<Space>,
    /// Luminance component counts (chroma: a quarter, at least 2), per cluster for local PCA.
    pub components: Vec<usize>,
    /// Families.
    pub families: Vec<Family>,
    /// Cluster counts of the local-PCA family.
    pub clusters: Vec<usize>,
    /// Luminance component counts per cluster of the local-PCA family (`None`: `components`).
    pub local_components: Option<Vec<usize>>,
    /// Reassignments of the local-PCA fit.
    pub reassignments: usize,
    /// Flat space of the global family: leave the VDIM offsets out and cast them (`fbtf compress
    /// --vdim cast`, spec §9.12) where the file's mesostructure reproduces them; stored where it
    /// does not (the point says which).
    pub vdim_cast: bool,
    /// Write only the layers a renderer reads (`--render-layers-only`): the geometry images
    /// and, unless a cast needs it, the mesostructure are left out.
    pub render_layers_only: bool,
}

impl Default for RdOptions {
    /// The global family in both spaces at 8 and 32 components, offsets cast where they can be,
    /// the renderer's layers only.
    fn default() -> Self {
        RdOptions {
            spaces: vec![Space::Flat, Space::Classic],
            components: vec![8, 32],
            families: vec![Family::Global],
            clusters: Vec::new(),
            local_components: None,
            reassignments: 1,
            vdim_cast: true,
            render_layers_only: true,
        }
    }
}

/// One compressed file of the curve.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Point {
    /// The codec's family.
    pub family: Family,
    /// Clusters (local PCA only).
    pub clusters: Option<usize>,
    /// Where the factorization ran.
    pub space: Space,
    /// Components per YCoCg channel.
    pub components: Vec<usize>,
    /// How the file holds the VDIM offsets: `"stored"`, or `"cast"` (`vdim_cast` or
    /// `vdim_cast_mesh`, spec §9.12).
    pub vdim: &'static str,
    /// Whether only the renderer's layers were written.
    pub render_layers_only: bool,
    /// Bytes of the whole file.
    pub bytes: u64,
    /// Stored bytes of the factors.
    pub factor_bytes: u64,
    /// Stored bytes of the VDIM.
    pub vdim_bytes: u64,
    /// Stored bytes of the masks.
    pub mask_bytes: u64,
    /// The 8-bit raw classic reflectance over `bytes`.
    pub ratio_raw8: f64,
    /// Mean ΔE76 of every rebuilt classic texel against the reference.
    pub mean: f64,
    /// 95th percentile of the same.
    pub p95: f64,
    /// Seconds to compress.
    pub compress_seconds: f64,
}

/// The curve of one material.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RateDistortion {
    /// The lossless input: its bytes.
    pub lossless_bytes: u64,
    /// The lossless input's own rebuild error against the reference: mean ΔE76.
    pub lossless_mean: f64,
    /// And its 95th percentile.
    pub lossless_p95: f64,
    /// `V·L·W·H·C` at the reference size.
    pub raw8_bytes: u64,
    /// Every compressed file, by space then components.
    pub points: Vec<Point>,
    /// The targets, as measured (see [`Targets`]).
    pub targets: Targets,
}

/// The two comparisons the codec is held to.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Targets {
    /// Mean ΔE of classic space at 32 luminance components (if measured).
    pub classic32_mean: Option<f64>,
    /// Bytes of that classic-space file.
    pub classic32_bytes: Option<u64>,
    /// The smallest flat-space file (global family) whose mean ΔE is at most `classic32_mean`:
    /// its bytes over `classic32_bytes` (target ≤ 0.5).
    pub flat_over_classic_at_equal_error: Option<f64>,
    /// The largest ratio against the 8-bit raw classic reflectance among flat-space files
    /// (global family) whose mean ΔE is at most the lossless error + 1 (target ≥ 100).
    pub ratio_within_1_of_lossless: Option<f64>,
}

/// Compresses `input` (a lossless `.fbtf` with a VDIM) in each space at each component count
/// (luminance; chroma a quarter, at least 2) into a temporary folder and measures each file
/// against `reference`. `progress(what)` is told each step.
pub fn rate_distortion(
    input: &Path,
    reference: &Classic,
    spaces: &[Space],
    components: &[usize],
    progress: &(dyn Fn(&str) + Sync),
) -> Result<RateDistortion, Error> {
    rate_distortion_with(
        input,
        reference,
        &RdOptions {
            spaces: spaces.to_vec(),
            components: components.to_vec(),
            ..RdOptions::default()
        },
        progress,
    )
}

/// [`rate_distortion`] of the families of `o`: the global family in each of `o.spaces`, local
/// PCA (flat space) at each of `o.clusters`, each at every component count.
pub fn rate_distortion_with(
    input: &Path,
    reference: &Classic,
    o: &RdOptions,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<RateDistortion, Error> {
    let spaces: &[Space] = if o.families.contains(&Family::Global) {
        &o.spaces
    } else {
        &[]
    };
    let components = &o.components;
    let quiet = |_: usize, _: usize| {};
    let lossless = Classic::open(input)?;
    progress("the lossless file's own rebuild error");
    let base = reconstruction(reference, &lossless, &quiet)?;
    let lossless_bytes = std::fs::metadata(input)
        .map_err(|source| Error::Io {
            what: input.display().to_string(),
            source,
        })?
        .len();
    let tmp = tempfile::tempdir().map_err(|source| Error::Io {
        what: "a temporary folder".into(),
        source,
    })?;
    let mut points = Vec::new();
    let mut raw8 = 0;
    for &space in spaces {
        for &n in components {
            progress(&format!("{space:?} space, {n} components"));
            let out = tmp.path().join(format!("{space:?}-{n}.fbtf"));
            let opts = Options::default()
                .with_components(n)
                .with_space(space)
                .with_render_layers_only(o.render_layers_only);
            let t = Instant::now();
            let cast = o.vdim_cast && space == Space::Flat;
            let rep = match fbtf_compress::compress_file(
                input,
                &out,
                &opts.clone().with_vdim_cast(cast),
                |_| {},
                &|_, _, _| {},
            ) {
                // the cast does not apply to this file (no mesostructure, or offsets it does
                // not reproduce): the offsets stay stored
                Err(fbtf_compress::Error::Options(why)) if cast => {
                    progress(&format!("offsets stored: {why}"));
                    fbtf_compress::compress_file(input, &out, &opts, |_| {}, &|_, _, _| {})?
                }
                r => r?,
            };
            let secs = t.elapsed().as_secs_f64();
            raw8 = rep.raw8_classic_bytes;
            let rec: Reconstruction = reconstruction(reference, &Classic::open(&out)?, &quiet)?;
            points.push(Point {
                family: Family::Global,
                clusters: None,
                space,
                components: rep.components.clone(),
                vdim: if rep.vdim_cast.is_empty() {
                    "stored"
                } else {
                    "cast"
                },
                render_layers_only: o.render_layers_only,
                bytes: rep.output_bytes,
                factor_bytes: rep.factor_bytes,
                vdim_bytes: rep.vdim_bytes,
                mask_bytes: rep.mask_bytes,
                ratio_raw8: rep.ratio_raw8(),
                mean: rec.samples.mean,
                p95: rec.samples.p95,
                compress_seconds: secs,
            });
            let _ = std::fs::remove_file(&out);
        }
    }
    if o.families.contains(&Family::LocalPca) {
        let carrier = tmp.path().join("carrier.fbtf");
        progress("local PCA: the VDIM, masks and other layers (a first-family file, zero factors)");
        let c = local_pca::write_carrier(input, &carrier, Options::default().zstd_level)?;
        raw8 = c.raw8_classic_bytes;
        let cr = crate::source::open_fbtf(&carrier)?;
        let r = crate::source::open_fbtf(input)?;
        let encoding = cr.meta().samples.encoding;
        let m = cr.meta();
        let size = (m.reference.width as usize, m.reference.height as usize);
        for &k in &o.clusters {
            for &n in o.local_components.as_ref().unwrap_or(components) {
                progress(&format!("local PCA, {k} clusters, {n} components"));
                let t = Instant::now();
                let opts = LocalPcaOptions::default()
                    .with_clusters(k)
                    .with_components(n)
                    .with_reassignments(o.reassignments);
                let fit = local_pca::fit(&r, &opts, &|what, done, total| {
                    if done == 0 || done == total {
                        progress(&format!("  {what} {done}/{total}"));
                    }
                })?;
                let (_, stored) = fit.encode(r.meta(), Options::default().zstd_level)?;
                let secs = t.elapsed().as_secs_f64();
                let dec = fit.decoder();
                let e = |err: fbtf::Error| Error::in_file(&carrier, err);
                let read_view = |v: usize| -> Result<Vec<Vec<f32>>, Error> {
                    let view = cr.classic_view(v as u64, 0).map_err(e)?;
                    Ok(dec
                        .view_linear(v, encoding)
                        .par_iter()
                        .map(|f| view.rebuild(f))
                        .collect())
                };
                let rec = reconstruction_of(
                    reference,
                    &Rebuilt {
                        views: m.views.directions.clone(),
                        lights: m.lights.directions.clone(),
                        size,
                        read_view: &read_view,
                    },
                    &|_, _| {},
                )?;
                let bytes = c.output_bytes - c.factor_bytes + stored.in_file;
                points.push(Point {
                    family: Family::LocalPca,
                    clusters: Some(k),
                    space: Space::Flat,
                    components: fit.model.components.clone(),
                    vdim: "stored",
                    render_layers_only: false,
                    bytes,
                    factor_bytes: stored.total(),
                    vdim_bytes: c.vdim_bytes,
                    mask_bytes: c.mask_bytes,
                    ratio_raw8: raw8 as f64 / bytes.max(1) as f64,
                    mean: rec.samples.mean,
                    p95: rec.samples.p95,
                    compress_seconds: secs,
                });
            }
        }
        drop(cr);
        let _ = std::fs::remove_file(&carrier);
    }
    let targets = targets(&points, base.samples.mean);
    Ok(RateDistortion {
        lossless_bytes,
        lossless_mean: base.samples.mean,
        lossless_p95: base.samples.p95,
        raw8_bytes: raw8,
        points,
        targets,
    })
}

fn targets(points: &[Point], lossless_mean: f64) -> Targets {
    let classic32 = points.iter().find(|p| {
        p.family == Family::Global && p.space == Space::Classic && p.components.first() == Some(&32)
    });
    let flat = || {
        points
            .iter()
            .filter(|p| p.family == Family::Global && p.space == Space::Flat)
    };
    let flat_at = classic32.and_then(|c| {
        flat()
            .filter(|p| p.mean <= c.mean)
            .map(|p| p.bytes)
            .min()
            .map(|b| b as f64 / c.bytes as f64)
    });
    let within = flat()
        .filter(|p| p.mean <= lossless_mean + 1.0)
        .map(|p| p.ratio_raw8)
        .fold(None, |acc: Option<f64>, r| {
            Some(acc.map_or(r, |a| a.max(r)))
        });
    Targets {
        classic32_mean: classic32.map(|c| c.mean),
        classic32_bytes: classic32.map(|c| c.bytes),
        flat_over_classic_at_equal_error: flat_at,
        ratio_within_1_of_lossless: within,
    }
}

impl RateDistortion {
    /// The table as text.
    pub fn to_text(&self) -> String {
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        let mut s = format!(
            "lossless: {:.2} MiB, mean ΔE76 {:.3} (p95 {:.3}) against the reference; 8-bit raw \
             classic {:.1} MiB\n\n",
            mib(self.lossless_bytes),
            self.lossless_mean,
            self.lossless_p95,
            mib(self.raw8_bytes)
        );
        s += "| family | space | components (Y, Co, Cg) | offsets | layers | file MiB | factors | VDIM | masks | ratio | mean ΔE76 | p95 | s |\n";
        s += "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
        for p in &self.points {
            let family = match p.clusters {
                Some(k) => format!("{}, {k} clusters", p.family.name()),
                None => p.family.name().to_string(),
            };
            s += &format!(
                "| {family} | {:?} | {:?} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1}:1 | {:.3} | {:.2} | {:.1} |\n",
                p.space,
                p.components,
                p.vdim,
                if p.render_layers_only {
                    "render"
                } else {
                    "all"
                },
                mib(p.bytes),
                mib(p.factor_bytes),
                mib(p.vdim_bytes),
                mib(p.mask_bytes),
                p.ratio_raw8,
                p.mean,
                p.p95,
                p.compress_seconds
            );
        }
        let t = &self.targets;
        s += &format!(
            "\nflat bytes at classic-32's error (mean {}): {} of classic's (target <= 0.5)\n",
            t.classic32_mean
                .map_or("not measured".into(), |m| format!("{m:.3}")),
            t.flat_over_classic_at_equal_error
                .map_or("no flat file reaches it".into(), |r| format!("{r:.2}"))
        );
        s += &format!(
            "best ratio within 1.0 of the lossless error ({:.3}): {} (target >= 100:1)\n",
            self.lossless_mean + 1.0,
            t.ratio_within_1_of_lossless
                .map_or("no flat file within it".into(), |r| format!("{r:.1}:1"))
        );
        s
    }

    /// Mean ΔE (solid) and p95 (dotted) against MiB, one colour per space.
    pub fn plot(&self, title: &str) -> LinePlot {
        let mut p = LinePlot::new(
            format!("RATE DISTORTION {}", title.to_uppercase()),
            "FILE SIZE (MIB)",
            "DELTA E76",
        );
        // One curve per (family, space, clusters), in the order the points were measured.
        let mut curves: Vec<(Family, Space, Option<usize>)> = Vec::new();
        for q in &self.points {
            if !curves.contains(&(q.family, q.space, q.clusters)) {
                curves.push((q.family, q.space, q.clusters));
            }
        }
        for (k, (family, space, clusters)) in curves.into_iter().enumerate() {
            let pts: Vec<&Point> = self
                .points
                .iter()
                .filter(|q| q.family == family && q.space == space && q.clusters == clusters)
                .collect();
            let k = if k >= 2 { k + 1 } else { k };
            let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
            let several = self.points.iter().any(|q| q.family != Family::Global);
            let name = match clusters {
                Some(c) => format!("LOCAL PCA K{c}"),
                None if several => format!("GLOBAL {space:?}").to_uppercase(),
                None => format!("{space:?}").to_uppercase(),
            };
            p.series.push(Series::new(
                format!("{name} MEAN"),
                palette(k),
                pts.iter().map(|q| (mib(q.bytes), q.mean)).collect(),
            ));
            p.series.push(
                Series::new(
                    format!("{name} P95"),
                    palette(k),
                    pts.iter().map(|q| (mib(q.bytes), q.p95)).collect(),
                )
                .dotted(),
            );
        }
        p.series.push(
            Series::new(
                "LOSSLESS MEAN",
                palette(2),
                vec![
                    (0.0, self.lossless_mean),
                    (
                        self.points
                            .iter()
                            .map(|q| q.bytes as f64 / (1024.0 * 1024.0))
                            .fold(0.0, f64::max),
                        self.lossless_mean,
                    ),
                ],
            )
            .dotted(),
        );
        p
    }
}
