//! Classic BTF → Flat-BTF conversion, and export back.
//!
//! * [`convert`] turns a [`Catalog`](fbtf_classic::Catalog) (the images of a classic BTF source,
//!   read by [`fbtf_classic::scan`]) and a mesostructure ([`Meso`]: a height map, an OBJ mesh, or
//!   a height estimated from the BTF itself, see [`meso`]; [`Relief::build`] makes one from
//!   what the user gave) into a `.fbtf` file: per view the VDIM by ray casting, a scatter of
//!   every reference texel into flat space with a footprint that grows at grazing views,
//!   per-view masks (splat weight and classic pixels per flat texel) and the view-consistent
//!   filler [`fbtf::fill::ViewFill`] (thesis §5.4, §6.5.3). Progress is reported to a
//!   [`Progress`] observer.
//! * [`export`] rebuilds classic BTF images from a `.fbtf` (thesis eq. 5.1) with UBO2003 names
//!   ([`fbtf_classic::ubo_name`]), or dumps the Flat-BTF slices and masks.
//!
//! Errors are [`Error`]: a container error keeps its [`fbtf::Error`] (code and location) as
//! the error's [`source`](std::error::Error::source), an image or file error names the file.

#![forbid(unsafe_code)]

use std::path::PathBuf;

mod convert;
mod export;
pub mod meso;
pub mod orient;
pub mod parallax;
mod relief;

pub use convert::{
    ConvertOptions, ConvertSummary, FOLD_MIN_PIXELS, FOLD_OVERHANG, Fill, FlatSampler, LINEAR_EDGE,
    Meso, Progress, SHARP_WEIGHT, StageTimes, TENT_REACH, ViewSummary, convert,
};
pub use export::{ExportOptions, ExportSummary, Select, export};
pub use meso::MesoError;
pub use orient::Frame;
pub use relief::{AUTO_MAX_HEIGHT, ChosenMeso, Estimate, Relief};

/// An error of a conversion or an export.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The `.fbtf` container refused (its code and location are in the source).
    #[error("{0}")]
    Fbtf(#[from] fbtf::Error),
    /// A `.fbtf` file could not be opened.
    #[error("{}: {source}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: fbtf::Error,
    },
    /// Reading the classic BTF source failed.
    #[error("{0}")]
    Classic(#[from] fbtf_classic::Error),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// An image could not be decoded or encoded.
    #[error("{file}: {source}")]
    Image {
        /// The image's file name.
        file: String,
        /// Why.
        #[source]
        source: fbtf_classic::ImageError,
    },
    /// Writing a zip failed.
    #[error("{}: {source}", path.display())]
    Zip {
        /// The zip file.
        path: PathBuf,
        /// Why.
        #[source]
        source: zip::result::ZipError,
    },
    /// The mesostructure cannot be made from what was given.
    #[error("{0}")]
    Mesostructure(#[from] MesoError),
    /// A mesostructure file is malformed.
    #[error("{}: {source}", path.display())]
    MesoFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        #[source]
        source: MesoError,
    },
    /// What was asked does not fit the file or the input (a direction it lacks, an array it
    /// does not have).
    #[error("{0}")]
    Request(String),
}
