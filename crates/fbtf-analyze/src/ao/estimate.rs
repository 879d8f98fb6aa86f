//! The estimate itself (thesis eq. 4.3): the mean over the lights of a texel's L\*, normalized
//! by a maximum ([`Normalize`]), accumulated one light image at a time.

use rayon::prelude::*;
use serde::Serialize;

use fbtf_classic::image_io::Image;
use fbtf_convert::meso::texel_lightness;

use crate::Error;

/// Which maximum normalizes the mean luminance (see the [module documentation](super)).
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
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        match s.to_ascii_lowercase().as_str() {
            "texel" => Ok(Normalize::Texel),
            "image" => Ok(Normalize::Image),
            _ => Err(Error::options(format!(
                "unknown normalization '{s}' (texel, image)"
            ))),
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
    pub fn add_lightness(&mut self, l: &[f64]) -> Result<(), Error> {
        if l.len() != self.sum.len() {
            return Err(Error::input(format!(
                "{} values for a {}x{} image",
                l.len(),
                self.width,
                self.height
            )));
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
    pub fn add_linear(&mut self, samples: &[f32], channels: usize) -> Result<(), Error> {
        if channels != 1 && channels != 3 {
            return Err(Error::input(format!(
                "the estimate needs 1 or 3 channels, the images have {channels}"
            )));
        }
        if samples.len() != self.sum.len() * channels {
            return Err(Error::input(format!(
                "{} samples for a {}x{} image of {channels} channels",
                samples.len(),
                self.width,
                self.height
            )));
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
    pub fn finish(&self, normalize: Normalize) -> Result<AoMap, Error> {
        if self.lights == 0 {
            return Err(Error::input("no light images"));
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
pub fn ao_map(images: &[Image], normalize: Normalize) -> Result<AoMap, Error> {
    let first = images
        .first()
        .ok_or_else(|| Error::input("no light images"))?;
    let mut acc = AoAccumulator::new(first.width, first.height);
    for img in images {
        if (img.width, img.height) != (first.width, first.height) {
            return Err(Error::input(format!(
                "images of {}x{} and {}x{} in one view",
                first.width, first.height, img.width, img.height
            )));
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
        assert_eq!("image".parse::<Normalize>().unwrap(), Normalize::Image);
        assert!("max".parse::<Normalize>().is_err());
    }
}
