//! `fbtf view`: serve one file to the browser viewer (crate `fbtf-view`) and open it.

use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use crate::CliResult;

/// Arguments of `fbtf view`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  fbtf view demo-out/demo.fbtf\n  \
fbtf view tricot-c32.fbtf --port 9000 --no-open\n  \
fbtf view material.fbtf --bind 0.0.0.0      # reachable from other machines: only do this on a trusted network\n\n\
The page renders the material with WebGL2 on a plane or a sphere with its parallax (3 nearest \
views x 3 nearest lights through the VDIM, as `fbtf render`). Drag: view; shift-drag, right-drag \
or the hemisphere widget: light; wheel: zoom; click: the texel's ABRDF (as `fbtf analyze abrdf`), \
beside the flat image and mask of the nearest measured view. The URL carries the state, e.g. \
?view=45,30&light=30,200&shape=sphere&texel=12,40. Coarse levels (or the first components of a \
compressed file) are drawn first and refined as data arrives. Only FILE and the page are served; \
a file the reader refuses is served too, and the page shows the reader's error.")]
pub struct Args {
    /// The .fbtf file.
    file: PathBuf,
    /// Port to listen on (0: any free port).
    #[arg(long, default_value_t = 8417)]
    port: u16,
    /// Address to listen on (default loopback only).
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// Do not open a browser.
    #[arg(long)]
    no_open: bool,
}

pub fn run(a: Args) -> CliResult {
    let opts = fbtf_view::ViewOptions::default()
        .with_bind(a.bind)
        .with_port(a.port);
    let v = fbtf_view::Viewer::start(&a.file, &opts).map_err(|e| match e {
        fbtf_view::Error::Bind { .. } => {
            Box::new(std::io::Error::other(e.to_string())) as Box<dyn std::error::Error>
        }
        other => Box::new(other),
    })?;
    if let Some(e) = v.open_error() {
        eprintln!(
            "warning: the reader refused {}: {e}\n         (the page shows this error)",
            a.file.display()
        );
    }
    let url = v.url();
    outln!("serving {} at {url} (Ctrl-C to stop)", a.file.display());
    std::io::stdout().flush()?;
    if !a.no_open && !open_browser(&url) {
        eprintln!("note: could not start a browser; open {url}");
    }
    v.wait();
    Ok(ExitCode::SUCCESS)
}

/// Starts the system's browser on `url`; false when no opener could be started.
fn open_browser(url: &str) -> bool {
    let cmd: &[&str] = if cfg!(target_os = "macos") {
        &["open"]
    } else if cfg!(windows) {
        &["cmd", "/C", "start", ""]
    } else {
        &["xdg-open"]
    };
    std::process::Command::new(cmd[0])
        .args(&cmd[1..])
        .arg(url)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .is_ok()
}
