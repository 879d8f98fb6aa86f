//! Bonn University's UBO2014 binary BTF files (`.btf`): DFMF, FMF, PVF and BDI, read lazily.
//!
//! [`UboBtf::open`] reads and checks the headers only (signature, meta block, direction sampling,
//! sizes, rotations, the variant's own header) and records where each factor matrix or chunk
//! lies; every count, size and offset is checked against [`Limits`] and the file's length before
//! anything is allocated, and errors name the field and its byte offset. The data is then read on
//! demand with positioned reads: one (view, light) image ([`UboBtf::read_image`]), one whole
//! view ([`UboBtf::read_view`], a blocked matrix product), or one texel's ABRDF
//! ([`UboBtf::read_abrdf`]). Values come back decoded as btflib decodes them: colour model
//! undone, dynamic-range reduction undone, the cosine of the light's polar angle divided out when
//! the file says it is in the data.
//!
//! The layouts, field by field, and every choice where the existing readers disagree, are in
//! `docs/ubo2014.md`; the sections cited here (§n) are that document's.
//!
//! Conventions of the values returned: texel order as everywhere in fbtf (row `j = 0` is the
//! bottom row of the image, spec §2.3; the file stores its top row first, so `j = H − 1 − y`),
//! channels interleaved, views and lights in file order, directions in degrees (θ, φ) with
//! φ in `[0, 360)`, rounded to 1e-4° (the file stores `f32` radians).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use fbtf::{Direction, FileSource, Limits, ReadAt};
use serde::Serialize;

mod colour;
mod parse;

use colour::undecorrelate_all;
pub use colour::{ColorModel, ColorTransform, DRR_EPS, lab_to_srgb, undecorrelate};
use parse::{Cursor, c_string};

/// Reads exactly `buf.len()` bytes at `offset`.
pub(crate) fn read_at(src: &dyn ReadAt, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    src.read_exact_at(offset, buf)
}

/// Most channels a file may name (spectral files have tens).
pub const MAX_CHANNELS: u64 = 1024;
/// Most rotations (local frames) a file may list.
pub const MAX_ROTATIONS: u64 = 1 << 24;

/// Why a `.btf` file could not be read. Each names the field and the byte offset.
#[derive(Debug, thiserror::Error)]
pub enum UboError {
    /// The file system refused.
    #[error("{what} at byte {offset}: {source}")]
    Io {
        /// What was being read.
        what: String,
        /// Where.
        offset: u64,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file ends before a field does.
    #[error("{field} at byte {offset}: needs {needed} bytes, the file ends at byte {len}")]
    Truncated {
        /// The field.
        field: String,
        /// Its offset.
        offset: u64,
        /// Bytes it needs.
        needed: u64,
        /// The file's length.
        len: u64,
    },
    /// A count or size is larger than the reader's limit.
    #[error("{what} at byte {offset}: {found} is over the limit of {max}")]
    Limit {
        /// The field or the allocation.
        what: String,
        /// Where the field is.
        offset: u64,
        /// The value found.
        found: u64,
        /// The limit.
        max: u64,
    },
    /// A field holds a value the format does not allow, or one inconsistent with another field.
    #[error("{field} at byte {offset}: {message}")]
    Invalid {
        /// The field.
        field: String,
        /// Its offset.
        offset: u64,
        /// What was found and what was expected.
        message: String,
    },
    /// A request outside the file's views, lights or texels.
    #[error("{0}")]
    Request(String),
}

fn invalid(field: impl Into<String>, offset: u64, message: impl Into<String>) -> UboError {
    UboError::Invalid {
        field: field.into(),
        offset,
        message: message.into(),
    }
}

/// The seven signatures btflib knows (§1). A file is identified by the longest one its first
/// bytes start with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Signature {
    /// `!DFMF08FCR`: decorrelated full matrix factorization, one SVD per colour channel.
    #[serde(rename = "!DFMF08FCR")]
    Dfmf08Fcr,
    /// `!FMF12FCER`: full matrix factorization with its extra header (DRR, height map).
    #[serde(rename = "!FMF12FCER")]
    Fmf12Fcer,
    /// `!FMF06FCR`: full matrix factorization with rotations.
    #[serde(rename = "!FMF06FCR")]
    Fmf06Fcr,
    /// `!FMF06FC`: full matrix factorization.
    #[serde(rename = "!FMF06FC")]
    Fmf06Fc,
    /// `!PVF06FCR`: per-view factorization with rotations.
    #[serde(rename = "!PVF06FCR")]
    Pvf06Fcr,
    /// `!PVF06FC`: per-view factorization.
    #[serde(rename = "!PVF06FC")]
    Pvf06Fc,
    /// `!BDIF06R2!`: uncompressed bidirectional images, ABRDFs in chunks of scan lines.
    #[serde(rename = "!BDIF06R2!")]
    Bdif06R2,
}

impl Signature {
    /// Every signature.
    pub const ALL: [Signature; 7] = [
        Signature::Dfmf08Fcr,
        Signature::Fmf12Fcer,
        Signature::Fmf06Fcr,
        Signature::Fmf06Fc,
        Signature::Pvf06Fcr,
        Signature::Pvf06Fc,
        Signature::Bdif06R2,
    ];

    /// The signature's bytes.
    pub fn text(self) -> &'static str {
        match self {
            Signature::Dfmf08Fcr => "!DFMF08FCR",
            Signature::Fmf12Fcer => "!FMF12FCER",
            Signature::Fmf06Fcr => "!FMF06FCR",
            Signature::Fmf06Fc => "!FMF06FC",
            Signature::Pvf06Fcr => "!PVF06FCR",
            Signature::Pvf06Fc => "!PVF06FC",
            Signature::Bdif06R2 => "!BDIF06R2!",
        }
    }

    /// The longest signature `head` starts with.
    pub fn identify(head: &[u8]) -> Option<Signature> {
        Signature::ALL
            .into_iter()
            .filter(|s| head.starts_with(s.text().as_bytes()))
            .max_by_key(|s| s.text().len())
    }

    /// The variant: `DFMF`, `FMF`, `PVF` or `BDI`.
    pub fn format(self) -> &'static str {
        match self {
            Signature::Dfmf08Fcr => "DFMF",
            Signature::Fmf12Fcer | Signature::Fmf06Fcr | Signature::Fmf06Fc => "FMF",
            Signature::Pvf06Fcr | Signature::Pvf06Fc => "PVF",
            Signature::Bdif06R2 => "BDI",
        }
    }

    /// Whether the common header ends with a rotation list (signatures ending in `R`, §3).
    fn has_rotations(self) -> bool {
        !matches!(self, Signature::Fmf06Fc | Signature::Pvf06Fc)
    }
}

/// The meta block (§2).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct UboMeta {
    /// `struct_size`: bytes of the whole block, itself included.
    pub struct_size: u32,
    /// `version` (1 to 4; 0 for legacy PVF files, which have no block).
    pub version: u32,
    /// `measurement_setup` (80 bytes, NUL padded).
    pub measurement_setup: String,
    /// `image_sensor` (80 bytes).
    pub image_sensor: String,
    /// `light_source` (80 bytes).
    pub light_source: String,
    /// `ppmm`: pixels per millimetre.
    pub ppmm: f32,
    /// `rgb_scale_factor` (reported, not applied, as by btflib).
    pub rgb_scale_factor: [f32; 3],
    /// `cosine_flag` (version > 1): the data holds reflectance × cos θ_light.
    pub cosine_flag: bool,
    /// The measurement XML (version > 2), as text.
    pub xml: String,
    /// Channel names (version > 3; `R`, `G`, `B` before).
    pub channel_names: Vec<String>,
}

impl Default for UboMeta {
    fn default() -> Self {
        UboMeta {
            struct_size: 0,
            version: 0,
            measurement_setup: String::new(),
            image_sensor: String::new(),
            light_source: String::new(),
            ppmm: 1.0,
            rgb_scale_factor: [1.0; 3],
            cosine_flag: false,
            xml: String::new(),
            channel_names: vec!["R".into(), "G".into(), "B".into()],
        }
    }
}

/// Size of a stored scalar (`scalar_size`, §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Scalar {
    /// 2: IEEE half.
    Half,
    /// 4: IEEE single.
    Single,
    /// 8: IEEE double.
    Double,
}

impl Scalar {
    fn from_code(c: u8) -> Option<Self> {
        match c {
            2 => Some(Scalar::Half),
            4 => Some(Scalar::Single),
            8 => Some(Scalar::Double),
            _ => None,
        }
    }

    /// Bytes per value.
    pub fn size(self) -> u64 {
        match self {
            Scalar::Half => 2,
            Scalar::Single => 4,
            Scalar::Double => 8,
        }
    }

    /// Values of `bytes` (little-endian) into `out` (`bytes.len() / size` values).
    fn decode_into(self, bytes: &[u8], out: &mut [f32]) {
        match self {
            Scalar::Half => decode_halves(bytes, out),
            Scalar::Single => {
                for (d, b) in out.iter_mut().zip(bytes.chunks_exact(4)) {
                    *d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
            Scalar::Double => {
                for (d, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
                    *d =
                        f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32;
                }
            }
        }
    }

    /// Values of `bytes` appended to `out` ([`Scalar::decode_into`]).
    fn decode(self, bytes: &[u8], out: &mut Vec<f32>) {
        let start = out.len();
        out.resize(start + bytes.len() / self.size() as usize, 0.0);
        self.decode_into(bytes, &mut out[start..]);
    }
}

/// Little-endian halves to `f32`, through `half`'s slice conversion (F16C where the processor
/// has it) in blocks of 256 values.
fn decode_halves(bytes: &[u8], out: &mut [f32]) {
    use half::slice::HalfFloatSliceExt;
    let mut buf = [half::f16::ZERO; 256];
    for (src, dst) in bytes.chunks(512).zip(out.chunks_mut(256)) {
        let n = dst.len();
        for (h, b) in buf[..n].iter_mut().zip(src.chunks_exact(2)) {
            *h = half::f16::from_bits(u16::from_le_bytes([b[0], b[1]]));
        }
        buf[..n].convert_to_f32_slice(dst);
    }
}

/// FMF12's height map (§7.2), as stored: `width × height` halves, top row first.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HeightMap {
    /// Texels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Byte offset of the first value.
    pub offset: u64,
    /// The values, texel order (row `j = 0` at the bottom), in the file's units.
    #[serde(skip)]
    pub values: Vec<f32>,
}

/// What [`UboBtf::open`] found: everything but the data.
#[derive(Clone, Debug, Serialize)]
pub struct UboInfo {
    /// The signature.
    pub signature: Signature,
    /// `DFMF`, `FMF`, `PVF` or `BDI`.
    pub format: &'static str,
    /// The meta block (defaults for legacy PVF files).
    pub meta: UboMeta,
    /// View directions, file order.
    pub views: Vec<Direction>,
    /// Each view's light directions, file order.
    pub lights: Vec<Vec<Direction>>,
    /// View angles as stored (θ, φ in radians).
    #[serde(skip)]
    pub view_radians: Vec<[f32; 2]>,
    /// Light angles as stored, per view.
    #[serde(skip)]
    pub light_radians: Vec<Vec<[f32; 2]>>,
    /// Texels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Channels (the meta block's count, 3 before version 4).
    pub channels: usize,
    /// Rotations of the local frames (3×3 each, as stored).
    pub rotations: Vec<[f32; 9]>,
    /// The colour model (DFMF; `Rgb` for the other variants).
    pub color_model: ColorModel,
    /// The PCA model's mean and matrix (DFMF).
    pub color_transform: ColorTransform,
    /// `dynamic_range_reduction_method` (FMF12; 0 = none).
    pub dynamic_range_reduction: u32,
    /// Components: per channel (DFMF), one (FMF), per view (PVF), none (BDI).
    pub components: Vec<usize>,
    /// Whether the factor matrices have the angular index on the rows of `U` (btflib's first
    /// orientation; the other stacks images column-wise). `None` for BDI.
    pub angular_rows: Option<bool>,
    /// Scalar sizes in bytes, per factor block (BDI: 2).
    pub scalar_sizes: Vec<u64>,
    /// FMF12's height map, if any.
    pub height_map: Option<HeightMap>,
    /// PVF without a meta block (the legacy magic number 301074).
    pub legacy_pvf: bool,
    /// BDI: `scan_lines_per_chunk`.
    pub bdi_scan_lines: Option<u32>,
    /// BDI: the `compression` byte (0 dense, 2 sparse).
    pub bdi_compression: Option<u8>,
    /// BDI: stored ABRDFs (texels whose mask byte is not 0, or all).
    pub bdi_stored: Option<usize>,
    /// Bytes after the last field (ignored, as by btflib).
    pub trailing_bytes: u64,
}

impl UboInfo {
    /// Total (view, light) pairs.
    pub fn pairs(&self) -> usize {
        self.lights.iter().map(Vec::len).sum()
    }

    /// Whether every view has the same light set (same angles, same order).
    pub fn uniform_lights(&self) -> bool {
        self.light_radians.windows(2).all(|w| w[0] == w[1])
    }
}

/// A factor matrix in the file: `rows × k` scalars, row-major.
#[derive(Clone, Debug)]
struct Mat {
    name: String,
    offset: u64,
    rows: u64,
    k: u64,
    scalar: Scalar,
}

/// Rows of a matrix for index `i`: `i·stride + off`.
#[derive(Clone, Copy, Debug)]
struct RowMap {
    stride: u64,
    off: u64,
}

#[derive(Debug)]
struct Pair {
    u: Mat,
    sxv: Mat,
}

#[derive(Debug)]
struct PvfSlot {
    mean: Mat,
    cs: Mat,
    ws: Mat,
}

#[derive(Debug)]
enum Body {
    Dfmf(Vec<Pair>),
    Fmf(Pair),
    Pvf(Vec<PvfSlot>),
    Bdi {
        chunk_begin: u64,
        per_chunk: u64,
        /// Bytes from one chunk to the next (a full chunk and its size field).
        chunk_stride: u64,
        /// Storage index of each texel (file order `y·W + x`), `u32::MAX` if not stored.
        storage: Vec<u32>,
    },
}

/// A spatial factor matrix kept by the factor cache, whole, in file order: halves as halves
/// (the file's own size), single and double as `f32`.
enum Kept {
    Half(Vec<half::f16>),
    Float(Vec<f32>),
}

impl Kept {
    fn bytes(&self) -> u64 {
        match self {
            Kept::Half(v) => v.len() as u64 * 2,
            Kept::Float(v) => v.len() as u64 * 4,
        }
    }

    fn len(&self) -> usize {
        match self {
            Kept::Half(v) => v.len(),
            Kept::Float(v) => v.len(),
        }
    }

    /// Values `start..start + out.len()` as `f32`.
    fn decode_into(&self, start: usize, out: &mut [f32]) {
        use half::slice::HalfFloatSliceExt;
        match self {
            Kept::Half(v) => v[start..start + out.len()].convert_to_f32_slice(out),
            Kept::Float(v) => out.copy_from_slice(&v[start..start + out.len()]),
        }
    }
}

/// An open `.btf` file.
pub struct UboBtf {
    file: Box<dyn ReadAt>,
    path: PathBuf,
    limits: Limits,
    /// What the headers say.
    pub info: UboInfo,
    /// First (view, light) index of each view: `light_offset[v] + l` (§4).
    light_offset: Vec<u64>,
    body: Body,
    /// Factor matrices decoded whole, by offset.
    cache: Mutex<Vec<(u64, Arc<Vec<f32>>)>>,
    /// Spatial factor matrices kept whole, in file order ([`UboBtf::spatial`]), by offset.
    spatial: Mutex<Vec<(u64, Arc<Kept>)>>,
    /// Whether decoded factors are kept ([`UboBtf::set_factor_cache`]).
    keep_factors: AtomicBool,
}

/// Rows of a factor matrix: decoded for one request, or a range of a cached whole matrix.
enum Rows {
    Owned(Vec<f32>),
    Shared(Arc<Vec<f32>>, usize, usize),
}

impl std::ops::Deref for Rows {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        match self {
            Rows::Owned(v) => v,
            Rows::Shared(a, s, e) => &a[*s..*e],
        }
    }
}

/// Up to this many images, [`UboBtf::images_into`] multiplies along the row itself; above, the
/// blocked product of faer.
const SMALL_PRODUCT: usize = 4;

/// Which texels a decode covers.
#[derive(Clone, Copy)]
enum Sel {
    All,
    One(u64),
}

fn check_dim(found: u64, limits: &Limits, what: &str, offset: u64) -> Result<u64, UboError> {
    if found > limits.max_dimension {
        return Err(UboError::Limit {
            what: what.into(),
            offset,
            found,
            max: limits.max_dimension,
        });
    }
    Ok(found)
}

fn mul(a: u64, b: u64, what: &str, offset: u64) -> Result<u64, UboError> {
    a.checked_mul(b).ok_or_else(|| UboError::Limit {
        what: what.into(),
        offset,
        found: u64::MAX,
        max: u64::MAX,
    })
}

/// Rounds radians to degrees on a 1e-4° grid.
fn degrees(r: f32) -> f64 {
    (f64::from(r).to_degrees() * 1e4).round() / 1e4
}

fn direction(a: [f32; 2]) -> Direction {
    let phi = degrees(a[1]).rem_euclid(360.0);
    Direction::new(degrees(a[0]), if phi >= 360.0 { 0.0 } else { phi })
}

/// Reads a factor matrix's position and skips it.
fn mat(cur: &mut Cursor, name: String, rows: u64, k: u64, scalar: Scalar) -> Result<Mat, UboError> {
    let bytes = mul(mul(rows, k, &name, cur.pos)?, scalar.size(), &name, cur.pos)?;
    let offset = cur.pos;
    cur.skip(bytes, &name)?;
    Ok(Mat {
        name,
        offset,
        rows,
        k,
        scalar,
    })
}

struct Common {
    meta: UboMeta,
    view_radians: Vec<[f32; 2]>,
    light_radians: Vec<Vec<[f32; 2]>>,
    width: u64,
    height: u64,
}

fn read_meta(cur: &mut Cursor, limits: &Limits) -> Result<UboMeta, UboError> {
    let start = cur.pos;
    let struct_size = cur.u32("meta struct_size")?;
    let version = cur.u32("meta version")?;
    let mut text =
        |name: &str| -> Result<String, UboError> { Ok(c_string(&cur.bytes(80, 80, name)?)) };
    let measurement_setup = text("meta measurement_setup")?;
    let image_sensor = text("meta image_sensor")?;
    let light_source = text("meta light_source")?;
    let ppmm = cur.f32("meta ppmm")?;
    let rgb_scale_factor = [
        cur.f32("meta rgb_scale_factor")?,
        cur.f32("meta rgb_scale_factor")?,
        cur.f32("meta rgb_scale_factor")?,
    ];
    let mut meta = UboMeta {
        struct_size,
        version,
        measurement_setup,
        image_sensor,
        light_source,
        ppmm,
        rgb_scale_factor,
        ..UboMeta::default()
    };
    if version > 4 {
        return Err(invalid(
            "meta version",
            start + 4,
            format!("version {version}: versions 1 to 4 are known"),
        ));
    }
    if version > 1 {
        let at = cur.pos;
        meta.cosine_flag = match cur.u32("meta cosine_flag")? {
            0 => false,
            1 => true,
            other => {
                return Err(invalid(
                    "meta cosine_flag",
                    at,
                    format!("{other}: expected 0 or 1"),
                ));
            }
        };
    }
    if version > 2 {
        let at = cur.pos;
        let n = u64::from(cur.u32("meta xml_size")?);
        let xml = cur
            .bytes(n, limits.max_metadata_bytes, "meta xml")
            .map_err(|e| match e {
                UboError::Limit { found, max, .. } => UboError::Limit {
                    what: "meta xml_size".into(),
                    offset: at,
                    found,
                    max,
                },
                e => e,
            })?;
        meta.xml = String::from_utf8_lossy(&xml).into_owned();
    }
    if version > 3 {
        let at = cur.pos;
        let n = u64::from(cur.u32("meta num_channels")?);
        if n == 0 || n > MAX_CHANNELS {
            return Err(invalid(
                "meta num_channels",
                at,
                format!("{n}: expected 1 to {MAX_CHANNELS}"),
            ));
        }
        // each name needs its 4-byte length at least
        cur.need(4 * n, "meta channel names")?;
        meta.channel_names = (0..n)
            .map(|c| {
                let len = u64::from(cur.u32(&format!("meta channel {c} name length"))?);
                Ok(String::from_utf8_lossy(&cur.bytes(
                    len,
                    limits.max_metadata_bytes,
                    &format!("meta channel {c} name"),
                )?)
                .into_owned())
            })
            .collect::<Result<_, UboError>>()?;
    }
    let read = cur.pos - start;
    if read != u64::from(struct_size) {
        return Err(invalid(
            "meta struct_size",
            start,
            format!("{struct_size}, but the block of version {version} as read is {read} bytes"),
        ));
    }
    Ok(meta)
}

type Sampling = (Vec<[f32; 2]>, Vec<Vec<[f32; 2]>>);

fn read_sampling(cur: &mut Cursor, limits: &Limits) -> Result<Sampling, UboError> {
    let at = cur.pos;
    let nv = check_dim(u64::from(cur.u32("num_views")?), limits, "num_views", at)?;
    if nv == 0 {
        return Err(invalid("num_views", at, "0: a BTF has at least one view"));
    }
    // each view needs 12 bytes at least: bound the allocation by the file
    cur.need(mul(nv, 12, "num_views", at)?, "view directions")?;
    let mut views = Vec::with_capacity(nv as usize);
    let mut lights = Vec::with_capacity(nv as usize);
    for v in 0..nv {
        let th = cur.f32(&format!("view {v} theta"))?;
        let ph = cur.f32(&format!("view {v} phi"))?;
        views.push([th, ph]);
        let lat = cur.pos;
        let field = format!("view {v} num_lights");
        let nl = check_dim(u64::from(cur.u32(&field)?), limits, &field, lat)?;
        if nl == 0 {
            return Err(invalid(field, lat, "0: a view has at least one light"));
        }
        cur.need(nl * 8, &format!("view {v} light directions"))?;
        let mut ls = Vec::with_capacity(nl as usize);
        for _ in 0..nl {
            let t = cur.f32("light theta")?;
            let p = cur.f32("light phi")?;
            ls.push([t, p]);
        }
        lights.push(ls);
    }
    for (v, a) in views.iter().enumerate() {
        if !a[0].is_finite() || !a[1].is_finite() {
            return Err(invalid(
                format!("view {v} direction"),
                at,
                "angles must be finite",
            ));
        }
    }
    for (v, ls) in lights.iter().enumerate() {
        if ls.iter().any(|a| !a[0].is_finite() || !a[1].is_finite()) {
            return Err(invalid(
                format!("view {v} light directions"),
                at,
                "angles must be finite",
            ));
        }
    }
    Ok((views, lights))
}

fn read_size(cur: &mut Cursor, limits: &Limits) -> Result<(u64, u64), UboError> {
    let at = cur.pos;
    let w = check_dim(u64::from(cur.u32("width")?), limits, "width", at)?;
    let h = check_dim(u64::from(cur.u32("height")?), limits, "height", at + 4)?;
    if w == 0 || h == 0 {
        return Err(invalid(
            "width, height",
            at,
            format!("{w}×{h}: both must be positive"),
        ));
    }
    Ok((w, h))
}

fn read_rotations(cur: &mut Cursor, limits: &Limits) -> Result<Vec<[f32; 9]>, UboError> {
    let at = cur.pos;
    let n = u64::from(cur.u32("num_rotations")?);
    if n > MAX_ROTATIONS {
        return Err(UboError::Limit {
            what: "num_rotations".into(),
            offset: at,
            found: n,
            max: MAX_ROTATIONS,
        });
    }
    let bytes = n * 36;
    if bytes > limits.max_alloc_bytes {
        return Err(UboError::Limit {
            what: "num_rotations".into(),
            offset: at,
            found: n,
            max: limits.max_alloc_bytes / 36,
        });
    }
    cur.need(bytes, "rotations")?;
    (0..n)
        .map(|_| {
            let mut r = [0.0f32; 9];
            for x in &mut r {
                *x = cur.f32("rotations")?;
            }
            Ok(r)
        })
        .collect()
}

fn read_common(
    cur: &mut Cursor,
    sig: Signature,
    limits: &Limits,
) -> Result<(Common, Vec<[f32; 9]>), UboError> {
    let meta = read_meta(cur, limits)?;
    let (view_radians, light_radians) = read_sampling(cur, limits)?;
    let (width, height) = read_size(cur, limits)?;
    let rotations = if sig.has_rotations() {
        read_rotations(cur, limits)?
    } else {
        Vec::new()
    };
    Ok((
        Common {
            meta,
            view_radians,
            light_radians,
            width,
            height,
        },
        rotations,
    ))
}

fn scalar(cur: &mut Cursor, field: &str) -> Result<Scalar, UboError> {
    let at = cur.pos;
    let c = cur.u8(field)?;
    Scalar::from_code(c).ok_or_else(|| {
        invalid(
            field,
            at,
            format!("{c}: expected 2 (half), 4 (single) or 8 (double)"),
        )
    })
}

fn components(cur: &mut Cursor, field: &str, limits: &Limits) -> Result<u64, UboError> {
    let at = cur.pos;
    let k = check_dim(u64::from(cur.u32(field)?), limits, field, at)?;
    if k == 0 {
        return Err(invalid(field, at, "0: at least one component"));
    }
    Ok(k)
}

impl std::fmt::Debug for UboBtf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UboBtf")
            .field("path", &self.path)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

impl UboBtf {
    /// Opens a `.btf` file and reads its headers under the default [`Limits`].
    pub fn open(path: &Path) -> Result<Self, UboError> {
        Self::open_with(path, Limits::default())
    }

    /// Opens a `.btf` file under `limits`: headers only, every size checked (see the module).
    pub fn open_with(path: &Path, limits: Limits) -> Result<Self, UboError> {
        let file = FileSource::open(path).map_err(|source| UboError::Io {
            what: path.display().to_string(),
            offset: 0,
            source,
        })?;
        Self::from_source(Box::new(file), path, limits)
    }

    /// Reads the headers of a `.btf` held by any [`ReadAt`] source (`path` only names it).
    pub fn from_source(
        file: Box<dyn ReadAt>,
        path: &Path,
        limits: Limits,
    ) -> Result<Self, UboError> {
        let len = file.size();
        let mut cur = Cursor::new(file.as_ref(), len, 0);
        let head_len = len.min(10);
        let head = cur.bytes(head_len, 10, "signature")?;
        let sig = Signature::identify(&head).ok_or_else(|| {
            invalid(
                "signature",
                0,
                format!(
                    "{:?}: not one of btflib's UBO signatures (!DFMF08FCR, !FMF12FCER, !FMF06FCR, !FMF06FC, !PVF06FCR, !PVF06FC, !BDIF06R2!)",
                    String::from_utf8_lossy(&head)
                ),
            )
        })?;
        cur.pos = sig.text().len() as u64;
        let mut info = UboInfo {
            signature: sig,
            format: sig.format(),
            meta: UboMeta::default(),
            views: Vec::new(),
            lights: Vec::new(),
            view_radians: Vec::new(),
            light_radians: Vec::new(),
            width: 0,
            height: 0,
            channels: 3,
            rotations: Vec::new(),
            color_model: ColorModel::Rgb,
            color_transform: ColorTransform {
                mean: [0.0; 3],
                matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            },
            dynamic_range_reduction: 0,
            components: Vec::new(),
            angular_rows: None,
            scalar_sizes: Vec::new(),
            height_map: None,
            legacy_pvf: false,
            bdi_scan_lines: None,
            bdi_compression: None,
            bdi_stored: None,
            trailing_bytes: 0,
        };
        let body = match sig {
            Signature::Dfmf08Fcr => Self::parse_dfmf(&mut cur, &mut info, &limits)?,
            Signature::Fmf12Fcer | Signature::Fmf06Fcr | Signature::Fmf06Fc => {
                Self::parse_fmf(&mut cur, &mut info, &limits)?
            }
            Signature::Pvf06Fcr | Signature::Pvf06Fc => {
                Self::parse_pvf(&mut cur, &mut info, &limits)?
            }
            Signature::Bdif06R2 => Self::parse_bdi(&mut cur, &mut info, &limits)?,
        };
        info.trailing_bytes = len - cur.pos;
        info.views = info.view_radians.iter().map(|&a| direction(a)).collect();
        info.lights = info
            .light_radians
            .iter()
            .map(|ls| ls.iter().map(|&a| direction(a)).collect())
            .collect();
        let mut light_offset = Vec::with_capacity(info.lights.len());
        let mut acc = 0u64;
        for ls in &info.lights {
            light_offset.push(acc);
            acc += ls.len() as u64;
        }
        Ok(UboBtf {
            file,
            path: path.to_path_buf(),
            limits,
            info,
            light_offset,
            body,
            cache: Mutex::new(Vec::new()),
            spatial: Mutex::new(Vec::new()),
            keep_factors: AtomicBool::new(true),
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn set_common(info: &mut UboInfo, c: Common) {
        info.channels = c.meta.channel_names.len();
        info.meta = c.meta;
        info.view_radians = c.view_radians;
        info.light_radians = c.light_radians;
        info.width = c.width as usize;
        info.height = c.height as usize;
    }

    fn pairs_of(info: &UboInfo) -> u64 {
        info.light_radians.iter().map(|l| l.len() as u64).sum()
    }

    fn parse_dfmf(cur: &mut Cursor, info: &mut UboInfo, limits: &Limits) -> Result<Body, UboError> {
        let (c, rot) = read_common(cur, info.signature, limits)?;
        Self::set_common(info, c);
        info.rotations = rot;
        let _k_max = components(cur, "num_components", limits)?;
        let at = cur.pos;
        let code = cur.i32("color_model")?;
        let model = ColorModel::from_code(code).ok_or_else(|| {
            invalid(
                "color_model",
                at,
                format!("{code}: btflib defines 0 to 6 and 9 to 12"),
            )
        })?;
        if model.needs_three() && info.channels != 3 {
            return Err(invalid(
                "color_model",
                at,
                format!(
                    "{} needs 3 channels, the meta block names {}",
                    model.name(),
                    info.channels
                ),
            ));
        }
        info.color_model = model;
        let mut mean = [0.0f32; 3];
        for m in &mut mean {
            *m = cur.f32("color_mean")?;
        }
        let mut matrix = [0.0f32; 9];
        for m in &mut matrix {
            *m = cur.f32("color_transformation_matrix")?;
        }
        info.color_transform = ColorTransform { mean, matrix };
        let (w, h) = (info.width as u64, info.height as u64);
        let texels = w * h;
        let pairs = Self::pairs_of(info);
        let mut channels = Vec::new();
        let mut angular = None;
        for ch in 0..info.channels {
            let s = scalar(cur, &format!("channel {ch} scalar_size"))?;
            let k = components(cur, &format!("channel {ch} num_components"), limits)?;
            let at = cur.pos;
            let rows = u64::from(cur.u32(&format!("channel {ch} num_rows"))?);
            let cols = u64::from(cur.u32(&format!("channel {ch} num_cols"))?);
            let u_angular = if rows == pairs && cols == texels {
                true
            } else if rows == texels && cols == pairs {
                false
            } else {
                return Err(invalid(
                    format!("channel {ch} num_rows, num_cols"),
                    at,
                    format!(
                        "{rows}×{cols}: expected {pairs}×{texels} (lights·views × texels) or {texels}×{pairs}"
                    ),
                ));
            };
            if *angular.get_or_insert(u_angular) != u_angular {
                return Err(invalid(
                    format!("channel {ch} num_rows"),
                    at,
                    "channels stack the matrix differently",
                ));
            }
            mat(cur, format!("channel {ch} S"), 1, k, s)?;
            let u = mat(cur, format!("channel {ch} U"), rows, k, s)?;
            let sxv = mat(cur, format!("channel {ch} SxV"), cols, k, s)?;
            info.components.push(k as usize);
            info.scalar_sizes.push(s.size());
            channels.push(Pair { u, sxv });
        }
        info.angular_rows = angular;
        Ok(Body::Dfmf(channels))
    }

    fn parse_fmf(cur: &mut Cursor, info: &mut UboInfo, limits: &Limits) -> Result<Body, UboError> {
        let (c, rot) = read_common(cur, info.signature, limits)?;
        Self::set_common(info, c);
        info.rotations = rot;
        if info.signature == Signature::Fmf12Fcer {
            let at = cur.pos;
            let version = cur.u8("FMF header_version")?;
            if version >= 3 {
                return Err(invalid(
                    "FMF header_version",
                    at,
                    format!("{version}: versions 0 to 2 are known"),
                ));
            }
            if version >= 1 {
                info.dynamic_range_reduction = cur.u32("dynamic_range_reduction_method")?;
            }
            if version >= 2 {
                let at = cur.pos;
                let hw = check_dim(
                    u64::from(cur.u32("height map width")?),
                    limits,
                    "height map width",
                    at,
                )?;
                let hh = check_dim(
                    u64::from(cur.u32("height map height")?),
                    limits,
                    "height map height",
                    at + 4,
                )?;
                let n = mul(hw, hh, "height map size", at)?;
                if n > 0 {
                    let offset = cur.pos;
                    let bytes = cur.bytes(
                        mul(n, 2, "height map size", at)?,
                        limits.max_alloc_bytes,
                        "height map",
                    )?;
                    let mut file_order = Vec::with_capacity(n as usize);
                    Scalar::Half.decode(&bytes, &mut file_order);
                    let (hw, hh) = (hw as usize, hh as usize);
                    let mut values = Vec::with_capacity(n as usize);
                    for j in 0..hh {
                        let y = hh - 1 - j;
                        values.extend_from_slice(&file_order[y * hw..(y + 1) * hw]);
                    }
                    info.height_map = Some(HeightMap {
                        width: hw,
                        height: hh,
                        offset,
                        values,
                    });
                }
            }
        }
        let _k_header = components(cur, "num_components", limits)?;
        let s = scalar(cur, "scalar_size")?;
        let k = components(cur, "num_components (second)", limits)?;
        let at = cur.pos;
        let rows = u64::from(cur.u32("num_rows")?);
        let cols = u64::from(cur.u32("num_cols")?);
        let nc = info.channels as u64;
        let texels = info.width as u64 * info.height as u64;
        let pairs = Self::pairs_of(info);
        let u_angular = if Some(rows) == nc.checked_mul(pairs) && cols == texels {
            true
        } else if Some(rows) == nc.checked_mul(texels) && cols == pairs {
            false
        } else {
            return Err(invalid(
                "num_rows, num_cols",
                at,
                format!(
                    "{rows}×{cols}: expected {}×{texels} (channels·lights·views × texels) or {}×{pairs}",
                    nc * pairs,
                    nc * texels
                ),
            ));
        };
        mat(cur, "S".into(), 1, k, s)?;
        let u = mat(cur, "U".into(), rows, k, s)?;
        let sxv = mat(cur, "SxV".into(), cols, k, s)?;
        info.components.push(k as usize);
        info.scalar_sizes.push(s.size());
        info.angular_rows = Some(u_angular);
        Ok(Body::Fmf(Pair { u, sxv }))
    }

    fn parse_pvf(cur: &mut Cursor, info: &mut UboInfo, limits: &Limits) -> Result<Body, UboError> {
        let at = cur.pos;
        let magic = cur.i32("PVF magic / meta struct_size")?;
        let slots;
        if magic == 301_074 {
            info.legacy_pvf = true;
            let _k = components(cur, "num_components", limits)?;
            let (w, h) = read_size(cur, limits)?;
            let sat = cur.pos;
            slots = u64::from(cur.u32("num_view_slots")?);
            let (v, l) = read_sampling(cur, limits)?;
            info.channels = 3;
            info.view_radians = v;
            info.light_radians = l;
            info.width = w as usize;
            info.height = h as usize;
            if slots != info.view_radians.len() as u64 {
                return Err(invalid(
                    "num_view_slots",
                    sat,
                    format!(
                        "{slots}, but the sampling has {} views",
                        info.view_radians.len()
                    ),
                ));
            }
        } else {
            cur.pos = at;
            let (c, rot) = read_common(cur, info.signature, limits)?;
            Self::set_common(info, c);
            info.rotations = rot;
            let _k = components(cur, "num_components", limits)?;
            let sat = cur.pos;
            slots = u64::from(cur.u32("num_view_slots")?);
            if slots != info.view_radians.len() as u64 {
                return Err(invalid(
                    "num_view_slots",
                    sat,
                    format!(
                        "{slots}, but the sampling has {} views",
                        info.view_radians.len()
                    ),
                ));
            }
        }
        let nc = info.channels as u64;
        let texels = info.width as u64 * info.height as u64;
        let mut out = Vec::new();
        let mut angular = None;
        for v in 0..slots as usize {
            let nl = info.light_radians[v].len() as u64;
            let s = scalar(cur, &format!("view slot {v} scalar_size"))?;
            let k = components(cur, &format!("view slot {v} num_components"), limits)?;
            let at = cur.pos;
            let weights = u64::from(cur.u32(&format!("view slot {v} num_weights"))?);
            let dim = u64::from(cur.u32(&format!("view slot {v} dimension"))?);
            let cs_angular = if dim == nc * nl && weights == texels {
                true
            } else if Some(dim) == nc.checked_mul(texels) && weights == nl {
                false
            } else {
                return Err(invalid(
                    format!("view slot {v} num_weights, dimension"),
                    at,
                    format!(
                        "{weights}, {dim}: expected {texels}, {} (texels, channels·lights) or {nl}, {}",
                        nc * nl,
                        nc * texels
                    ),
                ));
            };
            if *angular.get_or_insert(cs_angular) != cs_angular {
                return Err(invalid(
                    format!("view slot {v} dimension"),
                    at,
                    "view slots stack their matrices differently",
                ));
            }
            mat(cur, format!("view slot {v} eigenvalues"), 1, k, s)?;
            let mean = mat(cur, format!("view slot {v} mean"), dim, 1, s)?;
            let cs = mat(cur, format!("view slot {v} components"), dim, k, s)?;
            let ws = mat(cur, format!("view slot {v} weights"), weights, k, s)?;
            info.components.push(k as usize);
            info.scalar_sizes.push(s.size());
            out.push(PvfSlot { mean, cs, ws });
        }
        info.angular_rows = angular;
        Ok(Body::Pvf(out))
    }

    fn parse_bdi(cur: &mut Cursor, info: &mut UboInfo, limits: &Limits) -> Result<Body, UboError> {
        let meta = read_meta(cur, limits)?;
        let (v, l) = read_sampling(cur, limits)?;
        let (w, h) = read_size(cur, limits)?;
        Self::set_common(
            info,
            Common {
                meta,
                view_radians: v,
                light_radians: l,
                width: w,
                height: h,
            },
        );
        let at = cur.pos;
        let scan = cur.u32("scan_lines_per_chunk")?;
        if scan == 0 {
            return Err(invalid(
                "scan_lines_per_chunk",
                at,
                "0: at least one scan line",
            ));
        }
        let cat = cur.pos;
        let compression = cur.u8("compression")?;
        if compression == 1 {
            return Err(invalid(
                "compression",
                cat,
                "1 (BDI_FULL_BZIP): bzip2-compressed chunks are not supported (btflib reads none either)",
            ));
        }
        if compression > 2 {
            return Err(invalid(
                "compression",
                cat,
                format!(
                    "{compression}: expected 0 (full, uncompressed) or 2 (sparse, uncompressed)"
                ),
            ));
        }
        let texels = mul(w, h, "width·height", at)?;
        let mask_at = cur.pos;
        let mask = cur.bytes(texels, limits.max_alloc_bytes, "mask")?;
        mul(texels, 4, "mask", mask_at).and_then(|b| {
            if b > limits.max_alloc_bytes {
                Err(UboError::Limit {
                    what: "mask (texel index)".into(),
                    offset: mask_at,
                    found: b,
                    max: limits.max_alloc_bytes,
                })
            } else {
                Ok(b)
            }
        })?;
        info.rotations = read_rotations(cur, limits)?;
        // Storage order: file order y·W + x; presence: mask byte x·H + y (§8.2).
        let mut storage = vec![u32::MAX; texels as usize];
        let mut stored = 0u32;
        for y in 0..h as usize {
            for x in 0..w as usize {
                if compression == 0 || mask[x * h as usize + y] != 0 {
                    storage[y * w as usize + x] = stored;
                    stored += 1;
                }
            }
        }
        let pairs = Self::pairs_of(info);
        let abrdf_values = mul(pairs, info.channels as u64, "ABRDF size", at)?;
        let abrdf_bytes = mul(abrdf_values, 2, "ABRDF size", at)?;
        let per_chunk = mul(w, u64::from(scan), "ABRDFs per chunk", at)?;
        let chunk_begin = cur.pos;
        let mut left = u64::from(stored);
        let mut ci = 0u64;
        while left > 0 {
            let n = left.min(per_chunk);
            let field = format!("chunk {ci} size");
            let sat = cur.pos;
            let size = u64::from(cur.u32(&field)?);
            let expect = mul(n, abrdf_bytes, &field, sat)?;
            if size != expect {
                return Err(invalid(
                    field,
                    sat,
                    format!("{size} bytes: {n} ABRDFs of {abrdf_bytes} bytes are {expect}"),
                ));
            }
            cur.skip(size, &format!("chunk {ci}"))?;
            left -= n;
            ci += 1;
        }
        info.bdi_scan_lines = Some(scan);
        info.bdi_compression = Some(compression);
        info.bdi_stored = Some(stored as usize);
        info.scalar_sizes = vec![2];
        // only files with a second chunk need the stride: their first chunk is full, so checked
        let chunk_stride = if ci > 1 {
            4 + per_chunk * abrdf_bytes
        } else {
            0
        };
        Ok(Body::Bdi {
            chunk_begin,
            per_chunk,
            chunk_stride,
            storage,
        })
    }

    // ----- data -----

    fn check_alloc(&self, values: u64, what: &str) -> Result<(), UboError> {
        let bytes = values.saturating_mul(4);
        if bytes > self.limits.max_alloc_bytes {
            return Err(UboError::Limit {
                what: what.into(),
                offset: 0,
                found: bytes,
                max: self.limits.max_alloc_bytes,
            });
        }
        Ok(())
    }

    fn read_bytes(&self, offset: u64, n: u64, what: &str) -> Result<Vec<u8>, UboError> {
        if n > self.limits.max_alloc_bytes {
            return Err(UboError::Limit {
                what: what.into(),
                offset,
                found: n,
                max: self.limits.max_alloc_bytes,
            });
        }
        let mut buf = vec![0u8; n as usize];
        read_at(self.file.as_ref(), &mut buf, offset).map_err(|source| UboError::Io {
            what: what.into(),
            offset,
            source,
        })?;
        Ok(buf)
    }

    /// Rows `map(i)` for `i` in `first..first + n` of `m`, as `n × k` values.
    fn rows(&self, m: &Mat, map: RowMap, first: u64, n: u64) -> Result<Rows, UboError> {
        let r0 = first * map.stride + map.off;
        let span = (n - 1) * map.stride + 1;
        if r0 + span > m.rows {
            return Err(UboError::Request(format!(
                "{}: rows {r0}..{} outside its {} rows",
                m.name,
                r0 + span,
                m.rows
            )));
        }
        let k = m.k as usize;
        // a large part of a matrix: decode it whole, once (kept while the budget allows)
        if span.saturating_mul(4) >= m.rows {
            let whole = self.whole(m)?;
            if map.stride == 1 {
                let (s, e) = (r0 as usize * k, (r0 + span) as usize * k);
                return Ok(Rows::Shared(whole, s, e));
            }
            let mut out = Vec::with_capacity(n as usize * k);
            for i in 0..n as usize {
                let r = r0 as usize + i * map.stride as usize;
                out.extend_from_slice(&whole[r * k..(r + 1) * k]);
            }
            return Ok(Rows::Owned(out));
        }
        self.check_alloc(span * m.k, &m.name)?;
        let sz = m.scalar.size();
        let offset = m.offset + r0 * m.k * sz;
        let bytes = self.read_bytes(offset, span * m.k * sz, &m.name)?;
        let mut all = Vec::with_capacity((span * m.k) as usize);
        m.scalar.decode(&bytes, &mut all);
        if map.stride == 1 {
            return Ok(Rows::Owned(all));
        }
        let mut out = Vec::with_capacity((n * m.k) as usize);
        for i in 0..n as usize {
            let r = i * map.stride as usize;
            out.extend_from_slice(&all[r * k..(r + 1) * k]);
        }
        Ok(Rows::Owned(out))
    }

    /// Matrix `m` decoded whole, from the cache or read and (within half of
    /// `max_alloc_bytes` over all matrices) kept.
    fn whole(&self, m: &Mat) -> Result<Arc<Vec<f32>>, UboError> {
        if let Ok(c) = self.cache.lock()
            && let Some((_, v)) = c.iter().find(|(o, _)| *o == m.offset)
        {
            return Ok(v.clone());
        }
        let values = m.rows * m.k;
        let all = Arc::new(self.decode_whole(m)?);
        if self.may_keep(values.saturating_mul(4))
            && let Ok(mut c) = self.cache.lock()
        {
            c.push((m.offset, all.clone()));
        }
        Ok(all)
    }

    /// Matrix `m` read and decoded whole (not kept).
    fn decode_whole(&self, m: &Mat) -> Result<Vec<f32>, UboError> {
        let values = m.rows * m.k;
        self.check_alloc(values, &m.name)?;
        let sz = m.scalar.size();
        let bytes = self.read_bytes(m.offset, values * sz, &m.name)?;
        let mut all = Vec::with_capacity(values as usize);
        m.scalar.decode(&bytes, &mut all);
        Ok(all)
    }

    /// Whether `bytes` more may be kept: the cache is on and all it holds stays within half of
    /// `max_alloc_bytes`.
    fn may_keep(&self, bytes: u64) -> bool {
        self.keep_factors.load(Ordering::Relaxed)
            && self.factor_cache_bytes().saturating_add(bytes) <= self.limits.max_alloc_bytes / 2
    }

    /// Keeps (`true`, the default) or stops keeping and drops (`false`) the decoded factor
    /// matrices.
    ///
    /// Every image needs every texel's spatial factors: with the cache on, the first image reads
    /// them once (sequential reads of 1 MiB, on all threads) and keeps them as stored: half
    /// floats as half floats, single and double as `f32`. Each image then decodes the rows it
    /// needs from memory, and only reads the small angular rows from the file. The cache holds
    /// `2 · k · W · H` bytes per channel for half-float spatial factors (the file's own size:
    /// 32 MB for a 151 × 151 × 400² DFMF with 32 components), `4 · k · W · H` for single or
    /// double ones, plus `4 · k · pairs` per channel for angular factors read whole, never more
    /// than half of `Limits::max_alloc_bytes` in all (what does not fit is read per request).
    /// PVF's spatial factors are per view, so a cache of every view grows to the file's size.
    /// With the cache off, each image reads its spatial factors from the file again, row by row
    /// (bounded memory, slower).
    pub fn set_factor_cache(&self, keep: bool) {
        self.keep_factors.store(keep, Ordering::Relaxed);
        if !keep {
            self.clear_factor_cache();
        }
    }

    /// Drops the decoded factor matrices now (the cache stays on if it was, and fills again on
    /// the next request).
    pub fn clear_factor_cache(&self) {
        if let Ok(mut c) = self.cache.lock() {
            c.clear();
        }
        if let Ok(mut c) = self.spatial.lock() {
            c.clear();
        }
    }

    /// Bytes the factor cache holds now.
    pub fn factor_cache_bytes(&self) -> u64 {
        let cache = self.cache.lock().map_or(0, |c| {
            c.iter().map(|(_, a)| a.len() as u64 * 4).sum::<u64>()
        });
        let spatial = self
            .spatial
            .lock()
            .map_or(0, |c| c.iter().map(|(_, a)| a.bytes()).sum::<u64>());
        cache + spatial
    }

    /// Spatial factor matrix `m` whole (file order, [`Kept`]), from the factor cache, or read
    /// (blocks of 1 MiB, in parallel) and kept; `None` when the cache is off or has no room for
    /// it (the caller reads rows from the file).
    fn spatial(&self, m: &Mat) -> Result<Option<Arc<Kept>>, UboError> {
        use rayon::prelude::*;
        if !self.keep_factors.load(Ordering::Relaxed) {
            return Ok(None);
        }
        if let Ok(c) = self.spatial.lock()
            && let Some((_, v)) = c.iter().find(|(o, _)| *o == m.offset)
        {
            return Ok(Some(v.clone()));
        }
        let values = m.rows.saturating_mul(m.k);
        let half = m.scalar == Scalar::Half;
        if !self.may_keep(values.saturating_mul(if half { 2 } else { 4 })) {
            return Ok(None);
        }
        self.check_alloc(values, &m.name)?;
        let sz = m.scalar.size();
        let block = ((1u64 << 20) / sz) as usize;
        let read = |bytes: &mut Vec<u8>, b: usize, n: usize| -> Result<(), UboError> {
            let offset = m.offset + (b * block) as u64 * sz;
            bytes.resize(n * sz as usize, 0);
            read_at(self.file.as_ref(), bytes, offset).map_err(|source| UboError::Io {
                what: m.name.clone(),
                offset,
                source,
            })
        };
        let kept = if half {
            let mut all = vec![half::f16::ZERO; values as usize];
            all.par_chunks_mut(block).enumerate().try_for_each_init(
                Vec::new,
                |bytes, (b, dst)| -> Result<(), UboError> {
                    read(bytes, b, dst.len())?;
                    for (d, x) in dst.iter_mut().zip(bytes.chunks_exact(2)) {
                        *d = half::f16::from_bits(u16::from_le_bytes([x[0], x[1]]));
                    }
                    Ok(())
                },
            )?;
            Kept::Half(all)
        } else {
            let mut all = vec![0.0f32; values as usize];
            all.par_chunks_mut(block).enumerate().try_for_each_init(
                Vec::new,
                |bytes, (b, dst)| -> Result<(), UboError> {
                    read(bytes, b, dst.len())?;
                    m.scalar.decode_into(bytes, dst);
                    Ok(())
                },
            )?;
            Kept::Float(all)
        };
        let kept = Arc::new(kept);
        if let Ok(mut c) = self.spatial.lock() {
            match c.iter().find(|(o, _)| *o == m.offset) {
                // another request kept it meanwhile
                Some((_, v)) => return Ok(Some(v.clone())),
                None => c.push((m.offset, kept.clone())),
            }
        }
        Ok(Some(kept))
    }

    /// The `W` spatial factor rows of file row `y` (rows `map(y·W + x)` of `m`, `x < W`),
    /// decoded into `vals` texel-major (`vals[x·k + i]`): from `kept` (the whole matrix,
    /// [`UboBtf::spatial`]), or read from the file into the reused buffer `bytes`.
    #[allow(clippy::too_many_arguments)]
    fn row_values(
        &self,
        m: &Mat,
        map: RowMap,
        y: usize,
        w: usize,
        kept: Option<&Kept>,
        bytes: &mut Vec<u8>,
        vals: &mut Vec<f32>,
    ) -> Result<(), UboError> {
        let k = m.k as usize;
        let r0 = (y * w) as u64 * map.stride + map.off;
        let span = (w as u64 - 1) * map.stride + 1;
        if r0 + span > m.rows {
            return Err(UboError::Request(format!(
                "{}: rows {r0}..{} outside its {} rows",
                m.name,
                r0 + span,
                m.rows
            )));
        }
        vals.resize(w * k, 0.0);
        let (r0, stride) = (r0 as usize, map.stride as usize);
        if let Some(kept) = kept {
            if (r0 + span as usize) * k > kept.len() {
                return Err(UboError::Request(format!(
                    "{}: kept values too short",
                    m.name
                )));
            }
            if stride == 1 {
                kept.decode_into(r0 * k, vals);
            } else {
                for (x, dst) in vals.chunks_exact_mut(k).enumerate() {
                    kept.decode_into((r0 + x * stride) * k, dst);
                }
            }
            return Ok(());
        }
        self.check_alloc(span * m.k, &m.name)?;
        let sz = m.scalar.size() as usize;
        let offset = m.offset + (r0 * k * sz) as u64;
        let n = span as usize * k * sz;
        bytes.resize(n, 0);
        read_at(self.file.as_ref(), &mut bytes[..n], offset).map_err(|source| UboError::Io {
            what: m.name.clone(),
            offset,
            source,
        })?;
        if stride == 1 {
            m.scalar.decode_into(&bytes[..n], vals);
        } else {
            let row = k * sz;
            for (x, dst) in vals.chunks_exact_mut(k).enumerate() {
                let b = x * stride * row;
                m.scalar.decode_into(&bytes[b..b + row], dst);
            }
        }
        Ok(())
    }

    /// The factors of channel `c` (for PVF: of view slot `slot`): (angular matrix and rows,
    /// spatial matrix and rows, mean and whether it follows the angular index).
    #[allow(clippy::type_complexity)]
    fn factors(
        &self,
        c: usize,
        slot: usize,
    ) -> ((&Mat, RowMap), (&Mat, RowMap), Option<(&Mat, RowMap, bool)>) {
        let nc = self.info.channels as u64;
        let c = c as u64;
        let plain = RowMap { stride: 1, off: 0 };
        let inter = RowMap { stride: nc, off: c };
        let ang = self.info.angular_rows == Some(true);
        match &self.body {
            Body::Dfmf(ch) => {
                let p = &ch[c as usize];
                if ang {
                    ((&p.u, plain), (&p.sxv, plain), None)
                } else {
                    ((&p.sxv, plain), (&p.u, plain), None)
                }
            }
            Body::Fmf(p) => {
                if ang {
                    ((&p.u, inter), (&p.sxv, plain), None)
                } else {
                    ((&p.sxv, plain), (&p.u, inter), None)
                }
            }
            Body::Pvf(slots) => {
                let s = &slots[slot];
                if ang {
                    ((&s.cs, inter), (&s.ws, plain), Some((&s.mean, inter, true)))
                } else {
                    (
                        (&s.ws, plain),
                        (&s.cs, inter),
                        Some((&s.mean, inter, false)),
                    )
                }
            }
            Body::Bdi { .. } => unreachable!("BDI has no factors"),
        }
    }

    /// Stored values of channel planes: `[c][a][s]` for angular indices `a0..a0 + na` (global
    /// pair index, or the light index within `slot` for PVF) and texels `sel` (file order).
    fn eval(&self, slot: usize, a0: u64, na: u64, sel: Sel) -> Result<Vec<Vec<f32>>, UboError> {
        let texels = (self.info.width * self.info.height) as u64;
        let (s0, ns) = match sel {
            Sel::All => (0, texels),
            Sel::One(s) => (s, 1),
        };
        self.check_alloc(
            na.saturating_mul(ns)
                .saturating_mul(self.info.channels as u64),
            "decoded values",
        )?;
        (0..self.info.channels)
            .map(|c| {
                let ((am, amap), (sm, smap), mean) = self.factors(c, slot);
                let k = am.k as usize;
                let a = self.rows(am, amap, a0, na)?;
                let b = self.rows(sm, smap, s0, ns)?;
                let mut out = vec![0.0f32; (na * ns) as usize];
                let (na, ns) = (na as usize, ns as usize);
                if na * ns * k >= 1 << 16 {
                    let lhs = MatRef::from_row_major_slice(&a[..], na, k);
                    let rhs = MatRef::from_row_major_slice(&b[..], ns, k);
                    let dst = MatMut::from_row_major_slice_mut(&mut out, na, ns);
                    matmul(
                        dst,
                        Accum::Replace,
                        lhs,
                        rhs.transpose(),
                        1.0f32,
                        Par::rayon(0),
                    );
                } else {
                    for i in 0..na {
                        let ar = &a[i * k..(i + 1) * k];
                        for j in 0..ns {
                            let br = &b[j * k..(j + 1) * k];
                            out[i * ns + j] = ar.iter().zip(br).map(|(x, y)| x * y).sum();
                        }
                    }
                }
                if let Some((mm, mmap, by_angle)) = mean {
                    if by_angle {
                        let m = self.rows(mm, mmap, a0, na as u64)?;
                        for i in 0..na {
                            out[i * ns..(i + 1) * ns]
                                .iter_mut()
                                .for_each(|x| *x += m[i]);
                        }
                    } else {
                        let m = self.rows(mm, mmap, s0, ns as u64)?;
                        for i in 0..na {
                            for (x, mv) in out[i * ns..(i + 1) * ns].iter_mut().zip(m.iter()) {
                                *x += mv;
                            }
                        }
                    }
                }
                Ok(out)
            })
            .collect()
    }

    /// Whole images of the factorized variants, decoded into `out` (`[a][j][i][c]`, texel
    /// order): pairs `a0..a0 + na` (global, or the light index within view slot `slot` for
    /// PVF), `cosines` the divisor of each (empty without the cosine flag).
    ///
    /// One pass per file row (in parallel): per channel, the row's spatial factors (`W × k`,
    /// component-major, from [`UboBtf::planes`] or read from the file) times the angular rows
    /// (`k × na`) into a `W × na` block (faer's matrix product); then per texel the colour model,
    /// dynamic range and cosine (§6) and the write, channels interleaved, to row `j = H − 1 − y`
    /// of each image.
    fn images_into(
        &self,
        slot: usize,
        a0: u64,
        na: u64,
        cosines: &[f32],
        out: &mut [f32],
    ) -> Result<(), UboError> {
        use rayon::prelude::*;
        let (w, h, nc) = (self.info.width, self.info.height, self.info.channels);
        let texels = (w * h) as u64;
        if na == 0 || texels == 0 {
            return Ok(());
        }
        struct Chan<'a> {
            k: usize,
            angular: Rows,
            /// The spatial factors: matrix and rows, and the matrix whole if the cache keeps it.
            spatial: (&'a Mat, RowMap, Option<Arc<Kept>>),
            /// The mean (PVF): per pair, or its matrix and rows per texel.
            mean: Option<(&'a Mat, RowMap, bool)>,
            angular_mean: Option<Rows>,
        }
        let chans = (0..nc)
            .map(|c| {
                let ((am, amap), (sm, smap), mean) = self.factors(c, slot);
                let spatial = (sm, smap, self.spatial(sm)?);
                let angular_mean = match mean {
                    Some((mm, mmap, true)) => Some(self.rows(mm, mmap, a0, na)?),
                    _ => None,
                };
                Ok(Chan {
                    k: am.k as usize,
                    angular: self.rows(am, amap, a0, na)?,
                    spatial,
                    mean,
                    angular_mean,
                })
            })
            .collect::<Result<Vec<_>, UboError>>()?;
        let na = na as usize;
        // output rows grouped by image row j: rows[j] holds row j of every image
        let mut by_row: Vec<Vec<&mut [f32]>> = (0..h).map(|_| Vec::with_capacity(na)).collect();
        for (r, row) in out.chunks_mut(w * nc).enumerate() {
            by_row[r % h].push(row);
        }
        by_row.into_par_iter().enumerate().try_for_each_init(
            || (vec![0.0f32; nc * w * na], Vec::new(), Vec::new()),
            |(block, bytes, vals), (j, rows)| -> Result<(), UboError> {
                let y = h - 1 - j;
                let s0 = y * w;
                for (c, ch) in chans.iter().enumerate() {
                    let k = ch.k;
                    if k == 0 {
                        block[c * w * na..(c + 1) * w * na].fill(0.0);
                        continue;
                    }
                    // the row's spatial factors, `W × k` texel-major, times the angular rows
                    let (m, map, kept) = &ch.spatial;
                    let src: &[f32] = match kept.as_deref() {
                        Some(Kept::Float(all)) if map.stride == 1 => {
                            let r0 = (s0 as u64 + map.off) as usize * k;
                            all.get(r0..r0 + w * k).ok_or_else(|| {
                                UboError::Request(format!(
                                    "{}: row {y} outside its {} rows",
                                    m.name, m.rows
                                ))
                            })?
                        }
                        kept => {
                            self.row_values(m, *map, y, w, kept, bytes, vals)?;
                            &vals[..]
                        }
                    };
                    let plane = &mut block[c * w * na..(c + 1) * w * na];
                    if na <= SMALL_PRODUCT {
                        // a few images: one dot product per texel and image
                        for (a, col) in plane.chunks_exact_mut(w).enumerate() {
                            let coef = &ch.angular[a * k..(a + 1) * k];
                            for (d, sv) in col.iter_mut().zip(src.chunks_exact(k)) {
                                *d = dot(coef, sv);
                            }
                        }
                    } else {
                        let dst = MatMut::from_column_major_slice_mut(plane, w, na);
                        let lhs = MatRef::from_row_major_slice(src, w, k);
                        let rhs = MatRef::from_row_major_slice(&ch.angular[..], na, k).transpose();
                        matmul(dst, Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
                    }
                    let plane = &mut block[c * w * na..(c + 1) * w * na];
                    if let Some(m) = &ch.angular_mean {
                        for (col, mv) in plane.chunks_exact_mut(w).zip(m.iter()) {
                            col.iter_mut().for_each(|x| *x += mv);
                        }
                    } else if let Some((mm, mmap, false)) = ch.mean {
                        let m = self.rows(mm, mmap, s0 as u64, w as u64)?;
                        for col in plane.chunks_exact_mut(w) {
                            for (x, mv) in col.iter_mut().zip(m.iter()) {
                                *x += mv;
                            }
                        }
                    }
                }
                for (a, orow) in rows.into_iter().enumerate() {
                    for c in 0..nc {
                        let col = &block[(c * na + a) * w..(c * na + a + 1) * w];
                        for (px, &v) in orow.chunks_exact_mut(nc).zip(col) {
                            px[c] = v;
                        }
                    }
                    self.finish_values(orow, cosines.get(a).copied());
                }
                Ok(())
            },
        )
    }

    /// BDI: stored values `[a][s][c]` for the pairs `a0..a0 + na` (global) of texels `sel`.
    fn eval_bdi(&self, a0: u64, na: u64, sel: Sel) -> Result<Vec<f32>, UboError> {
        let Body::Bdi {
            chunk_begin,
            per_chunk,
            chunk_stride,
            storage,
        } = &self.body
        else {
            unreachable!("BDI only")
        };
        let nc = self.info.channels as u64;
        let abrdf = Self::pairs_of(&self.info) * nc;
        let texels = (self.info.width * self.info.height) as u64;
        let (s0, ns) = match sel {
            Sel::All => (0, texels),
            Sel::One(s) => (s, 1),
        };
        self.check_alloc(na.saturating_mul(ns).saturating_mul(nc), "decoded values")?;
        let mut out = vec![0.0f32; (na * ns * nc) as usize];
        let run = (na * nc) as usize;
        let mut tmp = Vec::with_capacity(run);
        for s in 0..ns {
            let st = storage[(s0 + s) as usize];
            if st == u32::MAX {
                continue;
            }
            let st = u64::from(st);
            let (chunk, within) = (st / per_chunk, st % per_chunk);
            let offset = chunk_begin + chunk * chunk_stride + 4 + (within * abrdf + a0 * nc) * 2;
            let bytes = self.read_bytes(offset, na * nc * 2, "BDI chunk")?;
            tmp.clear();
            Scalar::Half.decode(&bytes, &mut tmp);
            for a in 0..na as usize {
                let dst = (a * ns as usize + s as usize) * nc as usize;
                out[dst..dst + nc as usize]
                    .copy_from_slice(&tmp[a * nc as usize..(a + 1) * nc as usize]);
            }
        }
        Ok(out)
    }

    /// Decoded values `[a][s][c]` (file texel order) for pairs `a0..a0 + na` of view `v` (local
    /// light indices) or, with `v = None`, the global pairs.
    fn decode(&self, v: Option<usize>, a0: u64, na: u64, sel: Sel) -> Result<Vec<f32>, UboError> {
        let nc = self.info.channels;
        let texels = (self.info.width * self.info.height) as u64;
        let ns = match sel {
            Sel::All => texels,
            Sel::One(_) => 1,
        } as usize;
        let global0 = v.map_or(a0, |v| self.light_offset[v] + a0);
        let cosine = self.info.meta.cosine_flag;
        let cosines: Vec<f32> = if cosine {
            (global0..global0 + na)
                .map(|g| {
                    let view = self.light_offset.partition_point(|&o| o <= g) - 1;
                    let l = (g - self.light_offset[view]) as usize;
                    (f64::from(self.info.light_radians[view][l][0])).cos() as f32
                })
                .collect()
        } else {
            Vec::new()
        };
        if na == 0 {
            return Ok(Vec::new());
        }
        // whole images of the factorized variants: one fused pass (`images_into`)
        if matches!(sel, Sel::All) && !matches!(self.body, Body::Bdi { .. }) {
            self.check_alloc(
                na.saturating_mul(texels)
                    .saturating_mul(self.info.channels as u64),
                "decoded values",
            )?;
            let per_image = texels as usize * nc;
            let mut out = vec![0.0f32; na as usize * per_image];
            let mut g = global0;
            let end = global0 + na;
            while g < end {
                // PVF: one view slot at a time; the others: all pairs at once
                let (slot, local, n) = if matches!(self.body, Body::Pvf(_)) {
                    let view = self.light_offset.partition_point(|&o| o <= g) - 1;
                    let local = g - self.light_offset[view];
                    let n = (self.info.lights[view].len() as u64 - local).min(end - g);
                    (view, local, n)
                } else {
                    (0, g, end - g)
                };
                let i0 = (g - global0) as usize;
                let i1 = i0 + n as usize;
                let cs = if cosine { &cosines[i0..i1] } else { &[][..] };
                self.images_into(slot, local, n, cs, &mut out[i0 * per_image..i1 * per_image])?;
                g += n;
            }
            return Ok(out);
        }
        // whole images come back in texel order (§5: j = H − 1 − y), rows interleaved at once
        let rows = match sel {
            Sel::All => Some((self.info.width, self.info.height)),
            Sel::One(_) => None,
        };
        let mut vals = match &self.body {
            Body::Bdi { .. } => {
                let v = self.eval_bdi(global0, na, sel)?;
                if rows.is_some() { self.flip(&v, nc) } else { v }
            }
            Body::Pvf(_) => {
                // per view slot: split the pairs by view
                let mut out = Vec::new();
                let mut g = global0;
                let end = global0 + na;
                while g < end {
                    let view = self.light_offset.partition_point(|&o| o <= g) - 1;
                    let local = g - self.light_offset[view];
                    let n = (self.info.lights[view].len() as u64 - local).min(end - g);
                    let planes = self.eval(view, local, n, sel)?;
                    out.extend(interleave(&planes, n as usize * ns));
                    g += n;
                }
                out
            }
            _ => interleave(&self.eval(0, global0, na, sel)?, na as usize * ns),
        };
        // per value vector: colour model, dynamic range, cosine (§6)
        {
            use rayon::prelude::*;
            let row_px = rows.map_or(1, |r| r.0);
            vals.par_chunks_mut(nc * row_px)
                .enumerate()
                .for_each(|(r, row)| {
                    let a = r * row_px / ns;
                    self.finish_values(row, cosines.get(a).copied());
                });
        }
        Ok(vals)
    }

    /// The colour model, dynamic range and cosine of §6 applied, in that order, to `vals`
    /// (whole texels of the file's channels); `cosine` the divisor (`None` without the cosine
    /// flag).
    fn finish_values(&self, vals: &mut [f32], cosine: Option<f32>) {
        let model = self.info.color_model;
        let drr = self.info.dynamic_range_reduction != 0;
        if model == ColorModel::Rgb && !drr && cosine.is_none() {
            return;
        }
        undecorrelate_all(model, &self.info.color_transform, vals, self.info.channels);
        if drr {
            vals.iter_mut().for_each(|v| *v = v.exp() - DRR_EPS);
        }
        if let Some(c) = cosine {
            vals.iter_mut().for_each(|v| *v /= c);
        }
    }

    fn check_view_light(&self, v: usize, l: Option<usize>) -> Result<(), UboError> {
        if v >= self.info.views.len() {
            return Err(UboError::Request(format!(
                "view {v}: the file has {} views",
                self.info.views.len()
            )));
        }
        if let Some(l) = l
            && l >= self.info.lights[v].len()
        {
            return Err(UboError::Request(format!(
                "light {l} of view {v}: the view has {} lights",
                self.info.lights[v].len()
            )));
        }
        Ok(())
    }

    /// Rows of file order to texel order (§5: `j = H − 1 − y`), `block` values per texel.
    fn flip(&self, vals: &[f32], block: usize) -> Vec<f32> {
        let (w, h) = (self.info.width, self.info.height);
        let row = w * block;
        let mut out = Vec::with_capacity(vals.len());
        for img in vals.chunks_exact(h * row) {
            for j in 0..h {
                let y = h - 1 - j;
                out.extend_from_slice(&img[y * row..(y + 1) * row]);
            }
        }
        out
    }

    /// The image of light `l` of view `v`: `[j][i][c]` in texel order (row 0 at the bottom).
    /// Texels a sparse BDI does not store are 0.
    pub fn read_image(&self, v: usize, l: usize) -> Result<Vec<f32>, UboError> {
        self.check_view_light(v, Some(l))?;
        self.decode(Some(v), l as u64, 1, Sel::All)
    }

    /// Every image of view `v`, light after light: `[l][j][i][c]` in texel order.
    pub fn read_view(&self, v: usize) -> Result<Vec<f32>, UboError> {
        self.check_view_light(v, None)?;
        let nl = self.info.lights[v].len() as u64;
        self.decode(Some(v), 0, nl, Sel::All)
    }

    /// The ABRDF of texel `(i, j)` (texel order: `j = 0` the bottom row): every view's lights in
    /// file order, `[pair][c]`, pairs numbered view after view.
    pub fn read_abrdf(&self, i: usize, j: usize) -> Result<Vec<f32>, UboError> {
        let (w, h) = (self.info.width, self.info.height);
        if i >= w || j >= h {
            return Err(UboError::Request(format!(
                "texel ({i}, {j}): the images are {w}×{h}"
            )));
        }
        let s = ((h - 1 - j) * w + i) as u64;
        self.decode(None, 0, Self::pairs_of(&self.info), Sel::One(s))
    }

    /// Index of light `l` of view `v` in [`UboBtf::read_abrdf`]'s pairs.
    pub fn pair_index(&self, v: usize, l: usize) -> usize {
        self.light_offset[v] as usize + l
    }
}

/// `Σ a[i]·b[i]`, in eight running sums (so that it vectorizes), then their sum.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let (ac, at) = a.as_chunks::<8>();
    let (bc, bt) = b.as_chunks::<8>();
    let mut acc = [0.0f32; 8];
    for (x, y) in ac.iter().zip(bc) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f32 = at.iter().zip(bt).map(|(x, y)| x * y).sum();
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// `[c][n]` planes to `[n][c]` (whole images go through [`UboBtf::images_into`] instead).
fn interleave(planes: &[Vec<f32>], n: usize) -> Vec<f32> {
    let nc = planes.len();
    let mut out = vec![0.0f32; n * nc];
    for (c, p) in planes.iter().enumerate() {
        for (s, &x) in p[..n].iter().enumerate() {
            out[s * nc + c] = x;
        }
    }
    out
}

/// Whether `path` looks like a UBO `.btf` file: its name ends in `.btf` (any case) and it is a
/// file.
pub fn is_btf_path(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("btf"))
        && path.is_file()
}
