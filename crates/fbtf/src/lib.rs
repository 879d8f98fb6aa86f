//! Reader and writer for `.fbtf`, the Flat Bidirectional Texture Function container.
//!
//! The normative specification is `spec/fbtf-1.md` in this repository; sections cited as `§n` in
//! this crate refer to it. A file holds tiled, independently compressed and checksummed arrays
//! (reflectance over flat texels × views × lights, VDIM reference and offsets, visibility masks,
//! mesostructure, quantized appearance) described by a JSON metadata section.
//!
//! * [`Reader`] opens a file, a byte buffer or any [`ReadAt`] source, checks every structural rule
//!   on open under [`Limits`], and reads one tile, one region, one `(view, light)` image or one
//!   texel's ABRDF without decoding the rest.
//! * [`Writer`] streams tiles as they come, compresses batches in parallel and commits atomically.
//!
//! ```
//! use fbtf::*;
//! let meta = Metadata::new(
//!     "demo",
//!     Resolution { width: 4, height: 4 },
//!     Resolution { width: 4, height: 4 },
//!     DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
//!     DirectionSet::from_list(vec![Direction::new(0.0, 0.0), Direction::new(45.0, 90.0)]),
//!     Samples::rgb(SampleEncoding::U8Srgb),
//!     Provenance::this_tool("doc example", vec![]),
//! );
//! let mut w = Writer::in_memory(meta, WriterOptions::default())?;
//! let shape = [1, 2, 4, 4, 3];
//! let id = w.add_array(ArraySpec::new("reflectance", 0, DType::U8, &shape, &[1, 1, 2, 2, 3]))?;
//! let data: Vec<u8> = (0..96).collect();
//! w.write_array(id, &data)?;
//! let bytes = w.finish()?;
//!
//! let r = Reader::from_bytes(bytes)?;
//! assert_eq!(r.read_image(0, 1, 0)?, data[48..].to_vec());
//! assert_eq!(r.read_abrdf(0, 0, 0)?, vec![0, 1, 2, 48, 49, 50]);
//! # Ok::<(), fbtf::Error>(())
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

// Modules in the order of the spec; each uses only those above it (blank lines keep rustfmt from
// sorting them).
mod error; // errors, codes of Appendix A

mod source; // random-access sources

mod limits; // §11.2

mod check; // strict and collecting checkers (Appendix A severities)

pub mod format; // §3–§6: identifier, header, section index, sections, tile entries

mod meta; // §7: metadata

mod array; // §8: array descriptors, element types, codecs, chunk grids

mod codec; // §8.4: the codec pipeline

pub mod layers; // §9: the layers of a Flat-BTF

pub mod factor; // §9.11, annex FZ: factorized reflectance

mod open; // §11: opening a file, every structural rule

mod reader; // §11: random access

pub mod inspect; // what validators and rewriters need beyond an engine's reads

mod writer; // §12: writers

// The conventions every crate shares, one home each.
pub mod colour; // §9.1: the sRGB transfer

pub mod directions; // §2.4: directions as vectors, Delaunay interpolation of measured directions

pub mod fill; // §9.1–9.2: push-pull fill of undefined samples

pub mod rebuild; // §9.3: classic images rebuilt through the VDIM (eq. 5.1)

pub mod vdim_cast; // §9.3, §9.5: the VDIM offsets cast from a stored heightfield

pub use array::{ArrayId, ArraySpec, Codec, DType, Grid, MAX_RANK};
pub use check::{Checker, Finding, Severity};
pub use error::{Error, ErrorKind, FormatKind, Location, Result, UnsupportedKind};
pub use limits::Limits;
pub use meta::{
    ArrayDescriptor, CodecDescriptor, ColorSpace, Direction, DirectionSet, Extra, Material,
    Mesostructure, Metadata, PRESETS, Provenance, Resolution, SCHEMA_VERSION, SampleEncoding,
    Samples, check_directions, preset_directions,
};
pub use open::{ArrayInfo, SkippedArray};
pub use reader::{Element, ReadOptions, Reader, to_f32};
pub use source::{Counting, FileSource, ReadAt};
pub use writer::{AtomicFile, EncodedTile, TileEncoder, Writer, WriterOptions};

/// Shuffle helpers, exposed for other implementations' tests.
pub mod shuffle {
    pub use crate::codec::{shuffle, unshuffle};
}
