//! Filling undefined samples (spec §9.1, §9.2): where `mask` marks a flat texel undefined, its
//! reflectance carries no measurement and holds a fill. [`push_pull`] is the fill that the
//! toolchain writes (thesis §6.5.3; Gortler et al. 1996, "The Lumigraph", §3.3.2), and the one an
//! engine can apply to a file read without its fill.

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
}
