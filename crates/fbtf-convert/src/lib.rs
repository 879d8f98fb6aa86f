//! Import of classic (Bonn-style) BTF image sets, conversion to Flat-BTF, and export back.
//!
//! * [`scan`] finds the images of a BTF in a folder, a zip or a manifest, reads the four angles
//!   from each name ([`parse_name`]) or the manifest ([`parse_manifest`]), builds the view and
//!   light sets from them and reports every problem — missing pairs, duplicates, mixed sizes,
//!   unreadable files — by file name, together, before any work.
//! * [`convert`] turns a [`Catalog`] and a mesostructure ([`Meso`]: a height map, an OBJ mesh, or
//!   a height estimated from the BTF itself, see [`meso`]) into a `.fbtf` file: per view the
//!   VDIM by ray casting, a scatter of every reference texel into flat space with a footprint
//!   that grows at grazing views, per-view masks and push-pull filling (thesis §5.4, §6.5.3).
//! * [`export`] rebuilds classic BTF images from a `.fbtf` (thesis eq. 5.1) with UBO2003 names, or
//!   dumps the Flat-BTF slices and masks.
//!
//! Images are decoded to linear RGB in texel order (row `j = 0` at the bottom of the image file,
//! spec §2.3); 8- and 16-bit JPEG/PNG are sRGB encoded, EXR and Radiance HDR are linear.

#![forbid(unsafe_code)]

mod convert;
mod export;
pub mod hdr;
pub mod image_io;
mod input;
pub mod meso;
mod names;
mod pushpull;

pub use convert::{ConvertOptions, ConvertSummary, Meso, StageTimes, ViewSummary, convert};
pub use export::{ExportOptions, ExportSummary, Select, export};
pub use input::{Catalog, Dir, Filled, ImportError, ImportOptions, Problem, scan};
pub use names::{
    ImageAngles, MAX_MANIFEST_BYTES, MAX_MANIFEST_ROWS, ManifestEntry, parse_manifest, parse_name,
    ubo_name, ubo_view_name,
};
pub use pushpull::push_pull;
