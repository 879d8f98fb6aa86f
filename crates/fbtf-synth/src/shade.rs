//! The modified Phong BRDF (Lafortune & Willems 1994) and colour encoding.

use glam::DVec3;

/// A modified Phong BRDF `f = kd/π + ks·(n+2)/(2π)·cos^n α`, α the angle between the view and the
/// mirror direction of the light; energy conserving when `max(kd) + ks ≤ 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phong {
    /// Diffuse albedo per channel (linear RGB).
    pub kd: [f64; 3],
    /// Specular albedo (white).
    pub ks: f64,
    /// Phong exponent n.
    pub exponent: f64,
}

impl Phong {
    /// A BRDF from its parameters.
    pub const fn new(kd: [f64; 3], ks: f64, exponent: f64) -> Self {
        Self { kd, ks, exponent }
    }

    /// A Lambertian BRDF.
    pub const fn diffuse(kd: [f64; 3]) -> Self {
        Self::new(kd, 0.0, 1.0)
    }

    /// Reflected radiance towards unit `view` from a white directional light of irradiance π
    /// (normal incidence) in unit direction `light`, at a point with unit shading normal `n`:
    /// `π·f·max(0, n·l)`, so a white Lambertian surface facing the light reflects 1. Black when
    /// the light is below the shading normal's horizon.
    pub fn radiance(&self, n: DVec3, light: DVec3, view: DVec3) -> [f64; 3] {
        let cos_l = n.dot(light);
        if cos_l <= 0.0 {
            return [0.0; 3];
        }
        let spec = if self.ks > 0.0 {
            let r = n * (2.0 * cos_l) - light;
            let c = r.dot(view);
            if c > 0.0 {
                self.ks * 0.5 * (self.exponent + 2.0) * c.powf(self.exponent)
            } else {
                0.0
            }
        } else {
            0.0
        };
        self.kd.map(|k| (k + spec) * cos_l)
    }
}

/// Linear value to 8-bit sRGB (clamped to `[0, 1]`): `round(255·s(v))` with `s` the sRGB
/// transfer function. Exact and without a `powf` per call: the code is the number of the 255
/// decision thresholds (found once by bisection on the exact formula) that `v` reaches.
pub fn srgb_u8(v: f64) -> u8 {
    let t = srgb_thresholds();
    if v.is_nan() || v <= 0.0 {
        return 0;
    }
    if v >= 1.0 {
        return 255;
    }
    // a first guess from a uniform bucket of [0, 1], then a few steps to the exact code
    let mut c = t.bucket[((v * BUCKETS as f64) as usize).min(BUCKETS - 1)] as usize;
    while c < 255 && v >= t.at[c] {
        c += 1;
    }
    c as u8
}

const BUCKETS: usize = 4096;

struct Thresholds {
    /// `at[c]`: the smallest linear value whose code is above `c`.
    at: [f64; 255],
    /// The code of the lower end of each of `BUCKETS` equal parts of `[0, 1]`.
    bucket: Vec<u8>,
}

fn srgb_thresholds() -> &'static Thresholds {
    static T: std::sync::OnceLock<Thresholds> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let mut at = [0.0; 255];
        for (c, a) in at.iter_mut().enumerate() {
            // bisection on the bit patterns of non-negative doubles (ordered like integers)
            let (mut lo, mut hi) = (0u64, 1.0f64.to_bits());
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if usize::from(srgb_u8_exact(f64::from_bits(mid))) > c {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            *a = f64::from_bits(hi);
        }
        let bucket = (0..BUCKETS)
            .map(|k| {
                let v = k as f64 / BUCKETS as f64;
                at.iter().take_while(|&&x| v >= x).count() as u8
            })
            .collect();
        Thresholds { at, bucket }
    })
}

/// The formula itself, one `powf` per call.
fn srgb_u8_exact(v: f64) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

/// 8-bit sRGB to linear.
pub fn srgb_to_linear(c: u8) -> f64 {
    let s = f64::from(c) / 255.0;
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_srgb_equals_the_formula() {
        let t = srgb_thresholds();
        for c in 0..255 {
            // on both sides of every threshold and in between
            let a = t.at[c];
            assert_eq!(srgb_u8(a), srgb_u8_exact(a), "at threshold {c}");
            let below = f64::from_bits(a.to_bits() - 1);
            assert_eq!(srgb_u8(below), srgb_u8_exact(below), "below threshold {c}");
            assert_eq!(srgb_u8_exact(below) as usize, c);
        }
        let mut x = 0x1234_5678_u64;
        for k in 0..200_000u32 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = (x >> 11) as f64 / (1u64 << 53) as f64 * 1.2 - 0.1;
            assert_eq!(srgb_u8(v), srgb_u8_exact(v), "{v}");
            let f = f64::from(k) / 200_000.0;
            assert_eq!(srgb_u8(f), srgb_u8_exact(f), "{f}");
        }
        assert_eq!(srgb_u8(f64::NAN), 0);
        assert_eq!((srgb_u8(0.0), srgb_u8(1.0), srgb_u8(7.0)), (0, 255, 255));
    }
}
