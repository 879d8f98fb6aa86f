//! The reader (spec §4–§9, §11): every structural rule is checked once on open, then accessors slice
//! without re-checking.

use std::cell::RefCell;
use std::path::Path;

use rayon::prelude::*;

use crate::array::{ArraySpec, DType, Grid};
use crate::check::{Checker, Finding};
use crate::codec::{self, DecodeError};
use crate::error::{Error, FormatKind, Location, Result};
use crate::format::*;
use crate::layers;
use crate::limits::Limits;
use crate::meta::{ArrayDescriptor, Metadata};
use crate::open::{self, read, read_section, section_label};
use crate::source::{FileSource, ReadAt};

/// Identifies an array of a [`Reader`] or a [`crate::Writer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ArrayId(pub(crate) usize);

/// An array the reader understands.
#[derive(Debug, Clone)]
pub struct ArrayInfo {
    /// Its descriptor, interpreted.
    pub spec: ArraySpec,
    /// Its chunk grid.
    pub grid: Grid,
    /// Ordinal of its TIDX section.
    pub tile_index_section: u64,
    /// Stored bytes of its tiles.
    pub stored_bytes: u64,
    /// Raw bytes of its tiles.
    pub raw_bytes: u64,
    /// Number of empty tiles.
    pub empty_tiles: u64,
}

/// An array the reader skipped (unknown optional name, dtype or codec), kept for rewriting.
#[derive(Debug, Clone)]
pub struct SkippedArray {
    /// The descriptor as stored.
    pub descriptor: ArrayDescriptor,
    /// Why it was skipped.
    pub reason: String,
    /// Its tile index.
    pub tiles: Vec<TileEntry>,
}

/// Options of a reader.
#[derive(Debug, Clone, Copy)]
pub struct ReadOptions {
    /// Caps on what a file may make the reader allocate.
    pub limits: Limits,
    /// Verify tile checksums before decoding (spec §8.5). On by default; fuzzing builds skip them.
    pub verify_checksums: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            limits: Limits::default(),
            verify_checksums: !cfg!(fuzzing),
        }
    }
}

/// A `.fbtf` file opened for random access.
///
/// ```no_run
/// let r = fbtf::Reader::open("material.fbtf")?;
/// let img = r.read_image(0, 0, 0)?; // view 0, light 0, level 0: [Hf, Wf, C] samples
/// let abrdf = r.read_abrdf(10, 20, 0)?; // flat texel (10, 20): [V, L, C] samples
/// # Ok::<(), fbtf::Error>(())
/// ```
pub struct Reader<S: ReadAt = FileSource> {
    src: S,
    opts: ReadOptions,
    header: Header,
    sections: Vec<SectionEntry>,
    meta: Metadata,
    arrays: Vec<ArrayInfo>,
    tiles: Vec<Vec<TileEntry>>,
    skipped: Vec<SkippedArray>,
    unknown_sections: Vec<usize>,
    notices: Vec<Finding>,
}

impl<S: ReadAt> std::fmt::Debug for Reader<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reader")
            .field("header", &self.header)
            .field("arrays", &self.arrays.len())
            .finish_non_exhaustive()
    }
}

thread_local! {
    static STORED: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
    static RAW: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
    static EXPANDED: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
}

impl Reader<FileSource> {
    /// Open a file with the default [`ReadOptions`].
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path, ReadOptions::default())
    }

    /// Open a file with the given options.
    pub fn open_with(path: impl AsRef<Path>, opts: ReadOptions) -> Result<Self> {
        let path = path.as_ref();
        let src = FileSource::open(path)
            .map_err(|e| Error::io(format!("opening {}", path.display()), e))?;
        Reader::from_source(src, opts)
    }
}

impl Reader<Vec<u8>> {
    /// Read a file held in memory.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<Self> {
        Reader::from_source(bytes, ReadOptions::default())
    }
}

impl<S: ReadAt> Reader<S> {
    /// Open any source, checking every structural rule of the spec (§3–§9) that needs no tile
    /// decoding. The first broken rule is the error.
    pub fn from_source(src: S, opts: ReadOptions) -> Result<Self> {
        let mut chk = Checker::strict();
        let Some(o) = open::open(&src, &opts.limits, &mut chk)? else {
            return Err(Error::usage("file could not be opened"));
        };
        Ok(Self::from_opened(src, opts, o, chk.findings))
    }

    fn from_opened(src: S, opts: ReadOptions, o: open::Opened, notices: Vec<Finding>) -> Self {
        Reader {
            src,
            opts,
            header: o.header,
            sections: o.sections,
            meta: o.meta,
            arrays: o.arrays,
            tiles: o.tiles,
            skipped: o.skipped,
            unknown_sections: o.unknown_sections,
            notices,
        }
    }

    /// Open in collecting mode (the validator's structural pass): every finding is recorded in
    /// `chk`; the reader is returned when the file is usable enough to go on checking its data.
    pub fn open_collecting(src: S, opts: ReadOptions, chk: &mut Checker) -> Result<Option<Self>> {
        let Some(o) = open::open(&src, &opts.limits, chk)? else {
            return Ok(None);
        };
        // In collecting mode the notices are in `chk` with everything else.
        Ok(Some(Self::from_opened(src, opts, o, Vec::new())))
    }

    /// The metadata.
    pub fn meta(&self) -> &Metadata {
        &self.meta
    }
    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }
    /// The section index.
    pub fn sections(&self) -> &[SectionEntry] {
        &self.sections
    }
    /// The options in force.
    pub fn options(&self) -> &ReadOptions {
        &self.opts
    }
    /// The source.
    pub fn source(&self) -> &S {
        &self.src
    }
    /// What was noticed on open (newer minor version, skipped parts).
    pub fn notices(&self) -> &[Finding] {
        &self.notices
    }
    /// Arrays this reader skipped, kept for rewriting.
    pub fn skipped_arrays(&self) -> &[SkippedArray] {
        &self.skipped
    }
    /// Ordinals of unknown optional sections.
    pub fn unknown_sections(&self) -> &[usize] {
        &self.unknown_sections
    }
    /// The bytes of a section (for copying unknown optional sections when rewriting).
    pub fn section_bytes(&self, k: usize) -> Result<Vec<u8>> {
        let e = self
            .sections
            .get(k)
            .ok_or_else(|| Error::usage(format!("no section {k}")))?;
        self.opts
            .limits
            .alloc(e.length, || Location::section(section_label(k, e)))?;
        read_section(&self.src, k, e, &mut Checker::strict())?
            .ok_or_else(|| Error::usage("section could not be read"))
    }

    /// All understood arrays, with their ids.
    pub fn arrays(&self) -> impl Iterator<Item = (ArrayId, &ArrayInfo)> {
        self.arrays.iter().enumerate().map(|(k, a)| (ArrayId(k), a))
    }

    /// Find an array by name and level.
    pub fn array(&self, name: &str, level: u64) -> Option<ArrayId> {
        self.arrays
            .iter()
            .position(|a| a.spec.name == name && a.spec.level == level)
            .map(ArrayId)
    }

    /// Information on an array.
    pub fn info(&self, id: ArrayId) -> &ArrayInfo {
        &self.arrays[id.0]
    }

    /// The tile index of an array.
    pub fn tile_entries(&self, id: ArrayId) -> &[TileEntry] {
        &self.tiles[id.0]
    }

    fn need(&self, name: &str, level: u64) -> Result<ArrayId> {
        self.array(name, level)
            .ok_or_else(|| Error::usage(format!("the file has no array {name}@{level}")))
    }

    /// The stored bytes of a tile, checksum verified, not decoded (for copying).
    pub fn read_stored_tile(&self, id: ArrayId, lin: u64) -> Result<Vec<u8>> {
        let a = &self.arrays[id.0];
        let t = *self.tiles[id.0]
            .get(lin as usize)
            .ok_or_else(|| Error::usage(format!("tile {lin} outside array {}", a.spec.label())))?;
        if t.is_empty() {
            return Ok(Vec::new());
        }
        let mut buf = vec![0u8; t.stored_length as usize];
        self.fetch_verified(&a.spec.label(), &a.grid.coords(lin), &t, &mut buf)?;
        Ok(buf)
    }

    fn fetch_verified(
        &self,
        label: &str,
        coords: &[u64],
        t: &TileEntry,
        buf: &mut [u8],
    ) -> Result<()> {
        read(&self.src, t.offset, buf, "reading a tile")?;
        if self.opts.verify_checksums {
            let c = checksum(buf);
            if c != t.checksum {
                return Err(Error::format(
                    FormatKind::TileChecksum,
                    Location::array(label).tile(coords).at(t.offset),
                    format!(
                        "stored bytes hash to 0x{c:016x}, tile index says 0x{:016x}",
                        t.checksum
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Decode tile `lin` of an array into `dst` (its raw length, spec §8.3).
    fn decode_into(&self, id: ArrayId, lin: u64, dst: &mut [u8]) -> Result<()> {
        let a = &self.arrays[id.0];
        let t = self.tiles[id.0][lin as usize];
        if t.is_empty() {
            dst.fill(0);
            return Ok(());
        }
        let label = a.spec.label();
        let coords = a.grid.coords(lin);
        STORED.with(|s| {
            let mut stored = s.borrow_mut();
            stored.clear();
            stored.resize(t.stored_length as usize, 0);
            self.fetch_verified(&label, &coords, &t, &mut stored)?;
            codec::decode(&a.spec.codecs, a.spec.dtype, &stored, dst).map_err(|e| {
                let loc = Location::array(label.clone()).tile(&coords).at(t.offset);
                match e {
                    DecodeError::Malformed(m) => Error::format(FormatKind::Decompress, loc, m),
                    DecodeError::Length { declared, found } => Error::format(
                        FormatKind::DecodedLength,
                        loc,
                        format!("raw_length is {declared} but {found}"),
                    ),
                }
            })
        })?;
        if a.spec.dtype == DType::Bit {
            let n = a.grid.tile_elements(&coords);
            let used = (n % 8) as u32;
            if used != 0
                && let Some(&last) = dst.last()
                && last >> used != 0
            {
                return Err(Error::format(
                    FormatKind::BitPadding,
                    Location::array(label).tile(&coords).at(t.offset),
                    format!(
                        "last byte 0x{last:02x} has unused bits set, expected zero above bit {used}"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The raw bytes of one tile (spec §8.3: C order over the clipped extent; `bit` arrays packed).
    pub fn read_tile(&self, id: ArrayId, tile: &[u64]) -> Result<Vec<u8>> {
        let a = &self.arrays[id.0];
        let lin = a.grid.linear(tile).ok_or_else(|| {
            Error::usage(format!(
                "tile {tile:?} outside the grid {:?} of {}",
                a.grid.counts(),
                a.spec.label()
            ))
        })?;
        let raw = a
            .spec
            .dtype
            .raw_len(a.grid.tile_elements(tile))
            .unwrap_or(u64::MAX);
        let n = self
            .opts
            .limits
            .alloc(raw, || Location::array(a.spec.label()).tile(tile))?;
        let mut out = vec![0u8; n];
        self.decode_into(id, lin, &mut out)?;
        Ok(out)
    }

    /// Call `f(tile coordinates, elements)` for every tile of an array, in parallel; elements are
    /// in the API form (C order over the tile extent, `bit` expanded to one byte per element).
    /// This is the fastest way to stream a whole array.
    pub fn for_each_tile<F>(&self, id: ArrayId, f: F) -> Result<()>
    where
        F: Fn(&[u64], &[u8]) + Sync,
    {
        let a = &self.arrays[id.0];
        first_error((0..a.grid.tile_count()).into_par_iter().map(|lin| {
            let coords = a.grid.coords(lin);
            (
                lin,
                self.with_tile_elements(id, lin, &coords, |e| f(&coords, e)),
            )
        }))
    }

    fn with_tile_elements<R>(
        &self,
        id: ArrayId,
        lin: u64,
        coords: &[u64],
        f: impl FnOnce(&[u8]) -> R,
    ) -> Result<R> {
        let a = &self.arrays[id.0];
        let n = a.grid.tile_elements(coords);
        let raw_len = a.spec.dtype.raw_len(n).unwrap_or(u64::MAX) as usize;
        RAW.with(|r| {
            let mut raw = r.borrow_mut();
            raw.clear();
            raw.resize(raw_len, 0);
            self.decode_into(id, lin, &mut raw)?;
            if a.spec.dtype == DType::Bit {
                EXPANDED.with(|x| {
                    let mut ex = x.borrow_mut();
                    ex.clear();
                    ex.extend((0..n as usize).map(|k| (raw[k / 8] >> (k % 8)) & 1));
                    Ok(f(&ex))
                })
            } else {
                Ok(f(&raw))
            }
        })
    }

    /// Read a box of an array: `extent` elements from `start` on each axis, in C order, in the API
    /// form (`bit` expanded to one byte 0/1 per element). Tiles are decoded in parallel.
    pub fn read_region(&self, id: ArrayId, start: &[u64], extent: &[u64]) -> Result<Vec<u8>> {
        let a = &self.arrays[id.0];
        let rank = a.grid.rank();
        let shape = a.grid.shape();
        if start.len() != rank
            || extent.len() != rank
            || (0..rank).any(|k| {
                extent[k] == 0 || start[k].checked_add(extent[k]).is_none_or(|e| e > shape[k])
            })
        {
            return Err(Error::usage(format!(
                "region start {start:?} extent {extent:?} is not inside {} of shape {shape:?}",
                a.spec.label()
            )));
        }
        let elem = a.spec.dtype.size();
        let bytes = extent
            .iter()
            .try_fold(elem as u64, |acc, &e| acc.checked_mul(e))
            .unwrap_or(u64::MAX);
        let n = self
            .opts
            .limits
            .alloc(bytes, || Location::array(a.spec.label()))?;
        let mut out = vec![0u8; n];
        let chunk = a.grid.chunk_shape();
        let lo: Vec<u64> = (0..rank).map(|k| start[k] / chunk[k]).collect();
        let hi: Vec<u64> = (0..rank)
            .map(|k| (start[k] + extent[k] - 1) / chunk[k])
            .collect();
        // Split the output into contiguous slabs along the first axis whose tiles vary, when all
        // slower axes have extent 1: slabs then decode in parallel without sharing memory.
        let split = (0..rank).find(|&k| hi[k] > lo[k]);
        let contiguous = split.is_some_and(|k| extent[..k].iter().all(|&e| e == 1));
        match split {
            Some(k) if contiguous => {
                let inner: u64 = extent[k + 1..].iter().product::<u64>() * elem as u64;
                let mut slabs: Vec<(u64, &mut [u8])> = Vec::new();
                let mut rest: &mut [u8] = &mut out;
                for t in lo[k]..=hi[k] {
                    let a0 = (t * chunk[k]).max(start[k]);
                    let a1 = ((t + 1) * chunk[k]).min(start[k] + extent[k]);
                    let (head, tail) = rest.split_at_mut(((a1 - a0) * inner) as usize);
                    slabs.push((t, head));
                    rest = tail;
                }
                first_error(slabs.into_par_iter().map(|(t, slab)| {
                    let mut s_start = start.to_vec();
                    let mut s_ext = extent.to_vec();
                    s_start[k] = (t * chunk[k]).max(start[k]);
                    s_ext[k] = ((t + 1) * chunk[k]).min(start[k] + extent[k]) - s_start[k];
                    let mut tlo = lo.clone();
                    let mut thi = hi.clone();
                    tlo[k] = t;
                    thi[k] = t;
                    (t, self.fill_box(id, &tlo, &thi, &s_start, &s_ext, slab))
                }))?;
            }
            _ => self.fill_box(id, &lo, &hi, start, extent, &mut out)?,
        }
        Ok(out)
    }

    /// Decode the tiles `lo..=hi` and scatter them into `dst`, the box `start + extent`.
    fn fill_box(
        &self,
        id: ArrayId,
        lo: &[u64],
        hi: &[u64],
        start: &[u64],
        extent: &[u64],
        dst: &mut [u8],
    ) -> Result<()> {
        let a = &self.arrays[id.0];
        let elem = a.spec.dtype.size();
        let mut t = lo.to_vec();
        loop {
            let lin = a.grid.linear(&t).unwrap_or(0);
            let origin = a.grid.origin(&t);
            let text = a.grid.extent(&t);
            self.with_tile_elements(id, lin, &t, |src| {
                scatter(src, &origin, &text, dst, start, extent, elem)
            })?;
            // Odometer over the tile box.
            let mut k = t.len();
            loop {
                if k == 0 {
                    return Ok(());
                }
                k -= 1;
                if t[k] < hi[k] {
                    t[k] += 1;
                    break;
                }
                t[k] = lo[k];
            }
        }
    }

    /// A whole array in the API form.
    pub fn read_array(&self, id: ArrayId) -> Result<Vec<u8>> {
        let shape = self.arrays[id.0].grid.shape().to_vec();
        self.read_region(id, &vec![0; shape.len()], &shape)
    }

    /// One `(view, light)` image of `reflectance` at a level: `[Hf, Wf, C]` elements of the
    /// sample encoding's dtype, row `j = 0` first (spec §2.3).
    pub fn read_image(&self, view: u64, light: u64, level: u64) -> Result<Vec<u8>> {
        let id = self.need(layers::REFLECTANCE, level)?;
        let s = self.arrays[id.0].grid.shape().to_vec();
        self.read_region(id, &[view, light, 0, 0, 0], &[1, 1, s[2], s[3], s[4]])
            .map_err(|e| self.index_usage(e, view, light))
    }

    fn index_usage(&self, e: Error, view: u64, light: u64) -> Error {
        match e {
            Error::Usage(_) => Error::usage(format!(
                "view {view} / light {light} outside the {} views x {} lights of the file",
                self.meta.views.len(),
                self.meta.lights.len()
            )),
            e => e,
        }
    }

    /// One flat texel's ABRDF `(a, b)` (column, row) at a level: `[V, L, C]` elements.
    pub fn read_abrdf(&self, a: u64, b: u64, level: u64) -> Result<Vec<u8>> {
        let id = self.need(layers::REFLECTANCE, level)?;
        let s = self.arrays[id.0].grid.shape().to_vec();
        self.read_region(id, &[0, 0, b, a, 0], &[s[0], s[1], 1, 1, s[4]])
    }

    /// The visibility mask of a view at a level: `[Hf, Wf]` bytes, 1 = defined. Without a `mask`
    /// array every sample is defined (spec §9.2).
    pub fn read_mask(&self, view: u64, level: u64) -> Result<Vec<u8>> {
        match self.array(layers::MASK, level) {
            Some(id) => {
                let s = self.arrays[id.0].grid.shape().to_vec();
                self.read_region(id, &[view, 0, 0], &[1, s[1], s[2]])
            }
            None => {
                let r = self.need(layers::REFLECTANCE, level)?;
                let s = self.arrays[r.0].grid.shape();
                if view >= s[0] {
                    return Err(Error::usage(format!(
                        "view {view} outside the {} views",
                        s[0]
                    )));
                }
                Ok(vec![1; (s[2] * s[3]) as usize])
            }
        }
    }

    /// `vdim_ref` at a level as `[H, W, 2]` floats.
    pub fn read_vdim_ref(&self, level: u64) -> Result<Vec<f32>> {
        let id = self.need(layers::VDIM_REF, level)?;
        Ok(to_f32(DType::F32, &self.read_array(id)?))
    }

    /// `vdim_offset` of one view at a level as `[H, W, 2]` floats.
    pub fn read_vdim_offset(&self, view: u64, level: u64) -> Result<Vec<f32>> {
        let id = self.need(layers::VDIM_OFFSET, level)?;
        let a = &self.arrays[id.0];
        let s = a.grid.shape().to_vec();
        let bytes = self.read_region(id, &[view, 0, 0, 0], &[1, s[1], s[2], 2])?;
        Ok(to_f32(a.spec.dtype, &bytes))
    }

    /// Decode every tile of an array (in parallel) and return each tile's error (FB5007–FB5011),
    /// for the validator. I/O errors are returned as `Err`.
    pub fn tile_errors(&self, id: ArrayId) -> Result<Vec<Error>> {
        let a = &self.arrays[id.0];
        let errs: Vec<Error> = (0..a.grid.tile_count())
            .into_par_iter()
            .filter_map(|lin| {
                let coords = a.grid.coords(lin);
                self.with_tile_elements(id, lin, &coords, |_| ()).err()
            })
            .collect();
        if let Some(pos) = errs.iter().position(|e| matches!(e, Error::Io { .. })) {
            return Err(errs
                .into_iter()
                .nth(pos)
                .unwrap_or_else(|| Error::usage("I/O")));
        }
        Ok(errs)
    }

    /// Non-zero padding bytes between tiles of DATA sections (FB5010), at most one error per gap.
    pub fn padding_errors(&self) -> Result<Vec<Error>> {
        let mut chk = Checker::collecting(usize::MAX);
        check_data_padding(
            &self.src,
            &self.sections,
            &self.tiles,
            &self.skipped,
            &mut chk,
        )?;
        Ok(chk
            .findings
            .into_iter()
            .map(|f| Error::format(FormatKind::DataPadding, f.location, f.message))
            .collect())
    }

    /// Decode every tile of every understood array and check the padding of every DATA section:
    /// the rules of `validate --deep` (FB5007–FB5011). Returns the first error.
    pub fn verify_data(&self) -> Result<()> {
        for (id, _) in self.arrays() {
            self.for_each_tile(id, |_, _| {})?;
        }
        check_data_padding(
            &self.src,
            &self.sections,
            &self.tiles,
            &self.skipped,
            &mut Checker::strict(),
        )
    }
}

/// The error of the lowest key, so that parallel decoding reports the same error on every run
/// (the one a sequential reader would meet first).
fn first_error(results: impl ParallelIterator<Item = (u64, Result<()>)>) -> Result<()> {
    match results
        .filter_map(|(k, r)| r.err().map(|e| (k, e)))
        .min_by_key(|(k, _)| *k)
    {
        Some((_, e)) => Err(e),
        None => Ok(()),
    }
}

/// Convert elements of a numeric dtype to `f32` (`u8`/`u16`/`u32` as plain numbers).
pub fn to_f32(dtype: DType, bytes: &[u8]) -> Vec<f32> {
    match dtype {
        DType::U8 | DType::Bit => bytes.iter().map(|&b| b as f32).collect(),
        DType::U16 => bytes
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]) as f32)
            .collect(),
        DType::U32 => bytes
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32)
            .collect(),
        DType::F16 => bytes
            .chunks_exact(2)
            .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
            .collect(),
        DType::F32 => bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    }
}

/// Copy the intersection of a tile (`src`, box `so + se`) into a region (`dst`, box `d_o + de`).
fn scatter(
    src: &[u8],
    so: &[u64],
    se: &[u64],
    dst: &mut [u8],
    d_o: &[u64],
    de: &[u64],
    elem: usize,
) {
    let rank = so.len();
    let lo: Vec<u64> = (0..rank).map(|k| so[k].max(d_o[k])).collect();
    let hi: Vec<u64> = (0..rank)
        .map(|k| (so[k] + se[k]).min(d_o[k] + de[k]))
        .collect();
    if (0..rank).any(|k| lo[k] >= hi[k]) {
        return;
    }
    // Strides in elements.
    let mut ss = vec![1u64; rank];
    let mut ds = vec![1u64; rank];
    for k in (0..rank.saturating_sub(1)).rev() {
        ss[k] = ss[k + 1] * se[k + 1];
        ds[k] = ds[k + 1] * de[k + 1];
    }
    // Merge trailing axes that are whole in both boxes into one contiguous run.
    let mut run_axis = rank - 1;
    while run_axis > 0 {
        let k = run_axis;
        let whole =
            lo[k] == so[k] && hi[k] == so[k] + se[k] && lo[k] == d_o[k] && hi[k] == d_o[k] + de[k];
        if whole {
            run_axis -= 1;
        } else {
            break;
        }
    }
    let run = ((hi[run_axis] - lo[run_axis]) * ss[run_axis]) as usize * elem;
    let mut idx: Vec<u64> = lo[..run_axis].to_vec();
    loop {
        let mut so_off = (lo[run_axis] - so[run_axis]) * ss[run_axis];
        let mut do_off = (lo[run_axis] - d_o[run_axis]) * ds[run_axis];
        for k in 0..run_axis {
            so_off += (idx[k] - so[k]) * ss[k];
            do_off += (idx[k] - d_o[k]) * ds[k];
        }
        let s0 = so_off as usize * elem;
        let d0 = do_off as usize * elem;
        dst[d0..d0 + run].copy_from_slice(&src[s0..s0 + run]);
        let mut k = run_axis;
        loop {
            if k == 0 {
                return;
            }
            k -= 1;
            if idx[k] + 1 < hi[k] {
                idx[k] += 1;
                break;
            }
            idx[k] = lo[k];
        }
    }
}

/// Bytes of DATA sections outside every tile must be zero (spec §6.3, FB5010).
fn check_data_padding<S: ReadAt>(
    src: &S,
    sections: &[SectionEntry],
    tiles: &[Vec<TileEntry>],
    skipped: &[SkippedArray],
    chk: &mut Checker,
) -> Result<()> {
    let mut ranges: Vec<(u64, u64)> = tiles
        .iter()
        .chain(skipped.iter().map(|s| &s.tiles))
        .flatten()
        .filter(|t| !t.is_empty())
        .map(|t| (t.offset, t.offset + t.stored_length))
        .collect();
    ranges.sort_unstable();
    let mut buf = vec![0u8; 1 << 16];
    for s in sections.iter().filter(|s| &s.kind == b"DATA") {
        let (s0, s1) = (s.offset, s.offset + s.length);
        let mut pos = s0;
        let k = ranges.partition_point(|r| r.1 <= s0);
        let mut holes = Vec::new();
        for r in ranges[k..].iter().take_while(|r| r.0 < s1) {
            if r.0 > pos {
                holes.push((pos, r.0));
            }
            pos = pos.max(r.1);
        }
        if pos < s1 {
            holes.push((pos, s1));
        }
        for (mut a, b) in holes {
            while a < b {
                let n = ((b - a) as usize).min(buf.len());
                read(src, a, &mut buf[..n], "reading DATA padding")?;
                if let Some(p) = buf[..n].iter().position(|&x| x != 0) {
                    chk.report(Error::format(
                        FormatKind::DataPadding,
                        Location::section("DATA").at(a + p as u64),
                        format!("byte 0x{:02x} between tiles, expected 0", buf[p]),
                    ))?;
                    break;
                }
                a += n as u64;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::scatter;

    #[test]
    fn scatter_copies_the_intersection() {
        // A 2x3 tile at (1, 1) into a 3x4 region at (0, 0).
        let src: Vec<u8> = (1..=6).collect();
        let mut dst = vec![0u8; 12];
        scatter(&src, &[1, 1], &[2, 3], &mut dst, &[0, 0], &[3, 4], 1);
        assert_eq!(dst, vec![0, 0, 0, 0, 0, 1, 2, 3, 0, 4, 5, 6]);
        // Only part of the tile falls in the region.
        let mut dst = vec![0u8; 2];
        scatter(&src, &[1, 1], &[2, 3], &mut dst, &[2, 2], &[1, 2], 1);
        assert_eq!(dst, vec![5, 6]);
    }
}
