//! The experiment of `fbtf analyze ao`: the estimate of every view written as PNGs with a contact
//! sheet, and the mean per θ ring.

use std::path::{Path, PathBuf};

use serde::Serialize;

use fbtf_classic::ubo_view_name;

use super::{AoInput, AoMap, GreyScale, Normalize, SheetTile, contact_sheet};
use crate::Error;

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
) -> Result<AoReport, Error> {
    let started = std::time::Instant::now();
    let dirs = input.views();
    let mut views: Vec<usize> = if views.is_empty() {
        (0..dirs.len()).collect()
    } else {
        views.to_vec()
    };
    if let Some(v) = views.iter().find(|v| **v >= dirs.len()) {
        return Err(Error::options(format!(
            "view {v} outside the {} views",
            dirs.len()
        )));
    }
    let mut seen = std::collections::HashSet::new();
    views.retain(|v| seen.insert(*v));
    if views.is_empty() {
        return Err(Error::input("the input has no views"));
    }
    let mut names = std::collections::HashSet::new();
    for &v in &views {
        let name = ao_file_name(dirs[v].0, dirs[v].1);
        if !names.insert(name.clone()) {
            return Err(Error::input(format!(
                "two views share the file name '{name}'"
            )));
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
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
        let png = map.to_png(scale).map_err(|e| Error::context(&name, e))?;
        std::fs::write(&path, png).map_err(|e| Error::io(&path, e))?;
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
        .map_err(|source| Error::Image {
            what: sheet_path.display().to_string(),
            source,
        })?;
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
