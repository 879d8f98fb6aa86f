//! `fbtf analyze coherence`: Table 7.1 and the variance images of Fig. 7.2.

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::coherence::{classic_variances, coherence, write_sigma_png};
use fbtf_analyze::source::{Classic, Flat, is_fbtf};

use super::progress;
use crate::CliResult;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze coherence tricot/tricot.fbtf\n  \
  fbtf analyze coherence tricot/tricot.fbtf --classic tricot/classic --images tricot/coherence\n  \
  fbtf analyze coherence corduroy.zip --json\n\n\
Per texel t and view k, the colours of t over all lights in CIE Lab form a vector; sigma(t) is the\n\
root mean square Lab distance (CIE76, averaged over lights) of these vectors from their mean over\n\
the views. The mean and max of sigma over texels are given for the classic BTF, for the Flat-BTF\n\
as stored (undefined samples filled) and with undefined samples ignored (masks). The exact\n\
formula and where the thesis is ambiguous: the fbtf_analyze::coherence documentation.")]
pub struct Args {
    /// A .fbtf file (Flat-BTF; its classic side is rebuilt through the VDIM unless --classic is
    /// given), or a classic BTF folder/zip/manifest alone
    file: PathBuf,
    /// The original classic BTF (folder, zip or manifest) to use instead of the rebuilt one
    #[arg(long)]
    classic: Option<PathBuf>,
    /// Write the per-texel sigma images (Fig. 7.2) into this folder
    #[arg(long, value_name = "DIR")]
    images: Option<PathBuf>,
    /// Print one JSON object on stdout
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> CliResult {
    let t0 = std::time::Instant::now();
    if !is_fbtf(&a.file) {
        if a.classic.is_some() {
            return Err("--classic goes with a .fbtf file".into());
        }
        return classic_only(&a, t0);
    }
    let flat = Flat::open(&a.file)?;
    let classic = match &a.classic {
        Some(p) => Classic::open(p)?,
        None => Classic::rebuilt(fbtf_analyze::source::open_fbtf(&a.file)?, &a.file)?,
    };
    let (c, maps) = coherence(&classic, &flat, &progress("coherence", a.json))?;
    let images = match &a.images {
        Some(dir) => maps.write_pngs(dir)?,
        None => Vec::new(),
    };
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        let mut j = serde_json::to_value(&c)?;
        j["file"] = serde_json::json!(a.file);
        j["images"] = serde_json::json!(images);
        j["seconds"] = serde_json::json!(secs);
        j["unit"] =
            serde_json::json!("CIE76 delta E (sigma); *_variance fields in delta E squared");
        outln!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        outln!(
            "coherence of {} ({} views x {} lights), sigma in CIE76 delta E:",
            a.file.display(),
            c.views,
            c.lights
        );
        outln!("  classic: {}", c.classic_source);
        outln!("  {:<22} {:>8} {:>8} {:>10}", "", "mean", "max", "texels");
        for (name, f) in [
            ("classic BTF", &c.classic),
            ("Flat-BTF, filled", &c.flat_filled),
            ("Flat-BTF, ignored", &c.flat_ignored),
        ] {
            outln!(
                "  {name:<22} {:>8.3} {:>8.3} {:>10}",
                f.mean,
                f.max,
                f.texels
            );
        }
        outln!(
            "  Flat/classic: mean {:.2} (filled), {:.2} (ignored); max {:.2}, {:.2}",
            c.ratio_mean_filled,
            c.ratio_mean_ignored,
            c.ratio_max_filled,
            c.ratio_max_ignored
        );
        if !c.masks {
            outln!("  the file has no masks: every sample counts as defined");
        }
        if c.flat_ignored.texels_without_figure > 0 {
            outln!(
                "  {} flat texels are defined in fewer than two views (no figure when ignoring)",
                c.flat_ignored.texels_without_figure
            );
        }
        for p in &images {
            outln!("  wrote {}", p.display());
        }
        outln!("  in {secs:.1} s");
    }
    Ok(ExitCode::SUCCESS)
}

fn classic_only(a: &Args, t0: std::time::Instant) -> CliResult {
    let classic = Classic::open(&a.file)?;
    let var = classic_variances(&classic, &progress("coherence", a.json))?;
    let f = fbtf_analyze::coherence::figures(&var);
    let mut images = Vec::new();
    if let Some(dir) = &a.images {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("sigma-classic.png");
        write_sigma_png(&path, &var, classic.size(), f.max.max(1e-9))?;
        images.push(path);
    }
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        let j = serde_json::json!({
            "file": a.file,
            "classic": f,
            "flat_filled": null,
            "flat_ignored": null,
            "classic_source": classic.describe(),
            "views": classic.views().len(),
            "lights": classic.lights().len(),
            "images": images,
            "seconds": secs,
        });
        outln!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        outln!(
            "coherence of the classic BTF {}: sigma mean {:.3}, max {:.3} (CIE76 delta E, {} texels) in {secs:.1} s",
            classic.describe(),
            f.mean,
            f.max,
            f.texels
        );
        for p in &images {
            outln!("  wrote {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
