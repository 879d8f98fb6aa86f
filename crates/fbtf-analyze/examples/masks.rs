//! Measures one defined test and filler of `fbtf convert` on a synthesized material: converts
//! its classic images through its mesh (as `fbtf analyze report` does) and prints, as one JSON
//! line, the fraction of defined samples, the coherence ratios (filled, ignored) and the
//! reconstruction mean (docs/masks.md).
//!
//! ```sh
//! fbtf synth bouton -o m/bouton --size 64 --push-pull
//! cargo run --release -p fbtf-analyze --example masks -- m/bouton out.fbtf \
//!     --min-pixels 0.2 --edge-jump 3 --fill views
//! cargo run --release -p fbtf-analyze --example masks -- --synth bouton 256 m/bouton
//! ```
//!
//! `--synth MATERIAL SIZE DIR` synthesizes the material as `fbtf analyze report` does (seed 1,
//! PNG, push-pull) into `DIR` and stops.

use std::path::PathBuf;

use fbtf_analyze::coherence::coherence;
use fbtf_analyze::reconstruction::reconstruction;
use fbtf_analyze::source::{Classic, Flat, open_fbtf};
use fbtf_convert::{ConvertOptions, Fill, Meso};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() == 4 && args[0] == "--synth" {
        let kind: fbtf_synth::MaterialKind = args[1].parse()?;
        let mut so = fbtf_synth::SynthOptions::new(args[2].parse()?);
        so.push_pull = true;
        so.seed = 1;
        let material = fbtf_synth::Material::new(kind, so.relief(), so.seed);
        fbtf_synth::write_material(
            &material,
            &so,
            fbtf_synth::ImageFormat::Png,
            std::path::Path::new(&args[3]),
            &format!("fbtf synth {} --size {} --push-pull", args[1], args[2]),
            &|_: &str, _: usize, _: usize| {},
        )?;
        return Ok(());
    }
    if args.len() < 2 {
        return Err(
            "usage: masks MATERIAL_DIR OUT.fbtf [--defined-weight W] [--min-pixels P] \
                    [--edge-jump J] [--sharp-weight W] [--linear-edge F|off] [--rays N] [--refine K] [--tent-reach F] [--fill views|push-pull] [--no-measure]"
                .into(),
        );
    }
    let dir = PathBuf::from(&args[0]);
    let out = PathBuf::from(&args[1]);
    let name = dir
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or("material folder name")?
        .to_string();
    let mut opts = ConvertOptions {
        material: name.clone(),
        ..ConvertOptions::default()
    };
    let mut measure = true;
    let mut k = 2;
    while k < args.len() {
        if args[k] == "--no-measure" {
            measure = false;
            k += 1;
            continue;
        }
        let v = args.get(k + 1).ok_or("option without a value")?;
        match args[k].as_str() {
            "--defined-weight" => opts.defined_weight = v.parse()?,
            "--min-pixels" => opts.min_pixels = Some(v.parse()?),
            "--edge-jump" => opts.edge_jump = v.parse()?,
            "--sharp-weight" => {
                opts.sharp_weight = Some(if v == "off" {
                    f32::INFINITY
                } else {
                    v.parse()?
                })
            }
            "--rays" => opts.rays_per_axis = v.parse()?,
            "--refine" => opts.refine = Some(v.parse()?),
            "--tent-reach" => opts.tent_reach = v.parse()?,
            "--linear-edge" => {
                opts.linear_edge = if v == "off" {
                    f64::INFINITY
                } else {
                    v.parse()?
                }
            }
            "--fill" => {
                opts.fill = match v.as_str() {
                    "views" => Fill::Views,
                    "push-pull" => Fill::PushPull,
                    _ => return Err(format!("unknown fill {v}").into()),
                }
            }
            a => return Err(format!("unknown option {a}").into()),
        }
        k += 2;
    }
    let classic_dir = dir.join("classic");
    let catalog = fbtf_classic::scan(&classic_dir, &fbtf_classic::ImportOptions::default())?;
    let bytes = std::fs::read(dir.join(format!("{name}.obj")))?;
    let (mesh, uv) = fbtf_convert::meso::parse_obj(&bytes)?;
    let t = std::time::Instant::now();
    let summary =
        fbtf_convert::convert(&catalog, &Meso::Mesh(mesh, uv), &out, &opts, &|_, _, _| {})?;
    let convert_s = t.elapsed().as_secs_f64();
    let defined = 1.0
        - summary
            .per_view
            .iter()
            .map(|v| v.masked_fraction)
            .sum::<f64>()
            / summary.per_view.len().max(1) as f64;
    if !measure {
        println!(
            "{}",
            serde_json::json!({
                "material": name,
                "size": summary.size,
                "min_pixels": opts.min_pixels,
                "fill": format!("{:?}", opts.fill),
                "defined_fraction": defined,
                "convert_s": convert_s,
            })
        );
        return Ok(());
    }
    let quiet = |_: usize, _: usize| {};
    let classic = Classic::open(&classic_dir)?;
    let flat = Flat::open(&out)?;
    let (coh, _) = coherence(&classic, &flat, &quiet)?;
    let rebuilt = Classic::rebuilt(open_fbtf(&out)?, &out)?;
    let rec = reconstruction(&classic, &rebuilt, &quiet)?;
    println!(
        "{}",
        serde_json::json!({
            "material": name,
            "size": summary.size,
            "defined_weight": opts.defined_weight,
            "min_pixels": opts.min_pixels,
            "edge_jump": if opts.edge_jump.is_finite() { Some(opts.edge_jump) } else { None },
            "fill": format!("{:?}", opts.fill),
            "defined_fraction": defined,
            "ratio_filled": coh.ratio_mean_filled,
            "ratio_ignored": coh.ratio_mean_ignored,
            "reconstruction_mean": rec.per_image.mean,
            "convert_s": convert_s,
        })
    );
    Ok(())
}
