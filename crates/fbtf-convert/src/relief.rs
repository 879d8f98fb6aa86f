//! Choosing the mesostructure of a conversion: a height map, a mesh, an estimate from the BTF
//! itself, or none (flat). See [`crate::meso`] for each method's strengths and failures.

use std::path::{Path, PathBuf};

use fbtf_classic::{Catalog, image_io};

use crate::meso::{self, MesoError};
use crate::orient::{Frame, subset};
use crate::parallax;
use crate::{Error, Meso};

/// How to estimate the relief from the BTF itself, from its zenith view's images.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Estimate {
    /// The ambient-occlusion estimate ([`meso::estimate_height_ao`]): relative heights,
    /// scaled to the given height (default 0.05 tile widths).
    Ao,
    /// Lambertian normals integrated by Frankot–Chellappa
    /// ([`meso::estimate_height_photometric`]): absolute heights, optionally rescaled.
    Photometric,
    /// The photometric shape scaled and offset to the heights that the parallax between
    /// views measures ([`crate::parallax`]): absolute heights, no scale needed.
    Auto,
}

/// Highest height (tile widths) the parallax sweep of [`Estimate::Auto`] searches.
pub const AUTO_MAX_HEIGHT: f64 = 0.3;

/// Where the mesostructure of a conversion comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Relief {
    /// None given: a flat relief, no parallax (the VDIM is the identity).
    Flat,
    /// A grey height map file (8/16-bit PNG, or EXR; see [`image_io::decode_gray`]). `scale`
    /// is the height in tile widths of the map's full-scale value; it is required for 8/16-bit
    /// maps and defaults to 1 for float maps (heights given in tile widths).
    HeightMap {
        /// The file.
        path: PathBuf,
        /// Tile widths of the full-scale value.
        scale: Option<f64>,
    },
    /// Heights given as values, e.g. the height map stored in a UBO FMF12 `.btf` file
    /// (`fbtf convert --stored-height`): height in tile widths = value × `scale`. The map is the
    /// frame's reference, as a height map file.
    Heights {
        /// Texels per row.
        width: usize,
        /// Rows.
        height: usize,
        /// The values, texel order (row `j = 0` at the bottom).
        values: Vec<f64>,
        /// Tile widths per unit of the values.
        scale: f64,
        /// Where the values come from, for the provenance (e.g. `stored in x.btf`).
        source: String,
    },
    /// A tile mesh as Wavefront OBJ (see [`meso::parse_obj`]); its UVs are the
    /// parameterization.
    Mesh(PathBuf),
    /// Estimated from the catalogue's zenith view (θv = 0).
    Estimate {
        /// The method.
        method: Estimate,
        /// The height of the highest point, in tile widths (the AO estimate defaults to 0.05).
        scale: Option<f64>,
    },
}

/// A mesostructure and how it was obtained, in words (for the provenance).
#[derive(Clone, Debug)]
pub struct ChosenMeso {
    /// The mesostructure.
    pub meso: Meso,
    /// How it was obtained, e.g. `height map h.png, scale 0.08`.
    pub note: String,
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default()
}

fn read(path: &Path) -> Result<Vec<u8>, Error> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl Relief {
    /// Builds the mesostructure for `catalog`: reads the height map or mesh, or estimates the
    /// relief from the zenith view's images (read here), or makes a flat one of the catalogue's
    /// size. Errors name the file. The catalogue is taken to be in the spec's frame
    /// ([`Relief::build_in`]).
    pub fn build(&self, catalog: &Catalog) -> Result<ChosenMeso, Error> {
        self.build_in(catalog, Frame::Spec, 0.0)
    }

    /// [`Relief::build`] for a catalogue in source frame `frame` (spec §2.7): an estimate reads
    /// the zenith images and the light directions mapped into the spec's frame, so the relief
    /// is in the spec's frame. A height map or mesh is the frame's reference and is read as is.
    /// `reference_plane` is the height the images are registered to (spec §2.2), for the
    /// parallax of [`Estimate::Auto`].
    pub fn build_in(
        &self,
        catalog: &Catalog,
        frame: Frame,
        reference_plane: f64,
    ) -> Result<ChosenMeso, Error> {
        let in_file = |path: &Path| {
            let path = path.to_path_buf();
            move |source: MesoError| Error::MesoFile { path, source }
        };
        Ok(match self {
            Relief::Flat => ChosenMeso {
                meso: Meso::flat(catalog.width, catalog.height),
                note: "flat (none given)".into(),
            },
            Relief::HeightMap { path, scale } => {
                let (mw, mh, vals, full) =
                    image_io::decode_gray(&read(path)?).map_err(|source| Error::Image {
                        file: path.display().to_string(),
                        source,
                    })?;
                let s = match scale {
                    Some(s) => *s,
                    None if full == 1.0 => 1.0,
                    None => {
                        return Err(Error::Mesostructure(MesoError(
                            "an 8/16-bit --height map needs --height-scale".into(),
                        )));
                    }
                };
                ChosenMeso {
                    meso: Meso::Height(meso::height_from_map(mw, mh, &vals, full, s)?),
                    note: format!("height map {}, scale {s}", file_name(path)),
                }
            }
            Relief::Heights {
                width,
                height,
                values,
                scale,
                source,
            } => ChosenMeso {
                meso: Meso::Height(meso::height_from_map(*width, *height, values, 1.0, *scale)?),
                note: format!("height map {source}, scale {scale}"),
            },
            Relief::Mesh(path) => {
                let (m, uv) = meso::parse_obj(&read(path)?).map_err(in_file(path))?;
                ChosenMeso {
                    meso: Meso::Mesh(m, uv),
                    note: format!("mesh {}", file_name(path)),
                }
            }
            Relief::Estimate { method, scale } => {
                let zenith = catalog
                    .views
                    .iter()
                    .position(|d| d.theta == 0.0)
                    .ok_or_else(|| {
                        Error::Mesostructure(MesoError(
                            "--estimate-height needs a zenith view (θv = 0)".into(),
                        ))
                    })?;
                let mut imgs = catalog.read_view(zenith)?;
                imgs.iter_mut().for_each(|img| frame.image(img));
                let lights = frame.directions(&catalog.lights);
                match method {
                    Estimate::Ao => {
                        let s = scale.unwrap_or(0.05);
                        ChosenMeso {
                            meso: Meso::Height(meso::estimate_height_ao(&imgs, s)?),
                            note: format!("ambient-occlusion estimate, scale {s}"),
                        }
                    }
                    Estimate::Auto => {
                        let shape = meso::estimate_height_photometric(&imgs, &lights, None)?;
                        let (vs, ls) = subset(&catalog.views, &catalog.lights);
                        let mut views = Vec::with_capacity(vs.len());
                        for &v in &vs {
                            let all = catalog.read_view(v)?;
                            let mut some: Vec<fbtf_classic::Image> =
                                ls.iter().map(|&l| all[l].clone()).collect();
                            some.iter_mut().for_each(|img| frame.image(img));
                            views.push((frame.direction(catalog.views[v]), some));
                        }
                        let ph =
                            parallax::parallax_heights(&views, reference_plane, AUTO_MAX_HEIGHT)?;
                        let (hf, fit) = parallax::estimate_height_auto(
                            shape.width(),
                            shape.height(),
                            shape.heights(),
                            &ph,
                        )?;
                        let note = format!(
                            "auto estimate (photometric shape, parallax of {} views): heights {:.4}–{:.4} tile widths{}",
                            views.len(),
                            fit.range[0],
                            fit.range[1],
                            if fit.parallax_only {
                                ", parallax heights alone (the photometric shape did not fit)"
                                    .to_string()
                            } else {
                                format!(", fit R² {:.2}", fit.r2)
                            }
                        );
                        ChosenMeso {
                            meso: Meso::Height(hf),
                            note,
                        }
                    }
                    Estimate::Photometric => ChosenMeso {
                        meso: Meso::Height(meso::estimate_height_photometric(
                            &imgs, &lights, *scale,
                        )?),
                        note: "photometric estimate (Frankot–Chellappa)".into(),
                    },
                }
            }
        })
    }
}
