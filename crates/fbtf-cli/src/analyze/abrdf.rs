//! `fbtf analyze abrdf`: spiral-ordered ABRDF images, classic and flat side by side, and their
//! PNG/JPEG sizes (Table 7.2).

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_analyze::abrdf::{classic_abrdf, flat_abrdf, flat_texel_of, side_by_side};
use fbtf_analyze::source::{Classic, Flat, open_fbtf};

use crate::CliResult;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf analyze abrdf tricot/tricot.fbtf --texel 12,40 -o abrdf.png\n  \
  fbtf analyze abrdf tricot/tricot.fbtf --texel 12,40 --classic tricot/classic --json\n\n\
Rows are views, columns lights, both in spiral order from the pole (theta rings outwards, phi\n\
increasing). The classic ABRDF is that of reference texel I,J; the flat one that of the flat\n\
texel the zenith view sees there (vdim_ref). Undefined rows of the flat ABRDF (views whose mask\n\
leaves the texel undefined) are marked by a red bar on its right. Beside OUT, OUT-classic.png\n\
and OUT-flat.png hold the bare images whose PNG and JPEG (quality 100) sizes are reported.")]
pub struct Args {
    /// The .fbtf file
    file: PathBuf,
    /// Reference texel I,J (column, row; row 0 at the bottom)
    #[arg(long, value_name = "I,J")]
    texel: String,
    /// The original classic BTF (folder, zip or manifest) instead of the one rebuilt through the VDIM
    #[arg(long)]
    classic: Option<PathBuf>,
    /// Side-by-side PNG to write (default abrdf-I-J.png)
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Magnification of the side-by-side image
    #[arg(long, default_value_t = 4)]
    zoom: usize,
    /// Print one JSON object on stdout
    #[arg(long)]
    json: bool,
}

fn parse_texel(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("--texel '{s}': expected I,J"))?;
    let p = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| format!("--texel '{s}': '{t}' is not a texel index"))
    };
    Ok((p(a)?, p(b)?))
}

pub fn run(a: Args) -> CliResult {
    let (i, j) = parse_texel(&a.texel)?;
    if !(1..=32).contains(&a.zoom) {
        return Err("--zoom must be in 1..=32".into());
    }
    let flat = Flat::open(&a.file)?;
    let classic = match &a.classic {
        Some(p) => Classic::open(p)?,
        None => Classic::rebuilt(open_fbtf(&a.file)?, &a.file)?,
    };
    let (fa, fb) = flat_texel_of(&flat.reader, i, j)?;
    let c = classic_abrdf(&classic, &flat.views(), &flat.lights(), i, j)?;
    let f = flat_abrdf(&flat, fa, fb)?;
    let out = a
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("abrdf-{i}-{j}.png")));
    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d)?;
    }
    let stem = out.with_extension("");
    let side = |tag: &str| PathBuf::from(format!("{}-{tag}.png", stem.display()));
    let (cp, fp) = (side("classic"), side("flat"));
    let (c_png, c_jpg, f_png, f_jpg) = (c.png()?, c.jpeg()?, f.png()?, f.jpeg()?);
    std::fs::write(&cp, &c_png)?;
    std::fs::write(&fp, &f_png)?;
    side_by_side(&c, &f, a.zoom)
        .save(&out)
        .map_err(|e| crate::exit::context(out.display().to_string(), e))?;
    let undefined = f.defined.iter().filter(|d| !**d).count();
    if a.json {
        let j = serde_json::json!({
            "file": a.file,
            "texel": [i, j],
            "flat_texel": [fa, fb],
            "classic_source": classic.describe(),
            "rows": c.rows,
            "cols": c.cols,
            "undefined_rows": undefined,
            "sizes": {
                "classic": {"png": c_png.len(), "jpeg": c_jpg.len()},
                "flat": {"png": f_png.len(), "jpeg": f_jpg.len()},
            },
            "files": {"side_by_side": out, "classic": cp, "flat": fp},
        });
        outln!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        outln!(
            "ABRDF of texel ({i}, {j}) (flat texel ({fa}, {fb})), {} views x {} lights, spiral order:",
            c.rows,
            c.cols
        );
        outln!(
            "  classic ({}): PNG {:.1} kB, JPEG {:.1} kB",
            classic.describe(),
            kb(&c_png),
            kb(&c_jpg)
        );
        outln!(
            "  flat: PNG {:.1} kB, JPEG {:.1} kB; {undefined} of {} rows undefined",
            kb(&f_png),
            kb(&f_jpg),
            f.rows
        );
        outln!(
            "  wrote {}, {}, {}",
            out.display(),
            cp.display(),
            fp.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn kb(b: &[u8]) -> f64 {
    b.len() as f64 / 1000.0
}
