//! `fbtf view`: a browser viewer for one `.fbtf` file, served from a local HTTP server.
//!
//! [`Viewer::start`] opens the file through [`fbtf::Reader`] (every structural rule checked, under
//! the reader's `Limits`) and serves, on a loopback address unless told otherwise:
//!
//! - the page (`/`, `/app.js`, `/btf.glsl`, `/style.css`), embedded in the binary: a WebGL2 render
//!   of the material on a plane or a sphere with its parallax, the same 3 × 3 direction blending as
//!   `fbtf render` (the shader math is `assets/btf.glsl`, the twin of `fbtf-gpu`'s CPU reference);
//! - the file's data, level by level (spec §9.8), read on demand: see [`api`] for the endpoints.
//!
//! Nothing else is ever served: request paths are matched against a fixed table, never mapped to
//! the file system. Memory is bounded whatever the file's size: a response is produced one
//! tile-aligned slab at a time by a fixed number of worker threads. A file the reader refuses is
//! still served: the page shows the reader's error (FB code, location) instead of a picture.
//!
//! ```no_run
//! let v = fbtf_view::Viewer::start("material.fbtf".as_ref(), &fbtf_view::ViewOptions::default())?;
//! println!("open {}", v.url());
//! v.wait();
//! # Ok::<(), fbtf_view::Error>(())
//! ```

#![forbid(unsafe_code)]

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;

pub mod api;
mod http;

/// The page.
pub const INDEX_HTML: &str = include_str!("../assets/index.html");
/// The page's script: data loading, navigation, texel picking.
pub const APP_JS: &str = include_str!("../assets/app.js");
/// The shader math (GLSL ES 3.00): the twin of `fbtf-gpu`'s CPU reference (`btf_sample`).
pub const BTF_GLSL: &str = include_str!("../assets/btf.glsl");
/// The page's style sheet.
pub const STYLE_CSS: &str = include_str!("../assets/style.css");

/// Errors of the viewer.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {msg}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// Why.
        msg: String,
    },
    /// The file could not be read at all (not found, no permission).
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// How the server listens.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct ViewOptions {
    /// Address to bind (default `127.0.0.1`: loopback only).
    pub bind: IpAddr,
    /// Port (0: any free port).
    pub port: u16,
    /// Worker threads answering requests (at least 1).
    pub workers: usize,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: 0,
            workers: 8,
        }
    }
}

impl ViewOptions {
    /// With this address.
    pub fn with_bind(mut self, bind: IpAddr) -> Self {
        self.bind = bind;
        self
    }
    /// With this port.
    pub fn with_port(mut self, port: u16) -> Self {
        self.port = port;
        self
    }
    /// With this many workers.
    pub fn with_workers(mut self, workers: usize) -> Self {
        self.workers = workers.max(1);
        self
    }
}

/// A running server.
pub struct Viewer {
    http: Arc<tiny_http::Server>,
    addr: SocketAddr,
    workers: Vec<JoinHandle<()>>,
    state: Arc<api::State>,
}

impl Viewer {
    /// Opens `path` and starts serving it on worker threads.
    pub fn start(path: &Path, opts: &ViewOptions) -> Result<Viewer, Error> {
        let state = Arc::new(api::State::open(path)?);
        let want = SocketAddr::new(opts.bind, opts.port);
        let http = tiny_http::Server::http(want).map_err(|e| Error::Bind {
            addr: want,
            msg: e.to_string(),
        })?;
        let addr = http.server_addr().to_ip().ok_or_else(|| Error::Bind {
            addr: want,
            msg: "not an IP listener".into(),
        })?;
        let http = Arc::new(http);
        let workers = (0..opts.workers.max(1))
            .map(|_| {
                let (http, state) = (Arc::clone(&http), Arc::clone(&state));
                std::thread::spawn(move || http::worker(&http, &state))
            })
            .collect();
        Ok(Viewer {
            http,
            addr,
            workers,
            state,
        })
    }

    /// The address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        match self.addr {
            SocketAddr::V6(a) => format!("http://[{}]:{}/", a.ip(), a.port()),
            SocketAddr::V4(a) => format!("http://{}:{}/", a.ip(), a.port()),
        }
    }

    /// The reader's error if it refused the file (the page then shows it).
    pub fn open_error(&self) -> Option<&str> {
        self.state.open_error()
    }

    /// Serves until the process ends.
    pub fn wait(self) {
        for w in self.workers {
            let _ = w.join();
        }
    }

    /// Stops the workers (requests in flight finish first).
    pub fn stop(self) {
        for _ in &self.workers {
            self.http.unblock();
        }
        for w in self.workers {
            let _ = w.join();
        }
    }
}
