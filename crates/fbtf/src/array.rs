//! Arrays: element types, chunk grids and codec pipelines (spec §8).

use crate::error::{Error, FormatKind, Location, Result, UnsupportedKind};
use crate::meta::{ArrayDescriptor, CodecDescriptor, Extra};

/// Element type (spec §8.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DType {
    /// Unsigned 8-bit.
    U8,
    /// Unsigned 16-bit.
    U16,
    /// Unsigned 32-bit.
    U32,
    /// IEEE binary16.
    F16,
    /// IEEE binary32.
    F32,
    /// Booleans, 8 per byte.
    Bit,
}

impl DType {
    /// All element types.
    pub const ALL: [DType; 6] = [
        DType::U8,
        DType::U16,
        DType::U32,
        DType::F16,
        DType::F32,
        DType::Bit,
    ];

    /// The name used in the file.
    pub fn name(self) -> &'static str {
        match self {
            DType::U8 => "u8",
            DType::U16 => "u16",
            DType::U32 => "u32",
            DType::F16 => "f16",
            DType::F32 => "f32",
            DType::Bit => "bit",
        }
    }

    /// Parse a name.
    pub fn parse(s: &str) -> Option<DType> {
        DType::ALL.into_iter().find(|d| d.name() == s)
    }

    /// Bytes per element in the API (1 for `bit`: one byte 0 or 1 per element outside raw tiles).
    pub fn size(self) -> usize {
        match self {
            DType::U8 | DType::Bit => 1,
            DType::U16 | DType::F16 => 2,
            DType::U32 | DType::F32 => 4,
        }
    }

    /// Raw bytes of `n` elements in a tile (spec §8.3), or `None` on overflow.
    pub fn raw_len(self, n: u64) -> Option<u64> {
        match self {
            DType::Bit => Some(n.div_ceil(8)),
            _ => n.checked_mul(self.size() as u64),
        }
    }
}

/// A codec (spec §8.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Codec {
    /// Byte shuffle of multi-byte elements.
    Shuffle,
    /// A Zstandard frame, compressed at the given level.
    Zstd {
        /// Compression level (informative to readers).
        level: i32,
    },
}

impl Codec {
    fn descriptor(self) -> CodecDescriptor {
        let mut params = Extra::new();
        let id = match self {
            Codec::Shuffle => "shuffle",
            Codec::Zstd { level } => {
                params.insert("level".into(), level.into());
                "zstd"
            }
        };
        CodecDescriptor {
            id: id.into(),
            params,
        }
    }
}

/// Check a pipeline's order and applicability (spec §8.4, FB4007).
pub fn check_pipeline(codecs: &[Codec], dtype: DType) -> std::result::Result<(), String> {
    match codecs {
        [] | [Codec::Zstd { .. }] => Ok(()),
        [Codec::Shuffle] | [Codec::Shuffle, Codec::Zstd { .. }] => {
            if dtype.size() >= 2 {
                Ok(())
            } else {
                Err(format!(
                    "shuffle applies to 2- and 4-byte elements, not {}",
                    dtype.name()
                ))
            }
        }
        _ => Err(format!(
            "pipeline {:?} is not one of [], [zstd], [shuffle], [shuffle, zstd]",
            codecs
        )),
    }
}

/// What a writer is asked to create (spec §8.1).
#[derive(Debug, Clone, PartialEq)]
pub struct ArraySpec {
    /// Layer name (spec §9).
    pub name: String,
    /// Resolution level.
    pub level: u64,
    /// Whether a reader that does not know the name must refuse the file.
    pub critical: bool,
    /// Element type.
    pub dtype: DType,
    /// Shape, slowest axis first.
    pub shape: Vec<u64>,
    /// Chunk shape.
    pub chunk_shape: Vec<u64>,
    /// Codec pipeline.
    pub codecs: Vec<Codec>,
    /// Layer-specific attributes.
    pub attrs: Extra,
}

impl ArraySpec {
    /// A spec with zstd level 3 compression (plus byte shuffle for multi-byte elements), critical
    /// (the safe default for an array a reader may not know). [`crate::Writer::add_array`] gives
    /// the layers of spec §9 the criticality the table of §9 prescribes; [`ArraySpec::optional`]
    /// makes an array of another name optional.
    pub fn new(name: &str, level: u64, dtype: DType, shape: &[u64], chunk_shape: &[u64]) -> Self {
        let codecs = if dtype.size() >= 2 {
            vec![Codec::Shuffle, Codec::Zstd { level: 3 }]
        } else {
            vec![Codec::Zstd { level: 3 }]
        };
        ArraySpec {
            name: name.into(),
            level,
            critical: true,
            dtype,
            shape: shape.to_vec(),
            chunk_shape: chunk_shape.to_vec(),
            codecs,
            attrs: Extra::new(),
        }
    }

    /// The same spec with another codec pipeline.
    pub fn with_codecs(mut self, codecs: Vec<Codec>) -> Self {
        self.codecs = codecs;
        self
    }

    /// The same spec marked optional (`critical = false`): a reader that does not know the array
    /// may skip it (spec §10.2). For extension arrays; the layers of §9 have a fixed criticality.
    pub fn optional(mut self) -> Self {
        self.critical = false;
        self
    }

    /// The same spec with an attribute set.
    pub fn with_attr(mut self, key: &str, value: impl Into<serde_json::Value>) -> Self {
        self.attrs.insert(key.into(), value.into());
        self
    }

    /// `name@level`, as errors name arrays.
    pub fn label(&self) -> String {
        format!("{}@{}", self.name, self.level)
    }

    pub(crate) fn descriptor(&self, tile_index: u64) -> ArrayDescriptor {
        ArrayDescriptor {
            name: self.name.clone(),
            level: self.level,
            critical: self.critical,
            dtype: self.dtype.name().into(),
            shape: self.shape.clone(),
            chunk_shape: self.chunk_shape.clone(),
            codecs: self.codecs.iter().map(|c| c.descriptor()).collect(),
            tile_index,
            attrs: self.attrs.clone(),
            extra: Extra::new(),
        }
    }
}

/// The result of interpreting a stored descriptor.
pub(crate) enum Interpreted {
    /// An array this reader can decode.
    Known(ArraySpec),
    /// An array this reader must skip (unknown optional name, dtype or codec), with the reason.
    Skipped(String),
}

impl crate::meta::SampleEncoding {
    /// The element type of `reflectance` for this encoding (spec §9.1 with §8.2; defined here,
    /// with the element types, so that the metadata of §7 does not depend on §8).
    pub fn dtype(self) -> DType {
        match self {
            Self::U8Srgb => DType::U8,
            Self::F16Linear => DType::F16,
            Self::F32Linear => DType::F32,
        }
    }
}

/// Identifies an array of a [`crate::Reader`] or a [`crate::Writer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ArrayId(pub(crate) usize);

/// Interpret a stored descriptor: element type and codecs (spec §8.1–8.4). Unknown features of a
/// critical array are errors; of an optional one, a reason to skip.
///
/// `known_name` says whether §9 defines the array's name (the caller looks it up: §8 comes before
/// the layers of §9).
pub(crate) fn interpret(
    desc: &ArrayDescriptor,
    known_name: bool,
    reader_minor: u16,
) -> Result<Interpreted> {
    let label = format!("{}@{}", desc.name, desc.level);
    let loc = || Location::array(label.clone());
    if !known_name {
        if desc.critical {
            return Err(Error::unsupported(
                UnsupportedKind::CriticalArray,
                loc(),
                format!(
                    "critical array {:?} is not defined by fbtf 1.{reader_minor}",
                    desc.name
                ),
            ));
        }
        return Ok(Interpreted::Skipped(format!(
            "optional array {:?} is not defined by this version",
            desc.name
        )));
    }
    let Some(dtype) = DType::parse(&desc.dtype) else {
        return Err(Error::format(
            FormatKind::ArrayDescriptor,
            loc(),
            format!(
                "dtype {:?}, expected one of u8, u16, u32, f16, f32, bit",
                desc.dtype
            ),
        ));
    };
    let mut codecs = Vec::new();
    for c in &desc.codecs {
        match c.id.as_str() {
            "shuffle" => codecs.push(Codec::Shuffle),
            "zstd" => {
                let level = c
                    .params
                    .get("level")
                    .and_then(|v| v.as_i64())
                    .unwrap_or(0)
                    .clamp(i32::MIN as i64, i32::MAX as i64) as i32;
                codecs.push(Codec::Zstd { level });
            }
            other => {
                if desc.critical {
                    return Err(Error::unsupported(
                        UnsupportedKind::Codec,
                        loc(),
                        format!("codec {other:?} is not defined by this version"),
                    ));
                }
                return Ok(Interpreted::Skipped(format!(
                    "codec {other:?} is not defined by this version"
                )));
            }
        }
    }
    check_pipeline(&codecs, dtype)
        .map_err(|m| Error::format(FormatKind::CodecPipeline, loc(), m))?;
    Ok(Interpreted::Known(ArraySpec {
        name: desc.name.clone(),
        level: desc.level,
        critical: desc.critical,
        dtype,
        shape: desc.shape.clone(),
        chunk_shape: desc.chunk_shape.clone(),
        codecs,
        attrs: desc.attrs.clone(),
    }))
}

/// A regular chunk grid (spec §8.3). Constructed only from checked shapes, so that no per-tile
/// computation can overflow.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grid {
    shape: Vec<u64>,
    chunk: Vec<u64>,
    counts: Vec<u64>,
    tile_count: u64,
    elements: u64,
}

/// Largest rank (spec §8.1).
pub const MAX_RANK: usize = 8;

impl Grid {
    /// Check a shape and chunk shape (FB4001, FB4002) and build the grid. `elem_bytes` bounds the
    /// raw size; `max_dimension` is the reader's limit on one axis.
    pub fn new(
        shape: &[u64],
        chunk: &[u64],
        dtype: DType,
        max_dimension: u64,
        label: &str,
    ) -> Result<Grid> {
        let loc = || Location::array(label.to_string());
        if shape.is_empty() || shape.len() > MAX_RANK || chunk.len() != shape.len() {
            return Err(Error::format(
                FormatKind::ArrayDescriptor,
                loc(),
                format!(
                    "shape has rank {} and chunk_shape rank {}, expected equal ranks from 1 to {MAX_RANK}",
                    shape.len(),
                    chunk.len()
                ),
            ));
        }
        for (k, (&s, &c)) in shape.iter().zip(chunk).enumerate() {
            if s == 0 || c == 0 || c > s {
                return Err(Error::format(
                    FormatKind::ArrayDescriptor,
                    loc(),
                    format!("axis {k}: shape {s}, chunk {c}, expected 1 <= chunk <= shape"),
                ));
            }
            crate::Limits::check(s, max_dimension, "max_dimension", loc)?;
        }
        let overflow = || {
            Error::format(
                FormatKind::SizeOverflow,
                loc(),
                format!(
                    "shape {shape:?} of {} has more bytes than fit in 64 bits",
                    dtype.name()
                ),
            )
        };
        let mut elements: u64 = 1;
        let mut tile_count: u64 = 1;
        let mut counts = Vec::with_capacity(shape.len());
        for (&s, &c) in shape.iter().zip(chunk) {
            elements = elements.checked_mul(s).ok_or_else(overflow)?;
            let g = s.div_ceil(c);
            tile_count = tile_count.checked_mul(g).ok_or_else(overflow)?;
            counts.push(g);
        }
        // Byte size of the whole array must fit too (and therefore of every tile).
        dtype.raw_len(elements).ok_or_else(overflow)?;
        elements
            .checked_mul(dtype.size() as u64)
            .ok_or_else(overflow)?;
        Ok(Grid {
            shape: shape.to_vec(),
            chunk: chunk.to_vec(),
            counts,
            tile_count,
            elements,
        })
    }

    /// The array's shape.
    pub fn shape(&self) -> &[u64] {
        &self.shape
    }
    /// The chunk shape.
    pub fn chunk_shape(&self) -> &[u64] {
        &self.chunk
    }
    /// Tiles per axis.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }
    /// Number of tiles.
    pub fn tile_count(&self) -> u64 {
        self.tile_count
    }
    /// Number of elements.
    pub fn elements(&self) -> u64 {
        self.elements
    }
    /// Rank.
    pub fn rank(&self) -> usize {
        self.shape.len()
    }

    /// Elements of a full (unclipped) tile.
    pub fn chunk_elements(&self) -> u64 {
        self.chunk.iter().product()
    }

    /// Linear (C-order) index of tile coordinates, or `None` if outside the grid.
    pub fn linear(&self, tile: &[u64]) -> Option<u64> {
        if tile.len() != self.rank() {
            return None;
        }
        let mut lin = 0u64;
        for (&t, &g) in tile.iter().zip(&self.counts) {
            if t >= g {
                return None;
            }
            lin = lin * g + t;
        }
        Some(lin)
    }

    /// Tile coordinates of a linear index (`lin < tile_count`).
    pub fn coords(&self, mut lin: u64) -> Vec<u64> {
        let mut c = vec![0; self.rank()];
        for k in (0..self.rank()).rev() {
            c[k] = lin % self.counts[k];
            lin /= self.counts[k];
        }
        c
    }

    /// First element of a tile, per axis.
    pub fn origin(&self, tile: &[u64]) -> Vec<u64> {
        tile.iter().zip(&self.chunk).map(|(t, c)| t * c).collect()
    }

    /// Clipped extent of a tile, per axis.
    pub fn extent(&self, tile: &[u64]) -> Vec<u64> {
        (0..self.rank())
            .map(|k| (self.shape[k] - tile[k] * self.chunk[k]).min(self.chunk[k]))
            .collect()
    }

    /// Elements in a tile.
    pub fn tile_elements(&self, tile: &[u64]) -> u64 {
        self.extent(tile).iter().product()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_clips_edges() {
        let g = Grid::new(&[81, 5], &[9, 2], DType::U8, u64::MAX, "t").unwrap();
        assert_eq!(g.counts(), &[9, 3]);
        assert_eq!(g.extent(&[8, 2]), vec![9, 1]);
        assert_eq!(g.linear(&[1, 2]), Some(5));
        assert_eq!(g.coords(5), vec![1, 2]);
        assert_eq!(g.linear(&[9, 0]), None);
    }

    #[test]
    fn grid_rejects_overflow() {
        let e = Grid::new(&[1 << 40, 1 << 30], &[1, 1], DType::F32, u64::MAX, "t").unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Format(FormatKind::SizeOverflow));
    }
}
