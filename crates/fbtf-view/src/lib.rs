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
//! the file system. The server is [hyper](https://hyper.rs) (HTTP/1.1) on a small tokio runtime:
//! every connection is a task, so idle keep-alive connections never hold back a new one (they
//! are closed after 20 s idle; at most 256 are served at once). Memory is bounded whatever the
//! file's size: the handlers run on a bounded pool of blocking threads ([`ViewOptions::workers`]),
//! a response is produced one tile-aligned slab at a time and sent in chunks of at most 1 MiB,
//! each read only when the client is ready for it. A file the reader refuses is still served:
//! the page shows the reader's error (FB code, location) instead of a picture.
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
use std::time::Duration;

use tokio::sync::oneshot;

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
    /// Threads answering requests at once: the routes and the reads of streamed bodies
    /// (at least 1).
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
    rt: tokio::runtime::Runtime,
    server: tokio::task::JoinHandle<()>,
    stop: oneshot::Sender<()>,
    addr: SocketAddr,
    state: Arc<api::State>,
}

impl Viewer {
    /// Opens `path` and starts serving it.
    pub fn start(path: &Path, opts: &ViewOptions) -> Result<Viewer, Error> {
        let state = Arc::new(api::State::open(path)?);
        let want = SocketAddr::new(opts.bind, opts.port);
        let bind_err = |e: std::io::Error| Error::Bind {
            addr: want,
            msg: e.to_string(),
        };
        let listener = std::net::TcpListener::bind(want).map_err(bind_err)?;
        listener.set_nonblocking(true).map_err(bind_err)?;
        let addr = listener.local_addr().map_err(bind_err)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .max_blocking_threads(opts.workers.max(1))
            .thread_name("fbtf-view")
            .enable_io()
            .enable_time()
            .build()
            .map_err(bind_err)?;
        let listener = {
            let _in_rt = rt.enter();
            tokio::net::TcpListener::from_std(listener).map_err(bind_err)?
        };
        let (stop, stopped) = oneshot::channel();
        let server = rt.spawn(http::serve(listener, Arc::clone(&state), stopped));
        Ok(Viewer {
            rt,
            server,
            stop,
            addr,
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
        let Viewer {
            rt, server, stop, ..
        } = self;
        let _ = rt.block_on(server);
        drop(stop);
    }

    /// Stops the server: no new connections; the requests in flight finish first (for at most
    /// a few seconds), idle connections are closed.
    pub fn stop(self) {
        let Viewer {
            rt, server, stop, ..
        } = self;
        let _ = stop.send(());
        let _ = rt.block_on(server);
        rt.shutdown_timeout(Duration::from_secs(1));
    }
}
