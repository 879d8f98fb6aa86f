//! `fbtf analyze`: the thesis's coherence and error tables, ABRDF images, ambient occlusion and
//! the VDIM-grid sampling experiment, each with a human summary and `--json`.

use clap::{Args as ClapArgs, Subcommand};

use crate::CliResult;

mod abrdf;
mod ao;
mod coherence;
mod rate_distortion;
mod reconstruction;
mod report;
mod storage;
mod vdim_sampling;

/// Analyse a BTF or Flat-BTF.
#[derive(ClapArgs)]
#[command(after_help = "Examples:\n  \
  fbtf analyze coherence tricot/tricot.fbtf\n  \
  fbtf analyze coherence tricot/tricot.fbtf --classic tricot/classic --json\n  \
  fbtf analyze reconstruction tricot/tricot.fbtf --classic tricot/classic\n  \
  fbtf analyze abrdf tricot/tricot.fbtf --texel 12,40 -o abrdf.png\n  \
  fbtf analyze ao tricot/tricot.fbtf -o ao/\n  \
  fbtf analyze vdim-sampling --material tricot --grid 8x32 --grid 16x16\n  \
  fbtf analyze rate-distortion bouton/bouton.fbtf --plot rd.png\n  \
  fbtf analyze report --size 64")]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Appearance coherence across views: classic BTF vs Flat-BTF, filled and ignored (Table 7.1).
    Coherence(coherence::Args),
    /// Error of the classic images rebuilt through the VDIM against reference images (Table 7.3).
    Reconstruction(reconstruction::Args),
    /// A texel's ABRDF as spiral-ordered images, classic and flat side by side, with PNG/JPEG sizes.
    Abrdf(abrdf::Args),
    /// Stored size of the whole material: classic BTF vs Flat-BTF (+ VDIM + masks), same codecs.
    Storage(storage::Args),
    /// Ambient-occlusion estimate per view (thesis eq. 4.3), as PNGs.
    Ao(ao::Args),
    /// Interpolated (VDIM grid, eq. 8.2) vs ray-cast indirection over random views (Fig. 8.4).
    VdimSampling(vdim_sampling::Args),
    /// The thesis's tables on the four synthetic materials, ours beside theirs, and its claims.
    Report(report::Args),
    /// Stored bytes against the error of the rebuilt classic images, flat vs classic space.
    RateDistortion(rate_distortion::Args),
}

pub fn run(a: Args) -> CliResult {
    match a.command {
        Command::Coherence(a) => coherence::run(a),
        Command::Abrdf(a) => abrdf::run(a),
        Command::Report(a) => report::run(a),
        Command::Storage(a) => storage::run(a),
        Command::Reconstruction(a) => reconstruction::run(a),
        Command::Ao(a) => ao::run(a),
        Command::VdimSampling(a) => vdim_sampling::run(a),
        Command::RateDistortion(a) => rate_distortion::run(a),
    }
}

/// Progress on stderr (every tenth of the views), silent with `--json` or when `quiet`.
pub fn progress(stage: &'static str, quiet: bool) -> impl Fn(usize, usize) + Sync {
    move |done: usize, total: usize| {
        if quiet || total == 0 {
            return;
        }
        if done == 0 {
            eprintln!("  {stage}: 0/{total} views");
        } else if done == total || done * 10 / total != (done - 1) * 10 / total {
            eprintln!("  {stage}: {done}/{total} views");
        }
    }
}

/// The reference classic images: `--classic`, or the `classic/` folder beside the file (the
/// layout `fbtf synth` writes), said on stderr unless `quiet`.
pub fn reference_path(
    file: &std::path::Path,
    classic: Option<&std::path::Path>,
    quiet: bool,
) -> Result<std::path::PathBuf, String> {
    if let Some(p) = classic {
        return Ok(p.to_path_buf());
    }
    let beside = file
        .parent()
        .map(|d| d.join("classic"))
        .filter(|d| d.is_dir())
        .ok_or_else(|| {
            format!(
                "{}: name the reference classic images with --classic (no classic/ folder beside \
                 the file)",
                file.display()
            )
        })?;
    if !quiet {
        eprintln!("  reference: {} (beside the file)", beside.display());
    }
    Ok(beside)
}
