//! `fbtf synth`: a procedural material with its ground truth (classic BTF folder, `.fbtf`, height
//! map).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;

use fbtf_synth::{
    Direction, ImageFormat, Material, MaterialKind, SynthOptions, VdimGridSpec, write_material,
};

use crate::CliResult;

/// Arguments of `fbtf synth`.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  fbtf synth tricot -o out/tricot --size 32\n  fbtf synth bouton -o out/bouton --size 256 --format jpg\n  fbtf synth isba -o out/isba --size 128 --supersample 2 --push-pull\n  fbtf synth eponge -o out/eponge --directions dirs.txt --format exr --json\n\nMaterials: bouton (studs, Phong), isba (folded marble slabs, mesh), tricot (knit), eponge (sponge).\nA directions FILE holds one 'theta phi' pair (degrees) per line; '#' starts a comment."
)]
pub struct Args {
    /// Material: bouton, isba, tricot or eponge.
    material: MaterialKind,
    /// Output folder (created): classic/, MATERIAL.fbtf, height map, README.txt.
    #[arg(short, long)]
    out: PathBuf,
    /// Reference and flat resolution (texels per side).
    #[arg(long, default_value_t = 64)]
    size: usize,
    /// Views and lights: bonn81 (or another fbtf preset name) or a file of 'theta phi' lines.
    #[arg(long, default_value = "bonn81")]
    directions: String,
    /// Image format of the classic BTF: png, jpg (8-bit sRGB) or exr (linear float).
    #[arg(long, default_value = "png")]
    format: ImageFormat,
    /// Samples per texel and axis (classic rays and VDIM rays; geometry images at N× size).
    #[arg(long, default_value_t = 1)]
    supersample: u32,
    /// Seed of the procedural content and of Monte-Carlo sampling.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Fill undefined Flat-BTF samples (the texel's mean over the views that see it, push-pull
    /// where none does; masks are written either way).
    #[arg(long)]
    push_pull: bool,
    /// Rays per shading point for one bounce of Monte-Carlo indirect light (0: direct only).
    #[arg(long, default_value_t = 0)]
    indirect: u32,
    /// VDIM view grid GθxGφ, or 'none'.
    #[arg(long, default_value = "8x32")]
    vdim_grid: String,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Reads a direction list: `bonn81`, an fbtf preset name, or a file of `theta phi` lines.
pub fn directions(spec: &str) -> Result<Vec<Direction>, Box<dyn std::error::Error>> {
    let preset = if spec == "bonn81" { "ubo2003-81" } else { spec };
    if let Some(d) = fbtf::preset_directions(preset) {
        return Ok(d);
    }
    let text =
        std::fs::read_to_string(spec).map_err(|e| format!("reading directions '{spec}': {e}"))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{spec}:{}: {e}", k + 1))?;
        match v[..] {
            [t, p] if (0.0..90.0).contains(&t) => out.push(Direction::new(t, p.rem_euclid(360.0))),
            _ => {
                return Err(
                    format!("{spec}:{}: want 'theta phi' with theta in [0, 90)", k + 1).into(),
                );
            }
        }
    }
    if out.is_empty() {
        return Err(format!("{spec}: no directions").into());
    }
    Ok(out)
}

fn vdim_grid(spec: &str) -> Result<Option<VdimGridSpec>, String> {
    if spec == "none" {
        return Ok(None);
    }
    let bad = || format!("--vdim-grid '{spec}': want GθxGφ (e.g. 8x32, Gθ ≥ 2) or none");
    let (a, b) = spec.split_once('x').ok_or_else(bad)?;
    let (a, b): (usize, usize) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
    if a < 2 || b < 1 {
        return Err(bad());
    }
    Ok(Some(VdimGridSpec::new(a, b)))
}

/// Prints progress lines on stderr: each stage once, views at every tenth.
pub fn progress_printer() -> impl Fn(&str, usize, usize) + Sync {
    let last = Mutex::new(String::new());
    move |stage: &str, done: usize, total: usize| {
        let mut l = last.lock().unwrap_or_else(|e| e.into_inner());
        if total > 1 {
            if done == total || done * 10 / total != (done - 1) * 10 / total {
                eprintln!("  {stage}: {done}/{total}");
            }
        } else if *l != stage {
            eprintln!("  {stage}…");
        }
        *l = stage.to_string();
    }
}

/// Builds the options of a synthesis from the command line.
fn options(a: &Args) -> Result<SynthOptions, Box<dyn std::error::Error>> {
    if !(1..=4096).contains(&a.size) || !(1..=8).contains(&a.supersample) {
        return Err("--size must be in 1..=4096 and --supersample in 1..=8".into());
    }
    let dirs = directions(&a.directions)?;
    let mut o = SynthOptions::new(a.size);
    o.views = dirs.clone();
    o.lights = dirs;
    o.supersample = a.supersample;
    o.seed = a.seed;
    o.push_pull = a.push_pull;
    o.indirect_samples = a.indirect;
    o.vdim_grid = vdim_grid(&a.vdim_grid)?;
    Ok(o)
}

/// The command line as recorded in the file's provenance.
fn command_line(a: &Args) -> String {
    format!(
        "fbtf synth {} --size {} --directions {} --format {} --supersample {} --seed {}{}{} --vdim-grid {}",
        a.material,
        a.size,
        Path::new(&a.directions)
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        a.format.extension(),
        a.supersample,
        a.seed,
        if a.push_pull { " --push-pull" } else { "" },
        if a.indirect > 0 {
            format!(" --indirect {}", a.indirect)
        } else {
            String::new()
        },
        a.vdim_grid
    )
}

pub fn run(a: Args) -> CliResult {
    let opts = options(&a)?;
    let started = std::time::Instant::now();
    eprintln!(
        "synthesizing {} at {}x{}, {} views x {} lights, {}x{} samples per texel",
        a.material,
        a.size,
        a.size,
        opts.views.len(),
        opts.lights.len(),
        opts.supersample,
        opts.supersample
    );
    let material = Material::new(a.material, opts.relief(), a.seed);
    let report = write_material(
        &material,
        &opts,
        a.format,
        &a.out,
        &command_line(&a),
        &progress_printer(),
    )
    .map_err(|e| e.to_string())?;
    let secs = started.elapsed().as_secs_f64();
    if a.json {
        let doc = serde_json::json!({
            "material": a.material.name(),
            "size": a.size,
            "views": opts.views.len(),
            "lights": opts.lights.len(),
            "supersample": opts.supersample,
            "fbtf": report.fbtf,
            "classic_dir": report.classic_dir,
            "images": report.images,
            "height_files": report.height_files,
            "height_scale": report.height_scale,
            "mesh_obj": report.mesh_obj,
            "readme": report.readme,
            "masked_fraction": report.masked_fraction,
            "misses": report.misses,
            "shadow_tests": report.shadow_tests,
            "shadow_rays": report.shadow_rays,
            "seconds": secs,
        });
        outln!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        outln!("wrote {} in {secs:.1} s", a.out.display());
        outln!("  {:<14}{} images", "classic/", report.images);
        outln!(
            "  {:<14}ground truth Flat-BTF, masks, VDIM, mesostructure",
            file_name(&report.fbtf)
        );
        for f in &report.height_files {
            outln!("  {:<14}height map", file_name(f));
        }
        if let Some(o) = &report.mesh_obj {
            outln!("  {:<14}tile mesh with flat coordinates", file_name(o));
        }
        outln!("  {:<14}what is where", "README.txt");
        outln!(
            "  masked: {:.1}% of (view, flat texel) pairs undefined",
            100.0 * report.masked_fraction
        );
        outln!(
            "  shadows of the classic images: {:.1}% of {} (hit, light) decisions by a shadow ray, \
             the rest from the Flat-BTF's samples",
            100.0 * report.shadow_rays as f64 / report.shadow_tests.max(1) as f64,
            report.shadow_tests
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default()
}
