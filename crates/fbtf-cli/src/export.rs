//! `fbtf export`: a Flat-BTF back to classic BTF images (or its flat slices and masks).

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_classic::Format;
use fbtf_convert::{ExportOptions, Select};

use crate::CliResult;

/// Arguments of `fbtf export`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf export corduroy.fbtf -o corduroy-btf/\n  \
  fbtf export corduroy.fbtf -o corduroy.zip --format jpg\n  \
  fbtf export corduroy.fbtf -o flat/ --flat --view 30,90 --light 0\n  \
  fbtf export carpet.btf -o carpet-images/ --view 0\n  \
  fbtf export corduroy.fbtf -o corduroy.btf --btf dfmf --components 32\n\n\
A .btf input (Bonn UBO2014) exports its decoded images (EXR by default; --view/--light are indices).\n\
An output ending in .btf writes the rebuilt classic BTF as a BDI (default) or a DFMF file.\n\
Images are named like UBO2003 (`tl015 pl060 tv030 pv090.png`, row 0 of the file at the top).\n\
--view/--light take an index into the file's directions or THETA,PHI in degrees; repeatable.")]
pub struct Args {
    /// The .fbtf file.
    file: PathBuf,
    /// Output folder, or a .zip file.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Output folder or .zip (same as -o).
    #[arg(conflicts_with = "output")]
    out: Option<PathBuf>,
    /// Write the Flat-BTF slices and a masks/ folder (one PNG per view, white = defined).
    #[arg(long)]
    flat: bool,
    /// Image format (default: the converted source's, else PNG for 8-bit and EXR for float files).
    #[arg(long)]
    format: Option<String>,
    /// Only these views (index or THETA,PHI).
    #[arg(long)]
    view: Vec<String>,
    /// Only these lights (index or THETA,PHI).
    #[arg(long)]
    light: Vec<String>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
    /// With a .btf output: the variant written.
    #[arg(long, value_enum, default_value = "bdi")]
    btf: crate::btf::BtfKind,
    /// With --btf dfmf: components per channel.
    #[arg(long, default_value_t = 32)]
    components: usize,
}

pub fn run(args: Args) -> CliResult {
    let out = args
        .output
        .or(args.out)
        .ok_or("give an output folder or .zip (-o)")?;
    let format = match &args.format {
        Some(f) => Some(
            Format::parse(f).ok_or_else(|| format!("unknown format {f:?} (png, jpg, exr, hdr)"))?,
        ),
        None => None,
    };
    let parse = |v: &[String]| {
        v.iter()
            .map(|s| Select::parse(s))
            .collect::<Result<Vec<_>, _>>()
    };
    let opts = ExportOptions {
        flat: args.flat,
        format,
        views: parse(&args.view)?,
        lights: parse(&args.light)?,
    };
    if crate::btf::is_btf(&args.file) || crate::btf::is_btf(&out) {
        return crate::btf::export_run(
            &args.file,
            &out,
            format,
            &args.view,
            &args.light,
            args.btf,
            args.components,
            args.json,
        );
    }
    let s = fbtf_convert::export(&args.file, &out, &opts)?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        eprintln!(
            "wrote {} {:?} images{} to {} in {:.1} s",
            s.images,
            s.format,
            if s.masks > 0 {
                format!(" and {} masks", s.masks)
            } else {
                String::new()
            },
            out.display(),
            s.seconds
        );
    }
    Ok(ExitCode::SUCCESS)
}
