//! The thesis's ambient-occlusion estimate (§4.2.1, eq. 4.3, Fig. 4.3), per view.
//!
//! For a fixed view `v` and a texel `x` of that view's classic images,
//!
//! ```text
//! A(x, v) = (1 / l_max) · (1 / K) · Σ_{i=1..K} l_i
//! ```
//!
//! where `l_i` is the CIE L\* (0–100) of the texel under light `i` and `K` the number of lights.
//! Cavities are lit by fewer lights than crests and come out darker, so the images reveal the
//! relief; they also served the thesis to build heightfields (§6.1, here
//! `fbtf convert --estimate-height ao`).
//!
//! Two readings of the thesis are settled here:
//!
//! * The printed eq. 4.3 has no `1/K`, but the text calls the result the *normalized mean*
//!   luminance ("la luminance moyenne normalisée"), so the mean is taken: `A ∈ [0, 1]`.
//! * "`l_max` la valeur maximale de la luminance pour l'ensemble des directions lumineuses K"
//!   does not say whether the maximum is taken per texel or over the whole image.
//!   [`Normalize::Texel`] (the default, and what the height estimator of `fbtf-convert` uses,
//!   [`fbtf_convert::meso::ao_per_texel`]) takes each texel's own maximum over the `K` lights:
//!   albedo cancels out and `A` measures only how many lights reach the texel, in `[1/K, 1]`.
//!   [`Normalize::Image`] takes the maximum over every texel and light of the view: `A` then
//!   keeps the albedo (dark fibres look occluded), as a plain normalized mean image would.
//!
//! Luminance is [`fbtf_convert::meso::texel_lightness`]: L\* of the Rec. 709 luminance of the
//! linear RGB sample (white = 100).
//!
//! Inputs ([`AoInput`]): a `.fbtf` file, whose classic images are rebuilt through its VDIM
//! (thesis eq. 5.1, [`fbtf::rebuild`]); a `.fbtf` without VDIM, whose flat images are used as
//! they are; or a classic BTF (folder, zip or manifest of images named by their angles, read by
//! [`fbtf_classic::scan`]).

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use rayon::prelude::*;
use serde::Serialize;

use fbtf::{Reader, layers};
use fbtf_classic::image_io::{self, Image};
use fbtf_classic::{Catalog, ImportOptions, ubo_view_name};
use fbtf_convert::meso::texel_lightness;

use crate::plot::{draw_text, text_height, text_width};

/// Which maximum normalizes the mean luminance (see the [module documentation](self)).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Normalize {
    /// Each texel's maximum over the lights.
    #[default]
    Texel,
    /// The maximum over every texel and light of the view.
    Image,
}

impl std::str::FromStr for Normalize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "texel" => Ok(Normalize::Texel),
            "image" => Ok(Normalize::Image),
            _ => Err(format!("unknown normalization '{s}' (texel, image)")),
        }
    }
}

/// Sums and maxima of L\* over the lights of one view, one light image at a time (constant
/// memory in the number of lights).
#[derive(Clone, Debug, PartialEq)]
pub struct AoAccumulator {
    width: usize,
    height: usize,
    lights: usize,
    sum: Vec<f64>,
    max: Vec<f64>,
}

impl AoAccumulator {
    /// An empty accumulator for `width × height` texels.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            lights: 0,
            sum: vec![0.0; width * height],
            max: vec![0.0; width * height],
        }
    }

    /// Number of light images added.
    pub fn lights(&self) -> usize {
        self.lights
    }

    /// Adds one light's L\* values (texel order).
    pub fn add_lightness(&mut self, l: &[f64]) -> Result<(), String> {
        if l.len() != self.sum.len() {
            return Err(format!(
                "{} values for a {}x{} image",
                l.len(),
                self.width,
                self.height
            ));
        }
        for ((s, m), &v) in self.sum.iter_mut().zip(&mut self.max).zip(l) {
            *s += v;
            *m = m.max(v);
        }
        self.lights += 1;
        Ok(())
    }

    /// Adds one light's image of linear samples with `channels` values per texel: 3 (RGB) or 1
    /// (grey, taken as `r = g = b`).
    pub fn add_linear(&mut self, samples: &[f32], channels: usize) -> Result<(), String> {
        if channels != 1 && channels != 3 {
            return Err(format!(
                "the estimate needs 1 or 3 channels, the images have {channels}"
            ));
        }
        if samples.len() != self.sum.len() * channels {
            return Err(format!(
                "{} samples for a {}x{} image of {channels} channels",
                samples.len(),
                self.width,
                self.height
            ));
        }
        let l: Vec<f64> = samples
            .par_chunks_exact(channels)
            .map(|p| {
                if channels == 3 {
                    texel_lightness(p)
                } else {
                    texel_lightness(&[p[0], p[0], p[0]])
                }
            })
            .collect();
        self.add_lightness(&l)
    }

    /// The estimate `A = Σ l_i / (K · l_max)`; 0 where `l_max = 0`. Errors if no light was added.
    pub fn finish(&self, normalize: Normalize) -> Result<AoMap, String> {
        if self.lights == 0 {
            return Err("no light images".into());
        }
        let k = self.lights as f64;
        let global = self.max.iter().copied().fold(0.0, f64::max);
        let values = self
            .sum
            .iter()
            .zip(&self.max)
            .map(|(&s, &m)| {
                let l_max = match normalize {
                    Normalize::Texel => m,
                    Normalize::Image => global,
                };
                if l_max > 0.0 { s / (k * l_max) } else { 0.0 }
            })
            .collect();
        Ok(AoMap {
            width: self.width,
            height: self.height,
            values,
        })
    }
}

/// The estimate of [`AoAccumulator`] for a list of linear RGB images of one view.
pub fn ao_map(images: &[Image], normalize: Normalize) -> Result<AoMap, String> {
    let first = images.first().ok_or("no light images")?;
    let mut acc = AoAccumulator::new(first.width, first.height);
    for img in images {
        if (img.width, img.height) != (first.width, first.height) {
            return Err(format!(
                "images of {}x{} and {}x{} in one view",
                first.width, first.height, img.width, img.height
            ));
        }
        acc.add_linear(&img.rgb, 3)?;
    }
    acc.finish(normalize)
}

/// An ambient-occlusion image: `A` per texel, texel order (row `j = 0` first).
#[derive(Clone, Debug, PartialEq)]
pub struct AoMap {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// `A(x)` in `[0, 1]`, `[height][width]`.
    pub values: Vec<f64>,
}

/// Mean, minimum and maximum of an [`AoMap`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AoStats {
    /// Mean of `A`.
    pub mean: f64,
    /// Smallest `A`.
    pub min: f64,
    /// Largest `A`.
    pub max: f64,
}

impl AoMap {
    /// Mean, minimum and maximum.
    pub fn stats(&self) -> AoStats {
        let n = self.values.len().max(1) as f64;
        AoStats {
            mean: self.values.iter().sum::<f64>() / n,
            min: self.values.iter().copied().fold(f64::INFINITY, f64::min),
            max: self
                .values
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// 8-bit grey values in texel order through `scale`.
    pub fn to_gray8(&self, scale: GreyScale) -> Vec<u8> {
        self.values.iter().map(|&a| scale.grey(a)).collect()
    }

    /// The image as an 8-bit grey PNG through `scale`, top row (`j = H−1`) first as image files
    /// store it.
    pub fn to_png(&self, scale: GreyScale) -> Result<Vec<u8>, String> {
        image_io::encode_gray_png(self.width, self.height, &self.to_gray8(scale))
            .map_err(|e| e.to_string())
    }

    /// `A` at pixel `(x, r)` of the image as a file shows it (row `r = 0` at the top).
    fn at_file(&self, x: usize, r: usize) -> f64 {
        self.values[(self.height - 1 - r) * self.width + x]
    }
}

/// How `A` maps to 8-bit grey: `round(255·(A − lo)/(hi − lo))`, clamped.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GreyScale {
    /// `A` drawn black.
    pub lo: f64,
    /// `A` drawn white.
    pub hi: f64,
}

impl Default for GreyScale {
    /// `A` as it is: 0 black, 1 white.
    fn default() -> Self {
        Self { lo: 0.0, hi: 1.0 }
    }
}

impl GreyScale {
    /// A contrast stretch common to all the maps, so views stay comparable: from the 1st to the
    /// 99th percentile of their values (a few deep cavities do not flatten the rest); the identity
    /// scale if the maps are empty or constant.
    pub fn stretch<'a>(maps: impl IntoIterator<Item = &'a AoMap>) -> Self {
        let mut all: Vec<f64> = maps
            .into_iter()
            .flat_map(|m| m.values.iter().copied())
            .filter(|a| a.is_finite())
            .collect();
        if all.is_empty() {
            return Self::default();
        }
        all.sort_unstable_by(f64::total_cmp);
        let at = |q: f64| all[((all.len() - 1) as f64 * q).round() as usize];
        let (lo, hi) = (at(0.01), at(0.99));
        if hi > lo {
            Self { lo, hi }
        } else {
            Self::default()
        }
    }

    /// The grey level of `a`.
    pub fn grey(&self, a: f64) -> u8 {
        let t = if self.hi > self.lo {
            (a - self.lo) / (self.hi - self.lo)
        } else {
            a
        };
        (t.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

/// One view of a [`contact_sheet`].
#[derive(Clone, Copy, Debug)]
pub struct SheetTile<'a> {
    /// View θ in degrees (tiles of one θ share a row).
    pub theta: f64,
    /// View φ in degrees (order within a row).
    pub phi: f64,
    /// The image.
    pub map: &'a AoMap,
}

/// Every view side by side, one row per θ ring (θ increasing downwards, φ increasing to the
/// right), each row labelled with its θ in degrees, as thesis Fig. 4.3 shows the relief appear.
/// Tiles are resampled (box filter, nearest when enlarging) to `tile` pixels on their longer
/// side; grey through `scale` on a light background.
pub fn contact_sheet(tiles: &[SheetTile<'_>], tile: usize, scale: GreyScale) -> RgbImage {
    let tile = tile.max(1);
    let mut rows: Vec<(f64, Vec<&SheetTile<'_>>)> = Vec::new();
    let mut sorted: Vec<&SheetTile<'_>> = tiles.iter().collect();
    sorted.sort_by(|a, b| a.theta.total_cmp(&b.theta).then(a.phi.total_cmp(&b.phi)));
    for t in sorted {
        match rows.last_mut() {
            Some((th, r)) if (*th - t.theta).abs() < 1e-6 => r.push(t),
            _ => rows.push((t.theta, vec![t])),
        }
    }
    let (mw, mh) = tiles
        .first()
        .map_or((1, 1), |t| (t.map.width.max(1), t.map.height.max(1)));
    let (tw, th) = if mw >= mh {
        (tile, (tile * mh / mw).max(1))
    } else {
        ((tile * mw / mh).max(1), tile)
    };
    let gap = 4usize;
    let ts = crate::plot::TEXT_SCALE;
    let label_w = text_width("00.0", ts) as usize + 12;
    let cols = rows.iter().map(|r| r.1.len()).max().unwrap_or(1);
    let width = label_w + cols * (tw + gap) + gap;
    let height = rows.len().max(1) * (th + gap) + gap;
    let bg = [236, 236, 236];
    let mut img = RgbImage::from_pixel(width as u32, height as u32, Rgb(bg));
    for (r, (theta, row)) in rows.iter().enumerate() {
        let y0 = gap + r * (th + gap);
        let label = if (theta - theta.round()).abs() < 1e-6 {
            format!("{theta:.0}")
        } else {
            format!("{theta:.1}")
        };
        let lh = text_height(ts) as usize;
        draw_text(
            &mut img,
            (label_w - 8 - text_width(&label, ts) as usize) as i64,
            (y0 + th / 2) as i64 - (lh / 2) as i64,
            &label,
            ts,
            [0, 0, 0],
        );
        for (c, t) in row.iter().enumerate() {
            let x0 = label_w + c * (tw + gap);
            let m = t.map;
            if m.width == 0 || m.height == 0 {
                continue;
            }
            for y in 0..th {
                let (sy0, sy1) = span(y, th, m.height);
                for x in 0..tw {
                    let (sx0, sx1) = span(x, tw, m.width);
                    let mut sum = 0.0;
                    for sy in sy0..sy1 {
                        for sx in sx0..sx1 {
                            sum += m.at_file(sx, sy);
                        }
                    }
                    let g = scale.grey(sum / ((sy1 - sy0) * (sx1 - sx0)) as f64);
                    img.put_pixel((x0 + x) as u32, (y0 + y) as u32, Rgb([g, g, g]));
                }
            }
        }
    }
    img
}

/// Source pixels `[a, b)` under destination pixel `k` of `n` over a source of `m` pixels (at
/// least one).
fn span(k: usize, n: usize, m: usize) -> (usize, usize) {
    let a = k * m / n;
    let b = ((k + 1) * m).div_ceil(n).max(a + 1).min(m);
    (a.min(m - 1), b)
}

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
    pub fn open(path: &Path) -> Result<AoInput, String> {
        let is_fbtf = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("fbtf"));
        if is_fbtf {
            let reader = Reader::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
            let vdim = reader.array(layers::VDIM_REF, 0).is_some()
                && reader.array(layers::VDIM_OFFSET, 0).is_some();
            if reader.array(layers::REFLECTANCE, 0).is_none() {
                return Err(format!(
                    "{}: no reflectance array at level 0",
                    path.display()
                ));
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
            .map_err(|e| format!("{}: {}", path.display(), e.to_string().trim_end()))?;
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
    pub fn view_ao(&self, view: usize, normalize: Normalize) -> Result<AoMap, String> {
        let nv = self.views().len();
        if view >= nv {
            return Err(format!("view {view} outside the {nv} views"));
        }
        match self {
            AoInput::Fbtf { reader, vdim } => {
                let e = |err: fbtf::Error| format!("view {view}: {err}");
                let refl = reader
                    .array(layers::REFLECTANCE, 0)
                    .ok_or("no reflectance array at level 0")?;
                let shape = reader.info(refl).spec.shape.clone();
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
                        .map_err(|m| format!("view {view}, light {l}: {m}"))?;
                }
                acc.finish(normalize)
            }
            AoInput::Classic(cat) => {
                let imgs = cat.read_view(view).map_err(|e| e.to_string())?;
                ao_map(&imgs, normalize)
            }
        }
    }
}

/// One view's result in an [`AoReport`].
#[derive(Clone, Debug, Serialize)]
pub struct AoView {
    /// View index in the input.
    pub view: usize,
    /// View θ in degrees.
    pub theta: f64,
    /// View φ in degrees.
    pub phi: f64,
    /// Mean of `A`.
    pub mean: f64,
    /// Smallest `A`.
    pub min: f64,
    /// Largest `A`.
    pub max: f64,
    /// The PNG written.
    pub file: PathBuf,
}

/// Mean `A` over the views of one θ ring.
#[derive(Clone, Debug, Serialize)]
pub struct AoRing {
    /// θ in degrees.
    pub theta: f64,
    /// Views of that θ analysed.
    pub views: usize,
    /// Mean of their mean `A`.
    pub mean: f64,
}

/// What [`write_ao`] did.
#[derive(Clone, Debug, Serialize)]
pub struct AoReport {
    /// `fbtf`, `fbtf-flat` or `classic` (see [`AoInput::kind`]).
    pub input_kind: &'static str,
    /// The input in words.
    pub input: String,
    /// The normalization.
    pub normalize: Normalize,
    /// Number of lights `K`.
    pub lights: usize,
    /// The grey scale of the PNGs.
    pub grey: GreyScale,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Per view, in the order analysed.
    pub views: Vec<AoView>,
    /// Per θ ring, θ increasing.
    pub rings: Vec<AoRing>,
    /// The contact sheet.
    pub sheet: PathBuf,
    /// Seconds.
    pub seconds: f64,
}

/// The PNG file name of a view's estimate: `ao tv030 pv090.png`.
pub fn ao_file_name(theta: f64, phi: f64) -> String {
    format!("ao {}.png", ubo_view_name(fbtf::Direction::new(theta, phi)))
}

/// Options of [`write_ao`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AoOptions {
    /// The normalization.
    pub normalize: Normalize,
    /// Tile size of the contact sheet in pixels (at most 512); 0: the image size, between 48
    /// and 128.
    pub sheet_tile: usize,
    /// Stretch the grey scale to the 1st–99th percentiles of `A` over the views written
    /// ([`GreyScale::stretch`]) instead of 0 black, 1 white.
    pub stretch: bool,
}

/// Computes the estimate for `views` (indices; all views if empty) and writes one PNG per view
/// ([`ao_file_name`]) and the contact sheet `ao-sheet.png` ([`contact_sheet`]) into `out`
/// (created).
pub fn write_ao(
    input: &AoInput,
    views: &[usize],
    out: &Path,
    opts: &AoOptions,
) -> Result<AoReport, String> {
    let started = std::time::Instant::now();
    let dirs = input.views();
    let mut views: Vec<usize> = if views.is_empty() {
        (0..dirs.len()).collect()
    } else {
        views.to_vec()
    };
    if let Some(v) = views.iter().find(|v| **v >= dirs.len()) {
        return Err(format!("view {v} outside the {} views", dirs.len()));
    }
    let mut seen = std::collections::HashSet::new();
    views.retain(|v| seen.insert(*v));
    if views.is_empty() {
        return Err("the input has no views".into());
    }
    let mut names = std::collections::HashSet::new();
    for &v in &views {
        let name = ao_file_name(dirs[v].0, dirs[v].1);
        if !names.insert(name.clone()) {
            return Err(format!("two views share the file name '{name}'"));
        }
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let maps: Vec<AoMap> = views
        .iter()
        .map(|&v| input.view_ao(v, opts.normalize))
        .collect::<Result<_, _>>()?;
    let (width, height) = (maps[0].width, maps[0].height);
    let scale = if opts.stretch {
        GreyScale::stretch(&maps)
    } else {
        GreyScale::default()
    };
    let mut rows = Vec::with_capacity(views.len());
    for (&v, map) in views.iter().zip(&maps) {
        let (theta, phi) = dirs[v];
        let name = ao_file_name(theta, phi);
        let path = out.join(&name);
        let png = map.to_png(scale).map_err(|e| format!("{name}: {e}"))?;
        std::fs::write(&path, png).map_err(|e| format!("{}: {e}", path.display()))?;
        let s = map.stats();
        rows.push(AoView {
            view: v,
            theta,
            phi,
            mean: s.mean,
            min: s.min,
            max: s.max,
            file: path,
        });
    }
    let tile = if opts.sheet_tile > 0 {
        opts.sheet_tile.min(512)
    } else {
        width.max(height).clamp(48, 128)
    };
    let tiles: Vec<SheetTile<'_>> = rows
        .iter()
        .zip(&maps)
        .map(|(r, m)| SheetTile {
            theta: r.theta,
            phi: r.phi,
            map: m,
        })
        .collect();
    let sheet_path = out.join("ao-sheet.png");
    contact_sheet(&tiles, tile, scale)
        .save_with_format(&sheet_path, image::ImageFormat::Png)
        .map_err(|e| format!("{}: {e}", sheet_path.display()))?;
    let mut rings: Vec<AoRing> = Vec::new();
    let mut order: Vec<&AoView> = rows.iter().collect();
    order.sort_by(|a, b| a.theta.total_cmp(&b.theta));
    for r in order {
        match rings.last_mut() {
            Some(g) if (g.theta - r.theta).abs() < 1e-6 => {
                g.mean += r.mean;
                g.views += 1;
            }
            _ => rings.push(AoRing {
                theta: r.theta,
                views: 1,
                mean: r.mean,
            }),
        }
    }
    for g in &mut rings {
        g.mean /= g.views as f64;
    }
    Ok(AoReport {
        input_kind: input.kind(),
        input: input.describe(),
        normalize: opts.normalize,
        lights: input.light_count(),
        grey: scale,
        width,
        height,
        views: rows,
        rings,
        sheet: sheet_path,
        seconds: started.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey_image(w: usize, h: usize, f: impl Fn(usize) -> f32) -> Image {
        Image {
            width: w,
            height: h,
            rgb: (0..w * h).flat_map(|t| [f(t); 3]).collect(),
        }
    }

    /// Linear grey level whose L* is `l` (the inverse of the CIE L* curve).
    fn y_of(l: f64) -> f32 {
        if l <= 8.0 {
            (l * 27.0 / 24389.0) as f32
        } else {
            (((l + 16.0) / 116.0).powi(3)) as f32
        }
    }

    #[test]
    fn constant_images_give_one_everywhere() {
        let imgs: Vec<Image> = (0..5).map(|_| grey_image(3, 2, |_| 0.3)).collect();
        for n in [Normalize::Texel, Normalize::Image] {
            let m = ao_map(&imgs, n).unwrap();
            for a in &m.values {
                assert!((a - 1.0).abs() < 1e-12, "{a}");
            }
        }
    }

    #[test]
    fn two_lights_with_known_lightness() {
        // texel 0: L* 80 and 40 → (80 + 40) / (2 · 80) = 0.75
        // texel 1: L* 50 and 50 → 1
        // texel 2: L* 100 and 0 → 0.5
        // texel 3: black under both → 0
        let l1 = [80.0, 50.0, 100.0, 0.0];
        let l2 = [40.0, 50.0, 0.0, 0.0];
        let imgs = [
            grey_image(2, 2, |t| y_of(l1[t])),
            grey_image(2, 2, |t| y_of(l2[t])),
        ];
        // the grey levels do give those L*
        for (t, &l) in l1.iter().enumerate() {
            let got = texel_lightness(&imgs[0].rgb[t * 3..t * 3 + 3]);
            assert!((got - l).abs() < 1e-3, "{got} vs {l}");
        }
        let m = ao_map(&imgs, Normalize::Texel).unwrap();
        for (a, e) in m.values.iter().zip([0.75, 1.0, 0.5, 0.0]) {
            assert!((a - e).abs() < 1e-4, "{a} vs {e}");
        }
        // per image: l_max = 100 → 120/200, 100/200, 100/200, 0
        let m = ao_map(&imgs, Normalize::Image).unwrap();
        for (a, e) in m.values.iter().zip([0.6, 0.5, 0.5, 0.0]) {
            assert!((a - e).abs() < 1e-4, "{a} vs {e}");
        }
        let s = m.stats();
        assert!((s.mean - 0.4).abs() < 1e-4 && s.min == 0.0 && (s.max - 0.6).abs() < 1e-4);
        // the same as the height estimator's per-texel value
        let conv = fbtf_convert::meso::ao_per_texel(&imgs).unwrap();
        let m = ao_map(&imgs, Normalize::Texel).unwrap();
        for (a, b) in m.values.iter().zip(&conv) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn accumulator_checks_sizes_and_channels() {
        let mut acc = AoAccumulator::new(2, 2);
        assert!(acc.finish(Normalize::Texel).is_err());
        assert!(acc.add_linear(&[0.5; 12], 4).is_err());
        assert!(acc.add_linear(&[0.5; 11], 3).is_err());
        assert!(acc.add_lightness(&[1.0; 3]).is_err());
        acc.add_linear(&[0.5; 4], 1).unwrap();
        acc.add_linear(&[0.5; 12], 3).unwrap();
        assert_eq!(acc.lights(), 2);
        let m = acc.finish(Normalize::Texel).unwrap();
        assert!(m.values.iter().all(|a| (a - 1.0).abs() < 1e-9));
        let imgs = [grey_image(2, 2, |_| 0.5), grey_image(3, 2, |_| 0.5)];
        assert!(ao_map(&imgs, Normalize::Texel).is_err());
        assert!(ao_map(&[], Normalize::Texel).is_err());
        assert_eq!("image".parse::<Normalize>(), Ok(Normalize::Image));
        assert!("max".parse::<Normalize>().is_err());
    }

    #[test]
    fn png_rows_are_top_first_and_sheet_has_rows_per_theta() {
        // A = 0 on row j = 0 (bottom), 1 on row j = 1 (top)
        let m = AoMap {
            width: 2,
            height: 2,
            values: vec![0.0, 0.0, 1.0, 1.0],
        };
        let png = image::load_from_memory(&m.to_png(GreyScale::default()).unwrap())
            .unwrap()
            .to_luma8();
        assert_eq!(png.get_pixel(0, 0).0, [255]);
        assert_eq!(png.get_pixel(0, 1).0, [0]);
        let tiles = [
            SheetTile {
                theta: 30.0,
                phi: 90.0,
                map: &m,
            },
            SheetTile {
                theta: 0.0,
                phi: 0.0,
                map: &m,
            },
            SheetTile {
                theta: 30.0,
                phi: 0.0,
                map: &m,
            },
        ];
        let sheet = contact_sheet(&tiles, 8, GreyScale::default());
        let label_w = text_width("00.0", crate::plot::TEXT_SCALE) + 12;
        // two rows of 8-pixel tiles with 4-pixel gaps: 2·12 + 4
        assert_eq!(sheet.height(), 28);
        assert_eq!(sheet.width(), label_w + 2 * 12 + 4);
        // top half of a tile white, bottom half black
        let (x, y) = (label_w + 1, 4);
        assert_eq!(sheet.get_pixel(x, y).0, [255; 3]);
        assert_eq!(sheet.get_pixel(x, y + 7).0, [0; 3]);
        // a stretch maps the range to black..white
        let m2 = AoMap {
            width: 2,
            height: 1,
            values: vec![0.4, 0.6],
        };
        // percentiles: one outlier among 201 values does not set the range
        let mut v: Vec<f64> = (0..=200).map(|k| 0.5 + f64::from(k) / 1000.0).collect();
        v[0] = 0.0;
        let m3 = AoMap {
            width: 201,
            height: 1,
            values: v,
        };
        let st = GreyScale::stretch([&m3]);
        assert!(
            (st.lo - 0.502).abs() < 1e-12 && (st.hi - 0.698).abs() < 1e-12,
            "{st:?}"
        );
        let st = GreyScale::stretch([&m2]);
        assert_eq!((st.lo, st.hi), (0.4, 0.6));
        assert_eq!(m2.to_gray8(st), vec![0, 255]);
        assert_eq!(m2.to_gray8(GreyScale::default()), vec![102, 153]);
        assert_eq!(GreyScale::stretch([&m2, &m2]).grey(0.5), 128);
        assert_eq!(span(0, 8, 2), (0, 1));
        assert_eq!(span(7, 8, 2), (1, 2));
        assert_eq!(span(1, 2, 7), (3, 7));
    }
}
