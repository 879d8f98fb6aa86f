//! `fbtf analyze storage`: the whole material on disk, classic BTF vs Flat-BTF, through the same
//! codecs and chunk grid.

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::source::{Classic, Flat, open_fbtf};
use fbtf_analyze::storage::storage;

use super::progress;
use crate::CliResult;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze storage tricot/tricot.fbtf --classic tricot/classic\n  \
  fbtf analyze storage corduroy.fbtf --json\n\n\
The classic BTF (the --classic images, or the images rebuilt through the VDIM) is stored as a\n\
.fbtf reflectance array with the Flat-BTF's sample encoding, chunk shape and codecs in a\n\
temporary file, and its stored size compared with the Flat-BTF's reflectance + VDIM + masks.")]
pub struct Args {
    /// The .fbtf file
    file: PathBuf,
    /// The original classic BTF (folder, zip or manifest) instead of the one rebuilt through the VDIM
    #[arg(long)]
    classic: Option<PathBuf>,
    /// Print one JSON object on stdout
    #[arg(long)]
    json: bool,
}

fn mib(b: u64) -> f64 {
    b as f64 / (1u64 << 20) as f64
}

pub fn run(a: Args) -> CliResult {
    let t0 = std::time::Instant::now();
    let flat = Flat::open(&a.file)?;
    let classic = match &a.classic {
        Some(p) => Classic::open(p)?,
        None => Classic::rebuilt(open_fbtf(&a.file)?, &a.file)?,
    };
    let s = storage(&classic, &flat, &progress("storage", a.json))?;
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        let mut j = serde_json::to_value(&s)?;
        j["file"] = serde_json::json!(a.file);
        j["classic_source"] = serde_json::json!(classic.describe());
        j["seconds"] = serde_json::json!(secs);
        outln!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        outln!(
            "storage of {} (chunks {:?}, codecs {}), raw reflectance {:.2} MiB:",
            a.file.display(),
            s.chunks,
            s.codecs.join("+"),
            mib(s.raw_reflectance)
        );
        outln!(
            "  classic BTF ({}): {:.2} MiB",
            classic.describe(),
            mib(s.classic_reflectance)
        );
        outln!(
            "  Flat-BTF: reflectance {:.2} MiB + VDIM {:.2} MiB + masks {:.3} MiB = {:.2} MiB",
            mib(s.flat_reflectance),
            mib(s.flat_vdim),
            mib(s.flat_masks),
            mib(s.flat_total)
        );
        outln!(
            "  Flat-BTF / classic: {:.3} ({:.1}% smaller) in {secs:.1} s",
            s.ratio,
            100.0 * (1.0 - s.ratio)
        );
    }
    Ok(ExitCode::SUCCESS)
}
