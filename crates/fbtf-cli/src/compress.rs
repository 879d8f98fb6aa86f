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
  fbtf compress corduroy.fbtf -o corduroy-c32.fbtf --components 32 --chroma-components 8 --json\n\n\
The reflectance of every level becomes angular and spatial factors per channel of YCoCg (masked\n\
alternating least squares: undefined samples are not fitted); masks, VDIM (offsets as f16),\n\
mesostructure and other layers are kept. The output declares version 1.1; a 1.0 reader refuses it\n\
(FB4004). Unless --no-check, the rebuilt classic images of the output are compared with those of\n\
the input (mean and 95th percentile ΔE76).")]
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
    /// Fit the fill of undefined samples too (by default only defined samples are fitted).
    #[arg(long)]
    fit_fill: bool,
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
    let opts = Options::default()
        .with_space(space)
        .with_components(args.components)
        .with_chroma_components(args.chroma_components)
        .with_iterations(args.iterations)
        .with_transfer(transfer)
        .with_fit_fill(args.fit_fill)
        .with_render_layers_only(args.render_layers_only);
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
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
        println!(
            "{} -> {}: {:.2} MiB -> {:.2} MiB ({:.1}:1 against the 8-bit raw classic BTF, \
             {:.1}:1 against the input)",
            args.input.display(),
            args.output.display(),
            mib(report.input_bytes),
            mib(report.output_bytes),
            report.ratio_raw8(),
            report.input_bytes as f64 / report.output_bytes.max(1) as f64
        );
        println!(
            "  components {:?}; stored: factors {:.2} MiB, VDIM {:.2} MiB, masks {:.2} MiB, \
             other {:.2} MiB",
            report.components,
            mib(report.factor_bytes),
            mib(report.vdim_bytes),
            mib(report.mask_bytes),
            mib(report.other_bytes)
        );
        let rms: Vec<String> = report.rms.iter().map(|r| format!("{r:.4}")).collect();
        println!(
            "  fit residual (RMS over defined samples, per YCoCg channel): {}",
            rms.join(", ")
        );
        println!(
            "  read {:.1} s, fit {:.1} s, write {:.1} s",
            report.seconds.read, report.seconds.fit, report.seconds.write
        );
        if let Some((rec, secs)) = &check {
            println!(
                "  rebuilt classic images vs the input's: mean ΔE76 {:.3}, 95th percentile {:.3}, \
                 max {:.1} ({:.1} s)",
                rec.samples.mean, rec.samples.p95, rec.samples.max, secs
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
