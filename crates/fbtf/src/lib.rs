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

mod array;
mod check;
mod codec;
pub mod colour;
pub mod directions;
mod error;
pub mod fill;
pub mod format;
pub mod layers;
mod limits;
mod meta;
mod open;
mod reader;
pub mod rebuild;
mod source;
mod writer;

pub use array::{ArraySpec, Codec, DType, Grid, MAX_RANK};
pub use check::{Checker, Finding, Severity};
pub use error::{Error, ErrorKind, FormatKind, Location, Result, UnsupportedKind};
pub use limits::Limits;
pub use meta::{
    ArrayDescriptor, CodecDescriptor, ColorSpace, Direction, DirectionSet, Extra, Material,
    Mesostructure, Metadata, PRESETS, Provenance, Resolution, SCHEMA_VERSION, SampleEncoding,
    Samples, check_directions, preset_directions,
};
pub use reader::{ArrayId, ArrayInfo, ReadOptions, Reader, SkippedArray, to_f32};
pub use source::{Counting, FileSource, ReadAt};
pub use writer::{AtomicFile, Writer, WriterOptions};

/// Shuffle helpers, exposed for other implementations' tests.
pub mod shuffle {
    pub use crate::codec::{shuffle, unshuffle};
}
