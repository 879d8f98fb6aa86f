//! `fbtf analyze`: the thesis's coherence and error tables, ABRDF images, ambient occlusion and
//! the VDIM-grid sampling experiment, each with a human summary and `--json`.

use clap::{Args as ClapArgs, Subcommand};

use crate::CliResult;

mod ao;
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
  fbtf analyze report --size 64")]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Ambient-occlusion estimate per view (thesis eq. 4.3), as PNGs.
    Ao(ao::Args),
    /// Interpolated (VDIM grid, eq. 8.2) vs ray-cast indirection over random views (Fig. 8.4).
    VdimSampling(vdim_sampling::Args),
}

pub fn run(a: Args) -> CliResult {
    match a.command {
        Command::Ao(a) => ao::run(a),
        Command::VdimSampling(a) => vdim_sampling::run(a),
    }
}
