//! The images of the estimate: a `.fbtf` file (its classic images rebuilt through the VDIM, or
//! its flat images without one) or a classic BTF.

use std::path::Path;

use fbtf::{Reader, layers};
use fbtf_classic::{Catalog, ImportOptions};

use super::{AoAccumulator, AoMap, Normalize, ao_map};
use crate::Error;

/// Where the images of an ambient-occlusion analysis come from.
pub enum AoInput {
    /// A `.fbtf` file; `vdim` says whether classic images are rebuilt through its VDIM (else its
    /// flat images are used).
    Fbtf {
        /// The file.
        reader: Box<Reader>,
        /// The file has `vdim_ref` and `vdim_offset`.
        vdim: bool,
    },
    /// A classic BTF.
    Classic(Box<Catalog>),
}

impl AoInput {
    /// Opens `path`: a `.fbtf` file (by its extension), else a classic BTF folder, zip or
    /// manifest. Errors name the file and the problem.
    pub fn open(path: &Path) -> Result<AoInput, Error> {
        let is_fbtf = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("fbtf"));
        if is_fbtf {
            let reader = Reader::open(path).map_err(|e| Error::in_file(path, e))?;
            let vdim = reader.array(layers::VDIM_REF, 0).is_some() && reader.has_vdim_offsets(0);
            if reader.reflectance_shape(0).is_err() {
                return Err(Error::input(format!(
                    "{}: no reflectance array at level 0",
                    path.display()
                )));
            }
            Ok(AoInput::Fbtf {
                reader: Box::new(reader),
                vdim,
            })
        } else {
            let cat = fbtf_classic::scan(
                path,
                &ImportOptions {
                    allow_missing: false,
                },
            )
            .map_err(|e| {
                Error::in_file(path, Error::classic(e.to_string().trim_end().to_string()))
            })?;
            Ok(AoInput::Classic(Box::new(cat)))
        }
    }

    /// The view directions `(θ, φ)` in degrees, by view index.
    pub fn views(&self) -> Vec<(f64, f64)> {
        match self {
            AoInput::Fbtf { reader, .. } => reader
                .meta()
                .views
                .directions
                .iter()
                .map(|d| (d.theta, d.phi))
                .collect(),
            AoInput::Classic(c) => c.views.iter().map(|d| (d.theta, d.phi)).collect(),
        }
    }

    /// Number of lights `K`.
    pub fn light_count(&self) -> usize {
        match self {
            AoInput::Fbtf { reader, .. } => reader.meta().lights.len(),
            AoInput::Classic(c) => c.light_count(),
        }
    }

    /// What the images are, in words.
    pub fn describe(&self) -> String {
        match self {
            AoInput::Fbtf { vdim: true, .. } => {
                "classic images rebuilt from the Flat-BTF through its VDIM (eq. 5.1)".into()
            }
            AoInput::Fbtf { vdim: false, .. } => {
                "the file has no VDIM: its flat images are used as they are".into()
            }
            AoInput::Classic(_) => "classic BTF images".into(),
        }
    }

    /// Short name of the kind of input: `fbtf`, `fbtf-flat` or `classic`.
    pub fn kind(&self) -> &'static str {
        match self {
            AoInput::Fbtf { vdim: true, .. } => "fbtf",
            AoInput::Fbtf { vdim: false, .. } => "fbtf-flat",
            AoInput::Classic(_) => "classic",
        }
    }

    /// The estimate for view index `view`.
    pub fn view_ao(&self, view: usize, normalize: Normalize) -> Result<AoMap, Error> {
        let nv = self.views().len();
        if view >= nv {
            return Err(Error::options(format!(
                "view {view} outside the {nv} views"
            )));
        }
        match self {
            AoInput::Fbtf { reader, vdim } => {
                let e = |err: fbtf::Error| Error::context(format!("view {view}"), err);
                let shape = reader
                    .reflectance_shape(0)
                    .map_err(|_| Error::input("no reflectance at level 0"))?;
                let (hf, wf, c) = (shape[2] as usize, shape[3] as usize, shape[4] as usize);
                let cv = if *vdim {
                    Some(reader.classic_view(view as u64, 0).map_err(e)?)
                } else {
                    None
                };
                let (w, h) = cv.as_ref().map_or((wf, hf), |v| (v.width(), v.height()));
                let mut acc = AoAccumulator::new(w, h);
                for (l, flat) in reader
                    .read_view_linear(view as u64, 0)
                    .map_err(e)?
                    .into_iter()
                    .enumerate()
                {
                    let img = match &cv {
                        Some(v) => v.rebuild(&flat),
                        None => flat,
                    };
                    acc.add_linear(&img, c)
                        .map_err(|m| Error::context(format!("view {view}, light {l}"), m))?;
                }
                acc.finish(normalize)
            }
            AoInput::Classic(cat) => {
                let imgs = cat.read_view(view).map_err(Error::classic)?;
                ao_map(&imgs, normalize)
            }
        }
    }
}
