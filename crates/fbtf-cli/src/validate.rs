//! `fbtf validate`.

use std::path::PathBuf;

use fbtf_validate::{Options, Report, to_json, validate_source};

use crate::CliResult;
use crate::exit::{self, Exit, classify};

/// Output format.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Format {
    /// One summary line per file, one line per finding.
    Text,
    /// The JSON report of spec Appendix D (spec/validate-report.schema.json).
    Json,
}

/// Arguments of `fbtf validate`.
#[derive(clap::Args)]
#[command(
    after_help = "Exit codes: 0 all files valid, 1 some file invalid, 2 usage error, 3 a file could \
not be read (the table of every command: fbtf --help).\n\n\
Examples:\n  fbtf validate material.fbtf\n  fbtf validate --deep --format json *.fbtf\n  fbtf validate --warnings-as-errors material.fbtf"
)]
pub struct Args {
    /// Files to check.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Decode every tile (reflectance included), verify every checksum and the padding between tiles.
    #[arg(long)]
    deep: bool,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Text)]
    format: Format,
    /// Count warnings as errors for the exit code.
    #[arg(long)]
    warnings_as_errors: bool,
    /// Most findings reported per file.
    #[arg(long, default_value_t = 1000)]
    max_findings: usize,
}

pub fn run(args: Args) -> CliResult {
    let opts = Options {
        deep: args.deep,
        max_findings: args.max_findings,
        ..Options::default()
    };
    let mut reports: Vec<Report> = Vec::new();
    // the code of the first file that could not be checked
    let mut failed: Option<Exit> = None;
    for f in &args.files {
        // validate_path, with the I/O error kept for the exit code
        let checked: Result<Report, Box<dyn std::error::Error + Send + Sync>> =
            match fbtf::FileSource::open(f) {
                Ok(src) => {
                    validate_source(src, &f.display().to_string(), &opts).map_err(Into::into)
                }
                Err(e) => Err(exit::context(format!("opening {}", f.display()), e).into()),
            };
        match checked {
            Ok(r) => {
                if matches!(args.format, Format::Text) {
                    out!("{}", r.to_text());
                }
                reports.push(r);
            }
            Err(e) => {
                failed.get_or_insert(classify(e.as_ref()));
                eprintln!("fbtf validate: {e}");
            }
        }
    }
    if matches!(args.format, Format::Json) {
        outln!(
            "{}",
            serde_json::to_string_pretty(&to_json(&reports, args.deep))?
        );
    }
    Ok(match failed {
        Some(code) => code,
        None if reports.iter().all(|r| r.passes(args.warnings_as_errors)) => Exit::Success,
        None => Exit::Invalid,
    }
    .into())
}
