//! Factorized reflectance (spec annex FZ): the model's attributes, the colour transform and the
//! decoding formula, shared by the reader, the writer's encoders and the GPU kernels' references.

use half::f16;
use serde_json::{Value, json};

use crate::array::ArraySpec;
use crate::error::{Error, FormatKind, Location, Result};
use crate::meta::SampleEncoding;

/// The most components per channel (annex FZ.1.1).
pub const MAX_COMPONENTS: u64 = 256;

/// The decorrelating colour transform (annex FZ.2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FactorColour {
    /// `(Y, Co, Cg)` of three channels.
    YCoCg,
    /// The channels as stored.
    Identity,
}

/// The domain the factors approximate (annex FZ.2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FactorTransfer {
    /// Display-encoded values in `[0, 1]` (sRGB transfer).
    Srgb,
    /// Linear values.
    Linear,
}

/// The attributes of `factor_angular` (annex FZ.1.5).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FactorModel {
    /// Components used by each decorrelated channel, each in `1..=N`.
    pub components: Vec<usize>,
    /// The colour transform.
    pub colour: FactorColour,
    /// The transfer domain.
    pub transfer: FactorTransfer,
}

impl FactorModel {
    /// The model of a `factor_angular` array `[C, N, V, L]` from its attributes: FB6014 when one
    /// is missing, mistyped or out of range.
    pub fn from_spec(spec: &ArraySpec) -> Result<Self> {
        let loc = || Location::array(spec.label());
        let bad = |m: String| Error::format(FormatKind::FactorAttrs, loc(), m);
        let (c, n) = (spec.shape[0] as usize, spec.shape[1] as usize);
        let comps = spec
            .attrs
            .get("components")
            .and_then(Value::as_array)
            .ok_or_else(|| bad("attrs.components missing or not an array".into()))?;
        if comps.len() != c {
            return Err(bad(format!(
                "attrs.components has {} entries, expected one per channel ({c})",
                comps.len()
            )));
        }
        let mut components = Vec::with_capacity(c);
        for (k, v) in comps.iter().enumerate() {
            match v.as_u64() {
                Some(x) if (1..=n as u64).contains(&x) && !v.is_f64() => {
                    components.push(x as usize)
                }
                _ => {
                    return Err(bad(format!(
                        "attrs.components[{k}] is {v}, expected an integer in 1..={n}"
                    )));
                }
            }
        }
        let colour = match spec.attrs.get("colour").and_then(Value::as_str) {
            Some("ycocg") if c == 3 => FactorColour::YCoCg,
            Some("ycocg") => {
                return Err(bad(format!(
                    "attrs.colour \"ycocg\" needs 3 channels, the file has {c}"
                )));
            }
            Some("identity") => FactorColour::Identity,
            other => {
                return Err(bad(format!(
                    "attrs.colour is {other:?}, expected \"ycocg\" or \"identity\""
                )));
            }
        };
        let transfer = match spec.attrs.get("transfer").and_then(Value::as_str) {
            Some("srgb") => FactorTransfer::Srgb,
            Some("linear") => FactorTransfer::Linear,
            other => {
                return Err(bad(format!(
                    "attrs.transfer is {other:?}, expected \"srgb\" or \"linear\""
                )));
            }
        };
        Ok(FactorModel {
            components,
            colour,
            transfer,
        })
    }

    /// The attributes as written on `factor_angular`.
    pub fn attrs(&self) -> [(&'static str, Value); 3] {
        [
            ("components", json!(self.components)),
            (
                "colour",
                json!(match self.colour {
                    FactorColour::YCoCg => "ycocg",
                    FactorColour::Identity => "identity",
                }),
            ),
            (
                "transfer",
                json!(match self.transfer {
                    FactorTransfer::Srgb => "srgb",
                    FactorTransfer::Linear => "linear",
                }),
            ),
        ]
    }

    /// A stored pixel `x` (transfer domain) to the decorrelated channels, in place (FZ.2.2,
    /// the writer's direction).
    pub fn decorrelate(&self, x: &mut [f32]) {
        if self.colour == FactorColour::YCoCg {
            let (r, g, b) = (x[0], x[1], x[2]);
            x[0] = 0.25 * r + 0.5 * g + 0.25 * b;
            x[1] = 0.5 * (r - b);
            x[2] = -0.25 * r + 0.5 * g - 0.25 * b;
        }
    }

    /// Decorrelated channels back to the stored channels, in place (FZ.2.2).
    pub fn correlate(&self, y: &mut [f32]) {
        if self.colour == FactorColour::YCoCg {
            let (yy, co, cg) = (y[0], y[1], y[2]);
            y[0] = yy + co - cg;
            y[1] = yy + cg;
            y[2] = yy - co - cg;
        }
    }

    /// A value of the transfer domain to its linear value (FZ.2.3).
    pub fn to_linear(&self, x: f32) -> f32 {
        match self.transfer {
            FactorTransfer::Srgb => crate::colour::srgb_to_linear_f32(clamp01(x)),
            FactorTransfer::Linear => {
                if x > 0.0 {
                    x
                } else {
                    0.0
                }
            }
        }
    }

    /// A linear value to the transfer domain (the writer's direction).
    pub fn from_linear(&self, v: f32) -> f32 {
        match self.transfer {
            FactorTransfer::Srgb => crate::colour::linear_to_srgb_f32(v.max(0.0)),
            FactorTransfer::Linear => v,
        }
    }

    /// A value of the transfer domain as the 8-bit code of `u8_srgb` (FZ.2.4).
    pub fn to_srgb8(&self, x: f32) -> u8 {
        match self.transfer {
            FactorTransfer::Srgb => (255.0 * clamp01(x)).round() as u8,
            FactorTransfer::Linear => crate::colour::linear_f32_to_srgb8(x.max(0.0)),
        }
    }
}

/// The share `q / 255` of a `factor_visibility` code (annex FZ.1.7), exact in `f32` up to its
/// rounding.
#[inline]
pub fn visibility_share(q: u8) -> f32 {
    f32::from(q) / 255.0
}

fn clamp01(x: f32) -> f32 {
    // NaN maps to 0 (FZ.2.3)
    if x > 0.0 { x.min(1.0) } else { 0.0 }
}

/// The decoded factors of one level: what annex FZ.2 multiplies.
#[derive(Debug, Clone)]
pub struct Factors {
    /// The model (attributes of `factor_angular`).
    pub model: FactorModel,
    /// Channels `C`.
    pub channels: usize,
    /// Components `N` (the array axis; channel `c` uses `model.components[c]`).
    pub n: usize,
    /// Views `V`.
    pub views: usize,
    /// Lights `L`.
    pub lights: usize,
    /// Flat height `Hf_l`.
    pub height: usize,
    /// Flat width `Wf_l`.
    pub width: usize,
    /// `factor_angular` `[C, N, V, L]` as `f32`.
    pub angular: Vec<f32>,
    /// `factor_spatial` `[C, N, Hf_l, Wf_l]` as `f32`.
    pub spatial: Vec<f32>,
    /// `factor_visibility` `[L, Hf_l, Wf_l]` (annex FZ.1.7), `None` where the level has none
    /// (every light reaches every texel).
    pub visibility: Option<Vec<u8>>,
}

impl Factors {
    /// `A[c, n, v, l]`.
    #[inline]
    pub fn a(&self, c: usize, n: usize, v: usize, l: usize) -> f32 {
        self.angular[((c * self.n + n) * self.views + v) * self.lights + l]
    }

    /// The spatial plane `S[c, n, :, :]`.
    #[inline]
    pub fn s_plane(&self, c: usize, n: usize) -> &[f32] {
        let p = self.height * self.width;
        let o = (c * self.n + n) * p;
        &self.spatial[o..o + p]
    }

    /// The share of light `l` reaching texel `t` (row-major in the level's flat grid), as the
    /// factor FZ.2.2a multiplies by: `q / 255`, 1 without `factor_visibility`.
    #[inline]
    pub fn share(&self, l: usize, t: usize) -> f32 {
        match &self.visibility {
            Some(q) => visibility_share(q[l * self.height * self.width + t]),
            None => 1.0,
        }
    }

    /// The stored-channel values `x` (transfer domain, FZ.2.1–2.2a) of a block of texels of one
    /// `(view, light)` image: rows `b0..b0+eh`, columns `a0..a0+ew`, into `out`
    /// (`eh·ew·C` floats, texel-major).
    pub fn image_block(
        &self,
        v: usize,
        l: usize,
        rows: (usize, usize),
        cols: (usize, usize),
        out: &mut [f32],
    ) {
        self.view_block(v, (l, 1), rows, cols, out);
    }

    /// [`Factors::image_block`] for the lights `l0..l0+el` of view `v` at once, into `out`
    /// (`el·eh·ew·C` floats, light-major then texel-major): each spatial row is read once for all
    /// the lights, not once per image, and each sample sums its components in order.
    pub fn view_block(
        &self,
        v: usize,
        (l0, el): (usize, usize),
        (b0, eh): (usize, usize),
        (a0, ew): (usize, usize),
        out: &mut [f32],
    ) {
        let c = self.channels;
        let per_image = eh * ew * c;
        // a run of at most 1024 texels of one row for every light: 81 lights in 324 kB
        let run = ew.clamp(1, 1024);
        let mut acc = vec![0f32; el * run];
        for ch in 0..c {
            for r in 0..eh {
                let mut x0 = 0;
                while x0 < ew {
                    let w = run.min(ew - x0);
                    acc[..el * w].iter_mut().for_each(|p| *p = 0.0);
                    let o = (b0 + r) * self.width + a0 + x0;
                    for n in 0..self.model.components[ch] {
                        let srow = &self.s_plane(ch, n)[o..o + w];
                        let arow = &self.angular
                            [((ch * self.n + n) * self.views + v) * self.lights + l0..][..el];
                        for (dst, &a) in acc.chunks_exact_mut(w).zip(arow) {
                            if a == 0.0 {
                                continue;
                            }
                            for (p, &sv) in dst.iter_mut().zip(srow) {
                                *p += a * sv;
                            }
                        }
                    }
                    for (l, dst) in acc.chunks_exact(w).take(el).enumerate() {
                        let base = l * per_image + (r * ew + x0) * c + ch;
                        for (k, &p) in dst.iter().enumerate() {
                            out[base + k * c] = p;
                        }
                    }
                    x0 += w;
                }
            }
        }
        for px in out[..el * per_image].chunks_exact_mut(c) {
            self.model.correlate(px);
        }
        if let Some(q) = &self.visibility {
            let hw = self.height * self.width;
            for l in 0..el {
                let plane = &q[(l0 + l) * hw..(l0 + l + 1) * hw];
                let img = &mut out[l * per_image..(l + 1) * per_image];
                for (r, row) in img.chunks_exact_mut(ew * c).enumerate() {
                    let o = (b0 + r) * self.width + a0;
                    for (px, &qv) in row.chunks_exact_mut(c).zip(&plane[o..o + ew]) {
                        let k = visibility_share(qv);
                        px.iter_mut().for_each(|x| *x *= k);
                    }
                }
            }
        }
    }

    /// The stored-channel values of one texel's ABRDF `(a, b)` for views `v0..v0+ev` and lights
    /// `l0..l0+el`, into `out` (`ev·el·C` floats, view-major).
    pub fn abrdf_block(
        &self,
        (a, b): (usize, usize),
        (v0, ev): (usize, usize),
        (l0, el): (usize, usize),
        out: &mut [f32],
    ) {
        let c = self.channels;
        let t = b * self.width + a;
        out.iter_mut().for_each(|x| *x = 0.0);
        for ch in 0..c {
            for n in 0..self.model.components[ch] {
                let s = self.s_plane(ch, n)[t];
                if s == 0.0 {
                    continue;
                }
                for v in 0..ev {
                    let row = ((ch * self.n + n) * self.views + v0 + v) * self.lights + l0;
                    for (l, &a) in self.angular[row..row + el].iter().enumerate() {
                        out[(v * el + l) * c + ch] += a * s;
                    }
                }
            }
        }
        for px in out.chunks_exact_mut(c) {
            self.model.correlate(px);
        }
        if self.visibility.is_some() {
            for (k, px) in out.chunks_exact_mut(c).enumerate() {
                let share = self.share(l0 + k % el, t);
                px.iter_mut().for_each(|x| *x *= share);
            }
        }
    }

    /// Values of the transfer domain to the bytes of `encoding` (FZ.2.4), appended to `out`.
    pub fn encode(&self, encoding: SampleEncoding, x: &[f32], out: &mut [u8]) {
        match encoding {
            SampleEncoding::U8Srgb => {
                for (o, &v) in out.iter_mut().zip(x) {
                    *o = self.model.to_srgb8(v);
                }
            }
            SampleEncoding::F16Linear => {
                for (o, &v) in out.chunks_exact_mut(2).zip(x) {
                    o.copy_from_slice(&f16::from_f32(self.model.to_linear(v)).to_le_bytes());
                }
            }
            SampleEncoding::F32Linear => {
                for (o, &v) in out.chunks_exact_mut(4).zip(x) {
                    o.copy_from_slice(&self.model.to_linear(v).to_le_bytes());
                }
            }
        }
    }

    /// Values of the transfer domain to linear values, in place.
    pub fn linearize(&self, encoding: SampleEncoding, x: &mut [f32]) {
        for v in x.iter_mut() {
            *v = match encoding {
                // the value a reader of the u8 samples would see: through the 8-bit code
                SampleEncoding::U8Srgb => {
                    crate::colour::srgb8_table()[usize::from(self.model.to_srgb8(*v))]
                }
                SampleEncoding::F16Linear => f16::from_f32(self.model.to_linear(*v)).to_f32(),
                SampleEncoding::F32Linear => self.model.to_linear(*v),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ycocg_round_trips_exactly_on_dyadic_values() {
        let m = FactorModel {
            components: vec![1; 3],
            colour: FactorColour::YCoCg,
            transfer: FactorTransfer::Srgb,
        };
        for x in [[0.25f32, 0.5, 0.75], [1.0, 0.0, 0.5], [0.125, 0.875, 0.0]] {
            let mut y = x;
            m.decorrelate(&mut y);
            m.correlate(&mut y);
            assert_eq!(y, x);
        }
    }

    #[test]
    fn srgb8_codes_round_trip_through_the_transfer_domain() {
        let m = FactorModel {
            components: vec![1],
            colour: FactorColour::Identity,
            transfer: FactorTransfer::Srgb,
        };
        for c in 0..=255u8 {
            assert_eq!(m.to_srgb8(f32::from(c) / 255.0), c);
        }
        assert_eq!(m.to_srgb8(f32::NAN), 0);
        assert_eq!(m.to_srgb8(-3.0), 0);
        assert_eq!(m.to_srgb8(7.0), 255);
    }
}
