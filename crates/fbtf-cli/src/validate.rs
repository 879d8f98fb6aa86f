//! `fbtf validate`.

use std::path::PathBuf;
use std::process::ExitCode;

use fbtf_validate::{Options, Report, to_json, validate_path};

use crate::CliResult;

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
    after_help = "Exit codes: 0 all files valid, 1 some file invalid, 2 usage or I/O error.\n\n\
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
    let mut io_failed = false;
    for f in &args.files {
        match validate_path(f, &opts) {
            Ok(r) => {
                if matches!(args.format, Format::Text) {
                    print!("{}", r.to_text());
                }
                reports.push(r);
            }
            Err(e) => {
                io_failed = true;
                eprintln!("fbtf validate: {e}");
            }
        }
    }
    if matches!(args.format, Format::Json) {
        println!(
            "{}",
            serde_json::to_string_pretty(&to_json(&reports, args.deep))?
        );
    }
    Ok(if io_failed {
        ExitCode::from(2)
    } else if reports.iter().all(|r| r.passes(args.warnings_as_errors)) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
