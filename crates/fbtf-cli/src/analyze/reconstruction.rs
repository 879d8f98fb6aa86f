//! `fbtf analyze reconstruction`: Table 7.3.

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::reconstruction::reconstruction;
use fbtf_analyze::source::{Classic, open_fbtf};

use super::progress;
use crate::CliResult;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze reconstruction tricot/tricot.fbtf --classic tricot/classic\n  \
  fbtf analyze reconstruction corduroy.fbtf --classic UBO_CORDUROY256.zip --json\n\n\
Every classic image rebuilt from the Flat-BTF through its VDIM (eq. 5.1, bilinear) is compared\n\
with the reference image of the same directions, texel by texel, in CIE76 delta E. 'per image'\n\
are statistics of the per-image mean errors (how the thesis's Table 7.3 reads); 'samples' are\n\
over every texel of every image. Without --classic, a classic/ folder beside the file (the\n\
layout 'fbtf synth' writes) is used.")]
pub struct Args {
    /// The .fbtf file
    file: PathBuf,
    /// The reference classic BTF (folder, zip or manifest)
    #[arg(long)]
    classic: Option<PathBuf>,
    /// Print one JSON object on stdout
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> CliResult {
    let t0 = std::time::Instant::now();
    let reference_path = super::reference_path(&a.file, a.classic.as_deref(), a.json)?;
    let reference = Classic::open(&reference_path)?;
    let rebuilt = Classic::rebuilt(open_fbtf(&a.file)?, &a.file)?;
    let r = reconstruction(&reference, &rebuilt, &progress("reconstruction", a.json))?;
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        let mut j = serde_json::to_value(&r)?;
        j["file"] = serde_json::json!(a.file);
        j["reference"] = serde_json::json!(reference.describe());
        j["seconds"] = serde_json::json!(secs);
        j["unit"] = serde_json::json!("CIE76 delta E");
        outln!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        outln!(
            "reconstruction of {} against {} (CIE76 delta E):",
            a.file.display(),
            reference.describe()
        );
        let p = &r.per_image;
        outln!(
            "  per image ({} images): mean {:.3}, max {:.3}, variance {:.3}",
            p.images,
            p.mean,
            p.max,
            p.variance
        );
        let s = &r.samples;
        outln!(
            "  samples ({}): mean {:.3}, max {:.2}, variance {:.2}, median {:.2}, p95 {:.2}, p99 {:.2}",
            s.count,
            s.mean,
            s.max,
            s.variance,
            s.p50,
            s.p95,
            s.p99
        );
        let per: Vec<String> = r
            .per_theta
            .iter()
            .map(|(t, m)| format!("{t}°: {m:.2}"))
            .collect();
        outln!("  mean per view elevation: {}", per.join(", "));
        outln!("  in {secs:.1} s");
    }
    Ok(ExitCode::SUCCESS)
}
