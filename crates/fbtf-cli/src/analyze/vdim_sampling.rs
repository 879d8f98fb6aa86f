//! `fbtf analyze vdim-sampling`: the VDIM interpolated from θ×φ view grids (spec §9.4, eq. 8.2)
//! against the VDIM ray cast for random views (thesis Fig. 8.4).

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::vdim_sampling::{
    DEFAULT_GRIDS, SamplingOptions, Surface, file_surface, material_surface, parse_grid,
    vdim_sampling,
};
use fbtf_meso::{SubTexel, VdimOptions};
use fbtf_synth::MaterialKind;

use crate::CliResult;

/// Arguments of `fbtf analyze vdim-sampling`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze vdim-sampling --material tricot -o vdim-sampling.png\n  \
  fbtf analyze vdim-sampling --material bouton --grid 8x32 --grid 16x16 --grid 4x64 --views 500\n  \
  fbtf analyze vdim-sampling tricot/tricot.fbtf --json > sampling.json\n\n\
For each grid GθxGφ (views θ_p = p·θmax/(Gθ−1), φ_q = 360°·q/Gφ) the VDIM is ray cast on the\n\
grid; for N random views, uniform in solid angle up to θmax, the offset interpolated from the\n\
grid (spec §9.4) is compared with the one ray cast for that view, per reference texel. Error =\n\
distance in flat texels. Reported per θ bin: mean, RMS, 95th percentile, maximum, and the\n\
fraction of texels off by more than one texel. The plot (-o) shows the mean (solid) and the 95th\n\
percentile (dotted) per grid against θ.\n\n\
The mesostructure is a synthetic material (--material, as `fbtf synth` makes it) or the one a\n\
.fbtf carries (meso_height, or meso_vertices + meso_uv + meso_triangles).")]
#[command(group(clap::ArgGroup::new("source").required(true).args(["file", "material"])))]
pub struct Args {
    /// A .fbtf file that carries its mesostructure.
    file: Option<PathBuf>,
    /// Synthetic material: bouton, isba, tricot or eponge.
    #[arg(long)]
    material: Option<MaterialKind>,
    /// View grid GθxGφ; repeatable (default: 8x32 and 16x16).
    #[arg(long)]
    grid: Vec<String>,
    /// Number of random views.
    #[arg(long, default_value_t = 200)]
    views: usize,
    /// Seed of the random views (and of the material's procedural content).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Reference and flat resolution of a --material (texels per side).
    #[arg(long, default_value_t = 64)]
    size: usize,
    /// θmax of the grids and the random views (degrees, at most 89).
    #[arg(long, default_value_t = 80.0)]
    theta_max: f64,
    /// Width of the θ bins (degrees).
    #[arg(long, default_value_t = 10.0)]
    bin: f64,
    /// Rays per reference texel and axis (1: the texel centre).
    #[arg(long, default_value_t = 1)]
    rays: u32,
    /// Write the plot of error against θ as PNG.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Print every figure as one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> CliResult {
    if !(1..=8).contains(&a.rays) {
        return Err("--rays must be in 1..=8".into());
    }
    let started = std::time::Instant::now();
    let grids: Vec<(usize, usize)> = if a.grid.is_empty() {
        DEFAULT_GRIDS.to_vec()
    } else {
        a.grid
            .iter()
            .map(|g| parse_grid(g).map_err(|e| crate::exit::context("--grid", e)))
            .collect::<Result<_, _>>()?
    };
    let surface: Surface = match (&a.file, a.material) {
        (Some(f), _) => file_surface(f)?,
        (None, Some(m)) => material_surface(m, a.size, a.seed)?,
        (None, None) => return Err("give a .fbtf file or --material".into()),
    };
    let setup_s = started.elapsed().as_secs_f64();
    let (w, h) = surface.reference;
    let opts = SamplingOptions {
        grids,
        views: a.views,
        seed: a.seed,
        theta_max_deg: a.theta_max,
        bin_deg: a.bin,
        vdim: VdimOptions {
            width: w,
            height: h,
            samples: SubTexel::Stratified(a.rays),
            reference_z: surface.reference_z,
        },
        flat_size: surface.flat,
    };
    if !a.json {
        eprintln!(
            "{}; {} random views up to θ = {}°, {}x{} ray(s) per texel",
            surface.note, a.views, a.theta_max, a.rays, a.rays
        );
    }
    let report = vdim_sampling(&surface.tracer, &opts)?;
    if let Some(out) = &a.output {
        if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d)
                .map_err(|e| crate::exit::context(d.display().to_string(), e))?;
        }
        let png = fbtf_analyze::vdim_sampling::plot(&report).to_png()?;
        std::fs::write(out, png).map_err(|e| crate::exit::context(out.display().to_string(), e))?;
    }
    let total_s = started.elapsed().as_secs_f64();
    if a.json {
        let v = serde_json::json!({
            "mesostructure": surface.note,
            "plot": a.output.as_ref().map(|p| p.display().to_string()),
            "setup_s": setup_s,
            "total_s": total_s,
            "report": report,
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(ExitCode::SUCCESS);
    }
    outln!(
        "VDIM grid vs direct ray casting: {} random views, {}x{} reference texels, errors in \
         texels of the {}x{} flat grid",
        report.views.len(),
        report.width,
        report.height,
        report.flat_width,
        report.flat_height
    );
    for g in &report.grids {
        outln!();
        outln!(
            "grid {} ({} MiB as f32, ray cast in {:.1} s): mean {:.3}, RMS {:.3}, p95 {:.3}, max {:.2}, {:.2}% > 1 texel",
            g.grid,
            (g.bytes as f64 / f64::from(1 << 20) * 10.0).round() / 10.0,
            g.build_s,
            g.overall.mean,
            g.overall.rms,
            g.overall.p95,
            g.overall.max,
            100.0 * g.overall.over_1
        );
        outln!(
            "  {:>9}  {:>5}  {:>7}  {:>7}  {:>7}  {:>7}  {:>8}",
            "θ (°)",
            "views",
            "mean",
            "RMS",
            "p95",
            "max",
            "> 1 tx"
        );
        for b in &g.bins {
            if b.views == 0 {
                outln!("  {:>4.0}–{:<4.0}  {:>5}", b.theta_lo, b.theta_hi, 0);
                continue;
            }
            outln!(
                "  {:>4.0}–{:<4.0}  {:>5}  {:>7.3}  {:>7.3}  {:>7.3}  {:>7.2}  {:>7.2}%",
                b.theta_lo,
                b.theta_hi,
                b.views,
                b.stats.mean,
                b.stats.rms,
                b.stats.p95,
                b.stats.max,
                100.0 * b.stats.over_1
            );
        }
    }
    outln!();
    outln!(
        "{:.1} s in all (setup {:.1} s, random views ray cast in {:.1} s){}",
        total_s,
        setup_s,
        report.direct_s,
        match &a.output {
            Some(p) => format!("; plot in {}", p.display()),
            None => "; -o FILE.png writes the plot".into(),
        }
    );
    Ok(ExitCode::SUCCESS)
}
