//! The HTTP side: the server loop (hyper over tokio), replies, byte ranges (RFC 9110 §14).
//!
//! Each connection is a tokio task, so an idle keep-alive connection costs no thread and never
//! delays another connection; the routes ([`api::route`]) are synchronous and run on tokio's
//! blocking pool, one request at a time per blocking thread. A streamed body is read from its
//! [`Read`] one chunk (at most [`CHUNK`] bytes) at a time, each chunk on the blocking pool,
//! only when the connection is ready for more: memory stays bounded, and a slow or stalled
//! client holds no thread.

use std::convert::Infallible;
use std::io::Read;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use bytes::Bytes;
use http_body::{Frame, SizeHint};
use hyper::body::Incoming;
use hyper::header::{HeaderName, HeaderValue};
use hyper::{Method, Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::server::graceful::GracefulShutdown;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, oneshot};
use tokio::task::JoinHandle;

use crate::api::{self, State};

/// A reply body: bytes in memory, or a stream of known length produced as it is sent.
pub enum Body {
    /// Whole.
    Bytes(Vec<u8>),
    /// Streamed, with its length.
    Stream(Box<dyn Read + Send>, u64),
}

/// One reply.
pub struct Reply {
    /// HTTP status.
    pub status: u16,
    /// `Content-Type`.
    pub ctype: &'static str,
    /// The body.
    pub body: Body,
    /// Other headers.
    pub headers: Vec<(&'static str, String)>,
}

impl Reply {
    /// A 200 reply.
    pub fn ok(ctype: &'static str, body: Vec<u8>) -> Self {
        Reply {
            status: 200,
            ctype,
            body: Body::Bytes(body),
            headers: Vec::new(),
        }
    }

    /// An error: a JSON object `{"error": message, "status": code}`.
    pub fn error(status: u16, msg: impl Into<String>) -> Self {
        let j = serde_json::json!({"error": msg.into(), "status": status});
        Reply {
            status,
            ctype: "application/json",
            body: Body::Bytes(j.to_string().into_bytes()),
            headers: Vec::new(),
        }
    }

    /// With one more header.
    pub fn header(mut self, name: &'static str, value: impl Into<String>) -> Self {
        self.headers.push((name, value.into()));
        self
    }
}

/// Largest piece of a streamed body read and held at once, per response.
pub const CHUNK: u64 = 1 << 20;
/// Connections served at once; further ones wait in the listen queue until one closes.
pub const MAX_CONNECTIONS: usize = 256;
/// An idle keep-alive connection (or one slow to send its request's head) is closed after this.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(20);
/// How long a stopping server waits for the requests in flight.
const GRACE: Duration = Duration::from_secs(10);

type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Accepts connections until `stop` fires (or its sender is dropped), then lets the requests in
/// flight finish (for at most [`GRACE`]).
pub async fn serve(listener: TcpListener, state: Arc<State>, mut stop: oneshot::Receiver<()>) {
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    let graceful = GracefulShutdown::new();
    let mut h1 = hyper::server::conn::http1::Builder::new();
    h1.timer(TokioTimer::new())
        .header_read_timeout(IDLE_TIMEOUT)
        .title_case_headers(true);
    loop {
        let slot = tokio::select! {
            biased;
            _ = &mut stop => break,
            s = Arc::clone(&slots).acquire_owned() => match s {
                Ok(s) => s,
                Err(_) => break,
            },
        };
        let sock = tokio::select! {
            biased;
            _ = &mut stop => break,
            r = listener.accept() => match r {
                Ok((sock, _)) => sock,
                Err(_) => {
                    // out of descriptors or an aborted handshake: try again shortly
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    continue;
                }
            },
        };
        let _ = sock.set_nodelay(true);
        let state = Arc::clone(&state);
        let svc = hyper::service::service_fn(move |req| {
            let state = Arc::clone(&state);
            async move { Ok::<_, Infallible>(answer(req, state).await) }
        });
        let conn = graceful.watch(h1.serve_connection(TokioIo::new(sock), svc));
        tokio::spawn(async move {
            // a client that went away (or sent garbage) only ends its own connection
            let _ = conn.await;
            drop(slot);
        });
    }
    drop(listener);
    let _ = tokio::time::timeout(GRACE, graceful.shutdown()).await;
}

/// Answers one request. A handler that panicked (a bug: handlers return errors) costs its
/// request a 500, never the server.
async fn answer(req: Request<Incoming>, state: Arc<State>) -> Response<Out> {
    let method = req.method().clone();
    let reply = if method == Method::GET || method == Method::HEAD {
        let path = path_of(req.uri().path()).to_owned();
        let range = req
            .headers()
            .get(hyper::header::RANGE)
            .and_then(|v| v.to_str().ok())
            .map(str::to_owned);
        tokio::task::spawn_blocking(move || {
            catch_unwind(AssertUnwindSafe(|| {
                api::route(&state, &path, range.as_deref())
            }))
        })
        .await
        .ok()
        .and_then(Result::ok)
        .unwrap_or_else(|| Reply::error(500, "internal error while answering"))
    } else {
        Reply::error(405, format!("method {method} not allowed: GET or HEAD"))
            .header("Allow", "GET, HEAD")
    };
    respond(reply, method == Method::HEAD)
}

/// The path of a request target, without its query (`?…`) or fragment.
fn path_of(url: &str) -> &str {
    let end = url.find(['?', '#']).unwrap_or(url.len());
    &url[..end]
}

/// The response for a reply; for a HEAD request its headers only.
fn respond(r: Reply, head: bool) -> Response<Out> {
    let (len, body) = match r.body {
        Body::Bytes(b) => (b.len() as u64, Out(Inner::Bytes(Bytes::from(b)))),
        Body::Stream(s, len) => (
            len,
            Out(Inner::Stream(Streamed {
                reader: Some(s),
                left: len,
                pending: None,
            })),
        ),
    };
    let mut resp = Response::new(if head { Out(Inner::Done) } else { body });
    *resp.status_mut() =
        StatusCode::from_u16(r.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let h = resp.headers_mut();
    let mut put = |k: &str, v: &str| {
        if let (Ok(k), Ok(v)) = (
            HeaderName::from_bytes(k.as_bytes()),
            HeaderValue::from_str(v),
        ) {
            h.append(k, v);
        }
    };
    put("Content-Type", r.ctype);
    put("Cache-Control", "no-store");
    put("X-Content-Type-Options", "nosniff");
    put("Content-Length", &len.to_string());
    for (k, v) in &r.headers {
        put(k, v);
    }
    resp
}

/// A response body as hyper sends it.
pub struct Out(Inner);

enum Inner {
    /// Nothing (left).
    Done,
    /// Whole, not yet sent.
    Bytes(Bytes),
    /// Streamed.
    Stream(Streamed),
}

/// A read result of the blocking pool: the reader back, and its next chunk.
type Chunk = (Box<dyn Read + Send>, std::io::Result<Vec<u8>>);

/// A body of known length read one chunk at a time on the blocking pool.
struct Streamed {
    /// The source, while no read of it is in flight.
    reader: Option<Box<dyn Read + Send>>,
    /// Bytes still to send (including a chunk being read).
    left: u64,
    /// The read in flight.
    pending: Option<JoinHandle<Chunk>>,
}

impl Streamed {
    fn poll_chunk(&mut self, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, BoxError>>> {
        if self.pending.is_none() {
            let Some(mut r) = self.reader.take().filter(|_| self.left > 0) else {
                return Poll::Ready(None);
            };
            let n = self.left.min(CHUNK);
            self.pending = Some(tokio::task::spawn_blocking(move || {
                let mut buf = Vec::with_capacity(n as usize);
                let got = (&mut r).take(n).read_to_end(&mut buf).map(|_| buf);
                (r, got)
            }));
        }
        let Some(p) = self.pending.as_mut() else {
            return Poll::Ready(None);
        };
        let done = match Pin::new(p).poll(cx) {
            Poll::Pending => return Poll::Pending,
            Poll::Ready(d) => d,
        };
        self.pending = None;
        match done {
            Ok((r, Ok(buf))) if !buf.is_empty() => {
                self.left -= buf.len() as u64;
                self.reader = Some(r);
                Poll::Ready(Some(Ok(Frame::data(Bytes::from(buf)))))
            }
            Ok((_, Ok(_))) => {
                self.left = 0;
                Poll::Ready(Some(Err("the body ended before its length".into())))
            }
            Ok((_, Err(e))) => {
                self.left = 0;
                Poll::Ready(Some(Err(e.into())))
            }
            // the reader panicked: this response is cut short, the server goes on
            Err(e) => {
                self.left = 0;
                Poll::Ready(Some(Err(e.into())))
            }
        }
    }
}

impl http_body::Body for Out {
    type Data = Bytes;
    type Error = BoxError;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, BoxError>>> {
        let inner = &mut self.get_mut().0;
        match inner {
            Inner::Done => Poll::Ready(None),
            Inner::Bytes(_) => match std::mem::replace(inner, Inner::Done) {
                Inner::Bytes(b) => Poll::Ready(Some(Ok(Frame::data(b)))),
                _ => Poll::Ready(None),
            },
            Inner::Stream(s) => s.poll_chunk(cx),
        }
    }

    fn is_end_stream(&self) -> bool {
        match &self.0 {
            Inner::Done => true,
            Inner::Bytes(b) => b.is_empty(),
            Inner::Stream(s) => s.left == 0 && s.pending.is_none(),
        }
    }

    fn size_hint(&self) -> SizeHint {
        SizeHint::with_exact(match &self.0 {
            Inner::Done => 0,
            Inner::Bytes(b) => b.len() as u64,
            Inner::Stream(s) => s.left,
        })
    }
}

/// What a `Range` header asks of a body of `len` bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Range {
    /// The whole body (no header, or one ignored as RFC 9110 §14.2 allows: another unit,
    /// several ranges, invalid syntax).
    Full,
    /// Bytes `start..=end`.
    Part(u64, u64),
    /// Nothing of it can be served (416).
    Unsatisfiable,
}

/// Parses a single `bytes=` range (RFC 9110 §14.1.2) against a body of `len` bytes.
pub fn parse_range(h: Option<&str>, len: u64) -> Range {
    let Some(h) = h else { return Range::Full };
    let Some(spec) = h.trim().strip_prefix("bytes=") else {
        return Range::Full;
    };
    if spec.contains(',') {
        return Range::Full;
    }
    let Some((a, b)) = spec.trim().split_once('-') else {
        return Range::Full;
    };
    let num = |s: &str| -> Option<u64> {
        let s = s.trim();
        if s.is_empty() || !s.bytes().all(|c| c.is_ascii_digit()) {
            return None;
        }
        s.parse().ok()
    };
    match (a.trim().is_empty(), b.trim().is_empty()) {
        // suffix: the last n bytes
        (true, false) => match num(b) {
            Some(n) if n > 0 && len > 0 => Range::Part(len - n.min(len), len - 1),
            Some(_) => Range::Unsatisfiable,
            None => Range::Full,
        },
        (false, _) => {
            let Some(s) = num(a) else { return Range::Full };
            let e = if b.trim().is_empty() {
                u64::MAX
            } else {
                match num(b) {
                    Some(e) if e >= s => e,
                    _ => return Range::Full,
                }
            };
            if s >= len {
                Range::Unsatisfiable
            } else {
                Range::Part(s, e.min(len - 1))
            }
        }
        (true, true) => Range::Full,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        assert_eq!(parse_range(None, 10), Range::Full);
        assert_eq!(parse_range(Some("bytes=0-3"), 10), Range::Part(0, 3));
        assert_eq!(parse_range(Some("bytes=5-"), 10), Range::Part(5, 9));
        assert_eq!(parse_range(Some("bytes=5-100"), 10), Range::Part(5, 9));
        assert_eq!(parse_range(Some("bytes=-3"), 10), Range::Part(7, 9));
        assert_eq!(parse_range(Some("bytes=-30"), 10), Range::Part(0, 9));
        assert_eq!(parse_range(Some("bytes=10-"), 10), Range::Unsatisfiable);
        assert_eq!(parse_range(Some("bytes=99-100"), 10), Range::Unsatisfiable);
        assert_eq!(parse_range(Some("bytes=-0"), 10), Range::Unsatisfiable);
        assert_eq!(parse_range(Some("bytes=4-2"), 10), Range::Full);
        assert_eq!(parse_range(Some("bytes=0-1,4-5"), 10), Range::Full);
        assert_eq!(parse_range(Some("items=0-1"), 10), Range::Full);
        assert_eq!(parse_range(Some("bytes=a-b"), 10), Range::Full);
        assert_eq!(parse_range(Some("bytes=+1-2"), 10), Range::Full);
        assert_eq!(
            parse_range(Some("bytes=18446744073709551615-"), 10),
            Range::Unsatisfiable
        );
        assert_eq!(
            parse_range(Some("bytes=0-99999999999999999999999"), 10),
            Range::Full
        );
    }

    /// The frames of a body, or the error that cut it short.
    fn frames(rt: &tokio::runtime::Runtime, mut body: Out) -> (Vec<usize>, Vec<u8>, bool) {
        use http_body::Body as _;
        rt.block_on(async {
            let (mut sizes, mut all) = (Vec::new(), Vec::new());
            while let Some(f) = std::future::poll_fn(|cx| Pin::new(&mut body).poll_frame(cx)).await
            {
                let Ok(f) = f else {
                    return (sizes, all, true);
                };
                let d = f.into_data().unwrap_or_default();
                sizes.push(d.len());
                all.extend_from_slice(&d);
            }
            (sizes, all, false)
        })
    }

    fn stream(r: impl Read + Send + 'static, len: u64) -> Reply {
        Reply {
            status: 200,
            ctype: "application/octet-stream",
            body: Body::Stream(Box::new(r), len),
            headers: vec![("X-Test", "1".into())],
        }
    }

    #[test]
    fn streamed_bodies_go_in_bounded_chunks_and_head_sends_none() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let len = 3 * CHUNK + 5;
        let data: Vec<u8> = (0..len).map(|i| (i % 251) as u8).collect();
        let resp = respond(stream(std::io::Cursor::new(data.clone()), len), false);
        assert_eq!(resp.status(), 200);
        let h = resp.headers();
        assert_eq!(h["content-length"], len.to_string().as_str());
        assert_eq!(h["cache-control"], "no-store");
        assert_eq!(h["x-content-type-options"], "nosniff");
        assert_eq!(h["x-test"], "1");
        let (sizes, all, cut) = frames(&rt, resp.into_body());
        assert!(!cut);
        assert_eq!(sizes.len(), 4, "{sizes:?}");
        assert!(sizes.iter().all(|&n| n as u64 <= CHUNK), "{sizes:?}");
        assert!(all == data);

        // HEAD: the length, no body, and the reader never read
        let resp = respond(stream(std::io::Cursor::new(data), len), true);
        assert_eq!(resp.headers()["content-length"], len.to_string().as_str());
        assert!(frames(&rt, resp.into_body()).0.is_empty());

        // a reader shorter than its length, one that fails, one that panics: the body is cut
        // short with an error (hyper then closes that connection), nothing else happens
        let resp = respond(stream(std::io::Cursor::new(vec![7u8; 10]), 20), false);
        let (sizes, _, cut) = frames(&rt, resp.into_body());
        assert_eq!((sizes, cut), (vec![10], true));
        struct Failing(bool);
        impl Read for Failing {
            fn read(&mut self, _: &mut [u8]) -> std::io::Result<usize> {
                if self.0 {
                    panic!("a bug in a reader");
                }
                Err(std::io::Error::other("disk gone"))
            }
        }
        for panics in [false, true] {
            let resp = respond(stream(Failing(panics), 20), false);
            assert_eq!(frames(&rt, resp.into_body()), (vec![], vec![], true));
        }
    }

    #[test]
    fn paths_lose_their_query() {
        assert_eq!(path_of("/api/meta?x=1"), "/api/meta");
        assert_eq!(path_of("/#a"), "/");
    }
}
