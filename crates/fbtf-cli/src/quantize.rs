//! `fbtf quantize`: the streaming appearance quantizer (spec annex AQ) and its error report.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_quant::{
    AppearanceScheme, DecodeOptions, InvalidPolicy, Options, ReportOptions, decode_ply,
    quantize_ply, report, to_text,
};

use crate::CliResult;
use crate::exit;

/// Arguments of `fbtf quantize`.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  fbtf quantize points.ply quantized.ply\n  fbtf quantize --decode quantized.ply decoded.ply\n  fbtf quantize --scheme sf17-rgb555-rep points.ply q.ply\n  fbtf quantize --report --json > errors.json"
)]
pub struct Args {
    /// Input PLY (binary little-endian, vertices with x y z, nx ny nz and red green blue).
    #[arg(required_unless_present = "report")]
    input: Option<PathBuf>,
    /// Output PLY (written through a temporary file and renamed).
    #[arg(required_unless_present = "report")]
    output: Option<PathBuf>,
    /// Decode a quantized PLY back to float normals and 8-bit colours.
    #[arg(long, conflicts_with = "report")]
    decode: bool,
    /// Appearance scheme (annex AQ.2); when decoding, overrides the scheme named in the input.
    #[arg(long)]
    scheme: Option<String>,
    /// Replace bad samples (NaN or zero normals, NaN colours) instead of stopping at the first.
    #[arg(long)]
    replace_invalid: bool,
    /// Vertices per buffer: memory stays constant whatever the file size.
    #[arg(long, default_value_t = 262_144)]
    buffer: usize,
    /// Print the angular and colour errors of every scheme instead of converting a file.
    #[arg(long)]
    report: bool,
    /// Random unit vectors per scheme for --report.
    #[arg(long, default_value_t = 10_000_000)]
    samples: u64,
    /// Machine-readable output (the report, or the conversion statistics).
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult {
    if args.report {
        let r = report(&ReportOptions {
            samples: args.samples,
            ..ReportOptions::default()
        });
        if args.json {
            outln!("{}", serde_json::to_string_pretty(&r)?);
        } else {
            out!("{}", to_text(&r));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let (Some(input), Some(output)) = (args.input, args.output) else {
        return Err("an input and an output PLY are needed".into());
    };
    let scheme = args
        .scheme
        .as_deref()
        .map(AppearanceScheme::from_id)
        .transpose()?;
    let invalid = if args.replace_invalid {
        InvalidPolicy::Replace
    } else {
        InvalidPolicy::Error
    };
    let reader = BufReader::with_capacity(
        1 << 20,
        File::open(&input).map_err(|e| exit::context(format!("opening {}", input.display()), e))?,
    );
    let file = fbtf::AtomicFile::create(&output)?;
    let mut writer = BufWriter::with_capacity(1 << 20, file);
    let stats = if args.decode {
        let opts = DecodeOptions {
            scheme,
            buffer_vertices: args.buffer.max(1),
            invalid,
        };
        decode_ply(reader, &mut writer, &opts)
    } else {
        let opts = Options {
            scheme: scheme.unwrap_or_default(),
            buffer_vertices: args.buffer.max(1),
            invalid,
            ..Options::default()
        };
        quantize_ply(reader, &mut writer, &opts)
    }
    .map_err(|e| exit::context(input.display().to_string(), e))?;
    writer.flush()?;
    let file = writer.into_inner().map_err(|e| e.into_error())?;
    file.commit()?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&stats)?);
    } else {
        eprintln!(
            "{} vertices {} with {} into {}",
            stats.vertices,
            if args.decode { "decoded" } else { "quantized" },
            stats.scheme,
            output.display()
        );
        if stats.replaced_normals + stats.replaced_colours + stats.clamped_channels > 0 {
            eprintln!(
                "  replaced {} normals and {} colours, clamped {} channels",
                stats.replaced_normals, stats.replaced_colours, stats.clamped_channels
            );
        }
        if !stats.dropped_properties.is_empty() {
            eprintln!(
                "  dropped properties: {}",
                stats.dropped_properties.join(", ")
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
