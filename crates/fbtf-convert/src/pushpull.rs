//! Push-pull filling of undefined flat texels (thesis §6.5.3; Gortler et al. 1996).

/// Fills the texels of a periodic `w × h` image of `c` channels where `defined` is false, and
/// keeps the defined ones exactly.
///
/// *Pull*: a pyramid of 2×2 reductions (sizes `⌈n/2⌉`) of weighted values, each coarse weight the
/// sum of its children's weights clamped to 1. *Push*: from the coarsest level down, each texel of
/// weight `w < 1` becomes `w·own + (1 − w)·coarser`, the coarser value interpolated bilinearly
/// with periodic wrap. With no defined texel at all the result is 0.
pub fn push_pull(img: &[f32], defined: &[bool], w: usize, h: usize, c: usize) -> Vec<f32> {
    // Level 0.
    let mut levels: Vec<(Vec<f32>, Vec<f32>, usize, usize)> = Vec::new();
    let wt0: Vec<f32> = defined.iter().map(|&d| if d { 1.0 } else { 0.0 }).collect();
    let v0: Vec<f32> = img
        .iter()
        .enumerate()
        .map(|(k, &x)| if defined[k / c] { x } else { 0.0 })
        .collect();
    levels.push((v0, wt0, w, h));
    while {
        let l = levels.last().expect("level 0");
        l.2 > 1 || l.3 > 1
    } {
        let (v, wt, lw, lh) = levels.last().expect("level");
        let (nw, nh) = (lw.div_ceil(2), lh.div_ceil(2));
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
                    if x < *lw && y < *lh {
                        let s = y * lw + x;
                        sw += wt[s];
                        for k in 0..c {
                            nv[t * c + k] += wt[s] * v[s * c + k];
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
        levels.push((nv, nwt, nw, nh));
    }
    // Push.
    for k in (0..levels.len() - 1).rev() {
        let (coarse, rest) = {
            let (lo, hi) = levels.split_at_mut(k + 1);
            (&hi[0], &mut lo[k])
        };
        let (cv, _, cw, ch) = coarse;
        let (v, wt, lw, lh) = rest;
        for b in 0..*lh {
            for a in 0..*lw {
                let t = b * *lw + a;
                if wt[t] >= 1.0 {
                    continue;
                }
                // Coarse continuous coordinates of this texel's centre.
                let fx = (a as f32 + 0.5) / 2.0 - 0.5;
                let fy = (b as f32 + 0.5) / 2.0 - 0.5;
                let (x0, y0) = (fx.floor(), fy.floor());
                let (ax, ay) = (fx - x0, fy - y0);
                let wrap = |i: f32, n: usize| (i as i64).rem_euclid(n as i64) as usize;
                let (xa, xb) = (wrap(x0, *cw), wrap(x0 + 1.0, *cw));
                let (ya, yb) = (wrap(y0, *ch), wrap(y0 + 1.0, *ch));
                let own = wt[t];
                for q in 0..c {
                    let s = |x: usize, y: usize| cv[(y * *cw + x) * c + q];
                    let up = (1.0 - ay) * ((1.0 - ax) * s(xa, ya) + ax * s(xb, ya))
                        + ay * ((1.0 - ax) * s(xa, yb) + ax * s(xb, yb));
                    v[t * c + q] = own * v[t * c + q] + (1.0 - own) * up;
                }
                wt[t] = 1.0;
            }
        }
    }
    levels.swap_remove(0).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_defined_and_fills_holes_smoothly() {
        let (w, h) = (16, 8);
        let img: Vec<f32> = (0..w * h).map(|k| (k % w) as f32).collect();
        let mut defined = vec![true; w * h];
        for b in 2..5 {
            for a in 5..9 {
                defined[b * w + a] = false;
            }
        }
        let out = push_pull(&img, &defined, w, h, 1);
        for k in 0..w * h {
            if defined[k] {
                assert_eq!(out[k], img[k]);
            } else {
                // A hole inside a ramp from 4 to 9 is filled with values inside that range.
                assert!((3.0..=10.0).contains(&out[k]), "texel {k}: {}", out[k]);
            }
        }
        let none = push_pull(&img, &vec![false; w * h], w, h, 1);
        assert!(none.iter().all(|&x| x == 0.0));
        let one = push_pull(
            &img,
            &(0..w * h).map(|k| k == 3).collect::<Vec<_>>(),
            w,
            h,
            1,
        );
        assert!(
            one.iter().all(|&x| (x - 3.0).abs() < 1e-5),
            "a single sample fills everything"
        );
    }
}
