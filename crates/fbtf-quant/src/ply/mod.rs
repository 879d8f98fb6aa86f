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
//! The header parser never panics: malformed input is an [`Error::Ply`](crate::Error::Ply) with the byte offset
//! and, in the header, the 1-based line number.

mod body;
mod decode;
mod header;
mod quantize;

use serde::Serialize;

use crate::colour::ColourDecode;
use crate::normal::{NormalEncoder, NormalScheme};
use crate::word::AppearanceScheme;

pub use decode::decode_ply;
pub use header::{Element, Header, Property, ScalarType, parse_header};
pub use quantize::quantize_ply;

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

/// The scheme used when none is given: re-exported for callers building [`Options`].
pub fn default_scheme() -> AppearanceScheme {
    AppearanceScheme {
        normal: NormalScheme::Cube17,
        colour: ColourDecode::Replicate,
    }
}
