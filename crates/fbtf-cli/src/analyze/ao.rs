//! `fbtf analyze ao`: the thesis's ambient-occlusion estimate (eq. 4.3) per view, as PNGs and a
//! contact sheet.

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::ao::{AoInput, AoOptions, Normalize, write_ao};

use crate::CliResult;

/// Which maximum normalizes the mean luminance.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Norm {
    /// Each texel's own maximum over the lights (albedo cancels; as `convert --estimate-height ao`).
    Texel,
    /// The maximum over the whole image of the view, every light (keeps the albedo).
    Image,
}

/// Arguments of `fbtf analyze ao`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze ao tricot/tricot.fbtf -o ao/\n  \
  fbtf analyze ao tricot/classic -o ao-classic/ --theta 0 --theta 60\n  \
  fbtf analyze ao UBO_CORDUROY256.zip -o ao/ --view 0 --view 60,90 --json\n  \
  fbtf analyze ao tricot/tricot.fbtf -o ao/ --normalize image --stretch\n\n\
Per view v and texel x: A(x, v) = (1/l_max) · (1/K) · Σ_i l_i over the K lights, l_i the CIE L*\n\
of the texel under light i (thesis eq. 4.3; the printed equation has no 1/K, the text calls it\n\
the normalized mean). The thesis does not say whether l_max is per texel or over the image:\n\
--normalize texel (default) takes each texel's maximum over the lights, --normalize image the\n\
maximum over the whole view.\n\n\
FILE is a .fbtf (classic images rebuilt through its VDIM, eq. 5.1; a file without VDIM uses its\n\
flat images) or a classic BTF folder, zip or manifest as `fbtf convert` reads them.\n\
Writes `ao tv030 pv090.png` per view (grey = 255·A, or stretched with --stretch; top row\n\
first) and `ao-sheet.png` (one row per θ ring, labelled with θ).")]
pub struct Args {
    /// A .fbtf file, or a classic BTF (folder, .zip, or manifest .csv/.json).
    file: PathBuf,
    /// Output folder (created).
    #[arg(short, long, default_value = "ao")]
    output: PathBuf,
    /// Normalization of the mean luminance.
    #[arg(long, value_enum, default_value = "texel")]
    normalize: Norm,
    /// Only these views: an index into the input's views or THETA,PHI in degrees; repeatable.
    #[arg(long, visible_alias = "views")]
    view: Vec<String>,
    /// Only the views of this θ (degrees); repeatable.
    #[arg(long)]
    theta: Vec<f64>,
    /// Stretch the grey scale to the 1st–99th percentiles of A over the views written (one
    /// scale for all of them) instead of A = 0 black, A = 1 white.
    #[arg(long)]
    stretch: bool,
    /// Tile size of the contact sheet in pixels, at most 512 (default: the image size, between
    /// 48 and 128).
    #[arg(long, default_value_t = 0)]
    sheet_tile: usize,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

/// Resolves `--view` (index or THETA,PHI) and `--theta` against the input's views.
fn select(a: &Args, dirs: &[(f64, f64)]) -> Result<Vec<usize>, String> {
    let mut out = Vec::new();
    for s in &a.view {
        let k = if let Some((t, p)) = s.split_once(',') {
            let t: f64 = t
                .trim()
                .parse()
                .map_err(|_| format!("--view {s:?}: bad θ"))?;
            let p: f64 = p
                .trim()
                .parse()
                .map_err(|_| format!("--view {s:?}: bad φ"))?;
            dirs.iter()
                .position(|d| {
                    let dphi = (d.1 - p).rem_euclid(360.0);
                    (d.0 - t).abs() < 1e-6 && (t == 0.0 || !(1e-6..=360.0 - 1e-6).contains(&dphi))
                })
                .ok_or_else(|| format!("--view {s}: no view ({t}°, {p}°) in the input"))?
        } else {
            let k: usize = s
                .trim()
                .parse()
                .map_err(|_| format!("--view {s:?} is neither an index nor THETA,PHI"))?;
            if k >= dirs.len() {
                return Err(format!("--view {k}: the input has {} views", dirs.len()));
            }
            k
        };
        out.push(k);
    }
    for &t in &a.theta {
        let ring: Vec<usize> = (0..dirs.len())
            .filter(|&k| (dirs[k].0 - t).abs() < 1e-6)
            .collect();
        if ring.is_empty() {
            let mut thetas: Vec<f64> = dirs.iter().map(|d| d.0).collect();
            thetas.sort_by(f64::total_cmp);
            thetas.dedup();
            return Err(format!(
                "--theta {t}: no view of that θ (the input has θ = {})",
                thetas
                    .iter()
                    .map(|t| format!("{t}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        out.extend(ring);
    }
    let mut seen = std::collections::HashSet::new();
    out.retain(|k| seen.insert(*k));
    Ok(out)
}

pub fn run(a: Args) -> CliResult {
    let input = AoInput::open(&a.file)?;
    let dirs = input.views();
    let views = select(&a, &dirs)?;
    let normalize = match a.normalize {
        Norm::Texel => Normalize::Texel,
        Norm::Image => Normalize::Image,
    };
    if !a.json {
        eprintln!(
            "{}: {} views × {} lights; {}",
            a.file.display(),
            dirs.len(),
            input.light_count(),
            input.describe()
        );
    }
    let opts = AoOptions {
        normalize,
        sheet_tile: a.sheet_tile,
        stretch: a.stretch,
    };
    let report = write_ao(&input, &views, &a.output, &opts)
        .map_err(|e| crate::exit::context(a.file.display().to_string(), e))?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(ExitCode::SUCCESS);
    }
    outln!(
        "wrote {} view images ({}x{}, K = {} lights, l_max per {}) and {} into {} in {:.1} s",
        report.views.len(),
        report.width,
        report.height,
        report.lights,
        match normalize {
            Normalize::Texel => "texel",
            Normalize::Image => "image",
        },
        report
            .sheet
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        a.output.display(),
        report.seconds
    );
    outln!("  {:>7}  {:>5}  {:>7}", "θ (°)", "views", "mean A");
    for r in &report.rings {
        outln!("  {:>7.1}  {:>5}  {:>7.3}", r.theta, r.views, r.mean);
    }
    Ok(ExitCode::SUCCESS)
}
