//! ABRDFs as images (thesis §4.3.1, Figs. 7.4–7.5, Table 7.2): one texel's samples with one row
//! per view and one column per light, both ordered along a spiral from the pole outwards.
//!
//! The spiral order is the order of increasing `θ` (ring by ring, θ compared to 0.01°), then
//! increasing `φ` in `[0°, 360°)` within a ring: for ring-sampled sets such as UBO2003's 81
//! directions this walks outwards from the pole ring after ring, like the thesis's figures.
//!
//! The classic ABRDF is that of a reference texel `(i, j)`; the flat one is that of the flat texel
//! at `R(i, j)` (`vdim_ref`: the surface point the zenith view sees there), so both show the same
//! surface point at the zenith view. Views whose mask leaves the flat texel undefined are the
//! "undefined rows".

use std::io::Cursor;

use fbtf::rebuild::{BilinearCell, samples_to_linear};
use fbtf::{Reader, layers};
use image::ImageEncoder;

use crate::Error;
use crate::source::{Classic, Dir, Flat, match_dirs};

/// Indices of `dirs` in spiral order.
pub fn spiral_order(dirs: &[Dir]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..dirs.len()).collect();
    let key = |d: Dir| ((d.theta * 100.0).round() as i64, d.phi.rem_euclid(360.0));
    idx.sort_by(|&a, &b| {
        let (ka, kb) = (key(dirs[a]), key(dirs[b]));
        ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
    });
    idx
}

/// One texel's ABRDF as an image: `rows × cols` linear RGB, row-major, first row = first view of
/// the spiral.
#[derive(Clone, Debug)]
pub struct AbrdfImage {
    /// Rows (views).
    pub rows: usize,
    /// Columns (lights).
    pub cols: usize,
    /// Linear RGB, `[rows][cols][3]`.
    pub rgb: Vec<f32>,
    /// Per row, whether the sample is defined (always true on the classic side).
    pub defined: Vec<bool>,
}

impl AbrdfImage {
    /// 8-bit sRGB pixels ([`fbtf::colour::linear_f32_to_srgb8`]), first row first (as the image
    /// is displayed).
    pub fn srgb8(&self) -> Vec<u8> {
        self.rgb
            .iter()
            .map(|&x| fbtf::colour::linear_f32_to_srgb8(x))
            .collect()
    }

    /// The image as a PNG (default compression of the `image` crate).
    pub fn png(&self) -> Result<Vec<u8>, Error> {
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(Cursor::new(&mut out))
            .write_image(
                &self.srgb8(),
                self.cols as u32,
                self.rows as u32,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|source| Error::Image {
                what: "PNG".into(),
                source,
            })?;
        Ok(out)
    }

    /// The image as a JPEG at the highest quality (100), as Table 7.2 measures.
    pub fn jpeg(&self) -> Result<Vec<u8>, Error> {
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(Cursor::new(&mut out), 100)
            .write_image(
                &self.srgb8(),
                self.cols as u32,
                self.rows as u32,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|source| Error::Image {
                what: "JPEG".into(),
                source,
            })?;
        Ok(out)
    }
}

/// The flat texel `(a, b)` at `R(i, j)` of a file with a VDIM (the texel itself without one, when
/// the grids have the same size).
pub fn flat_texel_of<S: fbtf::ReadAt>(
    r: &Reader<S>,
    i: usize,
    j: usize,
) -> Result<(usize, usize), Error> {
    let m = r.meta();
    let (w, h) = (m.reference.width as usize, m.reference.height as usize);
    let (wf, hf) = (m.flat.width as usize, m.flat.height as usize);
    if i >= w || j >= h {
        return Err(Error::options(format!(
            "texel ({i}, {j}) is outside the {w}x{h} reference grid"
        )));
    }
    if r.array(layers::VDIM_REF, 0).is_none() {
        if (w, h) == (wf, hf) {
            return Ok((i, j));
        }
        return Err(Error::input(
            "the file has no vdim_ref and its grids differ in size",
        ));
    }
    let vref = r.read_vdim_ref(0)?;
    let k = (j * w + i) * 2;
    let (u, v) = (f64::from(vref[k]), f64::from(vref[k + 1]));
    let a = ((u.rem_euclid(1.0) * wf as f64) as usize).min(wf - 1);
    let b = ((v.rem_euclid(1.0) * hf as f64) as usize).min(hf - 1);
    Ok((a, b))
}

/// The flat ABRDF of flat texel `(a, b)` in spiral order, with its undefined rows.
pub fn flat_abrdf(flat: &Flat, a: usize, b: usize) -> Result<AbrdfImage, Error> {
    let r = &flat.reader;
    let e = |err: fbtf::Error| Error::in_file(&flat.path, err);
    let (views, lights) = (flat.views(), flat.lights());
    let (wf, hf) = flat.size();
    if a >= wf || b >= hf {
        return Err(Error::options(format!(
            "flat texel ({a}, {b}) is outside the {wf}x{hf} flat grid"
        )));
    }
    let raw = r.read_abrdf(a as u64, b as u64, 0).map_err(e)?;
    let lin = samples_to_linear(r.meta().samples.encoding, &raw);
    let (vo, lo) = (spiral_order(&views), spiral_order(&lights));
    let nl = lights.len();
    let mut rgb = Vec::with_capacity(views.len() * nl * 3);
    let mut defined = Vec::with_capacity(views.len());
    for &v in &vo {
        for &l in &lo {
            let k = (v * nl + l) * 3;
            rgb.extend_from_slice(&lin[k..k + 3]);
        }
        defined.push(flat.read_mask(v)?[b * wf + a] == 1);
    }
    Ok(AbrdfImage {
        rows: views.len(),
        cols: nl,
        rgb,
        defined,
    })
}

/// The classic ABRDF of reference texel `(i, j)` over the given views and lights (matched by
/// angle in the classic BTF), in spiral order.
pub fn classic_abrdf(
    classic: &Classic,
    views: &[Dir],
    lights: &[Dir],
    i: usize,
    j: usize,
) -> Result<AbrdfImage, Error> {
    Ok(classic_abrdfs(classic, views, lights, &[(i, j)])?.remove(0))
}

/// [`classic_abrdf`] of several reference texels in one pass over the classic BTF (a folder's
/// images are decoded once for all of them).
pub fn classic_abrdfs(
    classic: &Classic,
    views: &[Dir],
    lights: &[Dir],
    texels: &[(usize, usize)],
) -> Result<Vec<AbrdfImage>, Error> {
    let (w, h) = classic.size();
    if let Some((i, j)) = texels.iter().find(|&&(i, j)| i >= w || j >= h) {
        return Err(Error::options(format!(
            "texel ({i}, {j}) is outside the {w}x{h} reference grid"
        )));
    }
    let vmap = match_dirs(views, &classic.views(), "view")?;
    let lmap = match_dirs(lights, &classic.lights(), "light")?;
    let (vo, lo) = (spiral_order(views), spiral_order(lights));
    let mut rgb = vec![Vec::with_capacity(views.len() * lights.len() * 3); texels.len()];
    for &v in &vo {
        for (out, row) in rgb
            .iter_mut()
            .zip(classic_texels(classic, vmap[v], texels)?)
        {
            for &l in &lo {
                out.extend_from_slice(&row[lmap[l]]);
            }
        }
    }
    Ok(rgb
        .into_iter()
        .map(|rgb| AbrdfImage {
            rows: views.len(),
            cols: lights.len(),
            rgb,
            defined: vec![true; views.len()],
        })
        .collect())
}

/// Per texel of `texels`, its colour in every light's image of classic view `v` (classic light
/// order). A rebuilt classic BTF reads only the four flat texels around each texel's VDIM target.
fn classic_texels(
    classic: &Classic,
    v: usize,
    texels: &[(usize, usize)],
) -> Result<Vec<Vec<[f32; 3]>>, Error> {
    match classic {
        Classic::Images { .. } => {
            let w = classic.size().0;
            let imgs = classic.read_view(v)?;
            Ok(texels
                .iter()
                .map(|&(i, j)| {
                    let k = (j * w + i) * 3;
                    imgs.iter()
                        .map(|img| [img[k], img[k + 1], img[k + 2]])
                        .collect()
                })
                .collect())
        }
        Classic::Rebuilt { reader, path } => {
            let e = |err: fbtf::Error| Error::in_file(path, err);
            let view = reader.classic_view(v as u64, 0).map_err(e)?;
            let m = reader.meta();
            let (wf, hf) = (m.flat.width as usize, m.flat.height as usize);
            let nl = m.lights.len();
            let mut all = Vec::with_capacity(texels.len());
            for &(i, j) in texels {
                let (u, vv) = view.target(i, j);
                let cell = BilinearCell::at(wf, hf, u, vv);
                let (ax, ay) = (cell.ax, cell.ay);
                let mut out = vec![[0f32; 3]; nl];
                for (dx, dy, wgt) in [
                    (0, 0, (1.0 - ax) * (1.0 - ay)),
                    (1, 0, ax * (1.0 - ay)),
                    (0, 1, (1.0 - ax) * ay),
                    (1, 1, ax * ay),
                ] {
                    let (a, b) = (cell.x[dx] as u64, cell.y[dy] as u64);
                    let mut lin = vec![0f32; nl * 3];
                    reader
                        .read_reflectance_linear_into(
                            0,
                            &[v as u64, 0, b, a, 0],
                            &[1, nl as u64, 1, 1, 3],
                            &mut lin,
                        )
                        .map_err(e)?;
                    for (l, o) in out.iter_mut().enumerate() {
                        for c in 0..3 {
                            o[c] += wgt * lin[l * 3 + c];
                        }
                    }
                }
                all.push(out);
            }
            Ok(all)
        }
    }
}

/// Classic on the left, flat on the right, a gap between, a red bar right of undefined rows.
pub fn side_by_side(c: &AbrdfImage, f: &AbrdfImage, zoom: usize) -> image::RgbImage {
    let gap = 2 * zoom;
    let bar = 2 * zoom;
    let (w, h) = (
        (c.cols + f.cols) * zoom + gap + bar + gap / 2,
        c.rows.max(f.rows) * zoom,
    );
    let mut img = image::RgbImage::from_pixel(w as u32, h as u32, image::Rgb([255, 255, 255]));
    let put = |img: &AbrdfImage, x0: usize, img_out: &mut image::RgbImage| {
        let px = img.srgb8();
        for r in 0..img.rows {
            for col in 0..img.cols {
                let k = (r * img.cols + col) * 3;
                let p = image::Rgb([px[k], px[k + 1], px[k + 2]]);
                for dy in 0..zoom {
                    for dx in 0..zoom {
                        img_out.put_pixel((x0 + col * zoom + dx) as u32, (r * zoom + dy) as u32, p);
                    }
                }
            }
        }
    };
    put(c, 0, &mut img);
    let fx = c.cols * zoom + gap;
    put(f, fx, &mut img);
    let bx = fx + f.cols * zoom + gap / 2;
    for (r, d) in f.defined.iter().enumerate() {
        if !d {
            for dy in 0..zoom {
                for dx in 0..bar {
                    img.put_pixel(
                        (bx + dx) as u32,
                        (r * zoom + dy) as u32,
                        image::Rgb([220, 0, 0]),
                    );
                }
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spiral_goes_ring_by_ring_then_by_azimuth() {
        let dirs = [
            (30.0, 90.0),
            (0.0, 0.0),
            (15.0, 300.0),
            (15.0, 0.0),
            (30.0, -90.0),
            (15.0, 60.0),
        ];
        assert_eq!(
            spiral_order(&dirs.map(|(t, p)| Dir::new(t, p))),
            vec![1, 3, 5, 2, 0, 4]
        );
    }

    #[test]
    fn abrdf_images_encode() {
        let img = AbrdfImage {
            rows: 3,
            cols: 4,
            rgb: (0..36).map(|k| k as f32 / 36.0).collect(),
            defined: vec![true; 3],
        };
        let png = img.png().unwrap();
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((back.width(), back.height()), (4, 3));
        assert_eq!(back.into_raw(), img.srgb8());
        assert!(!img.jpeg().unwrap().is_empty());
    }
}
