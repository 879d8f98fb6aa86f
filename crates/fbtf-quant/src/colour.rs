//! 15-bit 5-5-5 colours.
//!
//! A channel level `q` in `0..32` decodes to 8 bits by one of two rules ([`ColourDecode`]):
//! bit replication `q << 3 | q >> 2` (0..255, white stays 255) or the thesis's plain shift
//! `q << 3` (0..248). Encoders return the level whose decoded value is nearest to the input,
//! ties to the lower level, so the encoder depends on the decode rule.

use serde::Serialize;

use crate::Error;

/// How 5-bit channel levels decode to 8 bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum ColourDecode {
    /// Bit replication `q << 3 | q >> 2` (id `rep`): levels span 0..=255.
    Replicate,
    /// Plain shift `q << 3` (id `shl3`, the thesis's section 9.4.3): levels span 0..=248.
    Shift,
}

const fn build_decode(rep: bool) -> [u8; 32] {
    let mut t = [0u8; 32];
    let mut q = 0;
    while q < 32 {
        t[q] = if rep {
            (q << 3 | q >> 2) as u8
        } else {
            (q << 3) as u8
        };
        q += 1;
    }
    t
}

const fn build_encode(rep: bool) -> [u8; 256] {
    let dec = build_decode(rep);
    let mut t = [0u8; 256];
    let mut x = 0;
    while x < 256 {
        let mut best = 0;
        let mut q = 1;
        while q < 32 {
            let dq = (dec[q] as i32 - x as i32).abs();
            let db = (dec[best] as i32 - x as i32).abs();
            if dq < db {
                best = q;
            }
            q += 1;
        }
        t[x] = best as u8;
        x += 1;
    }
    t
}

static DEC_REP: [u8; 32] = build_decode(true);
static DEC_SHL: [u8; 32] = build_decode(false);
static ENC_REP: [u8; 256] = build_encode(true);
static ENC_SHL: [u8; 256] = build_encode(false);

impl ColourDecode {
    /// Both rules.
    pub const ALL: [ColourDecode; 2] = [ColourDecode::Replicate, ColourDecode::Shift];

    /// The rule's id as used in scheme strings (`rep`, `shl3`).
    pub fn id(self) -> &'static str {
        match self {
            ColourDecode::Replicate => "rep",
            ColourDecode::Shift => "shl3",
        }
    }

    /// The rule with this id.
    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.id() == id)
    }

    #[inline]
    fn dec(self) -> &'static [u8; 32] {
        match self {
            ColourDecode::Replicate => &DEC_REP,
            ColourDecode::Shift => &DEC_SHL,
        }
    }

    #[inline]
    fn enc(self) -> &'static [u8; 256] {
        match self {
            ColourDecode::Replicate => &ENC_REP,
            ColourDecode::Shift => &ENC_SHL,
        }
    }

    /// Decodes one 5-bit level (only the low 5 bits of `q` are used).
    #[inline]
    pub fn decode_level(self, q: u8) -> u8 {
        self.dec()[(q & 31) as usize]
    }

    /// The level whose decoded value is nearest to an 8-bit value (ties to the lower level).
    #[inline]
    pub fn encode_level(self, x: u8) -> u8 {
        self.enc()[x as usize]
    }

    /// Encodes an 8-bit RGB colour to 15 bits `R << 10 | G << 5 | B`.
    #[inline]
    pub fn encode_rgb8(self, c: [u8; 3]) -> u16 {
        let e = self.enc();
        u16::from(e[c[0] as usize]) << 10
            | u16::from(e[c[1] as usize]) << 5
            | u16::from(e[c[2] as usize])
    }

    /// Decodes 15 bits `R << 10 | G << 5 | B` (bit 15 ignored) to 8-bit RGB.
    #[inline]
    pub fn decode_rgb8(self, c: u16) -> [u8; 3] {
        let d = self.dec();
        [
            d[(c >> 10 & 31) as usize],
            d[(c >> 5 & 31) as usize],
            d[(c & 31) as usize],
        ]
    }

    /// The level whose decoded value `L(q)` is nearest to `255 x` (ties to the lower level),
    /// for `x` already clamped to `[0, 1]`.
    #[inline]
    fn encode_unit(self, x: f32) -> u8 {
        let d = self.dec();
        let t = x * 255.0;
        // L(q) is within 1 of 255 q / 31 (rep) or equals 8 q (shl3): start near the answer.
        let guess = match self {
            ColourDecode::Replicate => (x * 31.0).round() as i32,
            ColourDecode::Shift => (t / 8.0).round() as i32,
        };
        let mut best = guess.clamp(0, 31);
        for q in [guess - 1, guess + 1] {
            if (0..32).contains(&q) {
                let dq = (d[q as usize] as f32 - t).abs();
                let db = (d[best as usize] as f32 - t).abs();
                if dq < db || (dq == db && q < best) {
                    best = q;
                }
            }
        }
        best as u8
    }

    /// Encodes a float RGB colour. Channels are clamped to `[0, 1]` (`+inf` to 1, `-inf` to 0);
    /// a NaN channel is [`Error::InvalidColour`].
    #[inline]
    pub fn encode_rgbf(self, c: [f32; 3]) -> Result<u16, Error> {
        if c.iter().any(|x| x.is_nan()) {
            return Err(Error::InvalidColour { colour: c });
        }
        let q = |x: f32| u16::from(self.encode_unit(x.clamp(0.0, 1.0)));
        Ok(q(c[0]) << 10 | q(c[1]) << 5 | q(c[2]))
    }
}

/// sRGB (8-bit, D65) to CIE L*a*b*, for CIE76 colour differences (the transfer is
/// [`fbtf::colour::srgb8_to_linear`]).
pub fn srgb8_to_lab(c: [u8; 3]) -> [f64; 3] {
    let [r, g, b] = c.map(fbtf::colour::srgb8_to_linear);
    let x = 0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b;
    let y = 0.212_672_9 * r + 0.715_152_2 * g + 0.072_175_0 * b;
    let z = 0.019_333_9 * r + 0.119_192_0 * g + 0.950_304_1 * b;
    let (xn, yn, zn) = (0.950_47, 1.0, 1.088_83);
    let f = |t: f64| {
        let d: f64 = 6.0 / 29.0;
        if t > d * d * d {
            t.cbrt()
        } else {
            t / (3.0 * d * d) + 4.0 / 29.0
        }
    };
    let (fx, fy, fz) = (f(x / xn), f(y / yn), f(z / zn));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// CIE76 colour difference between two 8-bit sRGB colours.
pub fn delta_e76(a: [u8; 3], b: [u8; 3]) -> f64 {
    let (p, q) = (srgb8_to_lab(a), srgb8_to_lab(b));
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}
