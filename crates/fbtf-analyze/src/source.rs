//! Where the analysed images come from: a classic BTF (a Bonn-style folder or zip of images, or
//! the classic images rebuilt from a `.fbtf` through its VDIM) and a Flat-BTF (a `.fbtf`, with its
//! masks). Images are linear RGB, `[H][W][3]` in texel order (row `j = 0` first, spec §2.3).

use std::path::{Path, PathBuf};

use fbtf::{FileSource, Reader, layers};
use fbtf_classic::{Catalog, ImportOptions};
use rayon::prelude::*;

use crate::Error;

/// A direction `(θ, φ)` in degrees: the format's own type (spec §2.4).
pub use fbtf::Direction as Dir;

/// Opens a `.fbtf` file with the default reader limits.
pub fn open_fbtf(path: &Path) -> Result<Reader<FileSource>, Error> {
    Reader::open(path).map_err(|e| Error::in_file(path, e))
}

/// Whether a path names a `.fbtf` file (by its extension).
pub fn is_fbtf(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("fbtf"))
}

fn dirs_of(set: &fbtf::DirectionSet) -> Vec<Dir> {
    set.directions.clone()
}

fn need_rgb(r: &Reader<FileSource>, path: &Path) -> Result<(), Error> {
    let c = r
        .reflectance_shape(0)
        .map_err(|_| Error::input(format!("{}: no reflectance at level 0", path.display())))?[4];
    if c != 3 {
        return Err(Error::input(format!(
            "{}: {c} channels per sample, the analyses need RGB (3)",
            path.display()
        )));
    }
    Ok(())
}

/// A classic BTF: one image per (view, light) on the reference grid.
pub enum Classic {
    /// Images of a Bonn-style folder, zip or manifest.
    Images {
        /// The scanned input.
        catalog: Box<Catalog>,
        /// Where it is.
        path: PathBuf,
    },
    /// Rebuilt from a Flat-BTF through its VDIM (eq. 5.1).
    Rebuilt {
        /// The file.
        reader: Box<Reader<FileSource>>,
        /// Where it is.
        path: PathBuf,
    },
}

impl Classic {
    /// Opens a classic BTF: a `.fbtf` (its classic images rebuilt through the VDIM) or a folder,
    /// zip or manifest of images named by their angles.
    pub fn open(path: &Path) -> Result<Self, Error> {
        if is_fbtf(path) {
            let reader = open_fbtf(path)?;
            Self::rebuilt(reader, path)
        } else {
            let catalog = fbtf_classic::scan(path, &ImportOptions::default())
                .map_err(|e| Error::in_file(path, Error::classic(e)))?;
            Ok(Classic::Images {
                catalog: Box::new(catalog),
                path: path.to_path_buf(),
            })
        }
    }

    /// The classic BTF rebuilt from an open `.fbtf` (which must have a VDIM).
    pub fn rebuilt(reader: Reader<FileSource>, path: &Path) -> Result<Self, Error> {
        need_rgb(&reader, path)?;
        if reader.array(layers::VDIM_REF, 0).is_none() || !reader.has_vdim_offsets(0) {
            return Err(Error::input(format!(
                "{}: no VDIM (vdim_ref, vdim_offset) to rebuild the classic BTF from; name the \
                 classic images with --classic",
                path.display()
            )));
        }
        Ok(Classic::Rebuilt {
            reader: Box::new(reader),
            path: path.to_path_buf(),
        })
    }

    /// What it is, for summaries: `images in DIR` or `rebuilt from FILE through its VDIM`.
    pub fn describe(&self) -> String {
        match self {
            Classic::Images { path, .. } => format!("images in {}", path.display()),
            Classic::Rebuilt { path, .. } => {
                format!("rebuilt from {} through its VDIM", path.display())
            }
        }
    }

    /// View directions, in the source's order.
    pub fn views(&self) -> Vec<Dir> {
        match self {
            Classic::Images { catalog, .. } => catalog.views.clone(),
            Classic::Rebuilt { reader, .. } => dirs_of(&reader.meta().views),
        }
    }

    /// Light directions, in the source's order.
    pub fn lights(&self) -> Vec<Dir> {
        match self {
            Classic::Images { catalog, .. } => catalog.lights.clone(),
            Classic::Rebuilt { reader, .. } => dirs_of(&reader.meta().lights),
        }
    }

    /// Image size `(W, H)`.
    pub fn size(&self) -> (usize, usize) {
        match self {
            Classic::Images { catalog, .. } => (catalog.width, catalog.height),
            Classic::Rebuilt { reader, .. } => {
                let r = &reader.meta().reference;
                (r.width as usize, r.height as usize)
            }
        }
    }

    /// The images of view `v` for every light (source order), linear RGB `[H][W][3]`.
    pub fn read_view(&self, v: usize) -> Result<Vec<Vec<f32>>, Error> {
        match self {
            Classic::Images { catalog, .. } => Ok(catalog
                .read_view(v)
                .map_err(Error::classic)?
                .into_iter()
                .map(|img| img.rgb)
                .collect()),
            Classic::Rebuilt { reader, path } => {
                let e = |err: fbtf::Error| Error::in_file(path, err);
                let view = reader.classic_view(v as u64, 0).map_err(e)?;
                let flat = reader.read_view_linear(v as u64, 0).map_err(e)?;
                Ok(flat.par_iter().map(|f| view.rebuild(f)).collect())
            }
        }
    }
}

/// A Flat-BTF: flat images per (view, light) and a mask per view.
pub struct Flat {
    /// The file.
    pub reader: Reader<FileSource>,
    /// Where it is.
    pub path: PathBuf,
}

impl Flat {
    /// Opens a `.fbtf` file's Flat-BTF.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let reader = open_fbtf(path)?;
        need_rgb(&reader, path)?;
        Ok(Flat {
            reader,
            path: path.to_path_buf(),
        })
    }

    /// View directions.
    pub fn views(&self) -> Vec<Dir> {
        dirs_of(&self.reader.meta().views)
    }

    /// Light directions.
    pub fn lights(&self) -> Vec<Dir> {
        dirs_of(&self.reader.meta().lights)
    }

    /// Flat grid size `(Wf, Hf)`.
    pub fn size(&self) -> (usize, usize) {
        let f = &self.reader.meta().flat;
        (f.width as usize, f.height as usize)
    }

    /// Whether the file has a `mask` array (without one every sample is defined, spec §9.2).
    pub fn has_masks(&self) -> bool {
        self.reader.array(layers::MASK, 0).is_some()
    }

    fn err(&self, e: fbtf::Error) -> Error {
        Error::in_file(&self.path, e)
    }

    /// The flat images of view `v` for every light, linear RGB `[Hf][Wf][3]`.
    pub fn read_view(&self, v: usize) -> Result<Vec<Vec<f32>>, Error> {
        self.reader
            .read_view_linear(v as u64, 0)
            .map_err(|e| self.err(e))
    }

    /// The mask of view `v`: `[Hf][Wf]`, 1 = defined.
    pub fn read_mask(&self, v: usize) -> Result<Vec<u8>, Error> {
        self.reader.read_mask(v as u64, 0).map_err(|e| self.err(e))
    }
}

/// Two directions are the same when both angles agree within 0.01° (φ modulo 360, any φ at the
/// pole).
pub fn same_dir(a: Dir, b: Dir) -> bool {
    let dphi = ((a.phi - b.phi).rem_euclid(360.0)).min((b.phi - a.phi).rem_euclid(360.0));
    (a.theta - b.theta).abs() < 0.01 && (dphi < 0.01 || a.theta.abs() < 0.01)
}

/// For each direction of `want`, its index in `have`; an error names the directions missing.
pub fn match_dirs(want: &[Dir], have: &[Dir], what: &str) -> Result<Vec<usize>, Error> {
    let mut idx = Vec::with_capacity(want.len());
    let mut missing = Vec::new();
    for &d in want {
        match have.iter().position(|&h| same_dir(d, h)) {
            Some(k) => idx.push(k),
            None => missing.push(format!("({}, {})", d.theta, d.phi)),
        }
    }
    if missing.is_empty() {
        Ok(idx)
    } else {
        let n = missing.len();
        missing.truncate(8);
        Err(Error::input(format!(
            "{n} {what} directions (θ, φ) of the Flat-BTF are not in the classic BTF: {}{}",
            missing.join(", "),
            if n > 8 { ", ..." } else { "" }
        )))
    }
}
