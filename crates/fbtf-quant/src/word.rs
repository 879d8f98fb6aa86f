//! The 32-bit appearance word: a 17-bit normal code and a 15-bit colour.
//!
//! Layout (thesis Fig. 9.4, read as two `RGB 5-6-5` texels): the word is two 16-bit halves,
//! the low half first in a little-endian word.
//!
//! | bits  | half | field                          |
//! |-------|------|--------------------------------|
//! | 0–4   | low  | R (5-bit level)                |
//! | 5–10  | low  | normal code bits 6–11 (`i`)    |
//! | 11–15 | low  | normal code bits 12–16 (header)|
//! | 16–20 | high | B (5-bit level)                |
//! | 21–26 | high | normal code bits 0–5 (`j`)     |
//! | 27–31 | high | G (5-bit level)                |
//!
//! As 5-6-5 texels, the low half is `(header, i, R)` and the high half `(G, j, B)`.

use serde::Serialize;

use crate::Error;
use crate::colour::ColourDecode;
use crate::normal::{NormalEncoder, NormalScheme, prepare_normal};

/// Packs a 17-bit normal code and a 15-bit colour `R << 10 | G << 5 | B` into a word.
#[inline]
pub fn pack(normal: u32, colour: u16) -> u32 {
    let c = u32::from(colour);
    let (r, g, b) = (c >> 10 & 31, c >> 5 & 31, c & 31);
    (normal >> 12 & 31) << 11
        | (normal >> 6 & 63) << 5
        | r
        | g << 27
        | (normal & 63) << 21
        | b << 16
}

/// Splits a word into its 17-bit normal code and 15-bit colour `R << 10 | G << 5 | B`.
#[inline]
pub fn unpack(word: u32) -> (u32, u16) {
    let normal = (word >> 11 & 31) << 12 | (word >> 5 & 63) << 6 | (word >> 21 & 63);
    let (r, g, b) = (word & 31, word >> 27 & 31, word >> 16 & 31);
    (normal, (r << 10 | g << 5 | b) as u16)
}

/// An `appearance_q` scheme: a normal scheme and a colour decode rule, named by an id string
/// such as `cube17-rgb555-rep`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct AppearanceScheme {
    /// The normal code.
    pub normal: NormalScheme,
    /// How colour levels decode to 8 bits.
    pub colour: ColourDecode,
}

impl Default for AppearanceScheme {
    /// `cube17-rgb555-rep`.
    fn default() -> Self {
        Self {
            normal: NormalScheme::Cube17,
            colour: ColourDecode::Replicate,
        }
    }
}

impl AppearanceScheme {
    /// Every scheme.
    pub fn all() -> impl Iterator<Item = AppearanceScheme> {
        NormalScheme::ALL.into_iter().flat_map(|normal| {
            ColourDecode::ALL
                .into_iter()
                .map(move |colour| AppearanceScheme { normal, colour })
        })
    }

    /// The scheme id, `<normal>-rgb555-<rule>`.
    pub fn id(self) -> &'static str {
        use ColourDecode::*;
        use NormalScheme::*;
        match (self.normal, self.colour) {
            (Cube17, Replicate) => "cube17-rgb555-rep",
            (Cube17, Shift) => "cube17-rgb555-shl3",
            (Oct17, Replicate) => "oct17-rgb555-rep",
            (Oct17, Shift) => "oct17-rgb555-shl3",
            (Sf17, Replicate) => "sf17-rgb555-rep",
            (Sf17, Shift) => "sf17-rgb555-shl3",
        }
    }

    /// The scheme with this id ([`Error::UnknownScheme`] otherwise).
    pub fn from_id(id: &str) -> Result<Self, Error> {
        Self::all()
            .find(|s| s.id() == id)
            .ok_or_else(|| Error::UnknownScheme { id: id.to_string() })
    }

    /// Whether a word's normal code is valid (the `aq-unused-normal-code` rule).
    #[inline]
    pub fn is_valid_word(self, word: u32) -> bool {
        self.normal.is_valid(unpack(word).0)
    }

    /// Encodes a normal and an 8-bit colour with the scheme's default (nearest) encoder.
    #[inline]
    pub fn encode_rgb8(self, normal: [f32; 3], colour: [u8; 3]) -> Result<u32, Error> {
        self.encode_rgb8_with(self.normal.default_encoder(), normal, colour)
    }

    /// Encodes with a chosen normal encoder (which must belong to the scheme's normal scheme).
    #[inline]
    pub fn encode_rgb8_with(
        self,
        encoder: NormalEncoder,
        normal: [f32; 3],
        colour: [u8; 3],
    ) -> Result<u32, Error> {
        self.check_encoder(encoder)?;
        let n = encoder.encode_prepared(prepare_normal(normal)?);
        Ok(pack(n, self.colour.encode_rgb8(colour)))
    }

    /// Encodes a normal and a float colour (channels in `[0, 1]`, clamped; NaN is an error).
    #[inline]
    pub fn encode_rgbf_with(
        self,
        encoder: NormalEncoder,
        normal: [f32; 3],
        colour: [f32; 3],
    ) -> Result<u32, Error> {
        self.check_encoder(encoder)?;
        let n = encoder.encode_prepared(prepare_normal(normal)?);
        Ok(pack(n, self.colour.encode_rgbf(colour)?))
    }

    /// Checks that `encoder` produces codes of this scheme.
    pub fn check_encoder(self, encoder: NormalEncoder) -> Result<(), Error> {
        if encoder.scheme() == self.normal {
            Ok(())
        } else {
            Err(Error::EncoderMismatch {
                scheme: self.id(),
                encoder: encoder.scheme().id(),
            })
        }
    }

    /// Decodes a slice of words into normals and 8-bit colours (all three slices as long);
    /// stops at the first word with an unused normal code ([`Error::UnusedNormalCode`]).
    pub fn decode_slice(
        self,
        words: &[u32],
        normals: &mut [[f32; 3]],
        colours: &mut [[u8; 3]],
    ) -> Result<(), Error> {
        assert!(
            words.len() == normals.len() && words.len() == colours.len(),
            "decode_slice: length mismatch"
        );
        const CHUNK: usize = 1024;
        let mut codes = [0u32; CHUNK];
        for ((w, n), c) in words
            .chunks(CHUNK)
            .zip(normals.chunks_mut(CHUNK))
            .zip(colours.chunks_mut(CHUNK))
        {
            for ((code, col), &word) in codes.iter_mut().zip(c.iter_mut()).zip(w) {
                let (nc, cc) = unpack(word);
                *code = nc;
                *col = self.colour.decode_rgb8(cc);
            }
            self.normal.decode_slice(&codes[..w.len()], n)?;
        }
        Ok(())
    }

    /// Encodes slices of normals and 8-bit colours into words with the scheme's default
    /// (nearest) encoder; stops at the first invalid normal.
    pub fn encode_slice(
        self,
        normals: &[[f32; 3]],
        colours: &[[u8; 3]],
        words: &mut [u32],
    ) -> Result<(), Error> {
        assert!(
            words.len() == normals.len() && words.len() == colours.len(),
            "encode_slice: length mismatch"
        );
        let encoder = self.normal.default_encoder();
        const CHUNK: usize = 1024;
        for ((n, c), w) in normals
            .chunks(CHUNK)
            .zip(colours.chunks(CHUNK))
            .zip(words.chunks_mut(CHUNK))
        {
            encoder.encode_slice(n, w)?;
            for (word, &col) in w.iter_mut().zip(c) {
                *word = pack(*word, self.colour.encode_rgb8(col));
            }
        }
        Ok(())
    }

    /// Decodes a word to a unit normal and an 8-bit colour; a word whose normal code is unused
    /// is [`Error::UnusedNormalCode`].
    #[inline]
    pub fn decode(self, word: u32) -> Result<([f32; 3], [u8; 3]), Error> {
        let (n, c) = unpack(word);
        Ok((self.normal.decode(n)?, self.colour.decode_rgb8(c)))
    }
}
