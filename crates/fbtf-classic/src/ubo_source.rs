//! A UBO2014 `.btf` file as a classic BTF source: its images decoded view by view into the
//! [`Catalog`] every command reads (docs/ubo2014.md).
//!
//! A catalogue has one light set. A file whose views have different light sets is refused,
//! naming the views, unless [`BtfImport::resample_lights`] maps every view onto the largest set
//! (the first of the largest): a light the view has is taken as stored, another is blended from
//! the view's own lights by barycentric weights over their Delaunay triangulation in the
//! projected disc (`fbtf::directions`, the interpolation the renderer uses).

use std::path::Path;

use fbtf::Direction;
use fbtf::directions::{DirectionMesh, project};

use crate::image_io::Image;
use crate::source::{Catalog, ImportError, Problem};
use crate::ubo::{UboBtf, UboError};
use crate::{Error, ubo_view_name};

/// Options of [`scan_btf`].
#[derive(Clone, Debug, Default)]
pub struct BtfImport {
    /// Map views with their own light sets onto one set instead of refusing them.
    pub resample_lights: bool,
}

/// Where one catalogue light of one view comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum LightSource {
    /// The view's own light (file index).
    Stored(usize),
    /// A blend of the view's lights (file indices and weights).
    Blend([(usize, f32); 3]),
}

/// The decoded `.btf` file behind a [`Catalog`].
#[derive(Debug)]
pub struct UboSource {
    /// The open file.
    pub btf: UboBtf,
    /// File view of each catalogue view.
    pub view_map: Vec<usize>,
    /// Per catalogue view, per catalogue light: where its image comes from.
    pub light_map: Vec<Vec<LightSource>>,
}

impl UboSource {
    /// Catalogue views whose images are (partly) blended from other lights.
    pub fn resampled_views(&self) -> Vec<usize> {
        (0..self.light_map.len())
            .filter(|&v| {
                self.light_map[v]
                    .iter()
                    .any(|s| matches!(s, LightSource::Blend(_)))
            })
            .collect()
    }

    /// Decodes catalogue view `v`: one image per catalogue light (texel order, linear RGB).
    pub(crate) fn read_view(&self, v: usize, w: usize, h: usize) -> Result<Vec<Image>, Error> {
        let fv = self.view_map[v];
        let vals = self
            .btf
            .read_view(fv)
            .map_err(|e| ubo_error(&self.btf, e))?;
        let n = w * h * 3;
        let img = |fl: usize| &vals[fl * n..(fl + 1) * n];
        Ok(self.light_map[v]
            .iter()
            .map(|s| Image {
                width: w,
                height: h,
                rgb: match s {
                    LightSource::Stored(fl) => img(*fl).to_vec(),
                    LightSource::Blend(parts) => {
                        let mut out = vec![0.0f32; n];
                        for &(fl, wt) in parts.iter().filter(|p| p.1 != 0.0) {
                            for (o, x) in out.iter_mut().zip(img(fl)) {
                                *o += wt * x;
                            }
                        }
                        out
                    }
                },
            })
            .collect())
    }

    /// Decodes the image of catalogue view `v` and light `l` alone (texel order, linear RGB):
    /// one stored image, or the few a blended light is made of.
    pub(crate) fn read_image(
        &self,
        v: usize,
        l: usize,
        w: usize,
        h: usize,
    ) -> Result<Image, Error> {
        let fv = self.view_map[v];
        let read = |fl: usize| {
            self.btf
                .read_image(fv, fl)
                .map_err(|e| ubo_error(&self.btf, e))
        };
        let rgb = match &self.light_map[v][l] {
            LightSource::Stored(fl) => read(*fl)?,
            LightSource::Blend(parts) => {
                let mut out = vec![0.0f32; w * h * 3];
                for &(fl, wt) in parts.iter().filter(|p| p.1 != 0.0) {
                    for (o, x) in out.iter_mut().zip(read(fl)?) {
                        *o += wt * x;
                    }
                }
                out
            }
        };
        Ok(Image {
            width: w,
            height: h,
            rgb,
        })
    }
}

fn ubo_error(btf: &UboBtf, e: UboError) -> Error {
    Error::Io {
        path: btf.path().to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    }
}

fn same(a: Direction, b: Direction) -> bool {
    (a.theta - b.theta).abs() < 1e-6 && (a.phi - b.phi).abs() < 1e-6
}

fn order(a: &Direction, b: &Direction) -> std::cmp::Ordering {
    a.theta.total_cmp(&b.theta).then(a.phi.total_cmp(&b.phi))
}

/// Opens a `.btf` file as a classic BTF source (see the module). Spectral colour models, channel
/// counts other than 3, per-view light sets (without [`BtfImport::resample_lights`]) and views at
/// θ ≥ 89° are refused, naming them.
pub fn scan_btf(input: &Path, opts: &BtfImport) -> Result<Catalog, ImportError> {
    let source_name = input.file_name().map_or_else(
        || input.display().to_string(),
        |n| n.to_string_lossy().to_string(),
    );
    let one = |m: String| ImportError {
        problems: vec![Problem {
            file: source_name.clone(),
            message: m,
        }],
    };
    let btf = UboBtf::open(input).map_err(|e| one(e.to_string()))?;
    let info = &btf.info;
    if info.color_model.is_spectral() {
        return Err(one(format!(
            "colour model {} (code {}) holds {} spectral channels ({}); conversion needs RGB \
             (`fbtf export` writes the stored channels)",
            info.color_model.name(),
            info.color_model.code(),
            info.channels,
            info.meta.channel_names.join(", ")
        )));
    }
    if info.channels != 3 {
        return Err(one(format!(
            "{} channels ({}): conversion needs the 3 channels of RGB",
            info.channels,
            info.meta.channel_names.join(", ")
        )));
    }
    // views, sorted θ then φ as every catalogue
    let mut view_map: Vec<usize> = (0..info.views.len()).collect();
    view_map.sort_by(|&a, &b| order(&info.views[a], &info.views[b]));
    let views: Vec<Direction> = view_map.iter().map(|&v| info.views[v]).collect();
    let mut problems = Vec::new();
    for v in &views {
        if v.theta >= 89.0 {
            problems.push(Problem {
                file: ubo_view_name(*v),
                message: "view at θ ≥ 89° cannot be converted".into(),
            });
        }
    }
    // the light set: the largest (first among equals)
    let big = (0..info.lights.len())
        .max_by_key(|&v| (info.lights[v].len(), std::cmp::Reverse(v)))
        .unwrap_or(0);
    let mut lights = info.lights[big].clone();
    lights.sort_by(order);
    let mut light_map = Vec::with_capacity(views.len());
    let mut differing = Vec::new();
    for &fv in &view_map {
        let own = &info.lights[fv];
        let exact: Vec<Option<usize>> = lights
            .iter()
            .map(|&t| own.iter().position(|&d| same(d, t)))
            .collect();
        if own.len() == lights.len() && exact.iter().all(Option::is_some) {
            light_map.push(
                exact
                    .into_iter()
                    .map(|e| LightSource::Stored(e.unwrap_or(0)))
                    .collect(),
            );
            continue;
        }
        differing.push(fv);
        let mesh = DirectionMesh::new(own);
        light_map.push(
            lights
                .iter()
                .zip(&exact)
                .map(|(&t, e)| match e {
                    Some(i) => LightSource::Stored(*i),
                    None => {
                        let p = project(t);
                        let (idx, w) = mesh.locate([p[0] as f32, p[1] as f32]);
                        LightSource::Blend([
                            (idx[0] as usize, w[0]),
                            (idx[1] as usize, w[1]),
                            (idx[2] as usize, w[2]),
                        ])
                    }
                })
                .collect(),
        );
    }
    if !differing.is_empty() && !opts.resample_lights {
        for fv in &differing {
            problems.push(Problem {
                file: ubo_view_name(info.views[*fv]),
                message: format!(
                    "view {fv} has its own light set ({} lights; view {big} has {}): a .fbtf has \
                     one light set (--resample-lights maps every view onto view {big}'s lights)",
                    info.lights[*fv].len(),
                    info.lights[big].len()
                ),
            });
        }
    }
    if !problems.is_empty() {
        problems.sort_by(|a, b| a.file.cmp(&b.file));
        return Err(ImportError { problems });
    }
    let (w, h) = (info.width, info.height);
    Ok(Catalog::from_ubo(
        UboSource {
            btf,
            view_map,
            light_map,
        },
        source_name,
        views,
        lights,
        w,
        h,
    ))
}
