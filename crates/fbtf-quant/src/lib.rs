//! The appearance word of Flat-BTFs: a unit normal and a diffuse colour per flat texel in one
//! 32-bit word (17-bit normal, 15-bit colour), the `appearance_q` array of a `.fbtf` file.
//!
//! - [`normal`]: three 17-bit normal codes: the thesis's warped cube ([`normal::cube`], with a
//!   table encoder and a direct one, both returning the nearest code), an octahedral map
//!   ([`normal::oct`]) and a spherical Fibonacci set ([`normal::sf`]).
//! - [`colour`]: 5-5-5 colours with two decode rules (bit replication, plain shift).
//! - [`word`]: the 32-bit layout and the scheme ids ([`AppearanceScheme`]).
//! - [`ply`]: a streaming quantizer of binary PLY point streams, at constant memory.
//! - [`mod@report`]: measured errors of every scheme.
//!
//! The normative description is the annex "appearance_q" of the `.fbtf` v1 specification.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod colour;
mod geom;
pub mod normal;
pub mod ply;
pub mod report;
pub mod rng;
pub mod word;

pub use colour::ColourDecode;
pub use geom::angle_deg;
pub use normal::{NormalEncoder, NormalScheme, prepare_normal};
pub use ply::{DecodeOptions, InvalidPolicy, Options, Stats, decode_ply, quantize_ply};
pub use report::{Report, ReportOptions, report, to_text};
pub use word::{AppearanceScheme, pack, unpack};

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A normal with a NaN or infinite component, or all components zero.
    #[error("invalid normal {normal:?}: components must be finite and not all zero")]
    InvalidNormal {
        /// The offending normal.
        normal: [f32; 3],
    },
    /// A float colour with a NaN channel.
    #[error("invalid colour {colour:?}: NaN channel")]
    InvalidColour {
        /// The offending colour.
        colour: [f32; 3],
    },
    /// A normal code that the scheme does not use (rule `aq-unused-normal-code`).
    #[error("aq-unused-normal-code: normal code {code:#07x} is not used by scheme {scheme}")]
    UnusedNormalCode {
        /// The normal scheme id.
        scheme: &'static str,
        /// The 17-bit code.
        code: u32,
    },
    /// An unknown scheme id.
    #[error("unknown appearance_q scheme id {id:?}")]
    UnknownScheme {
        /// The id as given.
        id: String,
    },
    /// An encoder of another normal scheme than the chosen one.
    #[error("encoder of {encoder} cannot write scheme {scheme}")]
    EncoderMismatch {
        /// The scheme id.
        scheme: &'static str,
        /// The encoder's normal scheme id.
        encoder: &'static str,
    },
    /// Malformed PLY input.
    #[error("malformed PLY at byte {offset}{}: {message}", line.map(|l| format!(" (header line {l})")).unwrap_or_default())]
    Ply {
        /// Byte offset in the input where the problem was found.
        offset: u64,
        /// Header line (1-based), when the problem is in the header.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// Bad sample data in a PLY body (a normal or colour rejected by the input policy).
    #[error("vertex {vertex} (byte {offset}): {source}")]
    Sample {
        /// 0-based vertex index.
        vertex: u64,
        /// Byte offset of the vertex record.
        offset: u64,
        /// The underlying error.
        #[source]
        source: Box<Error>,
    },
    /// An I/O error of the underlying reader or writer.
    #[error("i/o error: {0}")]
    Io(#[from] std::io::Error),
}
