//! Reading classic BTF sources: one image per (view, light) direction pair.
//!
//! * [`scan`] finds the images of a BTF in a folder, a zip or a manifest, reads the four angles
//!   from each name ([`parse_name`]) or the manifest ([`parse_manifest`]), builds the view and
//!   light sets from them and reports every problem — missing pairs, duplicates, mixed sizes,
//!   unreadable files — by file name, together, before any work ([`ImportError`]). The
//!   [`Catalog`] it returns reads and decodes one view's images at a time
//!   ([`Catalog::read_view`]).
//! * [`ubo_name`] and [`ubo_view_name`] write Bonn-style (UBO2003) names,
//!   `tl015 pl060 tv030 pv090`, keeping decimal angles (`tl023.5`), the inverse of
//!   [`parse_name`].
//! * [`image_io`] decodes and encodes the images: JPEG, 8/16-bit PNG, OpenEXR and Radiance HDR
//!   ([`hdr`]); [`read_image`] reads one file.
//!
//! Images are decoded to linear RGB in texel order (row `j = 0` at the bottom of the image file,
//! spec §2.3); 8- and 16-bit JPEG/PNG are sRGB encoded, EXR and Radiance HDR are linear.
//! Directions are [`fbtf::Direction`]s, θ and φ in degrees (spec §2.4).

#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};

pub mod hdr;
pub mod image_io;
mod names;
mod source;
pub mod ubo;
pub mod ubo_source;
pub mod ubo_write;

pub use image_io::{Format, Image, ImageError};
pub use names::{
    ImageAngles, MAX_MANIFEST_BYTES, MAX_MANIFEST_ROWS, ManifestEntry, ManifestError,
    parse_manifest, parse_name, ubo_name, ubo_view_name,
};
pub use source::{
    Catalog, Filled, ImportError, ImportOptions, MAX_ENTRIES, MAX_FILE_BYTES, Problem, ReadError,
    scan,
};

/// An error reading a classic BTF source. Each names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The source's problems, found by [`scan`] and reported together.
    #[error("{0}")]
    Import(#[from] ImportError),
    /// A file of the source (relative name) could not be read.
    #[error("{file}: {source}")]
    Read {
        /// The file, relative to the source.
        file: String,
        /// Why.
        #[source]
        source: ReadError,
    },
    /// A file could not be decoded as an image.
    #[error("{file}: {source}")]
    Image {
        /// The file (relative to the source, or as given).
        file: String,
        /// Why.
        #[source]
        source: ImageError,
    },
    /// A file outside a source could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// Reads and decodes one image file (any of the [`Format`]s) to linear RGB in texel order.
/// Files larger than [`MAX_FILE_BYTES`] are refused. Errors name the file.
pub fn read_image(path: &Path) -> Result<Image, Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(Error::Read {
            file: path.display().to_string(),
            source: ReadError::TooLarge {
                what: "file",
                bytes: len,
            },
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    image_io::decode(&bytes)
        .map(|(_, img)| img)
        .map_err(|source| Error::Image {
            file: path.display().to_string(),
            source,
        })
}
