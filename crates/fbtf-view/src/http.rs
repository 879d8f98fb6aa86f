//! The HTTP side: the worker loop, replies, byte ranges (RFC 9110 §14).

use std::io::Read;
use std::panic::{AssertUnwindSafe, catch_unwind};

use tiny_http::{Header, Method, Request, Response, StatusCode};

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

/// Answers requests until the server is unblocked. A handler that panicked (a bug: handlers
/// return errors) costs its request a 500, never the worker.
pub fn worker(http: &tiny_http::Server, state: &State) {
    while let Ok(req) = http.recv() {
        let reply = match (req.method(), path_of(req.url())) {
            (Method::Get | Method::Head, path) => {
                let range = req
                    .headers()
                    .iter()
                    .find(|h| h.field.equiv("Range"))
                    .map(|h| h.value.as_str().to_owned());
                catch_unwind(AssertUnwindSafe(|| {
                    api::route(state, path, range.as_deref())
                }))
                .unwrap_or_else(|_| Reply::error(500, "internal error while answering"))
            }
            (m, _) => Reply::error(405, format!("method {m} not allowed: GET or HEAD"))
                .header("Allow", "GET, HEAD"),
        };
        respond(req, reply);
    }
}

/// The path of a request target, without its query (`?…`) or fragment.
fn path_of(url: &str) -> &str {
    let end = url.find(['?', '#']).unwrap_or(url.len());
    &url[..end]
}

fn hdr(name: &str, value: &str) -> Option<Header> {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).ok()
}

/// Sends a reply; a client that went away mid-transfer only ends its connection.
fn respond(req: Request, r: Reply) {
    let mut headers: Vec<Header> = Vec::new();
    headers.extend(hdr("Content-Type", r.ctype));
    headers.extend(hdr("Cache-Control", "no-store"));
    headers.extend(hdr("X-Content-Type-Options", "nosniff"));
    for (k, v) in &r.headers {
        headers.extend(hdr(k, v));
    }
    let status = StatusCode(r.status);
    let _ = match r.body {
        Body::Bytes(b) => {
            let len = b.len();
            req.respond(Response::new(
                status,
                headers,
                std::io::Cursor::new(b),
                Some(len),
                None,
            ))
        }
        Body::Stream(s, len) => match usize::try_from(len) {
            Ok(len) => req.respond(Response::new(status, headers, s, Some(len), None)),
            Err(_) => req.respond(Response::from_string("too large").with_status_code(500)),
        },
    };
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

    #[test]
    fn paths_lose_their_query() {
        assert_eq!(path_of("/api/meta?x=1"), "/api/meta");
        assert_eq!(path_of("/#a"), "/");
    }
}
