//! `fbtf compress`: a Flat-BTF to its factorized form (spec §9.11, annex FZ).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use fbtf::factor::FactorTransfer;
use fbtf_analyze::reconstruction::reconstruction;
use fbtf_analyze::source::Classic;
use fbtf_compress::Options;

use crate::CliResult;

/// Arguments of `fbtf compress`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf compress corduroy.fbtf -o corduroy-c16.fbtf\n  \
  fbtf compress corduroy.fbtf -o corduroy-c32.fbtf --components 32 --chroma-components 8 --json\n  \
  fbtf compress corduroy.fbtf -o corduroy-small.fbtf --components 64 --max-error 3\n  \
  fbtf compress tricot.fbtf -o tricot-cast.fbtf --components 32 --vdim cast --render-layers-only\n\n\
The reflectance of every level becomes angular and spatial factors per channel of YCoCg (masked\n\
alternating least squares: undefined samples are not fitted); masks, VDIM (offsets as f16),\n\
mesostructure and other layers are kept, except vdim_grid (unless --keep-vdim-grid). The output\n\
declares version 1.1; a 1.0 reader refuses it (FB4004).\n\n\
Cast shadows (--shadows auto, the default): in flat space a texel is one surface point, so the\n\
lights that reach it do not depend on the view. Where some light leaves some texel unlit (in\n\
more than 1 in 10 of its views), the output stores that map (factor_visibility, version 1.4; a\n\
reader of a lower version refuses it, FB4004), the factors model the unshadowed reflectance and\n\
decoding multiplies the shadows back in. A file without such shadows is written as before.\n\n\
With --vdim cast the offsets are left out and every reader casts them (spec §9.12, annex VC):\n\
from the heightfield (vdim_cast, version 1.2) or, for a mesh that folds over and no heightfield\n\
of its own, from the tile mesh (vdim_cast_mesh, version 1.3); a reader of a lower version\n\
refuses the file (FB4004). The cast is first checked against the stored offsets; a file without\n\
a mesostructure, or whose offsets the cast does not reproduce, is refused.\n\n\
Unless --no-check, the rebuilt classic images of the output are compared with those of\n\
the input (mean and 95th percentile ΔE76).\n\n\
Each angular and each spatial factor is rounded to a power-of-two step (--quantization,\n\
default 0.02: each rounding adds at most 2 % of the fit's residual variance); at 256² this\n\
halves the factors' stored size, so twice the components fit in the same bytes.")]
pub struct Args {
    /// The .fbtf file (stored or factorized reflectance).
    input: PathBuf,
    /// The output file.
    #[arg(short, long)]
    output: PathBuf,
    /// Components of the luminance channel (of every channel for non-RGB files), 1 to 256.
    #[arg(long, default_value_t = 16)]
    components: usize,
    /// Components of each chroma channel (default: a quarter of --components, at least 2).
    #[arg(long)]
    chroma_components: Option<usize>,
    /// Alternations of the least-squares solves.
    #[arg(long, default_value_t = 6)]
    iterations: usize,
    /// Fit display-encoded values (srgb, the default) or linear values (linear).
    #[arg(long, default_value = "srgb")]
    transfer: String,
    /// Factorize the Flat-BTF (flat, the default) or the classic BTF rebuilt through its VDIM
    /// (classic: the comparison of the thesis's claim; the output has an identity VDIM).
    #[arg(long, default_value = "flat")]
    space: String,
    /// Leave out the mesostructure and geometry images (layers a BTF renderer does not read).
    #[arg(long)]
    render_layers_only: bool,
    /// Keep vdim_grid, the VDIM on a view grid for interpolation between views (spec §9.4). Left
    /// out by default: as f32 it outweighs every other layer of a compressed file together.
    #[arg(long)]
    keep_vdim_grid: bool,
    /// Fit the fill of undefined samples too (by default only defined samples are fitted).
    #[arg(long)]
    fit_fill: bool,
    /// The fewest luminance components (up to --components) whose rebuilt classic images are
    /// within this mean ΔE76 of the input's: one fit at --components, then its truncations
    /// measured by bisection. If even --components does not reach it, nothing is written.
    #[arg(long, value_name = "DELTA_E")]
    max_error: Option<f64>,
    /// The VDIM offsets: stored (the default) or cast (left out; every reader casts them from
    /// meso_height or, for a mesh that folds over, from the tile mesh, spec §9.12).
    #[arg(long, default_value = "stored", value_name = "stored|cast")]
    vdim: String,
    /// factor_visibility (annex FZ.1.7, version 1.4; flat space only): which lights reach each
    /// flat texel, found from the samples (a light reaches a texel when 9 in 10 of its views
    /// show it lit),
    /// so that the factors model the unshadowed reflectance and decoding multiplies the cast
    /// shadows back in. auto: stored where the samples show a shadow; on: always; off: never.
    #[arg(long, default_value = "auto", value_name = "auto|on|off")]
    shadows: String,
    /// Round each angular and each spatial factor to a power-of-two step whose noise adds at
    /// most this fraction of the fit's residual variance, split over the components (annex
    /// FZ.5): the low bits it clears cost little after shuffle and zstd. 0 keeps the nearest
    /// f16.
    #[arg(long, default_value_t = fbtf_compress::DEFAULT_QUANTIZATION, value_name = "FRACTION")]
    quantization: f64,
    /// zstd level of the factor arrays, 1 to 22 (higher: smaller and slower to write; reading
    /// speed barely changes). The mask, vdim_ref and mesostructure are written at level 19.
    #[arg(long, default_value_t = fbtf_compress::DEFAULT_ZSTD_LEVEL, value_name = "LEVEL")]
    zstd_level: i32,
    /// Do not compare the output's rebuilt classic images with the input's.
    #[arg(long)]
    no_check: bool,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult {
    let transfer = match args.transfer.as_str() {
        "srgb" => FactorTransfer::Srgb,
        "linear" => FactorTransfer::Linear,
        t => return Err(format!("--transfer {t:?}: expected srgb or linear").into()),
    };
    let space = match args.space.as_str() {
        "flat" => fbtf_compress::Space::Flat,
        "classic" => fbtf_compress::Space::Classic,
        s => return Err(format!("--space {s:?}: expected flat or classic").into()),
    };
    let vdim_cast = match args.vdim.as_str() {
        "stored" => false,
        "cast" => true,
        v => return Err(format!("--vdim {v:?}: expected stored or cast").into()),
    };
    if vdim_cast && space == fbtf_compress::Space::Classic {
        return Err(
            "--vdim cast with --space classic: a classic-space file has an identity VDIM \
                    and nothing to cast"
                .into(),
        );
    }
    let shadows: fbtf_compress::Shadows =
        args.shadows.parse().map_err(|e| format!("--shadows {e}"))?;
    if shadows == fbtf_compress::Shadows::On && space == fbtf_compress::Space::Classic {
        return Err(
            "--shadows on with --space classic: in classic space a texel shows other \
                    surface points from each view, so its shadows are not one map per light"
                .into(),
        );
    }
    let opts = Options::default()
        .with_quantization(args.quantization)
        .with_shadows_mode(shadows)
        .with_vdim_cast(vdim_cast)
        .with_space(space)
        .with_components(args.components)
        .with_chroma_components(args.chroma_components)
        .with_iterations(args.iterations)
        .with_transfer(transfer)
        .with_fit_fill(args.fit_fill)
        .with_render_layers_only(args.render_layers_only)
        .with_keep_vdim_grid(args.keep_vdim_grid)
        .with_zstd_level(args.zstd_level);
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let quiet = args.json;
    let progress = move |stage: &str, done: usize, all: usize| {
        if !quiet {
            eprint!("\r  {stage:<18} {done:>4}/{all:<4}");
            if done == all {
                eprintln!();
            }
        }
    };
    if let Some(target) = args.max_error {
        return max_error(&args, &opts, target, command, &progress);
    }
    let report = fbtf_compress::compress_file(
        &args.input,
        &args.output,
        &opts,
        |m| m.provenance.command = command,
        &progress,
    )?;
    let check = if args.no_check {
        None
    } else {
        let t = Instant::now();
        let a = Classic::open(&args.input)?;
        let b = Classic::open(&args.output)?;
        let rec = reconstruction(&a, &b, &|_, _| {})?;
        Some((rec, t.elapsed().as_secs_f64()))
    };
    if args.json {
        let mut v = serde_json::to_value(&report)?;
        v["ratio_raw8"] = serde_json::json!(report.ratio_raw8());
        v["ratio_input"] =
            serde_json::json!(report.input_bytes as f64 / report.output_bytes.max(1) as f64);
        if let Some((rec, secs)) = &check {
            v["delta_e_vs_input"] = serde_json::json!({
                "mean": rec.samples.mean,
                "p95": rec.samples.p95,
                "max": rec.samples.max,
                "seconds": secs,
            });
        }
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        outln!(
            "{} -> {}: {:.2} MiB -> {:.2} MiB ({:.1}:1 against the 8-bit raw classic BTF, \
             {:.1}:1 against the input)",
            args.input.display(),
            args.output.display(),
            mib(report.input_bytes),
            mib(report.output_bytes),
            report.ratio_raw8(),
            report.input_bytes as f64 / report.output_bytes.max(1) as f64
        );
        outln!(
            "  components {:?}; stored: factors {:.2} MiB, VDIM {:.2} MiB, masks {:.2} MiB, \
             other {:.2} MiB",
            report.components,
            mib(report.factor_bytes),
            mib(report.vdim_bytes),
            mib(report.mask_bytes),
            mib(report.other_bytes)
        );
        let rms: Vec<String> = report.rms.iter().map(|r| format!("{r:.4}")).collect();
        outln!(
            "  fit residual (RMS over defined samples, per YCoCg channel): {}",
            rms.join(", ")
        );
        outln!(
            "  read {:.1} s, fit {:.1} s, write {:.1} s",
            report.seconds.read,
            report.seconds.fit,
            report.seconds.write
        );
        for c in &report.vdim_cast {
            outln!(
                "  vdim_offset@{} cast ({} rays per axis, {}): {:.2} MiB left out; against the \
                 stored offsets mean {:.4}, max {:.4} flat texels, {} of {} components beyond \
                 half a grid step ({:.1} s)",
                c.level,
                c.rays,
                c.flat_map,
                mib(c.stored_bytes),
                c.mean_difference,
                c.max_difference,
                c.beyond_half_step,
                c.components,
                c.seconds
            );
        }
        if let Some((rec, secs)) = &check {
            outln!(
                "  rebuilt classic images vs the input's: mean ΔE76 {:.3}, 95th percentile {:.3}, \
                 max {:.1} ({:.1} s)",
                rec.samples.mean,
                rec.samples.p95,
                rec.samples.max,
                secs
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `--max-error`: one fit at `--components`, then the fewest components whose truncation's
/// rebuilt classic images are within `target` mean ΔE76 of the input's.
fn max_error(
    args: &Args,
    opts: &Options,
    target: f64,
    command: String,
    progress: &(dyn Fn(&str, usize, usize) + Sync),
) -> CliResult {
    if !(target.is_finite() && target > 0.0) {
        return Err(format!("--max-error {target}: expected a positive ΔE76").into());
    }
    let r = fbtf::Reader::open(&args.input)?;
    let mut f = fbtf_compress::factorize(&r, opts, progress)?;
    if opts.vdim_cast {
        f.vdim_cast = fbtf_compress::cast::check_cast(&r)?;
    }
    let reference = Classic::open(&args.input)?;
    let dir = args
        .output
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let channels = r.meta().samples.channels.len();
    let fitted = f.model.components.clone();
    let comps_for = |k: usize| -> Vec<usize> {
        opts.clone()
            .with_components(k)
            .components_for(channels)
            .iter()
            .zip(&fitted)
            .map(|(&a, &b)| a.min(b))
            .collect()
    };
    let mut tried: Vec<(usize, f64)> = Vec::new();
    let mut eval = |k: usize| -> Result<(f64, tempfile::TempPath), Box<dyn std::error::Error>> {
        let t = f.truncated(&comps_for(k))?;
        let tmp = tempfile::Builder::new()
            .prefix(".fbtf-max-error-")
            .suffix(".fbtf")
            .tempfile_in(dir)?
            .into_temp_path();
        let mut meta = fbtf_compress::output_meta(&r, &t);
        meta.provenance.command = command.clone();
        let mut w = fbtf::Writer::create_with(&tmp, meta, fbtf::WriterOptions::default())?;
        fbtf_compress::write_factorized(&r, &t, &mut w, opts.zstd_level)?;
        w.finish()?;
        let rec = reconstruction(&reference, &Classic::open(&tmp)?, &|_, _| {})?;
        progress("measuring", k, fitted[0]);
        tried.push((k, rec.samples.mean));
        Ok((rec.samples.mean, tmp))
    };
    let top = fitted[0];
    let (e_top, tmp_top) = eval(top)?;
    if e_top > target {
        return Err(format!(
            "--max-error {target}: not reached with {top} components (mean ΔE76 {e_top:.3} \
             against the input's rebuilt images); nothing written; allow more with --components"
        )
        .into());
    }
    let (mut lo, mut hi) = (1usize, top);
    let mut best = (top, e_top, tmp_top);
    while lo < hi {
        let mid = (lo + hi) / 2;
        let (e, tmp) = eval(mid)?;
        if e <= target {
            hi = mid;
            best = (mid, e, tmp);
        } else {
            lo = mid + 1;
        }
    }
    let (k, e, tmp) = best;
    tmp.persist(&args.output)
        .map_err(|e| format!("{}: {e}", args.output.display()))?;
    let bytes = std::fs::metadata(&args.output)?.len();
    let ratio = fbtf_compress::raw8_classic_bytes(r.meta()) as f64 / bytes.max(1) as f64;
    if args.json {
        let v = serde_json::json!({
            "components": comps_for(k),
            "output_bytes": bytes,
            "ratio_raw8": ratio,
            "max_error": target,
            "delta_e_vs_input": {"mean": e},
            "tried": tried.iter().map(|(k, e)| serde_json::json!({"components": k, "mean": e})).collect::<Vec<_>>(),
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let tried: Vec<String> = tried.iter().map(|(k, e)| format!("{k}: {e:.3}")).collect();
        outln!(
            "{} -> {}: components {:?} (the fewest within mean ΔE76 {target} of the input's \
             rebuilt images: {e:.3}), {:.2} MiB, {ratio:.1}:1 against the 8-bit raw classic BTF\n  \
             tried (luminance components: mean ΔE76): {}",
            args.input.display(),
            args.output.display(),
            comps_for(k),
            bytes as f64 / (1024.0 * 1024.0),
            tried.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
