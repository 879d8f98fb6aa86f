//! `fbtf`: the Flat-BTF command-line tool.

#![forbid(unsafe_code)]

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// `println!` on stdout, except that a stdout that cannot be written ends the program instead
/// of panicking: quietly when the reader went away (`fbtf info --json f.fbtf | head`), with an
/// I/O error otherwise (see [`stdout_failed`]).
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($t)*) {
            $crate::stdout_failed(e);
        }
    }};
}

/// `print!` on stdout with the failure handling of `outln!`.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = write!(std::io::stdout().lock(), $($t)*) {
            $crate::stdout_failed(e);
        }
    }};
}

/// Ends the program after a failed write on stdout: with success when the reader closed the
/// pipe (what it asked for, it has read), with [`exit::Exit::Io`] and the error otherwise.
fn stdout_failed(e: std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(exit::Exit::Success as i32);
    }
    eprintln!("error: writing to the standard output: {e}");
    std::process::exit(exit::Exit::Io as i32);
}

mod analyze;
mod btf;
mod compress;
mod convert;
mod demo;
mod exit;
mod export;
mod info;
mod quantize;
mod render;
mod synth;
mod validate;
mod view;

/// Flat Bidirectional Texture Functions: inspect, build and convert `.fbtf` files.
#[derive(Parser)]
#[command(name = "fbtf", version, about, long_about = None)]
#[command(after_help = after_help())]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show what a .fbtf file holds: arrays, sizes, compression, directions, levels, provenance.
    Info(info::Args),
    /// Run the pipeline on a small synthetic material (no input needed): synthesize, write, read
    /// back, validate, rebuild classic images through the VDIM, write a preview PNG.
    Demo(demo::Args),
    /// Synthesize a procedural material with its ground truth (classic BTF folder, .fbtf, height map).
    Synth(synth::Args),
    /// Check files against every rule of the spec; coded findings as text or JSON.
    Validate(validate::Args),
    /// Convert a classic BTF (folder, zip or manifest of images) to a Flat-BTF.
    Convert(convert::Args),
    /// Rebuild classic BTF images from a Flat-BTF (or dump its flat slices and masks).
    Export(export::Args),
    /// Compress a Flat-BTF: its reflectance as low-rank angular x spatial factors (lossy).
    Compress(compress::Args),
    /// Quantize normals and colours of a PLY point stream to 32-bit words (and back), or report errors.
    Quantize(quantize::Args),
    /// Render a material on a plane or a sphere with its parallax (GPU, or --cpu), as a PNG.
    Render(render::Args),
    /// Measure a material: appearance coherence, reconstruction error, ABRDF images, ambient
    /// occlusion, VDIM sampling, and the thesis's tables side by side with ours.
    Analyze(analyze::Args),
    /// Look at a material in the browser: a local server streams it to a WebGL2 viewer.
    View(view::Args),
}

/// The top-level help after the options: examples and the exit-code table.
fn after_help() -> String {
    format!(
        "Examples:\n  fbtf demo demo-out\n  fbtf info demo-out/demo.fbtf\n  fbtf info --json demo-out/demo.fbtf\n\n{}",
        exit::TABLE
    )
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version print on stdout and succeed; anything else is a usage error
            let _ = e.print();
            return if e.use_stderr() {
                exit::classify(&e)
            } else {
                exit::Exit::Success
            }
            .into();
        }
    };
    let result = match cli.command {
        Command::Info(a) => info::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Validate(a) => validate::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Export(a) => export::run(a),
        Command::Compress(a) => compress::run(a),
        Command::Quantize(a) => quantize::run(a),
        Command::Render(a) => render::run(a),
        Command::Analyze(a) => analyze::run(a),
        Command::View(a) => view::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("fbtf: {e}");
            exit::classify(e.as_ref()).into()
        }
    }
}

/// Errors of the tool: a message, printed once; its exit code is [`exit::classify`]'s.
pub type CliResult = Result<ExitCode, Box<dyn std::error::Error>>;
