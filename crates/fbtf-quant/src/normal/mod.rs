//! Normal quantization schemes at 17 bits.

pub mod cube;
pub(crate) mod index;
pub mod oct;
pub mod sf;

use serde::Serialize;

use crate::Error;

/// A 17-bit normal code scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum NormalScheme {
    /// The thesis's warped cube, 24 quarter faces of 64x64 (`cube17`).
    Cube17,
    /// Octahedral map, cell-centred 362x362 grid (`oct17`).
    Oct17,
    /// Spherical Fibonacci, 2^17 points (`sf17`).
    Sf17,
}

/// An encoder of a [`NormalScheme`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum NormalEncoder {
    /// `cube17` by quarter-face table lookup (nearest code).
    CubeTable,
    /// `cube17` by direct computation (nearest code).
    CubeDirect,
    /// `oct17` with Cigolle et al.'s "precise" best-of-four-neighbours encoder.
    OctPrecise,
    /// `oct17` exact nearest code (candidate table).
    OctNearest,
    /// `sf17` with Keinert et al.'s fast inverse mapping.
    SfFast,
    /// `sf17` exact nearest code (candidate table).
    SfNearest,
}

impl NormalScheme {
    /// Every scheme.
    pub const ALL: [NormalScheme; 3] = [
        NormalScheme::Cube17,
        NormalScheme::Oct17,
        NormalScheme::Sf17,
    ];

    /// The scheme's id as used in scheme strings (`cube17`, `oct17`, `sf17`).
    pub fn id(self) -> &'static str {
        match self {
            NormalScheme::Cube17 => "cube17",
            NormalScheme::Oct17 => "oct17",
            NormalScheme::Sf17 => "sf17",
        }
    }

    /// The scheme with this id.
    pub fn from_id(id: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.id() == id)
    }

    /// Number of valid codes.
    pub fn valid_codes(self) -> u32 {
        match self {
            NormalScheme::Cube17 => cube::VALID_CODES,
            NormalScheme::Oct17 => oct::VALID_CODES,
            NormalScheme::Sf17 => sf::POINTS,
        }
    }

    /// Every valid code, in increasing order.
    pub fn codes(self) -> impl Iterator<Item = u32> {
        (0u32..1 << 17).filter(move |&c| self.is_valid(c))
    }

    /// Whether `code` is a valid code of this scheme (codes are 17 bits).
    #[inline]
    pub fn is_valid(self, code: u32) -> bool {
        match self {
            NormalScheme::Cube17 => cube::is_valid(code),
            NormalScheme::Oct17 => oct::is_valid(code),
            NormalScheme::Sf17 => sf::is_valid(code),
        }
    }

    /// Decodes a code to a unit normal.
    #[inline]
    pub fn decode(self, code: u32) -> Result<[f32; 3], Error> {
        let n = match self {
            NormalScheme::Cube17 => cube::decode(code),
            NormalScheme::Oct17 => oct::decode(code),
            NormalScheme::Sf17 => sf::decode(code),
        };
        n.ok_or(Error::UnusedNormalCode {
            scheme: self.id(),
            code,
        })
    }

    /// The scheme's default encoder (always an exact nearest-code encoder).
    pub fn default_encoder(self) -> NormalEncoder {
        match self {
            // The direct encoder returns the same codes as the table and is about twice as fast.
            NormalScheme::Cube17 => NormalEncoder::CubeDirect,
            NormalScheme::Oct17 => NormalEncoder::OctNearest,
            NormalScheme::Sf17 => NormalEncoder::SfNearest,
        }
    }

    /// Encodes any normal with the default encoder (see [`prepare_normal`] for bad input).
    #[inline]
    pub fn encode(self, n: [f32; 3]) -> Result<u32, Error> {
        self.default_encoder().encode(n)
    }

    /// Decodes a slice of codes into `out` (which must be as long); stops at the first unused
    /// code with [`Error::UnusedNormalCode`]. Faster than calling [`NormalScheme::decode`] per
    /// code.
    pub fn decode_slice(self, codes: &[u32], out: &mut [[f32; 3]]) -> Result<(), Error> {
        assert_eq!(codes.len(), out.len(), "decode_slice: length mismatch");
        let bad = |code| Error::UnusedNormalCode {
            scheme: self.id(),
            code,
        };
        match self {
            NormalScheme::Cube17 => {
                let lut = cube::lut();
                for (o, &c) in out.iter_mut().zip(codes) {
                    if !cube::is_valid(c) {
                        return Err(bad(c));
                    }
                    *o = cube::decode_with(lut, c);
                }
            }
            NormalScheme::Oct17 => {
                let t = oct::table();
                for (o, &c) in out.iter_mut().zip(codes) {
                    *o = *t.get(c as usize).ok_or_else(|| bad(c))?;
                }
            }
            NormalScheme::Sf17 => {
                let t = sf::table();
                for (o, &c) in out.iter_mut().zip(codes) {
                    *o = *t.get(c as usize).ok_or_else(|| bad(c))?;
                }
            }
        }
        Ok(())
    }

    /// Builds the lookup tables now (they are otherwise built on first use).
    pub fn warm_up(self) {
        match self {
            NormalScheme::Cube17 => cube::warm_up(),
            NormalScheme::Oct17 => oct::warm_up(),
            NormalScheme::Sf17 => sf::warm_up(),
        }
    }
}

impl NormalEncoder {
    /// Every encoder.
    pub const ALL: [NormalEncoder; 6] = [
        NormalEncoder::CubeTable,
        NormalEncoder::CubeDirect,
        NormalEncoder::OctPrecise,
        NormalEncoder::OctNearest,
        NormalEncoder::SfFast,
        NormalEncoder::SfNearest,
    ];

    /// A short name (`table`, `direct`, `precise`, `nearest`, `fast`).
    pub fn name(self) -> &'static str {
        match self {
            NormalEncoder::CubeTable => "table",
            NormalEncoder::CubeDirect => "direct",
            NormalEncoder::OctPrecise => "precise",
            NormalEncoder::OctNearest | NormalEncoder::SfNearest => "nearest",
            NormalEncoder::SfFast => "fast",
        }
    }

    /// The scheme this encoder produces codes of.
    pub fn scheme(self) -> NormalScheme {
        match self {
            NormalEncoder::CubeTable | NormalEncoder::CubeDirect => NormalScheme::Cube17,
            NormalEncoder::OctPrecise | NormalEncoder::OctNearest => NormalScheme::Oct17,
            NormalEncoder::SfFast | NormalEncoder::SfNearest => NormalScheme::Sf17,
        }
    }

    /// Whether the encoder always returns the nearest code.
    pub fn is_nearest(self) -> bool {
        !matches!(self, NormalEncoder::OctPrecise | NormalEncoder::SfFast)
    }

    /// A proven upper bound of the encoder's error in degrees, where one is known (the fast
    /// spherical Fibonacci inverse has none).
    pub fn error_bound_deg(self) -> Option<f64> {
        let r = match self {
            NormalEncoder::CubeTable | NormalEncoder::CubeDirect => cube::error_bound(),
            NormalEncoder::OctPrecise => oct::error_bound(),
            NormalEncoder::OctNearest => oct::nearest_error_bound(),
            NormalEncoder::SfFast => return None,
            NormalEncoder::SfNearest => sf::nearest_error_bound(),
        };
        Some(r.to_degrees())
    }

    /// Encodes a direction that is finite and non-zero (the output of [`prepare_normal`]).
    #[inline]
    pub fn encode_prepared(self, n: [f32; 3]) -> u32 {
        match self {
            NormalEncoder::CubeTable => cube::encode_table(n),
            NormalEncoder::CubeDirect => cube::encode_direct(n),
            NormalEncoder::OctPrecise => oct::encode_precise(n),
            NormalEncoder::OctNearest => oct::encode_nearest(n),
            NormalEncoder::SfFast => sf::encode_fast(n),
            NormalEncoder::SfNearest => sf::encode_nearest(n),
        }
    }

    /// Encodes a slice of normals into `out` (which must be as long), each validated by
    /// [`prepare_normal`]; stops at the first invalid one. Faster than calling
    /// [`NormalEncoder::encode`] per normal.
    pub fn encode_slice(self, normals: &[[f32; 3]], out: &mut [u32]) -> Result<(), Error> {
        assert_eq!(normals.len(), out.len(), "encode_slice: length mismatch");
        fn run(
            normals: &[[f32; 3]],
            out: &mut [u32],
            f: impl Fn([f32; 3]) -> u32,
        ) -> Result<(), Error> {
            for (o, &n) in out.iter_mut().zip(normals) {
                match prepare(n) {
                    Some(p) => *o = f(p),
                    None => return Err(Error::InvalidNormal { normal: n }),
                }
            }
            Ok(())
        }
        match self {
            NormalEncoder::CubeTable => {
                let (t, lut) = cube::tables();
                run(normals, out, |n| cube::encode_table_with(t, lut, n))
            }
            NormalEncoder::CubeDirect => match cube::encode_direct_slice(normals, out) {
                Some(k) => Err(Error::InvalidNormal { normal: normals[k] }),
                None => Ok(()),
            },
            NormalEncoder::OctPrecise => run(normals, out, oct::encode_precise),
            NormalEncoder::OctNearest => run(normals, out, oct::encode_nearest),
            NormalEncoder::SfFast => run(normals, out, sf::encode_fast),
            NormalEncoder::SfNearest => run(normals, out, sf::encode_nearest),
        }
    }

    /// Encodes any normal: validated and rescaled by [`prepare_normal`] first.
    #[inline]
    pub fn encode(self, n: [f32; 3]) -> Result<u32, Error> {
        Ok(self.encode_prepared(prepare_normal(n)?))
    }
}

/// Validates a normal before encoding: components must be finite and not all zero
/// ([`Error::InvalidNormal`] otherwise). Normals need not be unit: the direction is encoded.
/// A vector whose largest absolute component is outside `[1e-18, 1e18]` is rescaled by it so
/// that any finite length works. Signed zeros are treated as zero.
#[inline]
pub fn prepare_normal(n: [f32; 3]) -> Result<[f32; 3], Error> {
    prepare(n).ok_or(Error::InvalidNormal { normal: n })
}

/// [`prepare_normal`] returning an `Option` (cheaper in loops than the large `Result`).
#[inline]
pub(crate) fn prepare(n: [f32; 3]) -> Option<[f32; 3]> {
    let m = n[0].abs().max(n[1].abs()).max(n[2].abs());
    // `max` ignores NaN, so test each component.
    if !(n[0].is_finite() && n[1].is_finite() && n[2].is_finite()) || m == 0.0 {
        return None;
    }
    // `+ 0.0` turns -0.0 into +0.0.
    if (1e-18..=1e18).contains(&m) {
        // The encoders only form ratios and sums of components: no rescaling needed.
        return Some([n[0] + 0.0, n[1] + 0.0, n[2] + 0.0]);
    }
    let inv = 1.0 / m;
    if inv.is_finite() {
        Some([n[0] * inv + 0.0, n[1] * inv + 0.0, n[2] * inv + 0.0])
    } else {
        // Subnormal largest component: scale in two steps.
        let s = 2f32.powi(64);
        let n = [n[0] * s, n[1] * s, n[2] * s];
        let inv = 1.0 / n[0].abs().max(n[1].abs()).max(n[2].abs());
        Some([n[0] * inv + 0.0, n[1] * inv + 0.0, n[2] * inv + 0.0])
    }
}
