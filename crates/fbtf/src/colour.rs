//! The sRGB transfer function (IEC 61966-2-1), the one definition of the workspace (spec §9.1:
//! `u8_srgb` samples are sRGB-encoded, everything else is linear).
//!
//! Every conversion is computed in `f64` from the standard's formula; the `f32` forms round that
//! result once. Encoding to 8 bits is exact (`round(255·s(v))` of the `f64` formula) without a
//! `powf` per call: the code is the number of the 255 decision thresholds, found once by bisection
//! on the formula, that the value reaches.
//!
//! ```
//! use fbtf::colour;
//! assert_eq!(colour::linear_to_srgb8(0.5), 188);
//! assert_eq!(colour::linear_to_srgb8(colour::srgb8_to_linear(128)), 128);
//! assert!((colour::srgb8_to_linear(128) - 0.215_860_5).abs() < 1e-6);
//! assert_eq!(colour::srgb8_table()[255], 1.0);
//! ```

use std::sync::OnceLock;

/// Below this encoded value the transfer is linear (`s / 12.92`).
const ENCODED_KNEE: f64 = 0.040_45;
/// Below this linear value the transfer is linear (`12.92·v`).
const LINEAR_KNEE: f64 = 0.003_130_8;

/// An sRGB-encoded value in `[0, 1]` to linear. Values outside `[0, 1]` follow the same two
/// pieces (negative values stay on the linear piece), so HDR and out-of-gamut values survive.
pub fn srgb_to_linear(s: f64) -> f64 {
    if s <= ENCODED_KNEE {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// A linear value to sRGB encoding, unclamped (negative values stay on the linear piece).
pub fn linear_to_srgb(v: f64) -> f64 {
    if v <= LINEAR_KNEE {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// [`srgb_to_linear`] for `f32` (computed in `f64`, rounded once).
pub fn srgb_to_linear_f32(s: f32) -> f32 {
    srgb_to_linear(f64::from(s)) as f32
}

/// [`linear_to_srgb`] for `f32` (computed in `f64`, rounded once).
pub fn linear_to_srgb_f32(v: f32) -> f32 {
    linear_to_srgb(f64::from(v)) as f32
}

/// The linear value of an 8-bit sRGB code.
pub fn srgb8_to_linear(c: u8) -> f64 {
    srgb_to_linear(f64::from(c) / 255.0)
}

/// The linear values of the 256 8-bit sRGB codes, as `f32` (the decoding table of `u8_srgb`).
pub fn srgb8_table() -> &'static [f32; 256] {
    static TABLE: OnceLock<[f32; 256]> = OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(|k| srgb8_to_linear(k as u8) as f32))
}

/// A linear value to its 8-bit sRGB code, clamped to `[0, 1]` (NaN gives 0):
/// `round(255·linear_to_srgb(v))`, exactly.
pub fn linear_to_srgb8(v: f64) -> u8 {
    if v.is_nan() || v <= 0.0 {
        return 0;
    }
    if v >= 1.0 {
        return 255;
    }
    let t = thresholds();
    // a first guess from a uniform bucket of [0, 1], then a few steps to the exact code
    let mut c = usize::from(t.bucket[((v * BUCKETS as f64) as usize).min(BUCKETS - 1)]);
    while c < 255 && v >= t.at[c] {
        c += 1;
    }
    c as u8
}

/// [`linear_to_srgb8`] of an `f32`, the same code: a table indexed by the upper 16 bits of the
/// value's bit pattern (sign, exponent and 7 mantissa bits: buckets narrower than the gap
/// between two thresholds, checked when the table is made) gives, for every bucket, the code
/// below and above the one threshold it may hold (the smallest `f32` that reaches it); one
/// comparison of the bit pattern with that threshold picks. Negative values, NaN and the
/// infinities are buckets like the others, so the loop has no branch.
pub fn linear_f32_to_srgb8(v: f32) -> u8 {
    F32Encoder::get().encode(v)
}

/// [`linear_f32_to_srgb8`] of every value of `src`, appended to `dst`: the tables are looked up
/// once, and the loop inlined.
pub fn linear_f32_slice_to_srgb8(src: &[f32], dst: &mut Vec<u8>) {
    let e = F32Encoder::get();
    dst.reserve(src.len());
    dst.extend(src.iter().map(|&v| e.encode(v)));
}

/// Mantissa bits below the buckets of [`linear_f32_to_srgb8`].
const F32_BUCKET_SHIFT: u32 = 16;

struct F32Encoder {
    /// For each of the 65 536 buckets (bit pattern `>> F32_BUCKET_SHIFT`): the bit pattern of
    /// its threshold (`u32::MAX` when it holds none) in the low 32 bits, the code below it in
    /// bits 32–39 and the code from it on in bits 40–47.
    bucket: Vec<u64>,
}

impl F32Encoder {
    fn get() -> &'static F32Encoder {
        static T: OnceLock<F32Encoder> = OnceLock::new();
        T.get_or_init(|| {
            let t = thresholds();
            // at[c]: the smallest f32 whose code is above c
            let at: [f32; 255] = std::array::from_fn(|c| {
                // the f32 nearest the f64 threshold, then up or down to the smallest that reaches it
                let mut x = t.at[c] as f32;
                while f64::from(x) < t.at[c] {
                    x = f32::from_bits(x.to_bits() + 1);
                }
                while x > 0.0 && f64::from(f32::from_bits(x.to_bits() - 1)) >= t.at[c] {
                    x = f32::from_bits(x.to_bits() - 1);
                }
                x
            });
            let entry = |thr: u32, lo: u8, hi: u8| {
                u64::from(thr) | u64::from(lo) << 32 | u64::from(hi) << 40
            };
            let inf = f32::INFINITY.to_bits();
            let bucket: Vec<u64> = (0..1u32 << 16)
                .map(|k| {
                    let first = k << F32_BUCKET_SHIFT;
                    let last = first | ((1 << F32_BUCKET_SHIFT) - 1);
                    if first & 0x8000_0000 != 0 || first > inf {
                        // negative values (and -0, negative NaN), positive NaN: 0
                        entry(u32::MAX, 0, 0)
                    } else if first == inf {
                        // +inf, then NaN
                        entry(inf + 1, 255, 0)
                    } else if f32::from_bits(first) >= 1.0 {
                        entry(u32::MAX, 255, 255)
                    } else {
                        let lo = linear_to_srgb8(f64::from(f32::from_bits(first)));
                        let hi = linear_to_srgb8(f64::from(f32::from_bits(last)));
                        assert!(
                            hi <= lo.saturating_add(1),
                            "sRGB bucket {k} holds two thresholds"
                        );
                        if hi > lo {
                            entry(at[usize::from(lo)].to_bits(), lo, hi)
                        } else {
                            entry(u32::MAX, lo, lo)
                        }
                    }
                })
                .collect();
            F32Encoder { bucket }
        })
    }

    #[inline]
    fn encode(&self, v: f32) -> u8 {
        let b = v.to_bits();
        let e = self.bucket[(b >> F32_BUCKET_SHIFT) as usize];
        let (thr, lo, hi) = (e as u32, (e >> 32) as u8, (e >> 40) as u8);
        if b >= thr { hi } else { lo }
    }
}

const BUCKETS: usize = 4096;

struct Thresholds {
    /// `at[c]`: the smallest linear value whose code is above `c`.
    at: [f64; 255],
    /// The code of the lower end of each of `BUCKETS` equal parts of `[0, 1]`.
    bucket: Vec<u8>,
}

fn thresholds() -> &'static Thresholds {
    static T: OnceLock<Thresholds> = OnceLock::new();
    T.get_or_init(|| {
        let mut at = [0.0; 255];
        for (c, a) in at.iter_mut().enumerate() {
            // bisection on the bit patterns of non-negative doubles (ordered like integers)
            let (mut lo, mut hi) = (0u64, 1.0f64.to_bits());
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if usize::from(linear_to_srgb8_formula(f64::from_bits(mid))) > c {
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
fn linear_to_srgb8_formula(v: f64) -> u8 {
    (linear_to_srgb(v.clamp(0.0, 1.0)) * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoding_to_8_bits_equals_the_formula() {
        let t = thresholds();
        for c in 0..255 {
            // on both sides of every threshold
            let a = t.at[c];
            assert_eq!(linear_to_srgb8(a), linear_to_srgb8_formula(a), "at {c}");
            let below = f64::from_bits(a.to_bits() - 1);
            assert_eq!(
                linear_to_srgb8(below),
                linear_to_srgb8_formula(below),
                "below {c}"
            );
            assert_eq!(usize::from(linear_to_srgb8_formula(below)), c);
        }
        let mut x = 0x1234_5678_u64;
        for k in 0..200_000u32 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = (x >> 11) as f64 / (1u64 << 53) as f64 * 1.2 - 0.1;
            assert_eq!(linear_to_srgb8(v), linear_to_srgb8_formula(v), "{v}");
            let f = f64::from(k) / 200_000.0;
            assert_eq!(linear_to_srgb8(f), linear_to_srgb8_formula(f), "{f}");
        }
        assert_eq!(linear_to_srgb8(f64::NAN), 0);
        assert_eq!(
            (
                linear_to_srgb8(0.0),
                linear_to_srgb8(1.0),
                linear_to_srgb8(7.0)
            ),
            (0, 255, 255)
        );
    }

    #[test]
    fn encoding_an_f32_equals_encoding_it_as_f64() {
        let t = thresholds();
        let check = |v: f32| {
            assert_eq!(
                linear_f32_to_srgb8(v),
                linear_to_srgb8(f64::from(v)),
                "{v:e} (bits {:#x})",
                v.to_bits()
            );
        };
        // the f32 values on both sides of every threshold
        for &a in &t.at {
            let near = a as f32;
            for d in -3i32..=3 {
                check(f32::from_bits(near.to_bits().wrapping_add_signed(d)));
            }
        }
        // both ends of every table bucket: negatives, NaNs and infinities included
        for k in 0..1u32 << F32_BUCKET_SHIFT {
            check(f32::from_bits(k << F32_BUCKET_SHIFT));
            check(f32::from_bits((k << F32_BUCKET_SHIFT) | 0xffff));
        }
        // every 251st bit pattern of [0, 1], subnormals included, and the ends
        let one = 1.0f32.to_bits();
        for bits in (0..=one).step_by(251) {
            check(f32::from_bits(bits));
        }
        let specials = [
            0.0,
            -0.0,
            -1.0,
            1.0,
            2.0,
            f32::MIN_POSITIVE,
            f32::INFINITY,
            f32::NAN,
        ];
        for v in specials {
            check(v);
        }
        // the slice form is the same function
        let src: Vec<f32> = (0..=one)
            .step_by(9973)
            .map(f32::from_bits)
            .chain(specials)
            .collect();
        let mut out = vec![7u8];
        linear_f32_slice_to_srgb8(&src, &mut out);
        assert_eq!(out[0], 7);
        let each: Vec<u8> = src.iter().map(|&v| linear_to_srgb8(f64::from(v))).collect();
        assert_eq!(&out[1..], &each[..]);
    }

    #[test]
    fn every_8_bit_code_round_trips() {
        for c in 0..=255u8 {
            assert_eq!(linear_to_srgb8(srgb8_to_linear(c)), c);
            assert_eq!(linear_f32_to_srgb8(srgb8_table()[usize::from(c)]), c);
        }
    }

    #[test]
    fn the_two_pieces_meet_and_invert() {
        // IEC 61966-2-1 reference points
        assert!((srgb_to_linear(0.5) - 0.214_041_140_482_232_5).abs() < 1e-15);
        assert!((linear_to_srgb(0.214_041_140_482_232_5) - 0.5).abs() < 1e-12);
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-15);
        for k in 0..=1000 {
            let s = f64::from(k) / 1000.0;
            assert!((linear_to_srgb(srgb_to_linear(s)) - s).abs() < 1e-12, "{s}");
        }
        // the knees are continuous to the precision of the standard's rounded constants
        assert!((ENCODED_KNEE / 12.92 - srgb_to_linear(ENCODED_KNEE + 1e-12)).abs() < 1e-7);
        assert!((12.92 * LINEAR_KNEE - linear_to_srgb(LINEAR_KNEE + 1e-12)).abs() < 1e-7);
        // out of range values are kept, not clamped
        assert!(srgb_to_linear(-0.1) < 0.0);
        assert!(linear_to_srgb(2.0) > 1.0);
        assert_eq!(srgb_to_linear_f32(0.5), 0.214_041_14_f32);
        assert_eq!(linear_to_srgb_f32(0.214_041_14), 0.5);
    }
}
