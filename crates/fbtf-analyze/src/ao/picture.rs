//! The estimate as pictures: grey levels ([`GreyScale`]), one PNG per view and the contact
//! sheet of every view (thesis Fig. 4.3).

use image::{Rgb, RgbImage};
use serde::Serialize;

use super::AoMap;
use crate::Error;
use crate::plot::{draw_text, text_height, text_width};

impl AoMap {
    /// 8-bit grey values in texel order through `scale`.
    pub fn to_gray8(&self, scale: GreyScale) -> Vec<u8> {
        self.values.iter().map(|&a| scale.grey(a)).collect()
    }

    /// The image as an 8-bit grey PNG through `scale`, top row (`j = H−1`) first as image files
    /// store it.
    pub fn to_png(&self, scale: GreyScale) -> Result<Vec<u8>, Error> {
        fbtf_classic::image_io::encode_gray_png(self.width, self.height, &self.to_gray8(scale))
            .map_err(Error::classic)
    }

    /// `A` at pixel `(x, r)` of the image as a file shows it (row `r = 0` at the top).
    pub(super) fn at_file(&self, x: usize, r: usize) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;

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
