//! A material loaded from a reader into the flat arrays both the GPU kernels and the CPU
//! references read: one resolution level, optionally a subset of its views.

use fbtf::colour::{linear_to_srgb8, srgb8_table};
use fbtf::directions::{DirectionMesh, project};
use fbtf::{DType, Direction, ReadAt, Reader, SampleEncoding, layers};
use fbtf_quant::AppearanceScheme;
use half::f16;

use crate::Error;

/// How reflectance samples are stored in [`Material::reflectance`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexelFormat {
    /// One word per flat texel: 8-bit sRGB `R | G << 8 | B << 16` (`u8_srgb` files).
    Srgb8,
    /// Two words per flat texel: `R, G` and `B, 0` as pairs of half floats, linear (`f16_linear`
    /// files exactly; `f32_linear` files rounded to half).
    Half,
    /// The factors of a factorized level (spec §9.11, annex FZ) as `f32` words: the angular
    /// factors `[C, N, V, L]` of the loaded views, then the spatial factors `[C, N, Hf, Wf]`,
    /// then, where the level has `factor_visibility` (annex FZ.1.7), its codes `[L, Hf, Wf]`
    /// packed four to a word (see [`FactorTexels`]); a sample is decoded where it is read.
    Factors,
}

/// Where the factors lie in [`Material::reflectance`] and how they decode (annex FZ.2).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FactorTexels {
    /// The component axis `N`.
    pub n: usize,
    /// Components used per channel (at most 3 channels; unused entries 0).
    pub components: [u32; 3],
    /// YCoCg (else identity).
    pub ycocg: bool,
    /// sRGB transfer (else linear).
    pub srgb: bool,
    /// Word index of the spatial factors.
    pub spatial_offset: usize,
    /// Word index of the `factor_visibility` codes (annex FZ.1.7), `None` where the level has
    /// none (every light reaches every texel). Code `i = (l·Hf + b)·Wf + a` (light `l`, flat
    /// texel `(a, b)`) is byte `i % 4` of word `offset + i / 4`, little-endian: bits
    /// `8·(i % 4)..8·(i % 4) + 8`.
    pub visibility_offset: Option<usize>,
}

impl TexelFormat {
    /// Words per flat texel.
    pub fn words(self) -> usize {
        match self {
            TexelFormat::Srgb8 | TexelFormat::Factors => 1,
            TexelFormat::Half => 2,
        }
    }
}

/// The VDIM on a uniform view grid (spec §9.4).
#[derive(Clone, Debug, PartialEq)]
pub struct VdimGridData {
    /// `Gθ`.
    pub n_theta: usize,
    /// `Gφ`.
    pub n_phi: usize,
    /// `θ_max` in degrees.
    pub theta_max_deg: f32,
    /// `(d, δx, δy)` as stored, `[Gθ, Gφ, H, W]`.
    pub data: Vec<[f32; 3]>,
}

/// Where the appearance words came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AppearanceSource {
    /// The file's `appearance_q` layer.
    File,
    /// Derived from the reflectance of the view nearest the zenith (photometric stereo over its
    /// lights up to 60°), then quantized with `cube17-rgb555-rep`.
    Derived,
}

/// One resolution level of a Flat-BTF, decoded for sampling.
#[derive(Clone, Debug)]
pub struct Material {
    /// Resolution level loaded.
    pub level: u64,
    /// Reference size `W`.
    pub width: usize,
    /// Reference size `H`.
    pub height: usize,
    /// Flat size `Wf`.
    pub flat_width: usize,
    /// Flat size `Hf`.
    pub flat_height: usize,
    /// Indices (into the file's views) of the views loaded, in order.
    pub view_indices: Vec<usize>,
    /// Loaded view directions.
    pub views: Vec<Direction>,
    /// Light directions.
    pub lights: Vec<Direction>,
    /// Channels in the file (1 is shown as grey; only the first three are used).
    pub channels: usize,
    /// Sample storage.
    pub format: TexelFormat,
    /// With [`TexelFormat::Factors`]: the layout of the factors.
    pub factors: FactorTexels,
    /// Reflectance words, `[V, L, Hf, Wf, words]` over the loaded views.
    pub reflectance: Vec<u32>,
    /// `R(i, j)`, `[H, W, 2]`.
    pub vdim_ref: Vec<f32>,
    /// `Δ_v(i, j)`, `[V, H, W, 2]` over the loaded views.
    pub vdim_offset: Vec<f32>,
    /// Whether the file had `vdim_ref`/`vdim_offset` (otherwise `R` is the texel centre and `Δ = 0`).
    pub has_vdim: bool,
    /// The view-grid VDIM, if the file has one.
    pub vdim_grid: Option<VdimGridData>,
    /// One appearance word per flat texel, `[Hf, Wf]`.
    pub appearance: Vec<u32>,
    /// Scheme of [`Material::appearance`].
    pub scheme: AppearanceScheme,
    /// Where the words came from.
    pub appearance_source: AppearanceSource,
    /// Triangulated loaded views.
    pub view_mesh: DirectionMesh,
    /// Triangulated lights.
    pub light_mesh: DirectionMesh,
}

/// Bytes of `reflectance` for a view count.
fn refl_bytes(views: usize, lights: usize, fw: usize, fh: usize, f: TexelFormat) -> u64 {
    (views * lights * fw * fh * f.words() * 4) as u64
}

/// What a load should pick.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Resolution level; `None` picks the finest level whose reflectance fits `max_bytes`.
    pub level: Option<u64>,
    /// Views to load (file indices); `None` loads all of them, or an even subset if they do not
    /// fit `max_bytes` at the coarsest level.
    pub views: Option<Vec<usize>>,
    /// Largest reflectance buffer allowed (bytes); `None` for no limit.
    pub max_bytes: Option<u64>,
}

/// An even subset of `k` views: farthest-point sampling in the projected disc from the view
/// nearest the zenith, returned in file order.
pub fn spread_views(dirs: &[Direction], k: usize) -> Vec<usize> {
    let k = k.clamp(1, dirs.len());
    let p: Vec<[f64; 2]> = dirs.iter().map(|&d| project(d)).collect();
    let first = (0..dirs.len())
        .min_by(|&a, &b| dirs[a].theta.total_cmp(&dirs[b].theta))
        .unwrap_or(0);
    let mut chosen = vec![first];
    let mut dist: Vec<f64> = p
        .iter()
        .map(|q| (q[0] - p[first][0]).hypot(q[1] - p[first][1]))
        .collect();
    while chosen.len() < k {
        let next = (0..dirs.len())
            .max_by(|&a, &b| dist[a].total_cmp(&dist[b]))
            .unwrap_or(0);
        chosen.push(next);
        for (d, q) in dist.iter_mut().zip(&p) {
            *d = d.min((q[0] - p[next][0]).hypot(q[1] - p[next][1]));
        }
    }
    chosen.sort_unstable();
    chosen
}

impl Material {
    /// Loads a material as `opts` asks.
    pub fn load<S: ReadAt>(r: &Reader<S>, opts: &LoadOptions) -> Result<Self, Error> {
        let meta = r.meta();
        let format = match meta.samples.encoding {
            SampleEncoding::U8Srgb => TexelFormat::Srgb8,
            _ => TexelFormat::Half,
        };
        // A factorized level is loaded as its factors: every view fits (annex FZ).
        let factor_bytes = |l: u64| -> Option<u64> {
            let id = r.array(layers::FACTOR_SPATIAL, l)?;
            let a = r.array(layers::FACTOR_ANGULAR, 0)?;
            let (s, an) = (r.info(id).grid.shape(), r.info(a).grid.shape());
            // factor_visibility: [L, Hf, Wf] codes, four to a word
            let vis = r.array(layers::FACTOR_VISIBILITY, l).map_or(0, |q| {
                r.info(q).grid.shape().iter().product::<u64>().div_ceil(4)
            });
            Some(4 * (s.iter().product::<u64>() + an.iter().product::<u64>() + vis))
        };
        let lv = r.reflectance_levels();
        if lv.is_empty() {
            return Err(Error::Material("the file has no reflectance".into()));
        }
        let size_at = |l: u64| -> Result<(usize, usize, usize, usize), Error> {
            let s = r
                .reflectance_shape(l)
                .map_err(|_| Error::Material(format!("no reflectance at level {l}")))?;
            let (w, h) = (
                layers::level_size(meta.reference.width, l) as usize,
                layers::level_size(meta.reference.height, l) as usize,
            );
            Ok((w, h, s[3] as usize, s[2] as usize))
        };
        let nl = meta.lights.len();
        let all_views = &meta.views.directions;
        let max = opts.max_bytes.unwrap_or(u64::MAX);
        let level = match opts.level {
            Some(l) => l,
            None => {
                let nv = opts.views.as_ref().map_or(all_views.len(), |v| v.len());
                let mut pick = *lv.last().unwrap_or(&0);
                for &l in &lv {
                    let (_, _, fw, fh) = size_at(l)?;
                    let bytes =
                        factor_bytes(l).unwrap_or_else(|| refl_bytes(nv, nl, fw, fh, format));
                    if bytes <= max {
                        pick = l;
                        break;
                    }
                }
                pick
            }
        };
        let (w, h, fw, fh) = size_at(level)?;
        let view_indices = match &opts.views {
            Some(v) => {
                if let Some(&bad) = v.iter().find(|&&i| i >= all_views.len()) {
                    return Err(Error::Material(format!(
                        "view {bad} outside the {} views",
                        all_views.len()
                    )));
                }
                v.clone()
            }
            None if factor_bytes(level).is_some_and(|b| b <= max) => (0..all_views.len()).collect(),
            None => {
                let per_view = refl_bytes(1, nl, fw, fh, format).max(1);
                let fit = (max / per_view) as usize;
                if fit == 0 {
                    return Err(Error::Material(format!(
                        "one view of level {level} ({per_view} bytes) exceeds the device's buffer limit ({max} bytes)"
                    )));
                }
                if fit >= all_views.len() {
                    (0..all_views.len()).collect()
                } else {
                    spread_views(all_views, fit)
                }
            }
        };
        if view_indices.is_empty() {
            return Err(Error::Material("no view to load".into()));
        }
        let format = if r.is_factorized(level) {
            TexelFormat::Factors
        } else {
            format
        };
        Self::load_level(r, level, view_indices, (w, h, fw, fh), format)
    }

    /// The factors of a factorized level for the loaded views, as [`TexelFormat::Factors`] lays
    /// them out.
    fn load_factors<S: ReadAt>(
        r: &Reader<S>,
        level: u64,
        view_indices: &[usize],
    ) -> Result<(Vec<u32>, FactorTexels), Error> {
        let f = r
            .factors(level)?
            .ok_or_else(|| Error::Material(format!("no factors at level {level}")))?;
        let c = f.channels.min(3);
        let mut words = Vec::new();
        for ch in 0..c {
            for k in 0..f.n {
                for &v in view_indices {
                    for l in 0..f.lights {
                        words.push(f.a(ch, k, v, l).to_bits());
                    }
                }
            }
        }
        let spatial_offset = words.len();
        for ch in 0..c {
            for k in 0..f.n {
                words.extend(f.s_plane(ch, k).iter().map(|x| x.to_bits()));
            }
        }
        // factor_visibility of every light (it does not depend on the view), four codes a word
        let visibility_offset = f.visibility.as_ref().map(|q| {
            let o = words.len();
            words.extend(q.chunks(4).map(|w| {
                w.iter()
                    .enumerate()
                    .fold(0u32, |acc, (i, &b)| acc | u32::from(b) << (8 * i))
            }));
            o
        });
        let mut components = [0u32; 3];
        for (ch, n) in components.iter_mut().enumerate().take(c) {
            *n = f.model.components[ch] as u32;
        }
        Ok((
            words,
            FactorTexels {
                n: f.n,
                components,
                ycocg: f.model.colour == fbtf::factor::FactorColour::YCoCg,
                srgb: f.model.transfer == fbtf::factor::FactorTransfer::Srgb,
                spatial_offset,
                visibility_offset,
            },
        ))
    }

    fn load_level<S: ReadAt>(
        r: &Reader<S>,
        level: u64,
        view_indices: Vec<usize>,
        (w, h, fw, fh): (usize, usize, usize, usize),
        format: TexelFormat,
    ) -> Result<Self, Error> {
        let meta = r.meta();
        let c = meta.samples.channels.len().max(1);
        let nl = meta.lights.len();
        // Stored or factorized: a factorized level is decoded here (annex FZ.2).
        let dtype = meta.samples.encoding.dtype();
        let n = fw * fh;
        let mut factors = FactorTexels::default();
        let mut reflectance = Vec::new();
        if format == TexelFormat::Factors {
            (reflectance, factors) = Self::load_factors(r, level, &view_indices)?;
        }
        let stored_views: &[usize] = if format == TexelFormat::Factors {
            &[]
        } else {
            reflectance.reserve(view_indices.len() * nl * n * format.words());
            &view_indices
        };
        for &v in stored_views {
            let bytes = r.read_reflectance_region(
                level,
                &[v as u64, 0, 0, 0, 0],
                &[1, nl as u64, fh as u64, fw as u64, c as u64],
            )?;
            let get = |k: usize| -> [f32; 3] {
                let ch = |i: usize| {
                    let i = i.min(c - 1) + k * c;
                    match dtype {
                        DType::U8 => f32::from(bytes[i]),
                        DType::F16 => f16::from_le_bytes([bytes[2 * i], bytes[2 * i + 1]]).to_f32(),
                        _ => f32::from_le_bytes([
                            bytes[4 * i],
                            bytes[4 * i + 1],
                            bytes[4 * i + 2],
                            bytes[4 * i + 3],
                        ]),
                    }
                };
                if c == 2 {
                    [ch(0), ch(1), 0.0]
                } else {
                    [ch(0), ch(1), ch(2)]
                }
            };
            for k in 0..nl * n {
                let s = get(k);
                match format {
                    TexelFormat::Srgb8 => {
                        reflectance.push(s[0] as u32 | (s[1] as u32) << 8 | (s[2] as u32) << 16)
                    }
                    TexelFormat::Half => {
                        let hb = |x: f32| u32::from(f16::from_f32(x).to_bits());
                        reflectance.push(hb(s[0]) | hb(s[1]) << 16);
                        reflectance.push(hb(s[2]));
                    }
                    TexelFormat::Factors => {}
                }
            }
        }
        let has_vdim = r.array(layers::VDIM_REF, level).is_some() && r.has_vdim_offsets(level);
        let (vdim_ref, vdim_offset) = if has_vdim {
            let rf = r.read_vdim_ref(level)?;
            let mut off = Vec::with_capacity(view_indices.len() * w * h * 2);
            for &v in &view_indices {
                off.extend(r.read_vdim_offset(v as u64, level)?);
            }
            (rf, off)
        } else {
            let mut rf = Vec::with_capacity(w * h * 2);
            for j in 0..h {
                for i in 0..w {
                    rf.push((i as f32 + 0.5) / w as f32);
                    rf.push((j as f32 + 0.5) / h as f32);
                }
            }
            (rf, vec![0.0; view_indices.len() * w * h * 2])
        };
        if vdim_ref.len() != w * h * 2 || vdim_offset.len() != view_indices.len() * w * h * 2 {
            return Err(Error::Material(
                "VDIM arrays do not match the reference size".into(),
            ));
        }
        let vdim_grid = match r.array(layers::VDIM_GRID, level) {
            Some(gid) => {
                let info = r.info(gid);
                let s = info.grid.shape().to_vec();
                if s.len() != 5 || s[2] as usize != h || s[3] as usize != w || s[4] != 3 || s[0] < 2
                {
                    return Err(Error::Material(format!("vdim_grid has shape {s:?}")));
                }
                let theta_max_deg = info
                    .spec
                    .attrs
                    .get("theta_max_deg")
                    .and_then(|v| v.as_f64())
                    .unwrap_or(80.0) as f32;
                let f = fbtf::to_f32(DType::F32, &r.read_array(gid)?);
                Some(VdimGridData {
                    n_theta: s[0] as usize,
                    n_phi: s[1] as usize,
                    theta_max_deg,
                    data: f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
                })
            }
            None => None,
        };
        let views: Vec<Direction> = view_indices
            .iter()
            .map(|&v| meta.views.directions[v])
            .collect();
        let lights = meta.lights.directions.clone();
        let mut m = Material {
            level,
            width: w,
            height: h,
            flat_width: fw,
            flat_height: fh,
            view_indices,
            view_mesh: DirectionMesh::new(&views),
            light_mesh: DirectionMesh::new(&lights),
            views,
            lights,
            channels: c,
            format,
            factors,
            reflectance,
            vdim_ref,
            vdim_offset,
            has_vdim,
            vdim_grid,
            appearance: Vec::new(),
            scheme: AppearanceScheme::default(),
            appearance_source: AppearanceSource::File,
        };
        match r.array(layers::APPEARANCE_Q, level) {
            Some(aid) => {
                let info = r.info(aid);
                let id = info
                    .spec
                    .attrs
                    .get("scheme")
                    .and_then(|v| v.as_str())
                    .ok_or_else(|| Error::Material("appearance_q has no scheme".into()))?;
                m.scheme = AppearanceScheme::from_id(id)?;
                let b = r.read_array(aid)?;
                m.appearance = b
                    .chunks_exact(4)
                    .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                if m.appearance.len() != n {
                    return Err(Error::Material(
                        "appearance_q does not match the flat size".into(),
                    ));
                }
            }
            None => {
                m.appearance = m.derive_appearance()?;
                m.appearance_source = AppearanceSource::Derived;
            }
        }
        Ok(m)
    }

    /// Linear RGB of sample `(v, l, a, b)` (loaded view index `v`), as the kernels decode it.
    #[inline]
    pub fn sample(&self, v: usize, l: usize, a: usize, b: usize) -> [f32; 3] {
        let t = ((v * self.lights.len() + l) * self.flat_height + b) * self.flat_width + a;
        match self.format {
            TexelFormat::Srgb8 => {
                let w = self.reflectance[t];
                let lut = srgb8_table();
                [
                    lut[(w & 255) as usize],
                    lut[(w >> 8 & 255) as usize],
                    lut[(w >> 16 & 255) as usize],
                ]
            }
            TexelFormat::Half => {
                let (w0, w1) = (self.reflectance[2 * t], self.reflectance[2 * t + 1]);
                let h = |x: u32| f16::from_bits(x as u16).to_f32();
                [h(w0 & 0xFFFF), h(w0 >> 16), h(w1 & 0xFFFF)]
            }
            TexelFormat::Factors => self.factor_sample(v, l, a, b),
        }
    }

    /// Annex FZ.2 for one sample, in the kernel's order: per channel the sum over its
    /// components in increasing order, then YCoCg to RGB, then the share of light `l` reaching
    /// texel `(a, b)` (FZ.2.2a), then the transfer to linear. One channel is shown as grey.
    fn factor_sample(&self, v: usize, l: usize, a: usize, b: usize) -> [f32; 3] {
        let f = &self.factors;
        let (nv, nl) = (self.views.len(), self.lights.len());
        let (fw, fh) = (self.flat_width, self.flat_height);
        let c = self.channels.min(3);
        let mut y = [0f32; 3];
        for (ch, yc) in y.iter_mut().enumerate().take(c) {
            for k in 0..f.components[ch] as usize {
                let ai = ((ch * f.n + k) * nv + v) * nl + l;
                let si = f.spatial_offset + ((ch * f.n + k) * fh + b) * fw + a;
                *yc += f32::from_bits(self.reflectance[ai]) * f32::from_bits(self.reflectance[si]);
            }
        }
        self.factor_decode(y, self.factor_share(l, a, b))
    }

    /// The share `q / 255` of light `l` reaching flat texel `(a, b)` of a factorized level
    /// (annex FZ.1.7, [`fbtf::factor::visibility_share`]), read from the packed codes as the
    /// kernels read them; 1 where the level has no `factor_visibility`.
    #[inline]
    pub fn factor_share(&self, l: usize, a: usize, b: usize) -> f32 {
        match self.factors.visibility_offset {
            Some(o) => {
                let i = (l * self.flat_height + b) * self.flat_width + a;
                let code = (self.reflectance[o + i / 4] >> (8 * (i % 4))) & 255;
                fbtf::factor::visibility_share(code as u8)
            }
            None => 1.0,
        }
    }

    /// Decorrelated channels to linear RGB (annex FZ.2.2–2.3; one channel as grey), the stored
    /// channels multiplied by `share` before the transfer where the level has
    /// `factor_visibility` (FZ.2.2a; `share` is ignored where it has none).
    pub fn factor_decode(&self, y: [f32; 3], share: f32) -> [f32; 3] {
        let f = &self.factors;
        let c = self.channels.min(3);
        let mut x = if f.ycocg && c == 3 {
            [y[0] + y[1] - y[2], y[0] + y[2], y[0] - y[1] - y[2]]
        } else if c == 1 {
            [y[0]; 3]
        } else {
            y
        };
        if f.visibility_offset.is_some() {
            x = x.map(|e| e * share);
        }
        x.map(|e| {
            if f.srgb {
                // the one sRGB transfer (annex FZ.2.3 clamps first)
                fbtf::colour::srgb_to_linear_f32(if e > 0.0 { e.min(1.0) } else { 0.0 })
            } else {
                e.max(0.0)
            }
        })
    }

    /// Normal and albedo per flat texel by least squares over the lights of the view nearest the
    /// zenith, quantized to words of the default scheme.
    fn derive_appearance(&self) -> Result<Vec<u32>, Error> {
        use rayon::prelude::*;
        let v0 = (0..self.views.len())
            .min_by(|&a, &b| self.views[a].theta.total_cmp(&self.views[b].theta))
            .unwrap_or(0);
        let ls: Vec<(usize, [f64; 3])> = self
            .lights
            .iter()
            .enumerate()
            .filter(|(_, d)| d.theta <= 60.0)
            .map(|(k, d)| (k, d.to_vector()))
            .collect();
        let scheme = AppearanceScheme::default();
        let fw = self.flat_width;
        (0..fw * self.flat_height)
            .into_par_iter()
            .map(|t| {
                let (a, b) = (t % fw, t / fw);
                let samples: Vec<([f32; 3], [f64; 3])> = ls
                    .iter()
                    .map(|&(l, d)| (self.sample(v0, l, a, b), d))
                    .collect();
                let normal = solve_normal(&samples);
                let mut albedo = [0.0f64; 3];
                let mut den = 0.0f64;
                for (s, d) in &samples {
                    let c = (normal[0] * d[0] + normal[1] * d[1] + normal[2] * d[2]).max(0.0);
                    den += c * c;
                    for k in 0..3 {
                        albedo[k] += f64::from(s[k]) * c;
                    }
                }
                let rgb = albedo.map(|x| {
                    let lin = if den > 0.0 { x / den } else { 0.0 };
                    linear_to_srgb8(lin)
                });
                let n = [normal[0] as f32, normal[1] as f32, normal[2] as f32];
                scheme.encode_rgb8(n, rgb).map_err(Error::from)
            })
            .collect()
    }
}

/// Least-squares `g` of `I(l) ≈ g · l` on luminance, normalized; `+z` if degenerate.
fn solve_normal(samples: &[([f32; 3], [f64; 3])]) -> [f64; 3] {
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for (s, d) in samples {
        let y = 0.2126 * f64::from(s[0]) + 0.7152 * f64::from(s[1]) + 0.0722 * f64::from(s[2]);
        for r in 0..3 {
            atb[r] += d[r] * y;
            for c in 0..3 {
                ata[r][c] += d[r] * d[c];
            }
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&ata);
    if d.abs() < 1e-12 {
        return [0.0, 0.0, 1.0];
    }
    let mut g = [0.0f64; 3];
    for (k, gk) in g.iter_mut().enumerate() {
        let mut m = ata;
        for r in 0..3 {
            m[r][k] = atb[r];
        }
        *gk = det(&m) / d;
    }
    let len = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if len < 1e-9 || g[2] <= 0.0 {
        [0.0, 0.0, 1.0]
    } else {
        g.map(|x| x / len)
    }
}
