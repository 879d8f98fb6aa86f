//! `fbtf analyze report`: the thesis's Chapter 7 tables on our four synthetic materials.

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::report::{ReportOptions, claims, markdown, material_report};
use fbtf_synth::MaterialKind;

use crate::CliResult;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze report --size 32\n  \
  fbtf analyze report --dir report-256 -o report-256/REPORT.md\n  \
  fbtf analyze report --size 64 --material tricot --material eponge --json\n\n\
Synthesizes each material (81x81 directions, undefined samples filled from their other views;\n\
the thesis used 256x256), then measures coherence, reconstruction error, ABRDF image sizes and\n\
whole-material storage of the ground-truth Flat-BTF, and (unless --no-convert) of the Flat-BTF\n\
converted from the classic images through the material's mesh. Prints Markdown tables of our\n\
numbers beside the thesis's and whether its claims hold. At 256x256 expect several minutes per\n\
material.")]
pub struct Args {
    /// Texels per side
    #[arg(long, default_value_t = 256)]
    size: usize,
    /// Materials (repeatable; default all four)
    #[arg(long = "material", value_name = "NAME")]
    materials: Vec<String>,
    /// Keep the synthesized materials in this folder (default: a temporary folder)
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Skip converting the classic images back to a Flat-BTF
    #[arg(long)]
    no_convert: bool,
    /// Luminance component counts of the codec's rate-distortion points (flat and classic
    /// space); 'none' to skip
    #[arg(long, default_value = "8,32")]
    rate_distortion: String,
    /// Also write the Markdown report to this file
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Print one JSON object on stdout instead of Markdown
    #[arg(long)]
    json: bool,
}

fn parse_material(s: &str) -> Result<MaterialKind, String> {
    MaterialKind::ALL
        .into_iter()
        .find(|k| k.name().eq_ignore_ascii_case(s))
        .ok_or_else(|| {
            let names: Vec<&str> = MaterialKind::ALL.iter().map(|k| k.name()).collect();
            format!("unknown material '{s}' (known: {})", names.join(", "))
        })
}

pub fn run(a: Args) -> CliResult {
    if !(8..=1024).contains(&a.size) {
        return Err("--size must be in 8..=1024".into());
    }
    let materials = if a.materials.is_empty() {
        MaterialKind::ALL.to_vec()
    } else {
        a.materials
            .iter()
            .map(|m| parse_material(m))
            .collect::<Result<_, _>>()?
    };
    let tmp;
    let work = match &a.dir {
        Some(d) => {
            std::fs::create_dir_all(d)?;
            d.clone()
        }
        None => {
            tmp = tempfile::tempdir()?;
            tmp.path().to_path_buf()
        }
    };
    let opts = ReportOptions {
        size: a.size,
        materials: materials.clone(),
        convert: !a.no_convert,
        rate_distortion: if a.rate_distortion == "none" {
            Vec::new()
        } else {
            a.rate_distortion
                .split(',')
                .map(|x| {
                    x.trim()
                        .parse()
                        .map_err(|_| format!("--rate-distortion {x:?}: a component count"))
                })
                .collect::<Result<_, _>>()?
        },
        ..ReportOptions::new(&work)
    };
    let t0 = std::time::Instant::now();
    let log = |line: &str| eprintln!("  [{:6.1} s] {line}", t0.elapsed().as_secs_f64());
    let mut reports = Vec::new();
    for kind in &materials {
        reports.push(material_report(*kind, &opts, &log)?);
    }
    let md = markdown(&reports);
    if let Some(p) = &a.output {
        if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d)?;
        }
        std::fs::write(p, &md).map_err(|e| crate::exit::context(p.display().to_string(), e))?;
    }
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        let claims: Vec<serde_json::Value> = reports
            .iter()
            .flat_map(|r| {
                claims(r).into_iter().map(|(claim, holds, detail)| {
                    serde_json::json!({"material": r.material, "claim": claim, "holds": holds, "detail": detail})
                })
            })
            .collect();
        let j = serde_json::json!({
            "size": a.size,
            "materials": reports,
            "claims": claims,
            "seconds": secs,
            "kept_in": a.dir,
        });
        outln!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        out!("{md}");
        outln!("\n({secs:.0} s)");
    }
    Ok(ExitCode::SUCCESS)
}
