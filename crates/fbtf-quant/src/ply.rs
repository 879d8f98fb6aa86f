//! Streaming quantization of binary little-endian PLY point streams (thesis section 9.4).
//!
//! [`quantize_ply`] reads a `vertex` element with `x y z`, `nx ny nz` (`float` or `double`) and
//! `red green blue` (`uchar`, or `float`/`double` in `[0, 1]`), and writes a PLY whose vertices
//! keep `x y z` (same types, same bytes) and carry the appearance word as `property uint
//! appearance`; the scheme id is written as the header line `comment fbtf-appearance-scheme ID`.
//! [`decode_ply`] goes back to `float nx ny nz` and `uchar red green blue`.
//!
//! Both work on fixed-size buffers of vertices (read, convert, write), so memory does not depend
//! on the input size. Elements after `vertex` (faces, ...) are passed through unchanged; the
//! `vertex` element must come first. Other vertex properties are dropped (listed in [`Stats`]).
//!
//! The header parser never panics: malformed input is an [`Error::Ply`] with the byte offset
//! and, in the header, the 1-based line number.

use std::io::{self, BufRead, BufReader, Read, Write};

use rayon::prelude::*;
use serde::Serialize;

use crate::Error;
use crate::colour::ColourDecode;
use crate::normal::{NormalEncoder, NormalScheme, prepare_normal};
use crate::word::{AppearanceScheme, pack};

/// The header comment that names the scheme of the `appearance` property.
pub const SCHEME_COMMENT: &str = "fbtf-appearance-scheme";
/// The name of the quantized property.
pub const WORD_PROPERTY: &str = "appearance";
/// Longest header accepted, in bytes.
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// What to do with a sample that cannot be encoded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum InvalidPolicy {
    /// Stop with an error naming the vertex (default).
    #[default]
    Error,
    /// Replace: a normal with a NaN or infinite component or of zero length becomes `+Z`, a NaN
    /// colour channel becomes 0; the replacements are counted in [`Stats`].
    Replace,
}

/// Options of [`quantize_ply`].
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Options {
    /// The scheme to write.
    pub scheme: AppearanceScheme,
    /// The normal encoder (`None`: the scheme's nearest encoder).
    pub encoder: Option<NormalEncoder>,
    /// Vertices per buffer (at least 1).
    pub buffer_vertices: usize,
    /// Bad samples.
    pub invalid: InvalidPolicy,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            scheme: AppearanceScheme::default(),
            encoder: None,
            buffer_vertices: 1 << 18,
            invalid: InvalidPolicy::Error,
        }
    }
}

/// Options of [`decode_ply`].
#[derive(Clone, Copy, Debug, Serialize)]
pub struct DecodeOptions {
    /// The scheme, overriding the input's `comment fbtf-appearance-scheme` line (which is
    /// required when this is `None`).
    pub scheme: Option<AppearanceScheme>,
    /// Vertices per buffer (at least 1).
    pub buffer_vertices: usize,
    /// Words with an unused normal code: `Error` stops; `Replace` writes the normal `(0, 0, 0)`.
    pub invalid: InvalidPolicy,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            scheme: None,
            buffer_vertices: 1 << 18,
            invalid: InvalidPolicy::Error,
        }
    }
}

/// What a conversion did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Stats {
    /// The scheme id written or read.
    pub scheme: String,
    /// Vertices converted.
    pub vertices: u64,
    /// Invalid normals replaced (policy `Replace`), or invalid words decoded to zero.
    pub replaced_normals: u64,
    /// Colours with a NaN channel replaced (policy `Replace`).
    pub replaced_colours: u64,
    /// Float colour channels outside `[0, 1]` that were clamped.
    pub clamped_channels: u64,
    /// Vertex properties not carried over.
    pub dropped_properties: Vec<String>,
    /// Bytes of later elements passed through unchanged.
    pub passthrough_bytes: u64,
    /// Bytes after the last element that were ignored.
    pub trailing_bytes: u64,
    /// Bytes of the two conversion buffers (the memory use that grows with `buffer_vertices`).
    pub buffer_bytes: u64,
}

/// A PLY scalar type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScalarType {
    /// `char` / `int8`
    I8,
    /// `uchar` / `uint8`
    U8,
    /// `short` / `int16`
    I16,
    /// `ushort` / `uint16`
    U16,
    /// `int` / `int32`
    I32,
    /// `uint` / `uint32`
    U32,
    /// `float` / `float32`
    F32,
    /// `double` / `float64`
    F64,
}

impl ScalarType {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn read_f64(self, b: &[u8]) -> f64 {
        match self {
            Self::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Self::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
            Self::U8 => b[0] as f64,
            Self::I8 => b[0] as i8 as f64,
            Self::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Self::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Self::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Self::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        }
    }
}

/// A property declaration.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Property {
    /// `property TYPE NAME`
    Scalar {
        /// Name.
        name: String,
        /// Type.
        ty: ScalarType,
    },
    /// `property list COUNT_TYPE ITEM_TYPE NAME`
    List {
        /// Name.
        name: String,
    },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name } => name,
        }
    }
}

/// An element declaration.
#[derive(Clone, Debug)]
pub struct Element {
    /// Name.
    pub name: String,
    /// Number of records.
    pub count: u64,
    /// Properties in order.
    pub properties: Vec<Property>,
    /// The declaration's header lines, verbatim.
    pub lines: Vec<String>,
}

/// A parsed PLY header.
#[derive(Clone, Debug)]
pub struct Header {
    /// `comment` and `obj_info` lines, verbatim, in order.
    pub comments: Vec<String>,
    /// Elements in order.
    pub elements: Vec<Element>,
    /// Header length in bytes (the body starts here).
    pub len: u64,
}

fn ply_err(offset: u64, line: Option<usize>, message: impl Into<String>) -> Error {
    Error::Ply {
        offset,
        line,
        message: message.into(),
    }
}

/// Reads and parses a PLY header (up to and including the `end_header` line).
///
/// Accepts `\n` or `\r\n` line ends. Only `format binary_little_endian 1.0` is accepted.
pub fn parse_header<R: BufRead>(r: &mut R) -> Result<Header, Error> {
    let mut offset = 0u64;
    let mut lineno = 0usize;
    let mut comments = Vec::new();
    let mut elements: Vec<Element> = Vec::new();
    let mut saw_format = false;
    let mut raw = Vec::new();
    loop {
        raw.clear();
        let line_start = offset;
        lineno += 1;
        let limit = (MAX_HEADER_BYTES as u64).saturating_sub(offset) + 1;
        let n = r.by_ref().take(limit).read_until(b'\n', &mut raw)?;
        offset += n as u64;
        if n == 0 {
            return Err(ply_err(
                line_start,
                Some(lineno),
                if lineno == 1 {
                    "empty input: not a PLY file"
                } else {
                    "input ends inside the header (no end_header line)"
                },
            ));
        }
        if offset > MAX_HEADER_BYTES as u64 {
            return Err(ply_err(
                line_start,
                Some(lineno),
                format!("header longer than {MAX_HEADER_BYTES} bytes"),
            ));
        }
        if raw.last() != Some(&b'\n') {
            return Err(ply_err(
                offset,
                Some(lineno),
                "input ends inside the header (line without a line end)",
            ));
        }
        raw.pop();
        if raw.last() == Some(&b'\r') {
            raw.pop();
        }
        let Ok(text) = std::str::from_utf8(&raw) else {
            return Err(ply_err(
                line_start,
                Some(lineno),
                "header line is not ASCII text",
            ));
        };
        if !text.is_ascii() {
            return Err(ply_err(
                line_start,
                Some(lineno),
                "header line is not ASCII text",
            ));
        }
        let text = text.to_string();
        let mut words = text.split_ascii_whitespace();
        let first = words.next().unwrap_or("");
        let err = |m: String| ply_err(line_start, Some(lineno), m);
        if lineno == 1 {
            if text != "ply" {
                return Err(err("not a PLY file: the first line must be \"ply\"".into()));
            }
            continue;
        }
        match first {
            "format" => {
                let rest: Vec<&str> = words.collect();
                if saw_format {
                    return Err(err("second format line".into()));
                }
                if rest != ["binary_little_endian", "1.0"] {
                    return Err(err(format!(
                        "unsupported format {:?}: only \"binary_little_endian 1.0\" is accepted",
                        rest.join(" ")
                    )));
                }
                saw_format = true;
            }
            "comment" | "obj_info" => comments.push(text.clone()),
            "element" => {
                let (Some(name), Some(count), None) = (words.next(), words.next(), words.next())
                else {
                    return Err(err("expected \"element NAME COUNT\"".into()));
                };
                let Ok(count) = count.parse::<u64>() else {
                    return Err(err(format!(
                        "element count {count:?} is not a non-negative integer"
                    )));
                };
                if elements.iter().any(|e| e.name == name) {
                    return Err(err(format!("element {name:?} declared twice")));
                }
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                    lines: vec![text.clone()],
                });
            }
            "property" => {
                let Some(el) = elements.last_mut() else {
                    return Err(err("property before any element".into()));
                };
                let w: Vec<&str> = words.collect();
                let prop = match w.as_slice() {
                    ["list", ct, it, name] => {
                        let (Some(ct), Some(_)) = (ScalarType::parse(ct), ScalarType::parse(it))
                        else {
                            return Err(err(format!("unknown type in list property {name:?}")));
                        };
                        if matches!(ct, ScalarType::F32 | ScalarType::F64) {
                            return Err(err(format!("list property {name:?} has a float count type")));
                        }
                        Property::List {
                            name: name.to_string(),
                        }
                    }
                    [ty, name] => {
                        let Some(ty) = ScalarType::parse(ty) else {
                            return Err(err(format!("unknown property type {ty:?}")));
                        };
                        Property::Scalar {
                            name: name.to_string(),
                            ty,
                        }
                    }
                    _ => return Err(err("expected \"property TYPE NAME\" or \"property list COUNT_TYPE ITEM_TYPE NAME\"".into())),
                };
                if el.properties.iter().any(|p| p.name() == prop.name()) {
                    return Err(err(format!("property {:?} declared twice", prop.name())));
                }
                el.properties.push(prop);
                el.lines.push(text.clone());
            }
            "end_header" => {
                if words.next().is_some() {
                    return Err(err("text after end_header".into()));
                }
                if !saw_format {
                    return Err(err("no format line before end_header".into()));
                }
                return Ok(Header {
                    comments,
                    elements,
                    len: offset,
                });
            }
            "" => return Err(err("empty header line".into())),
            other => return Err(err(format!("unknown header keyword {other:?}"))),
        }
        if !saw_format && lineno == 2 {
            return Err(err("the second line must be the format line".into()));
        }
    }
}

/// Byte layout of the vertex element: stride and each scalar property's offset and type.
struct VertexLayout {
    stride: usize,
    props: Vec<(String, usize, ScalarType)>,
}

impl VertexLayout {
    fn new(el: &Element, header_len: u64) -> Result<Self, Error> {
        let mut props = Vec::new();
        let mut off = 0usize;
        for p in &el.properties {
            match p {
                Property::Scalar { name, ty } => {
                    props.push((name.clone(), off, *ty));
                    off += ty.size();
                }
                Property::List { name } => {
                    return Err(ply_err(
                        header_len,
                        None,
                        format!(
                            "vertex property {name:?} is a list: vertex records must have a fixed size"
                        ),
                    ));
                }
            }
        }
        if off == 0 {
            return Err(ply_err(
                header_len,
                None,
                "vertex element has no properties",
            ));
        }
        Ok(Self { stride: off, props })
    }

    fn find(&self, name: &str) -> Option<(usize, ScalarType)> {
        self.props.iter().find(|p| p.0 == name).map(|p| (p.1, p.2))
    }

    fn require(
        &self,
        name: &str,
        types: &[ScalarType],
        at: u64,
    ) -> Result<(usize, ScalarType), Error> {
        match self.find(name) {
            Some((o, t)) if types.contains(&t) => Ok((o, t)),
            Some((_, t)) => Err(ply_err(
                at,
                None,
                format!("vertex property {name:?} has type {t:?}, expected one of {types:?}"),
            )),
            None => Err(ply_err(
                at,
                None,
                format!("vertex element lacks property {name:?}"),
            )),
        }
    }
}

const FLOATS: &[ScalarType] = &[ScalarType::F32, ScalarType::F64];

fn vertex_element(h: &Header) -> Result<&Element, Error> {
    match h.elements.first() {
        Some(e) if e.name == "vertex" => Ok(e),
        _ => Err(ply_err(h.len, None, "the first element must be \"vertex\"")),
    }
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

fn write_tail<R: Read, W: Write>(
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

/// Quantizes a PLY stream: see the [module documentation](self).
pub fn quantize_ply<R: Read, W: Write>(r: R, w: W, opts: &Options) -> Result<Stats, Error> {
    let scheme = opts.scheme;
    let encoder = opts.encoder.unwrap_or(scheme.normal.default_encoder());
    scheme.check_encoder(encoder)?;
    let mut r = BufReader::with_capacity(1 << 16, r);
    let mut w = io::BufWriter::with_capacity(1 << 16, w);
    let h = parse_header(&mut r)?;
    let el = vertex_element(&h)?;
    let lay = VertexLayout::new(el, h.len)?;
    let pos: Vec<(usize, ScalarType)> = ["x", "y", "z"]
        .iter()
        .map(|n| lay.require(n, FLOATS, h.len))
        .collect::<Result<_, _>>()?;
    let nrm: Vec<(usize, ScalarType)> = ["nx", "ny", "nz"]
        .iter()
        .map(|n| lay.require(n, FLOATS, h.len))
        .collect::<Result<_, _>>()?;
    let col: Vec<(usize, ScalarType)> = ["red", "green", "blue"]
        .iter()
        .map(|n| {
            lay.require(
                n,
                &[ScalarType::U8, ScalarType::F32, ScalarType::F64],
                h.len,
            )
        })
        .collect::<Result<_, _>>()?;
    let col_u8 = col[0].1 == ScalarType::U8;
    if col.iter().any(|c| (c.1 == ScalarType::U8) != col_u8) {
        return Err(ply_err(
            h.len,
            None,
            "red, green and blue must all be uchar or all be float",
        ));
    }
    let known = ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"];
    let mut stats = Stats {
        scheme: scheme.id().to_string(),
        dropped_properties: lay
            .props
            .iter()
            .filter(|p| !known.contains(&p.0.as_str()))
            .map(|p| p.0.clone())
            .collect(),
        ..Stats::default()
    };

    // Output header.
    let mut out = String::from("ply\nformat binary_little_endian 1.0\n");
    for c in &h.comments {
        if !c.starts_with(&format!("comment {SCHEME_COMMENT}")) {
            out.push_str(c);
            out.push('\n');
        }
    }
    out.push_str(&format!("comment {SCHEME_COMMENT} {}\n", scheme.id()));
    out.push_str(&format!("element vertex {}\n", el.count));
    let tname = |t: ScalarType| {
        if t == ScalarType::F64 {
            "double"
        } else {
            "float"
        }
    };
    for (n, p) in ["x", "y", "z"].iter().zip(&pos) {
        out.push_str(&format!("property {} {n}\n", tname(p.1)));
    }
    out.push_str(&format!("property uint {WORD_PROPERTY}\n"));
    for e in &h.elements[1..] {
        for l in &e.lines {
            out.push_str(l);
            out.push('\n');
        }
    }
    out.push_str("end_header\n");
    w.write_all(out.as_bytes())?;

    let pos_bytes: usize = pos.iter().map(|p| p.1.size()).sum();
    let ostride = pos_bytes + 4;
    let bufv = opts.buffer_vertices.max(1);
    let mut inb = vec![0u8; bufv * lay.stride];
    let mut outb = vec![0u8; bufv * ostride];
    stats.buffer_bytes = (inb.len() + outb.len()) as u64;
    let replace = opts.invalid == InvalidPolicy::Replace;
    let plus_z = encoder.encode_prepared([0.0, 0.0, 1.0]);

    // One vertex: returns (replaced normal, replaced colour, clamped channels).
    let convert = |src: &[u8], dst: &mut [u8]| -> Result<(u64, u64, u64), Error> {
        let mut o = 0;
        for p in &pos {
            let s = p.1.size();
            dst[o..o + s].copy_from_slice(&src[p.0..p.0 + s]);
            o += s;
        }
        let n = [
            nrm[0].1.read_f64(&src[nrm[0].0..]) as f32,
            nrm[1].1.read_f64(&src[nrm[1].0..]) as f32,
            nrm[2].1.read_f64(&src[nrm[2].0..]) as f32,
        ];
        let (code, rn) = match prepare_normal(n) {
            Ok(p) => (encoder.encode_prepared(p), 0),
            Err(e) if !replace => return Err(e),
            Err(_) => (plus_z, 1),
        };
        let (colour, rc, cl) = if col_u8 {
            (
                scheme
                    .colour
                    .encode_rgb8([src[col[0].0], src[col[1].0], src[col[2].0]]),
                0,
                0,
            )
        } else {
            let mut c = [
                col[0].1.read_f64(&src[col[0].0..]) as f32,
                col[1].1.read_f64(&src[col[1].0..]) as f32,
                col[2].1.read_f64(&src[col[2].0..]) as f32,
            ];
            let cl = c.iter().filter(|x| **x < 0.0 || **x > 1.0).count() as u64;
            let mut rc = 0;
            if c.iter().any(|x| x.is_nan()) {
                if !replace {
                    return Err(Error::InvalidColour { colour: c });
                }
                c = c.map(|x| if x.is_nan() { 0.0 } else { x });
                rc = 1;
            }
            (scheme.colour.encode_rgbf(c)?, rc, cl)
        };
        dst[o..o + 4].copy_from_slice(&pack(code, colour).to_le_bytes());
        Ok((rn, rc, cl))
    };

    let mut done = 0u64;
    while done < el.count {
        let k = (el.count - done).min(bufv as u64) as usize;
        let src = &mut inb[..k * lay.stride];
        let got = read_full(&mut r, src)?;
        if got < src.len() {
            return Err(truncated(&h, lay.stride, el.count, done, got));
        }
        let dst = &mut outb[..k * ostride];
        let res = dst
            .par_chunks_mut(ostride)
            .zip(src.par_chunks(lay.stride))
            .with_min_len(4096)
            .map(|(d, s)| convert(s, d))
            .try_reduce(|| (0, 0, 0), |a, b| Ok((a.0 + b.0, a.1 + b.1, a.2 + b.2)));
        match res {
            Ok((rn, rc, cl)) => {
                stats.replaced_normals += rn;
                stats.replaced_colours += rc;
                stats.clamped_channels += cl;
            }
            Err(_) => {
                // Report the first bad vertex of the buffer, deterministically.
                let mut scratch = vec![0u8; ostride];
                for (v, s) in src.chunks(lay.stride).enumerate() {
                    if let Err(e) = convert(s, &mut scratch) {
                        let vertex = done + v as u64;
                        return Err(Error::Sample {
                            vertex,
                            offset: h.len + vertex * lay.stride as u64,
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
    write_tail(&mut r, &mut w, &h, &mut stats)?;
    w.flush()?;
    Ok(stats)
}

/// Decodes a quantized PLY stream back to float normals and `uchar` colours: see the
/// [module documentation](self).
pub fn decode_ply<R: Read, W: Write>(r: R, w: W, opts: &DecodeOptions) -> Result<Stats, Error> {
    let mut r = BufReader::with_capacity(1 << 16, r);
    let mut w = io::BufWriter::with_capacity(1 << 16, w);
    let h = parse_header(&mut r)?;
    let prefix = format!("comment {SCHEME_COMMENT} ");
    let named = h
        .comments
        .iter()
        .find_map(|c| c.strip_prefix(&prefix).map(|s| s.trim().to_string()));
    let scheme = match (opts.scheme, named) {
        (Some(s), _) => s,
        (None, Some(id)) => AppearanceScheme::from_id(&id)?,
        (None, None) => {
            return Err(ply_err(
                h.len,
                None,
                format!("no \"comment {SCHEME_COMMENT} ID\" line and no scheme given"),
            ));
        }
    };
    let el = vertex_element(&h)?;
    let lay = VertexLayout::new(el, h.len)?;
    let pos: Vec<(usize, ScalarType)> = ["x", "y", "z"]
        .iter()
        .map(|n| lay.require(n, FLOATS, h.len))
        .collect::<Result<_, _>>()?;
    let (wo, _) = lay.require(WORD_PROPERTY, &[ScalarType::U32], h.len)?;
    let known = ["x", "y", "z", WORD_PROPERTY];
    let mut stats = Stats {
        scheme: scheme.id().to_string(),
        dropped_properties: lay
            .props
            .iter()
            .filter(|p| !known.contains(&p.0.as_str()))
            .map(|p| p.0.clone())
            .collect(),
        ..Stats::default()
    };
    let mut out = String::from("ply\nformat binary_little_endian 1.0\n");
    for c in &h.comments {
        if !c.starts_with(&prefix) {
            out.push_str(c);
            out.push('\n');
        }
    }
    out.push_str(&format!("element vertex {}\n", el.count));
    let tname = |t: ScalarType| {
        if t == ScalarType::F64 {
            "double"
        } else {
            "float"
        }
    };
    for (n, p) in ["x", "y", "z"].iter().zip(&pos) {
        out.push_str(&format!("property {} {n}\n", tname(p.1)));
    }
    out.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    out.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    for e in &h.elements[1..] {
        for l in &e.lines {
            out.push_str(l);
            out.push('\n');
        }
    }
    out.push_str("end_header\n");
    w.write_all(out.as_bytes())?;

    let pos_bytes: usize = pos.iter().map(|p| p.1.size()).sum();
    let ostride = pos_bytes + 15;
    let bufv = opts.buffer_vertices.max(1);
    let mut inb = vec![0u8; bufv * lay.stride];
    let mut outb = vec![0u8; bufv * ostride];
    stats.buffer_bytes = (inb.len() + outb.len()) as u64;
    let replace = opts.invalid == InvalidPolicy::Replace;
    let convert = |src: &[u8], dst: &mut [u8]| -> Result<u64, Error> {
        let mut o = 0;
        for p in &pos {
            let s = p.1.size();
            dst[o..o + s].copy_from_slice(&src[p.0..p.0 + s]);
            o += s;
        }
        let word = u32::from_le_bytes([src[wo], src[wo + 1], src[wo + 2], src[wo + 3]]);
        let (n, c, bad) = match scheme.decode(word) {
            Ok((n, c)) => (n, c, 0),
            Err(e) if !replace => return Err(e),
            Err(_) => {
                let (_, c) = crate::word::unpack(word);
                ([0.0; 3], scheme.colour.decode_rgb8(c), 1)
            }
        };
        for (k, v) in n.iter().enumerate() {
            dst[o + 4 * k..o + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
        dst[o + 12..o + 15].copy_from_slice(&c);
        Ok(bad)
    };
    let mut done = 0u64;
    while done < el.count {
        let k = (el.count - done).min(bufv as u64) as usize;
        let src = &mut inb[..k * lay.stride];
        let got = read_full(&mut r, src)?;
        if got < src.len() {
            return Err(truncated(&h, lay.stride, el.count, done, got));
        }
        let dst = &mut outb[..k * ostride];
        let res = dst
            .par_chunks_mut(ostride)
            .zip(src.par_chunks(lay.stride))
            .with_min_len(4096)
            .map(|(d, s)| convert(s, d))
            .try_reduce(|| 0, |a, b| Ok(a + b));
        match res {
            Ok(bad) => stats.replaced_normals += bad,
            Err(_) => {
                let mut scratch = vec![0u8; ostride];
                for (v, s) in src.chunks(lay.stride).enumerate() {
                    if let Err(e) = convert(s, &mut scratch) {
                        let vertex = done + v as u64;
                        return Err(Error::Sample {
                            vertex,
                            offset: h.len + vertex * lay.stride as u64,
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
    write_tail(&mut r, &mut w, &h, &mut stats)?;
    w.flush()?;
    Ok(stats)
}

/// The scheme used when none is given: re-exported for callers building [`Options`].
pub fn default_scheme() -> AppearanceScheme {
    AppearanceScheme {
        normal: NormalScheme::Cube17,
        colour: ColourDecode::Replicate,
    }
}
