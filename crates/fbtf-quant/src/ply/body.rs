//! The body of a conversion, shared by [`quantize_ply`](super::quantize_ply) and
//! [`decode_ply`](super::decode_ply): the output header, and the vertex records read, converted
//! in parallel and written one fixed-size buffer at a time; later elements passed through.

use std::io::{self, Read, Write};

use rayon::prelude::*;

use super::Stats;
use super::header::{Header, ScalarType, ply_err};
use crate::Error;

/// The output header: the input's comments but those `drop_comment` rejects, `comment` (a line
/// without its newline) if any, the vertex count, `x y z` with their input types (`float` or
/// `double`), `vertex_properties` (whole lines), then the later elements verbatim.
pub(super) fn output_header(
    h: &Header,
    drop_comment: impl Fn(&str) -> bool,
    comment: Option<String>,
    count: u64,
    pos: &[(usize, ScalarType)],
    vertex_properties: &str,
) -> String {
    let mut out = String::from("ply\nformat binary_little_endian 1.0\n");
    for c in &h.comments {
        if !drop_comment(c) {
            out.push_str(c);
            out.push('\n');
        }
    }
    if let Some(c) = comment {
        out.push_str(&c);
        out.push('\n');
    }
    out.push_str(&format!("element vertex {count}\n"));
    let tname = |t: ScalarType| {
        if t == ScalarType::F64 {
            "double"
        } else {
            "float"
        }
    };
    for (n, p) in ["x", "y", "z"].iter().zip(pos) {
        out.push_str(&format!("property {} {n}\n", tname(p.1)));
    }
    out.push_str(vertex_properties);
    for e in &h.elements[1..] {
        for l in &e.lines {
            out.push_str(l);
            out.push('\n');
        }
    }
    out.push_str("end_header\n");
    out
}

/// Reads into `buf` until it is full or the input ends; returns the bytes read.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

fn truncated(h: &Header, stride: usize, count: u64, done: u64, got: usize) -> Error {
    let at = h.len + done * stride as u64 + got as u64;
    ply_err(
        at,
        None,
        format!(
            "input ends inside vertex {} of {count} (vertex records are {stride} bytes)",
            done + (got / stride) as u64
        ),
    )
}

/// Converts the `count` vertex records of `stride` bytes into records of `ostride` bytes,
/// `buffer_vertices` at a time, `convert` in parallel within a buffer; sums what `convert`
/// returns with `add`. The first bad vertex of a buffer is reported (deterministically) as
/// [`Error::Sample`]. Sets `stats.buffer_bytes` and `stats.vertices`.
#[allow(clippy::too_many_arguments)]
pub(super) fn convert_vertices<R, W, T, F>(
    r: &mut R,
    w: &mut W,
    h: &Header,
    (count, stride, ostride): (u64, usize, usize),
    buffer_vertices: usize,
    stats: &mut Stats,
    convert: F,
    add: fn(T, T) -> T,
) -> Result<T, Error>
where
    R: Read,
    W: Write,
    T: Default + Send,
    F: Fn(&[u8], &mut [u8]) -> Result<T, Error> + Sync,
{
    let bufv = buffer_vertices.max(1);
    let mut inb = vec![0u8; bufv * stride];
    let mut outb = vec![0u8; bufv * ostride];
    stats.buffer_bytes = (inb.len() + outb.len()) as u64;
    let mut total = T::default();
    let mut done = 0u64;
    while done < count {
        let k = (count - done).min(bufv as u64) as usize;
        let src = &mut inb[..k * stride];
        let got = read_full(r, src)?;
        if got < src.len() {
            return Err(truncated(h, stride, count, done, got));
        }
        let dst = &mut outb[..k * ostride];
        let res = dst
            .par_chunks_mut(ostride)
            .zip(src.par_chunks(stride))
            .with_min_len(4096)
            .map(|(d, s)| convert(s, d))
            .try_reduce(T::default, |a, b| Ok(add(a, b)));
        match res {
            Ok(t) => total = add(total, t),
            Err(_) => {
                // Report the first bad vertex of the buffer, deterministically.
                let mut scratch = vec![0u8; ostride];
                for (v, s) in src.chunks(stride).enumerate() {
                    if let Err(e) = convert(s, &mut scratch) {
                        let vertex = done + v as u64;
                        return Err(Error::Sample {
                            vertex,
                            offset: h.len + vertex * stride as u64,
                            source: Box::new(e),
                        });
                    }
                }
            }
        }
        w.write_all(dst)?;
        done += k as u64;
    }
    stats.vertices = done;
    Ok(total)
}

/// Passes the elements after `vertex` through (or counts the trailing bytes when there are none).
pub(super) fn write_tail<R: Read, W: Write>(
    r: &mut R,
    w: &mut W,
    h: &Header,
    stats: &mut Stats,
) -> Result<(), Error> {
    if h.elements.len() > 1 {
        stats.passthrough_bytes = io::copy(r, w)?;
    } else {
        stats.trailing_bytes = io::copy(r, &mut io::sink())?;
    }
    Ok(())
}
