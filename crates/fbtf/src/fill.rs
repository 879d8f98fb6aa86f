//! Filling undefined samples (spec §9.1, §9.2): where `mask` marks a flat texel undefined, its
//! reflectance carries no measurement and holds a fill.
//!
//! The toolchain's one filler is [`ViewFill`]: a flat texel undefined in one view takes, per
//! light, the mean of the same texel's defined samples in the other views (in flat space a texel
//! is one surface point, so this is a prediction of the hidden sample from its own measurements,
//! the same in every view that hides it); texels defined in no view take the [`push_pull`]
//! (thesis §6.5.3; Gortler et al. 1996, "The Lumigraph", §3.3.2) of these per-light mean images,
//! so every filled sample is the same in every view. It needs two passes over the views (one to
//! accumulate, one to fill) and holds one value per texel and light. [`push_pull`] alone is also
//! what an engine can apply to a file read without its fill.

/// Fills the undefined texels of periodic `width × height` images of `channels` interleaved
/// channels by push-pull, and keeps the defined ones bit for bit.
///
/// `images` holds any number of images `[height, width, channels]` one after the other, sharing
/// `mask` (`[height, width]`, as the `mask` layer of spec §9.2: non-zero where the sample is
/// defined, 0 where it is not).
///
/// *Pull*: a pyramid of 2×2 reductions (each level `⌈n/2⌉` texels per side) of weighted means,
/// each coarse weight the sum of its children's weights clamped to 1. *Push*: from the coarsest
/// level down, each texel of weight `w < 1` becomes `w·own + (1 − w)·coarser`, the coarser value
/// interpolated bilinearly with periodic wrap. Every filled value is therefore a convex
/// combination of defined values. Images without any defined texel become 0.
///
/// # Panics
///
/// If `mask` does not have `width · height` entries or `images` is not a whole number of images.
pub fn push_pull(images: &mut [f32], mask: &[u8], width: usize, height: usize, channels: usize) {
    let per = width * height * channels;
    assert_eq!(mask.len(), width * height, "push_pull: mask size");
    if per == 0 {
        return;
    }
    assert_eq!(
        images.len() % per,
        0,
        "push_pull: not a whole number of images"
    );
    if mask.iter().all(|&m| m != 0) {
        return;
    }
    for img in images.chunks_mut(per) {
        fill_one(img, mask, width, height, channels);
    }
}

/// The view-consistent filler: per texel and light, the mean of the texel's defined samples over
/// the views fed to it ([`ViewFill::add_view`]); [`ViewFill::finish`] fills the texels no view
/// defines in these mean images by [`push_pull`]; then [`ViewFill::fill_image`] writes the mean
/// image into the undefined samples of each view. Filled samples are therefore the same in every
/// view.
///
/// Memory: `texels · lights · channels` `f32` and one count per texel.
#[derive(Clone, Debug)]
pub struct ViewFill {
    texels: usize,
    lights: usize,
    channels: usize,
    /// `Σ_views` of the defined samples, `[lights][texels][channels]`.
    sum: Vec<f32>,
    /// Views defining each texel.
    count: Vec<u32>,
    /// Whether `sum` holds the filled mean images ([`ViewFill::finish`]).
    finished: bool,
}

impl ViewFill {
    /// An empty filler for images of `texels` texels of `channels` channels, `lights` images
    /// per view.
    pub fn new(texels: usize, lights: usize, channels: usize) -> ViewFill {
        let n = texels
            .checked_mul(lights)
            .and_then(|x| x.checked_mul(channels))
            .expect("ViewFill: size overflows usize");
        ViewFill {
            texels,
            lights,
            channels,
            sum: vec![0.0; n],
            count: vec![0; texels],
            finished: false,
        }
    }

    /// Adds one view's samples: its `lights` images, each `[texels][channels]`, and `mask`, its
    /// defined texels (non-zero: defined).
    ///
    /// # Panics
    ///
    /// If the sizes differ from the filler's.
    pub fn add_view<I, S>(&mut self, images: I, mask: &[u8])
    where
        I: IntoIterator<Item = S>,
        S: AsRef<[f32]> + Sync,
    {
        let (t, c) = (self.texels, self.channels);
        assert!(!self.finished, "ViewFill: add_view after finish");
        assert_eq!(mask.len(), t, "ViewFill: mask size");
        for (k, &m) in mask.iter().enumerate() {
            if m != 0 {
                self.count[k] = self.count[k].saturating_add(1);
            }
        }
        let images: Vec<S> = images.into_iter().collect();
        assert_eq!(images.len(), self.lights, "ViewFill: light count");
        use rayon::prelude::*;
        self.sum
            .par_chunks_mut(t * c)
            .zip(images.par_iter())
            .for_each(|(sum, img)| {
                let img = img.as_ref();
                assert_eq!(img.len(), t * c, "ViewFill: image size");
                for (k, &m) in mask.iter().enumerate() {
                    if m != 0 {
                        for q in 0..c {
                            sum[k * c + q] += img[k * c + q];
                        }
                    }
                }
            });
    }

    /// How many of the views added define texel `t`.
    pub fn views_defining(&self, t: usize) -> u32 {
        self.count[t]
    }

    /// Ends the accumulation: the sums become per-light mean images of `width × height` texels
    /// (`width · height` = the filler's texels), their texels that no view defines filled by
    /// [`push_pull`] from the texels around them.
    ///
    /// # Panics
    ///
    /// If `width · height` is not the filler's texel count.
    pub fn finish(&mut self, width: usize, height: usize) {
        let (t, c) = (self.texels, self.channels);
        assert_eq!(width * height, t, "ViewFill: image shape");
        if self.finished || t == 0 {
            self.finished = true;
            return;
        }
        let known: Vec<u8> = self.count.iter().map(|&n| u8::from(n > 0)).collect();
        for mean in self.sum.chunks_mut(t * c) {
            for k in 0..t {
                if self.count[k] > 0 {
                    let n = self.count[k] as f32;
                    for q in 0..c {
                        mean[k * c + q] /= n;
                    }
                }
            }
        }
        push_pull(&mut self.sum, &known, width, height, c);
        self.finished = true;
    }

    /// The filled mean image of light `light` (`[texels][channels]`).
    ///
    /// # Panics
    ///
    /// Before [`ViewFill::finish`], or if `light` is not one of the filler's.
    pub fn mean_image(&self, light: usize) -> &[f32] {
        let n = self.texels * self.channels;
        assert!(self.finished, "ViewFill: mean_image before finish");
        assert!(light < self.lights, "ViewFill: light index");
        &self.sum[light * n..(light + 1) * n]
    }

    /// Fills the undefined samples (`mask` 0) of the image of light `light` of one view with
    /// the filled mean image of that light. Defined samples are kept bit for bit.
    ///
    /// # Panics
    ///
    /// Before [`ViewFill::finish`], or if the sizes differ from the filler's.
    pub fn fill_image(&self, light: usize, image: &mut [f32], mask: &[u8]) {
        let (t, c) = (self.texels, self.channels);
        assert!(self.finished, "ViewFill: fill_image before finish");
        assert_eq!(mask.len(), t, "ViewFill: mask size");
        assert_eq!(image.len(), t * c, "ViewFill: image size");
        let mean = self.mean_image(light);
        for k in 0..t {
            if mask[k] == 0 {
                image[k * c..(k + 1) * c].copy_from_slice(&mean[k * c..(k + 1) * c]);
            }
        }
    }

    /// [`ViewFill::fill_image`] for every light of one view, `images` as in
    /// [`ViewFill::add_view`].
    pub fn fill_view<I, S>(&self, images: I, mask: &[u8])
    where
        I: IntoIterator<Item = S>,
        S: AsMut<[f32]>,
    {
        for (l, mut img) in images.into_iter().enumerate() {
            self.fill_image(l, img.as_mut(), mask);
        }
    }
}

/// One level of the pyramid: values `[h, w, c]` and weights `[h, w]`.
struct Level {
    v: Vec<f32>,
    wt: Vec<f32>,
    w: usize,
    h: usize,
}

fn fill_one(img: &mut [f32], mask: &[u8], w: usize, h: usize, c: usize) {
    let wt0: Vec<f32> = mask
        .iter()
        .map(|&d| if d != 0 { 1.0 } else { 0.0 })
        .collect();
    let v0: Vec<f32> = img
        .iter()
        .enumerate()
        .map(|(k, &x)| if mask[k / c] != 0 { x } else { 0.0 })
        .collect();
    let mut levels = vec![Level {
        v: v0,
        wt: wt0,
        w,
        h,
    }];
    // Pull.
    loop {
        let l = levels.last().expect("level 0");
        if l.w <= 1 && l.h <= 1 {
            break;
        }
        let (nw, nh) = (l.w.div_ceil(2), l.h.div_ceil(2));
        let mut nv = vec![0f32; nw * nh * c];
        let mut nwt = vec![0f32; nw * nh];
        for b in 0..nh {
            for a in 0..nw {
                let t = b * nw + a;
                let mut sw = 0.0;
                for (y, x) in [
                    (2 * b, 2 * a),
                    (2 * b, 2 * a + 1),
                    (2 * b + 1, 2 * a),
                    (2 * b + 1, 2 * a + 1),
                ] {
                    if x < l.w && y < l.h {
                        let s = y * l.w + x;
                        sw += l.wt[s];
                        for k in 0..c {
                            nv[t * c + k] += l.wt[s] * l.v[s * c + k];
                        }
                    }
                }
                if sw > 0.0 {
                    for k in 0..c {
                        nv[t * c + k] /= sw;
                    }
                }
                nwt[t] = sw.min(1.0);
            }
        }
        levels.push(Level {
            v: nv,
            wt: nwt,
            w: nw,
            h: nh,
        });
    }
    // Push.
    let wrap = |i: f32, n: usize| (i as i64).rem_euclid(n as i64) as usize;
    for k in (0..levels.len() - 1).rev() {
        let (fine, coarse) = levels.split_at_mut(k + 1);
        let (fine, coarse) = (&mut fine[k], &coarse[0]);
        for b in 0..fine.h {
            for a in 0..fine.w {
                let t = b * fine.w + a;
                if fine.wt[t] >= 1.0 {
                    continue;
                }
                // Coarse continuous coordinates of this texel's centre.
                let fx = (a as f32 + 0.5) / 2.0 - 0.5;
                let fy = (b as f32 + 0.5) / 2.0 - 0.5;
                let (x0, y0) = (fx.floor(), fy.floor());
                let (ax, ay) = (fx - x0, fy - y0);
                let (xa, xb) = (wrap(x0, coarse.w), wrap(x0 + 1.0, coarse.w));
                let (ya, yb) = (wrap(y0, coarse.h), wrap(y0 + 1.0, coarse.h));
                let own = fine.wt[t];
                for q in 0..c {
                    let s = |x: usize, y: usize| coarse.v[(y * coarse.w + x) * c + q];
                    let up = (1.0 - ay) * ((1.0 - ax) * s(xa, ya) + ax * s(xb, ya))
                        + ay * ((1.0 - ax) * s(xa, yb) + ax * s(xb, yb));
                    fine.v[t * c + q] = own * fine.v[t * c + q] + (1.0 - own) * up;
                }
                fine.wt[t] = 1.0;
            }
        }
    }
    img.copy_from_slice(&levels.swap_remove(0).v);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64 in `[0, 1)`.
    fn rng(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn keeps_defined_texels_and_fills_within_their_range() {
        let mut s = 3;
        for (w, h, c, p_defined) in [(16, 16, 3, 0.5), (13, 7, 3, 0.1), (32, 8, 1, 0.02)] {
            let n_img = 3;
            let mask: Vec<u8> = (0..w * h)
                .map(|_| u8::from(rng(&mut s) < p_defined))
                .collect();
            assert!(mask.contains(&1) && mask.contains(&0));
            let mut images: Vec<f32> = (0..n_img * w * h * c)
                .map(|k| {
                    let x = rng(&mut s) as f32;
                    // undefined texels start as NaN: whatever is left unfilled shows
                    if mask[(k / c) % (w * h)] == 0 {
                        f32::NAN
                    } else {
                        x
                    }
                })
                .collect();
            let before = images.clone();
            push_pull(&mut images, &mask, w, h, c);
            for (img, orig) in images.chunks(w * h * c).zip(before.chunks(w * h * c)) {
                let defined: Vec<f32> = (0..w * h * c)
                    .filter(|&k| mask[k / c] != 0)
                    .map(|k| orig[k])
                    .collect();
                let lo = defined.iter().copied().fold(f32::INFINITY, f32::min);
                let hi = defined.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                for k in 0..w * h * c {
                    if mask[k / c] != 0 {
                        assert_eq!(img[k].to_bits(), orig[k].to_bits(), "defined {k} changed");
                    } else {
                        assert!(
                            img[k].is_finite() && img[k] >= lo - 1e-6 && img[k] <= hi + 1e-6,
                            "sample {k}: {}",
                            img[k]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fills_holes_from_their_neighbourhood() {
        // A hole inside a ramp from 4 to 9 is filled with values near that range.
        let (w, h) = (16, 8);
        let img: Vec<f32> = (0..w * h).map(|k| (k % w) as f32).collect();
        let mut mask = vec![1u8; w * h];
        for b in 2..5 {
            for a in 5..9 {
                mask[b * w + a] = 0;
            }
        }
        let mut out = img.clone();
        push_pull(&mut out, &mask, w, h, 1);
        for k in 0..w * h {
            if mask[k] != 0 {
                assert_eq!(out[k], img[k]);
            } else {
                assert!((3.0..=10.0).contains(&out[k]), "texel {k}: {}", out[k]);
            }
        }
        // A texel inside a uniform half takes that half's value, not its far neighbours'.
        let (w, h) = (16, 16);
        let mut mask = vec![1u8; w * h];
        let mut img: Vec<f32> = (0..w * h)
            .map(|k| if k % w < w / 2 { 0.0 } else { 1.0 })
            .collect();
        mask[5 * w + 2] = 0;
        img[5 * w + 2] = f32::NAN;
        push_pull(&mut img, &mask, w, h, 1);
        assert_eq!(img[5 * w + 2], 0.0);
    }

    #[test]
    fn a_single_sample_fills_everything_and_none_gives_zero() {
        let (w, h) = (9, 5);
        let mut mask = vec![0u8; w * h];
        mask[17] = 1;
        let mut img = vec![0.5f32; w * h];
        img[17] = 0.625;
        push_pull(&mut img, &mask, w, h, 1);
        assert!(img.iter().all(|&v| (v - 0.625).abs() < 1e-6), "{img:?}");
        let mut img = vec![0.5f32; 2 * w * h];
        push_pull(&mut img, &vec![0; w * h], w, h, 1);
        assert!(img.iter().all(|&v| v == 0.0));
        // Fully defined and empty images are left as they are.
        let mut img = vec![0.5f32; w * h];
        push_pull(&mut img, &vec![1; w * h], w, h, 1);
        assert!(img.iter().all(|&v| v == 0.5));
        push_pull(&mut [], &[], 0, 0, 3);
    }
    #[test]
    fn view_fill_predicts_a_hidden_sample_from_its_other_views() {
        // Three views of a 6 × 4 texture, two lights, one channel. Every texel reads 1 in every
        // view except texel 9, which reads 0.2 and 0.4 (lights 0 and 1) in view 0 and 0.4 and
        // 0.8 in view 1, and is hidden in view 2. Texel 14 is hidden in every view.
        let (w, h, nl) = (6, 4, 2);
        let t = w * h;
        let mut views: Vec<Vec<Vec<f32>>> = vec![vec![vec![1.0; t]; nl]; 3];
        let mut masks = vec![vec![1u8; t]; 3];
        views[0][0][9] = 0.2;
        views[0][1][9] = 0.4;
        views[1][0][9] = 0.4;
        views[1][1][9] = 0.8;
        masks[2][9] = 0;
        views[2][0][9] = f32::NAN;
        views[2][1][9] = f32::NAN;
        for (v, m) in views.iter_mut().zip(masks.iter_mut()) {
            m[14] = 0;
            v[0][14] = f32::NAN;
            v[1][14] = f32::NAN;
        }
        let mut f = ViewFill::new(t, nl, 1);
        for (v, m) in views.iter().zip(&masks) {
            f.add_view(v, m);
        }
        assert_eq!((f.views_defining(9), f.views_defining(14)), (2, 0));
        f.finish(w, h);
        let before = views.clone();
        for (v, m) in views.iter_mut().zip(&masks) {
            f.fill_view(v.iter_mut(), m);
        }
        // The hidden sample is its own mean over the views that see it, per light, not the
        // average of its neighbours (which is 1).
        assert!((views[2][0][9] - 0.3).abs() < 1e-6, "{}", views[2][0][9]);
        assert!((views[2][1][9] - 0.6).abs() < 1e-6, "{}", views[2][1][9]);
        // The texel no view defines comes from its neighbourhood (all 1 around it) by
        // push-pull of the mean images; the same value in every view.
        for v in &views {
            for (l, img) in v.iter().enumerate() {
                assert!((img[14] - 1.0).abs() < 0.35, "{}", img[14]);
                assert_eq!(img[14].to_bits(), views[0][l][14].to_bits());
            }
        }
        // Defined samples are kept bit for bit.
        for ((v, b), m) in views.iter().zip(&before).zip(&masks) {
            for (img, orig) in v.iter().zip(b) {
                for k in 0..t {
                    if m[k] != 0 {
                        assert_eq!(img[k].to_bits(), orig[k].to_bits());
                    }
                }
            }
        }
    }

    #[test]
    fn view_fill_of_one_view_is_its_push_pull() {
        // One view: its mean image is itself, so the fill is that view's push-pull.
        let (w, h) = (8, 8);
        let mut mask = vec![1u8; w * h];
        mask[20] = 0;
        mask[21] = 0;
        let img: Vec<f32> = (0..w * h).map(|k| (k % 7) as f32 / 7.0).collect();
        let mut f = ViewFill::new(w * h, 1, 1);
        f.add_view([&img[..]], &mask);
        f.finish(w, h);
        let (mut a, mut b) = (img.clone(), img);
        f.fill_view([&mut a[..]], &mask);
        push_pull(&mut b, &mask, w, h, 1);
        assert_eq!(a, b);
    }
}
