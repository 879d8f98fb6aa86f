//! The PLY format: the header (elements, properties, comments) and the byte layout of the
//! `vertex` records.

use std::io::{BufRead, Read};

use super::MAX_HEADER_BYTES;
use crate::Error;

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
    pub(super) fn parse(s: &str) -> Option<Self> {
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

    pub(super) fn read_f64(self, b: &[u8]) -> f64 {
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
    pub(super) fn name(&self) -> &str {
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

pub(super) fn ply_err(offset: u64, line: Option<usize>, message: impl Into<String>) -> Error {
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
pub(super) struct VertexLayout {
    pub(super) stride: usize,
    pub(super) props: Vec<(String, usize, ScalarType)>,
}

impl VertexLayout {
    pub(super) fn new(el: &Element, header_len: u64) -> Result<Self, Error> {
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

    pub(super) fn require(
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

pub(super) const FLOATS: &[ScalarType] = &[ScalarType::F32, ScalarType::F64];

pub(super) fn vertex_element(h: &Header) -> Result<&Element, Error> {
    match h.elements.first() {
        Some(e) if e.name == "vertex" => Ok(e),
        _ => Err(ply_err(h.len, None, "the first element must be \"vertex\"")),
    }
}
