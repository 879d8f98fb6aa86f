//! Samples as linear values and classic BTF images rebuilt from a Flat-BTF through its VDIM:
//! `BTF_{v,l}(i, j) = FlatBTF_{v,l}(R(i, j) + Δ_v(i, j))` (spec §9.3, thesis eq. 5.1), looked up
//! bilinearly in flat space with periodic wrap (spec §2.5).
//!
//! With a [`Reader`]: `reader.classic_view(v, 0)?.rebuild(&reader.read_image_linear(v, l, 0)?)`.
//! The lookup itself:
//!
//! ```
//! use fbtf::rebuild::ClassicView;
//! // a 2×1 reference grid whose texels show the flat texel centres swapped
//! let vref = [0.25, 0.5, 0.75, 0.5];
//! let offsets = [0.5, 0.0, -0.5, 0.0];
//! let view = ClassicView::new(&vref, &offsets, (2, 1), (2, 1), 1)?;
//! assert_eq!(view.rebuild(&[10.0, 20.0]), vec![20.0, 10.0]);
//! # Ok::<(), fbtf::Error>(())
//! ```

use rayon::prelude::*;

use crate::meta::SampleEncoding;
use crate::reader::{Reader, to_f32};
use crate::source::ReadAt;
use crate::{DType, Error, Result, layers};

/// Stored reflectance samples (little-endian elements of `encoding`) as linear values: `u8_srgb`
/// through the sRGB curve, `f16_linear`/`f32_linear` as they are (spec §9.1).
pub fn samples_to_linear(encoding: SampleEncoding, raw: &[u8]) -> Vec<f32> {
    match encoding {
        SampleEncoding::U8Srgb => {
            let t = crate::colour::srgb8_table();
            raw.iter().map(|&b| t[usize::from(b)]).collect()
        }
        SampleEncoding::F16Linear => to_f32(DType::F16, raw),
        SampleEncoding::F32Linear => to_f32(DType::F32, raw),
    }
}

/// The four texels around flat coordinates `(u, v)` on a periodic `wf × hf` grid (spec §2.5:
/// continuous texel coordinate `u·wf − ½`) and the fractions towards the second of each pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BilinearCell {
    /// Columns `x0, x0 + 1`, wrapped.
    pub x: [usize; 2],
    /// Rows `y0, y0 + 1`, wrapped.
    pub y: [usize; 2],
    /// Weight of column `x[1]`.
    pub ax: f32,
    /// Weight of row `y[1]`.
    pub ay: f32,
}

impl BilinearCell {
    /// The cell of `(u, v)`.
    pub fn at(wf: usize, hf: usize, u: f64, v: f64) -> Self {
        let fx = u * wf as f64 - 0.5;
        let fy = v * hf as f64 - 0.5;
        let (x0, y0) = (fx.floor(), fy.floor());
        let wrap = |i: f64, n: usize| (i as i64).rem_euclid(n as i64) as usize;
        BilinearCell {
            x: [wrap(x0, wf), wrap(x0 + 1.0, wf)],
            y: [wrap(y0, hf), wrap(y0 + 1.0, hf)],
            ax: (fx - x0) as f32,
            ay: (fy - y0) as f32,
        }
    }

    /// The bilinear blend of the cell's four samples `s(x[0], y[0])`, `s(x[1], y[0])`,
    /// `s(x[0], y[1])`, `s(x[1], y[1])`: the one formula of every lookup in this module.
    #[inline]
    pub fn mix(&self, s00: f32, s10: f32, s01: f32, s11: f32) -> f32 {
        let (ax, ay) = (self.ax, self.ay);
        (1.0 - ay) * ((1.0 - ax) * s00 + ax * s10) + ay * ((1.0 - ax) * s01 + ax * s11)
    }
}

/// Periodic bilinear lookup of a `[hf][wf][c]` image at flat coordinates `(u, v)` into `out`
/// (`c` values): the continuous texel coordinate is `u·wf − ½` (spec §2.5), indices wrap.
pub fn bilinear_periodic(img: &[f32], wf: usize, hf: usize, u: f64, v: f64, out: &mut [f32]) {
    blend(&BilinearCell::at(wf, hf, u, v), img, wf, out);
}

/// The bilinear blend of a `[hf][wf][c]` image over one cell into `out` (`c` values).
#[inline]
fn blend(cell: &BilinearCell, img: &[f32], wf: usize, out: &mut [f32]) {
    let c = out.len();
    let ([xa, xb], [ya, yb]) = (cell.x, cell.y);
    for (k, o) in out.iter_mut().enumerate() {
        let s = |x: usize, y: usize| img[(y * wf + x) * c + k];
        *o = cell.mix(s(xa, ya), s(xb, ya), s(xa, yb), s(xb, yb));
    }
}

/// One view's indirection, ready to rebuild that view's classic images from flat ones.
#[derive(Clone, Debug)]
pub struct ClassicView {
    /// `R(i, j) + Δ_v(i, j)` per reference texel, `[H][W]` flat coordinates (unwrapped).
    targets: Vec<(f64, f64)>,
    /// The bilinear cell of each target, computed once: a rebuild is then gathers and blends.
    cells: Vec<BilinearCell>,
    width: usize,
    height: usize,
    flat_width: usize,
    flat_height: usize,
    channels: usize,
}

impl ClassicView {
    /// Builds a view's lookup from `vdim_ref` and that view's `vdim_offset` (both `[H][W][2]`).
    pub fn new(
        vref: &[f32],
        offsets: &[f32],
        (width, height): (usize, usize),
        (flat_width, flat_height): (usize, usize),
        channels: usize,
    ) -> Result<Self> {
        let n = width
            .checked_mul(height)
            .and_then(|n| n.checked_mul(2))
            .ok_or_else(|| Error::usage("reference size overflows"))?;
        if vref.len() != n || offsets.len() != n {
            return Err(Error::usage(format!(
                "VDIM of {} and {} values for a {width}x{height} reference grid (expected {n})",
                vref.len(),
                offsets.len()
            )));
        }
        if flat_width == 0 || flat_height == 0 || channels == 0 {
            return Err(Error::usage("empty flat grid or no channels"));
        }
        let targets: Vec<(f64, f64)> = vref
            .chunks_exact(2)
            .zip(offsets.chunks_exact(2))
            .map(|(r, d)| {
                (
                    f64::from(r[0]) + f64::from(d[0]),
                    f64::from(r[1]) + f64::from(d[1]),
                )
            })
            .collect();
        let cells = targets
            .iter()
            .map(|&(u, v)| BilinearCell::at(flat_width, flat_height, u, v))
            .collect();
        Ok(ClassicView {
            targets,
            cells,
            width,
            height,
            flat_width,
            flat_height,
            channels,
        })
    }

    /// Reference grid width `W`.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Reference grid height `H`.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Values per sample.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Flat coordinates `(u, v)` (unwrapped) that reference texel `(i, j)` shows in this view.
    pub fn target(&self, i: usize, j: usize) -> (f64, f64) {
        self.targets[j * self.width + i]
    }

    /// The classic image `[H][W][C]` of a flat image `[Hf][Wf][C]` (linear values) in this view.
    ///
    /// # Panics
    /// If `flat` does not hold `Hf·Wf·C` values.
    pub fn rebuild(&self, flat: &[f32]) -> Vec<f32> {
        let c = self.channels;
        assert_eq!(
            flat.len(),
            self.flat_width * self.flat_height * c,
            "flat image size"
        );
        let mut out = vec![0f32; self.targets.len() * c];
        let wf = self.flat_width;
        for (o, cell) in out.chunks_exact_mut(c).zip(&self.cells) {
            blend(cell, flat, wf, o);
        }
        out
    }
}

impl<S: ReadAt> Reader<S> {
    /// One `(view, light)` flat image of the reflectance as linear values `[Hf][Wf][C]`
    /// (spec §9.1: `u8_srgb` decoded through the sRGB curve; a factorized level decoded by
    /// annex FZ.2).
    pub fn read_image_linear(&self, view: u64, light: u64, level: u64) -> Result<Vec<f32>> {
        let s = self.reflectance_shape(level)?;
        let mut out = vec![0f32; (s[2] * s[3] * s[4]) as usize];
        self.read_image_linear_into(view, light, level, &mut out)?;
        Ok(out)
    }

    /// Every light's flat image of one view at a level, as linear values `[L][Hf·Wf·C]`: the
    /// view's region is read once, so each tile is decoded once (reading image by image decodes
    /// a tile once per light it holds).
    pub fn read_view_linear(&self, view: u64, level: u64) -> Result<Vec<Vec<f32>>> {
        let s = self.reflectance_shape(level)?;
        if self.is_factorized(level) {
            let per = (s[2] * s[3] * s[4]) as usize;
            let mut all = vec![0f32; per * s[1] as usize];
            self.read_reflectance_linear_into(
                level,
                &[view, 0, 0, 0, 0],
                &[1, s[1], s[2], s[3], s[4]],
                &mut all,
            )?;
            return Ok(all.chunks_exact(per.max(1)).map(<[f32]>::to_vec).collect());
        }
        let id = self
            .array(layers::REFLECTANCE, level)
            .ok_or_else(|| Error::usage(format!("no reflectance array at level {level}")))?;
        let raw = self.read_region(id, &[view, 0, 0, 0, 0], &[1, s[1], s[2], s[3], s[4]])?;
        let per = (s[2] * s[3] * s[4]) as usize * self.info(id).spec.dtype.size();
        let encoding = self.meta().samples.encoding;
        if per == 0 {
            return Ok(vec![Vec::new(); s[1] as usize]);
        }
        Ok(raw
            .par_chunks_exact(per)
            .map(|img| samples_to_linear(encoding, img))
            .collect())
    }

    /// The lookup that rebuilds view `view`'s classic images at a level from `vdim_ref` and
    /// `vdim_offset` (spec §9.3). Errors if the file has no VDIM.
    pub fn classic_view(&self, view: u64, level: u64) -> Result<ClassicView> {
        let shape = self.reflectance_shape(level)?;
        let (hf, wf, c) = (shape[2] as usize, shape[3] as usize, shape[4] as usize);
        let vid = self
            .array(layers::VDIM_REF, level)
            .ok_or_else(|| Error::usage(format!("no vdim_ref array at level {level}")))?;
        let vs = &self.info(vid).spec.shape;
        let (h, w) = (vs[0] as usize, vs[1] as usize);
        let vref = self.read_vdim_ref(level)?;
        let offs = self.read_vdim_offset(view, level)?;
        ClassicView::new(&vref, &offs, (w, h), (wf, hf), c)
    }

    /// The classic ABRDF of reference texel `(i, j)` (column, row) at a level: `[V][L][C]`
    /// linear values, each view's samples looked up at `R(i, j) + Δ_v(i, j)` exactly as
    /// [`ClassicView::rebuild`] looks them up for that view's images (eq. 5.1), so that the
    /// ABRDF and the rebuilt images agree value for value. Reads the texel's VDIM and, per view,
    /// the 2 × 2 flat texels around its target for every light, nothing else. Errors if the
    /// file has no VDIM or `(i, j)` is outside the reference grid.
    pub fn read_classic_abrdf_linear(&self, i: u64, j: u64, level: u64) -> Result<Vec<f32>> {
        let s = self.reflectance_shape(level)?;
        let (nv, nl, hf, wf, c) = (s[0], s[1], s[2], s[3], s[4]);
        let missing = |name: &str| Error::usage(format!("no {name} array at level {level}"));
        let vid = self
            .array(layers::VDIM_REF, level)
            .ok_or_else(|| missing(layers::VDIM_REF))?;
        if !self.has_vdim_offsets(level) {
            return Err(missing(layers::VDIM_OFFSET));
        }
        let vs = &self.info(vid).spec.shape;
        let (h, w) = (vs[0], vs[1]);
        if i >= w || j >= h {
            return Err(Error::usage(format!(
                "reference texel ({i}, {j}) outside the {w}x{h} reference grid"
            )));
        }
        let mut r = [0f32; 2];
        self.read_region_f32_into(vid, &[j, i, 0], &[1, 1, 2], &mut r)?;
        let mut d = vec![0f32; (nv * 2) as usize];
        match self.array(layers::VDIM_OFFSET, level) {
            Some(oid) => self.read_region_f32_into(oid, &[0, j, i, 0], &[nv, 1, 1, 2], &mut d)?,
            None => {
                // cast offsets (spec §9.12): each view's map, kept by the reader once cast
                let t = (j * w + i) as usize;
                for v in 0..nv {
                    let o = self.read_vdim_offset(v, level)?;
                    d[2 * v as usize..2 * v as usize + 2].copy_from_slice(&o[2 * t..2 * t + 2]);
                }
            }
        }
        let per_view = (nl * c) as usize;
        let mut out = vec![0f32; nv as usize * per_view];
        let (wfu, hfu) = (wf as usize, hf as usize);
        out.par_chunks_mut(per_view.max(1))
            .zip(d.par_chunks_exact(2))
            .enumerate()
            .try_for_each(|(v, (o, dv))| -> Result<()> {
                let u = f64::from(r[0]) + f64::from(dv[0]);
                let t = f64::from(r[1]) + f64::from(dv[1]);
                let cell = BilinearCell::at(wfu, hfu, u, t);
                let v = v as u64;
                // samples[q] of corner q = (x, y) in the order of `mix`, [L][C] each
                let corners = [
                    (cell.x[0], cell.y[0]),
                    (cell.x[1], cell.y[0]),
                    (cell.x[0], cell.y[1]),
                    (cell.x[1], cell.y[1]),
                ];
                let mut samples = vec![vec![0f32; per_view]; 4];
                if cell.x[1] == cell.x[0] + 1 && cell.y[1] == cell.y[0] + 1 {
                    // one 2 x 2 box: [L][2][2][C]
                    let mut b = vec![0f32; per_view * 4];
                    let (x0, y0) = (cell.x[0] as u64, cell.y[0] as u64);
                    self.read_reflectance_linear_into(
                        level,
                        &[v, 0, y0, x0, 0],
                        &[1, nl, 2, 2, c],
                        &mut b,
                    )?;
                    let cu = c as usize;
                    for (q, sq) in samples.iter_mut().enumerate() {
                        let (dx, dy) = (q % 2, q / 2);
                        for (l, sl) in sq.chunks_exact_mut(cu).enumerate() {
                            let k = ((l * 2 + dy) * 2 + dx) * cu;
                            sl.copy_from_slice(&b[k..k + cu]);
                        }
                    }
                } else {
                    for (sq, &(x, y)) in samples.iter_mut().zip(&corners) {
                        self.read_reflectance_linear_into(
                            level,
                            &[v, 0, y as u64, x as u64, 0],
                            &[1, nl, 1, 1, c],
                            sq,
                        )?;
                    }
                }
                for (k, ov) in o.iter_mut().enumerate() {
                    *ov = cell.mix(samples[0][k], samples[1][k], samples[2][k], samples[3][k]);
                }
                Ok(())
            })?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_wraps_and_interpolates() {
        // 2×1 image, one channel: values 0 and 1 at texel centres u = 0.25, 0.75
        let img = [0.0f32, 1.0];
        let mut o = [0f32];
        bilinear_periodic(&img, 2, 1, 0.25, 0.5, &mut o);
        assert_eq!(o[0], 0.0);
        bilinear_periodic(&img, 2, 1, 0.5, 0.5, &mut o);
        assert_eq!(o[0], 0.5);
        // u = 0 is half-way between texel 1 (wrapped, at −0.25) and texel 0
        bilinear_periodic(&img, 2, 1, 0.0, 0.5, &mut o);
        assert_eq!(o[0], 0.5);
        bilinear_periodic(&img, 2, 1, 1.25, 7.5, &mut o);
        assert_eq!(o[0], 0.0);
        bilinear_periodic(&img, 2, 1, -0.25, 0.5, &mut o);
        assert_eq!(o[0], 1.0);
    }

    #[test]
    fn identity_vdim_rebuilds_the_flat_image() {
        let (w, h) = (4, 3);
        let vref: Vec<f32> = (0..h)
            .flat_map(|j| {
                (0..w).flat_map(move |i| [(i as f32 + 0.5) / w as f32, (j as f32 + 0.5) / h as f32])
            })
            .collect();
        let zero = vec![0f32; w * h * 2];
        let flat: Vec<f32> = (0..w * h * 3).map(|k| k as f32).collect();
        let cv = ClassicView::new(&vref, &zero, (w, h), (w, h), 3).unwrap();
        let got = cv.rebuild(&flat);
        for (a, b) in got.iter().zip(&flat) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        // a whole-period offset rebuilds the same image
        let one = vec![1f32; w * h * 2];
        let cv = ClassicView::new(&vref, &one, (w, h), (w, h), 3).unwrap();
        for (a, b) in cv.rebuild(&flat).iter().zip(&flat) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        assert!(ClassicView::new(&vref[2..], &zero, (w, h), (w, h), 3).is_err());
    }
}
