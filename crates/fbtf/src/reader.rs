//! The reader (spec §4–§9, §11): every structural rule is checked once on open, then accessors slice
//! without re-checking.

use std::cell::RefCell;
use std::path::Path;
use std::sync::{Arc, Mutex};

use rayon::prelude::*;

use crate::array::{ArrayId, DType};
use crate::check::{Checker, Finding};
use crate::codec::{self, DecodeError};
use crate::error::{Error, FormatKind, Location, Result};
use crate::factor::{FactorModel, Factors};
use crate::format::*;
use crate::layers;
use crate::limits::Limits;
use crate::meta::{Metadata, SampleEncoding};
use crate::open::{self, ArrayInfo, SkippedArray, read};
use crate::source::{FileSource, ReadAt};

/// Options of a reader. Non-exhaustive: start from `ReadOptions::default()` and use the `with_*`
/// methods (or set fields), so that new options do not break callers.
#[non_exhaustive]
#[derive(Debug, Clone, Copy)]
pub struct ReadOptions {
    /// Caps on what a file may make the reader allocate.
    pub limits: Limits,
    /// Verify tile checksums before decoding (spec §8.5). On by default; fuzzing builds skip them.
    pub verify_checksums: bool,
    /// The minor version the reader implements: [`crate::format::MINOR_VERSION`] by default. A
    /// lower value reads a file as a reader of that version would (the layers later versions
    /// define become unknown names), to check what older readers do with a file.
    pub reader_minor: u16,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            limits: Limits::default(),
            verify_checksums: !cfg!(fuzzing),
            reader_minor: crate::format::MINOR_VERSION,
        }
    }
}

impl ReadOptions {
    /// With these limits.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }
    /// Whether tile checksums are verified before decoding.
    pub fn with_verify_checksums(mut self, on: bool) -> Self {
        self.verify_checksums = on;
        self
    }
    /// Read as a reader of minor version `minor` (clamped to this crate's).
    pub fn with_reader_minor(mut self, minor: u16) -> Self {
        self.reader_minor = minor.min(crate::format::MINOR_VERSION);
        self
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
    pub(crate) src: S,
    pub(crate) opts: ReadOptions,
    pub(crate) header: Header,
    pub(crate) sections: Vec<SectionEntry>,
    pub(crate) meta: Metadata,
    pub(crate) arrays: Vec<ArrayInfo>,
    pub(crate) tiles: Vec<Vec<TileEntry>>,
    pub(crate) skipped: Vec<SkippedArray>,
    pub(crate) unknown_sections: Vec<usize>,
    pub(crate) notices: Vec<Finding>,
    /// The factors of each level decoded so far (annex FZ): as large as the stored factors.
    pub(crate) factors: Mutex<Vec<(u64, Arc<Factors>)>>,
    /// The cast surfaces of each level prepared so far (annex VC).
    pub(crate) casts: Mutex<Vec<(u64, Arc<Cast>)>>,
}

/// What casting a level's offsets needs (annex VC.2), prepared once per level.
pub(crate) struct Cast {
    surface: crate::vdim_cast::CastSurface,
    grid: crate::vdim_cast::CastGrid,
    /// `Z` of step 6: the zenith view's mean flat coordinates.
    zenith: Vec<[f64; 2]>,
    /// Each view's offsets once cast, kept while they fit half of `Limits::max_alloc_bytes`.
    views: Mutex<Vec<Option<Arc<Vec<f32>>>>>,
}

impl<S: ReadAt> std::fmt::Debug for Reader<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reader")
            .field("header", &self.header)
            .field("arrays", &self.arrays.len())
            .finish_non_exhaustive()
    }
}

// Per-thread scratch buffers for decoding tiles: reused across reads so that streaming many tiles
// allocates once, but never kept above `SCRATCH_RETAIN` bytes once a read is done (one huge tile
// must not pin its size in every worker thread for the life of the process).
thread_local! {
    static STORED: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
    static RAW: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
    static EXPANDED: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
}

/// The most bytes one per-thread scratch buffer keeps between reads.
pub(crate) const SCRATCH_RETAIN: usize = 4 << 20;

fn release(v: &mut Vec<u8>) {
    if v.capacity() > SCRATCH_RETAIN {
        *v = Vec::new();
    }
}

/// The bytes held by this thread's scratch buffers (for tests of the bound).
#[cfg(test)]
pub(crate) fn scratch_capacity() -> usize {
    STORED.with(|s| s.borrow().capacity())
        + RAW.with(|s| s.borrow().capacity())
        + EXPANDED.with(|s| s.borrow().capacity())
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
        let Some(o) = open::open(&src, &opts.limits, opts.reader_minor, &mut chk)? else {
            return Err(Error::usage("file could not be opened"));
        };
        Ok(Self::from_opened(src, opts, o, chk.findings))
    }

    pub(crate) fn from_opened(
        src: S,
        opts: ReadOptions,
        o: open::Opened,
        notices: Vec<Finding>,
    ) -> Self {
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
            factors: Mutex::new(Vec::new()),
            casts: Mutex::new(Vec::new()),
        }
    }

    /// The metadata.
    pub fn meta(&self) -> &Metadata {
        &self.meta
    }
    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }
    /// What was noticed on open (newer minor version, skipped parts).
    pub fn notices(&self) -> &[Finding] {
        &self.notices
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

    fn need(&self, name: &str, level: u64) -> Result<ArrayId> {
        self.array(name, level)
            .ok_or_else(|| Error::usage(format!("the file has no array {name}@{level}")))
    }

    pub(crate) fn fetch_verified(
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
            let fetched = self.fetch_verified(&label, &coords, &t, &mut stored);
            let decoded =
                fetched.map(|()| codec::decode(&a.spec.codecs, a.spec.dtype, &stored, dst));
            release(&mut stored);
            decoded?.map_err(|e| {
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

    pub(crate) fn with_tile_elements<R>(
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
            let result = match self.decode_into(id, lin, &mut raw) {
                Err(e) => Err(e),
                Ok(()) if a.spec.dtype == DType::Bit => EXPANDED.with(|x| {
                    let mut ex = x.borrow_mut();
                    ex.clear();
                    ex.extend((0..n as usize).map(|k| (raw[k / 8] >> (k % 8)) & 1));
                    let r = f(&ex);
                    release(&mut ex);
                    Ok(r)
                }),
                Ok(()) => Ok(f(&raw)),
            };
            release(&mut raw);
            result
        })
    }

    /// Read a box of an array: `extent` elements from `start` on each axis, in C order, in the API
    /// form (`bit` expanded to one byte 0/1 per element). Tiles are decoded in parallel.
    pub fn read_region(&self, id: ArrayId, start: &[u64], extent: &[u64]) -> Result<Vec<u8>> {
        let n = self.region_bytes(id, start, extent)?;
        let mut out = vec![0u8; n];
        self.read_region_into(id, start, extent, &mut out)?;
        Ok(out)
    }

    /// The byte length of a region in the API form, checked against the array and the limits.
    fn region_bytes(&self, id: ArrayId, start: &[u64], extent: &[u64]) -> Result<usize> {
        let a = self.array_info(id)?;
        self.box_bytes(
            a.grid.shape(),
            start,
            extent,
            a.spec.dtype.size(),
            &a.spec.label(),
        )
    }

    /// Bytes of a region of `elem`-byte elements inside `shape` (labelled `label` in errors),
    /// checked against the shape and the allocation limit.
    fn box_bytes(
        &self,
        shape: &[u64],
        start: &[u64],
        extent: &[u64],
        elem: usize,
        label: &str,
    ) -> Result<usize> {
        let rank = shape.len();
        if start.len() != rank
            || extent.len() != rank
            || (0..rank).any(|k| {
                extent[k] == 0 || start[k].checked_add(extent[k]).is_none_or(|e| e > shape[k])
            })
        {
            return Err(Error::usage(format!(
                "region start {start:?} extent {extent:?} is not inside {label} of shape {shape:?}"
            )));
        }
        let bytes = extent
            .iter()
            .try_fold(elem as u64, |acc, &e| acc.checked_mul(e))
            .unwrap_or(u64::MAX);
        self.opts
            .limits
            .alloc(bytes, || Location::array(label.to_string()))
    }

    fn array_info(&self, id: ArrayId) -> Result<&ArrayInfo> {
        self.arrays
            .get(id.0)
            .ok_or_else(|| Error::usage(format!("array id {} is not of this reader", id.0)))
    }

    /// [`Reader::read_region`] into the caller's buffer, which must hold exactly the region's
    /// bytes (`product(extent) × element size`; `bit` as one byte per element).
    pub fn read_region_into(
        &self,
        id: ArrayId,
        start: &[u64],
        extent: &[u64],
        out: &mut [u8],
    ) -> Result<()> {
        let n = self.region_bytes(id, start, extent)?;
        if out.len() != n {
            return Err(Error::usage(format!(
                "a buffer of {} bytes for a region of {n} bytes of {}",
                out.len(),
                self.arrays[id.0].spec.label()
            )));
        }
        // `region_bytes` proved the box inside the array
        let a = &self.arrays[id.0];
        let rank = a.grid.rank();
        let elem = a.spec.dtype.size();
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
                let mut rest: &mut [u8] = out;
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
            _ => self.fill_box(id, &lo, &hi, start, extent, out)?,
        }
        Ok(())
    }

    /// A region as elements of their own type `T` (its dtype must be `T::DTYPE`, or `bit` for
    /// `u8`), into the caller's buffer of `product(extent)` elements; decoded in place, no copy.
    ///
    /// ```
    /// # use fbtf::*;
    /// # let meta = Metadata::new("d", Resolution { width: 2, height: 1 }, Resolution { width: 2, height: 1 },
    /// #     DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]), DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
    /// #     Samples::rgb(SampleEncoding::F32Linear), Provenance::this_tool("doc", vec![]));
    /// # let mut w = Writer::in_memory(meta, WriterOptions::default())?;
    /// # let id = w.add_array(ArraySpec::new("reflectance", 0, DType::F32, &[1, 1, 1, 2, 3], &[1, 1, 1, 2, 3]))?;
    /// # let v: Vec<u8> = (0..6).flat_map(|k| (k as f32 * 0.5).to_le_bytes()).collect();
    /// # w.write_array(id, &v)?;
    /// # let r = Reader::from_bytes(w.finish()?)?;
    /// let id = r.array("reflectance", 0).unwrap();
    /// let mut texel = [0f32; 3];
    /// r.read_region_as(id, &[0, 0, 0, 1, 0], &[1, 1, 1, 1, 3], &mut texel)?;
    /// assert_eq!(texel, [1.5, 2.0, 2.5]);
    /// # Ok::<(), fbtf::Error>(())
    /// ```
    pub fn read_region_as<T: Element>(
        &self,
        id: ArrayId,
        start: &[u64],
        extent: &[u64],
        out: &mut [T],
    ) -> Result<()> {
        let dtype = self.array_info(id)?.spec.dtype;
        if dtype != T::DTYPE && !(T::DTYPE == DType::U8 && dtype == DType::Bit) {
            return Err(Error::usage(format!(
                "{} holds {} elements, asked for {}",
                self.arrays[id.0].spec.label(),
                dtype.name(),
                T::DTYPE.name()
            )));
        }
        self.read_region_into(id, start, extent, bytemuck::cast_slice_mut(out))?;
        T::from_le_in_place(out);
        Ok(())
    }

    /// A region of any numeric array converted to `f32` (integers as plain numbers, no sRGB
    /// decoding: see [`Reader::read_image_linear_into`] for samples), into the caller's buffer of
    /// `product(extent)` elements.
    pub fn read_region_f32_into(
        &self,
        id: ArrayId,
        start: &[u64],
        extent: &[u64],
        out: &mut [f32],
    ) -> Result<()> {
        let dtype = self.array_info(id)?.spec.dtype;
        if dtype == DType::F32 {
            return self.read_region_as(id, start, extent, out);
        }
        let n = self.region_bytes(id, start, extent)?;
        if n / dtype.size() != out.len() {
            return Err(Error::usage(format!(
                "a buffer of {} elements for a region of {} elements of {}",
                out.len(),
                n / dtype.size(),
                self.arrays[id.0].spec.label()
            )));
        }
        let mut raw = vec![0u8; n];
        self.read_region_into(id, start, extent, &mut raw)?;
        convert_f32(dtype, &raw, out);
        Ok(())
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
            let lin = a.grid.linear(&t).ok_or_else(|| {
                Error::usage(format!("tile {t:?} outside the grid of {}", a.spec.label()))
            })?;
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

    /// The levels (§9.8) that hold reflectance, stored or factorized (§9.11), finest first.
    pub fn reflectance_levels(&self) -> Vec<u64> {
        let mut v: Vec<u64> = self
            .arrays()
            .filter(|(_, a)| {
                a.spec.name == layers::REFLECTANCE || a.spec.name == layers::FACTOR_SPATIAL
            })
            .map(|(_, a)| a.spec.level)
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Whether the reflectance of a level is factorized (annex FZ) rather than stored.
    pub fn is_factorized(&self, level: u64) -> bool {
        self.array(layers::FACTOR_SPATIAL, level).is_some()
    }

    /// The shape `[V, L, Hf, Wf, C]` of the reflectance at a level, stored or factorized.
    pub fn reflectance_shape(&self, level: u64) -> Result<[u64; 5]> {
        if let Some(id) = self.array(layers::REFLECTANCE, level) {
            let s = self.arrays[id.0].grid.shape();
            return Ok([s[0], s[1], s[2], s[3], s[4]]);
        }
        let id = self.array(layers::FACTOR_SPATIAL, level).ok_or_else(|| {
            Error::usage(format!(
                "the file has no reflectance or factor_spatial at level {level}"
            ))
        })?;
        let s = self.arrays[id.0].grid.shape();
        Ok([
            self.meta.views.len() as u64,
            self.meta.lights.len() as u64,
            s[2],
            s[3],
            s[0],
        ])
    }

    /// The decoded factors of a level (annex FZ), `None` where the reflectance is stored. Decoded
    /// once per level and kept (their size is the size of the stored factors, as `f32`); the
    /// attributes are checked (FB6014) and every value must be finite (FB6015).
    pub fn factors(&self, level: u64) -> Result<Option<Arc<Factors>>> {
        let Some(sid) = self.array(layers::FACTOR_SPATIAL, level) else {
            return Ok(None);
        };
        if let Some((_, f)) = self
            .factors
            .lock()
            .map_err(|_| Error::usage("a thread panicked while decoding factors"))?
            .iter()
            .find(|(l, _)| *l == level)
        {
            return Ok(Some(f.clone()));
        }
        let aid = self.need(layers::FACTOR_ANGULAR, 0)?;
        let aspec = &self.arrays[aid.0].spec;
        let model = FactorModel::from_spec(aspec)?;
        let finite = |id: ArrayId| -> Result<Vec<f32>> {
            let v = to_f32(DType::F16, &self.read_array(id)?);
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::format(
                    FormatKind::FactorValue,
                    Location::array(self.arrays[id.0].spec.label()),
                    format!("element {k} is {}, expected a finite value", v[k]),
                ));
            }
            Ok(v)
        };
        let ss = self.arrays[sid.0].grid.shape();
        let ash = self.arrays[aid.0].grid.shape();
        let (nv, nl) = (self.meta.views.len() as u64, self.meta.lights.len() as u64);
        if ash != [ss[0], ss[1], nv, nl] {
            // open refuses this (FB4010); a reader opened in collecting mode may still ask
            return Err(Error::format(
                FormatKind::LayerShape,
                Location::array(self.arrays[sid.0].spec.label()),
                format!("factor shapes {ss:?} and {ash:?} disagree on channels or components"),
            ));
        }
        let f = Arc::new(Factors {
            model,
            channels: ss[0] as usize,
            n: ss[1] as usize,
            views: self.meta.views.len(),
            lights: self.meta.lights.len(),
            height: ss[2] as usize,
            width: ss[3] as usize,
            angular: finite(aid)?,
            spatial: finite(sid)?,
            visibility: match self.array(layers::FACTOR_VISIBILITY, level) {
                Some(id) => {
                    let q = self.read_array(id)?;
                    let want = ss[2] as usize * ss[3] as usize * nl as usize;
                    if q.len() != want {
                        // open refuses this (FB4010); a collecting reader may still ask
                        return Err(Error::format(
                            FormatKind::LayerShape,
                            Location::array(self.arrays[id.0].spec.label()),
                            format!(
                                "{} elements, expected {want} (lights × flat texels)",
                                q.len()
                            ),
                        ));
                    }
                    Some(q)
                }
                None => None,
            },
        });
        if let Ok(mut cache) = self.factors.lock() {
            cache.push((level, f.clone()));
        }
        Ok(Some(f))
    }

    /// A region `[v, l, b, a, c]` of the reflectance at a level in the API form (elements of the
    /// sample encoding's dtype, C order): read from `reflectance`, or decoded from the factors
    /// (annex FZ.2.4) where the level is factorized.
    pub fn read_reflectance_region(
        &self,
        level: u64,
        start: &[u64; 5],
        extent: &[u64; 5],
    ) -> Result<Vec<u8>> {
        let n = self.reflectance_region_len(level, start, extent)?;
        let mut out = vec![0u8; n * self.meta.samples.encoding.dtype().size()];
        self.read_reflectance_region_into(level, start, extent, &mut out)?;
        Ok(out)
    }

    /// [`Reader::read_reflectance_region`] into the caller's buffer.
    pub fn read_reflectance_region_into(
        &self,
        level: u64,
        start: &[u64; 5],
        extent: &[u64; 5],
        out: &mut [u8],
    ) -> Result<()> {
        if let Some(id) = self.array(layers::REFLECTANCE, level) {
            return self.read_region_into(id, start, extent, out);
        }
        let n = self.reflectance_region_len(level, start, extent)?;
        let enc = self.meta.samples.encoding;
        if out.len() != n * enc.dtype().size() {
            return Err(Error::usage(format!(
                "a buffer of {} bytes for {n} samples of {} bytes",
                out.len(),
                enc.dtype().size()
            )));
        }
        let f = self.need_factors(level)?;
        let mut x = vec![0f32; n];
        decode_factored(&f, start, extent, &mut x);
        f.encode(enc, &x, out);
        Ok(())
    }

    /// A region of the reflectance as linear values (spec §9.1: `u8_srgb` through the sRGB curve
    /// of [`crate::colour`], `f16`/`f32` as stored; a factorized level decoded to its encoding
    /// first, so that both give what the samples' bytes say).
    pub fn read_reflectance_linear_into(
        &self,
        level: u64,
        start: &[u64; 5],
        extent: &[u64; 5],
        out: &mut [f32],
    ) -> Result<()> {
        if let Some(id) = self.array(layers::REFLECTANCE, level) {
            return self.read_samples_linear(id, start, extent, out);
        }
        let n = self.reflectance_region_len(level, start, extent)?;
        if out.len() != n {
            return Err(Error::usage(format!(
                "a buffer of {} elements for {n} samples",
                out.len()
            )));
        }
        let f = self.need_factors(level)?;
        decode_factored(&f, start, extent, out);
        f.linearize(self.meta.samples.encoding, out);
        Ok(())
    }

    fn need_factors(&self, level: u64) -> Result<Arc<Factors>> {
        self.factors(level)?.ok_or_else(|| {
            Error::usage(format!(
                "the file has no reflectance or factor_spatial at level {level}"
            ))
        })
    }

    /// Samples in a region of the reflectance, checked against its shape and the limits.
    fn reflectance_region_len(
        &self,
        level: u64,
        start: &[u64; 5],
        extent: &[u64; 5],
    ) -> Result<usize> {
        if let Some(id) = self.array(layers::REFLECTANCE, level) {
            let n = self.region_bytes(id, start, extent)?;
            return Ok(n / self.arrays[id.0].spec.dtype.size());
        }
        // decoded as f32 values: the limit is on those
        let shape = self.reflectance_shape(level)?;
        let label = format!("the reflectance@{level} (factor_spatial@{level})");
        Ok(self.box_bytes(&shape, start, extent, 4, &label)? / 4)
    }

    /// One `(view, light)` image of the reflectance at a level: `[Hf, Wf, C]` elements of the
    /// sample encoding's dtype, row `j = 0` first (spec §2.3).
    pub fn read_image(&self, view: u64, light: u64, level: u64) -> Result<Vec<u8>> {
        let (start, extent) = self.image_box(view, light, level)?;
        self.read_reflectance_region(level, &start, &extent)
            .map_err(|e| self.index_usage(e, view, light))
    }

    fn index_usage(&self, e: Error, view: u64, light: u64) -> Error {
        let outside =
            view >= self.meta.views.len() as u64 || light >= self.meta.lights.len() as u64;
        match e {
            Error::Usage(_) if outside => Error::usage(format!(
                "view {view} / light {light} outside the {} views x {} lights of the file",
                self.meta.views.len(),
                self.meta.lights.len()
            )),
            e => e,
        }
    }

    /// [`Reader::read_image`] into the caller's buffer (`Hf·Wf·C` elements' bytes).
    pub fn read_image_into(&self, view: u64, light: u64, level: u64, out: &mut [u8]) -> Result<()> {
        let (start, extent) = self.image_box(view, light, level)?;
        self.read_reflectance_region_into(level, &start, &extent, out)
            .map_err(|e| self.index_usage(e, view, light))
    }

    fn image_box(&self, view: u64, light: u64, level: u64) -> Result<([u64; 5], [u64; 5])> {
        let s = self.reflectance_shape(level)?;
        Ok(([view, light, 0, 0, 0], [1, 1, s[2], s[3], s[4]]))
    }

    fn abrdf_box(&self, a: u64, b: u64, level: u64) -> Result<([u64; 5], [u64; 5])> {
        let s = self.reflectance_shape(level)?;
        Ok(([0, 0, b, a, 0], [s[0], s[1], 1, 1, s[4]]))
    }

    /// One flat texel's ABRDF `(a, b)` (column, row) at a level: `[V, L, C]` elements.
    pub fn read_abrdf(&self, a: u64, b: u64, level: u64) -> Result<Vec<u8>> {
        let (start, extent) = self.abrdf_box(a, b, level)?;
        self.read_reflectance_region(level, &start, &extent)
    }

    /// [`Reader::read_abrdf`] into the caller's buffer (`V·L·C` elements' bytes).
    pub fn read_abrdf_into(&self, a: u64, b: u64, level: u64, out: &mut [u8]) -> Result<()> {
        let (start, extent) = self.abrdf_box(a, b, level)?;
        self.read_reflectance_region_into(level, &start, &extent, out)
    }

    /// One `(view, light)` flat image as linear values (spec §9.1: `u8_srgb` through the sRGB
    /// curve of [`crate::colour`], `f16`/`f32` as stored) into the caller's `Hf·Wf·C` floats.
    pub fn read_image_linear_into(
        &self,
        view: u64,
        light: u64,
        level: u64,
        out: &mut [f32],
    ) -> Result<()> {
        let (start, extent) = self.image_box(view, light, level)?;
        self.read_reflectance_linear_into(level, &start, &extent, out)
            .map_err(|e| self.index_usage(e, view, light))
    }

    /// One flat texel's ABRDF as linear values (`[V, L, C]`) into the caller's buffer.
    pub fn read_abrdf_linear_into(
        &self,
        a: u64,
        b: u64,
        level: u64,
        out: &mut [f32],
    ) -> Result<()> {
        let (start, extent) = self.abrdf_box(a, b, level)?;
        self.read_reflectance_linear_into(level, &start, &extent, out)
    }

    fn read_samples_linear(
        &self,
        id: ArrayId,
        start: &[u64],
        extent: &[u64],
        out: &mut [f32],
    ) -> Result<()> {
        match self.meta.samples.encoding {
            SampleEncoding::U8Srgb => {
                let n = self.region_bytes(id, start, extent)?;
                if n != out.len() {
                    return Err(Error::usage(format!(
                        "a buffer of {} elements for {n} samples",
                        out.len()
                    )));
                }
                let mut raw = vec![0u8; n];
                self.read_region_into(id, start, extent, &mut raw)?;
                let t = crate::colour::srgb8_table();
                for (o, &b) in out.iter_mut().zip(&raw) {
                    *o = t[usize::from(b)];
                }
                Ok(())
            }
            SampleEncoding::F16Linear | SampleEncoding::F32Linear => {
                self.read_region_f32_into(id, start, extent, out)
            }
        }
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
                let s = self.reflectance_shape(level)?;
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

    /// Whether a level has VDIM offsets: stored (`vdim_offset`) or cast (`vdim_cast`, spec
    /// §9.12). [`Reader::read_vdim_offset`] reads either.
    pub fn has_vdim_offsets(&self, level: u64) -> bool {
        self.array(layers::VDIM_OFFSET, level).is_some() || self.cast_layer(level).is_some()
    }

    /// A level's cast layer, `vdim_cast` or `vdim_cast_mesh` (annex VC.1.1), if it has one.
    fn cast_layer(&self, level: u64) -> Option<ArrayId> {
        self.array(layers::VDIM_CAST, level)
            .or_else(|| self.array(layers::VDIM_CAST_MESH, level))
    }

    /// [`Reader::cast_layer`], or the error of a level without one.
    fn need_cast_layer(&self, level: u64) -> Result<ArrayId> {
        match self.cast_layer(level) {
            Some(id) => Ok(id),
            None => self.need(layers::VDIM_CAST, level),
        }
    }

    /// The attributes of a level's `vdim_cast` or `vdim_cast_mesh` (annex VC.1.2), `None` where
    /// its offsets are stored or absent; FB6016 for attributes out of range.
    pub fn vdim_cast(&self, level: u64) -> Result<Option<crate::vdim_cast::CastAttrs>> {
        self.cast_layer(level)
            .map(|id| crate::vdim_cast::CastAttrs::from_spec(&self.arrays[id.0].spec))
            .transpose()
    }

    /// Whether a level's offsets are cast from the tile mesh (`vdim_cast_mesh`, annex VC).
    pub fn vdim_cast_is_mesh(&self, level: u64) -> bool {
        self.array(layers::VDIM_CAST, level).is_none()
            && self.array(layers::VDIM_CAST_MESH, level).is_some()
    }

    /// The offsets `Δ_v` of one view at a level as `[H, W, 2]` floats: `vdim_offset` as stored,
    /// or, where the level has `vdim_cast`, cast from `meso_height` (annex VC; the surface and
    /// zenith view are prepared once per level, each view is cast per call: 10–300 ms for 128²
    /// to 256² reference texels).
    pub fn read_vdim_offset(&self, view: u64, level: u64) -> Result<Vec<f32>> {
        let (w, h) = self.reference_size(level);
        let n = self
            .opts
            .limits
            .alloc(w.saturating_mul(h).saturating_mul(8), || {
                Location::array(format!("{}@{level}", layers::VDIM_OFFSET))
            })?
            / 4;
        let mut out = vec![0f32; n];
        self.read_vdim_offset_into(view, level, &mut out)?;
        Ok(out)
    }

    /// [`Reader::read_vdim_offset`] into the caller's `H·W·2` floats (`f16` offsets widened).
    pub fn read_vdim_offset_into(&self, view: u64, level: u64, out: &mut [f32]) -> Result<()> {
        if self.array(layers::VDIM_OFFSET, level).is_none() && self.cast_layer(level).is_some() {
            let views = self.meta.views.len() as u64;
            if view >= views {
                return Err(Error::usage(format!(
                    "view {view} outside the {views} views"
                )));
            }
            let cast = self.cast(level)?;
            if out.len() != cast.zenith.len() * 2 {
                return Err(Error::usage(format!(
                    "vdim_offset@{level}: {} floats for {} texels × 2",
                    out.len(),
                    cast.zenith.len()
                )));
            }
            let kept = cast
                .views
                .lock()
                .ok()
                .and_then(|v| v.get(view as usize).cloned().flatten());
            if let Some(d) = kept {
                out.copy_from_slice(&d);
                return Ok(());
            }
            let dir = self.meta.views.directions[view as usize];
            let d = crate::vdim_cast::cast_offsets(&cast.surface, dir, &cast.zenith, &cast.grid)?;
            out.copy_from_slice(&d);
            if let Ok(mut v) = cast.views.lock() {
                let held = v.iter().flatten().count() as u64;
                let bytes = (d.len() as u64 * 4).saturating_mul(held + 1);
                if bytes <= self.opts.limits.max_alloc_bytes / 2
                    && let Some(slot) = v.get_mut(view as usize)
                {
                    *slot = Some(Arc::new(d));
                }
            }
            return Ok(());
        }
        let id = self.need(layers::VDIM_OFFSET, level)?;
        let s = self.arrays[id.0].grid.shape().to_vec();
        self.read_region_f32_into(id, &[view, 0, 0, 0], &[1, s[1], s[2], 2], out)
    }

    /// The reference grid `(W_l, H_l)` of a level (spec §9.8).
    fn reference_size(&self, level: u64) -> (u64, u64) {
        (
            layers::level_size(self.meta.reference.width, level),
            layers::level_size(self.meta.reference.height, level),
        )
    }

    /// The rules of a level's `vdim_cast` that need no cast (annex VC.1.1, VC.1.2; FB6016): its
    /// attributes, every view below 90°, the mesh `"meso_uv"` needs (`(Wm + 1)·(Hm + 1)`
    /// vertices, from the shapes) and, if `read_values`, each element 1. Shared by the reader
    /// (before a cast) and the validator.
    pub fn check_vdim_cast(
        &self,
        level: u64,
        read_values: bool,
    ) -> Result<crate::vdim_cast::CastAttrs> {
        let id = self.need_cast_layer(level)?;
        let spec = &self.arrays[id.0].spec;
        let bad =
            |m: String| Error::format(FormatKind::CastAttrs, Location::array(spec.label()), m);
        let attrs = crate::vdim_cast::CastAttrs::from_spec(spec)?;
        if attrs.meso_uv && spec.name == layers::VDIM_CAST {
            let want = self.array(layers::MESO_HEIGHT, 0).map(|k| {
                let s = self.arrays[k.0].grid.shape();
                (s[0] + 1).saturating_mul(s[1] + 1)
            });
            let has = self
                .array(layers::MESO_UV, 0)
                .map(|k| self.arrays[k.0].grid.shape()[0]);
            if want.is_none() || has != want {
                return Err(bad(format!(
                    "flat_map \"meso_uv\" needs mesh layers of (Wm + 1)·(Hm + 1) = {} vertices, \
                     the file has {}",
                    want.map_or("?".to_string(), |w| w.to_string()),
                    has.map_or("none".to_string(), |n| n.to_string())
                )));
            }
        }
        let views = &self.meta.views.directions;
        if let Some(v) = views.iter().position(|d| d.theta >= 90.0) {
            return Err(bad(format!(
                "view {v} has θ = {}°: a cast needs every view below 90° (annex VC.1.2)",
                views[v].theta
            )));
        }
        if read_values {
            let marks = self.read_array(id)?;
            if let Some(k) = marks.iter().position(|&b| b != 1) {
                return Err(bad(format!("element {k} is {}, expected 1", marks[k])));
            }
        }
        Ok(attrs)
    }

    /// The cast of a level (annex VC.2), prepared once: the rules of
    /// [`Reader::check_vdim_cast`], the work within `Limits::max_cast_rays` (FB9001), then
    /// `meso_height`, the mesh for `"meso_uv"` and the zenith view.
    fn cast(&self, level: u64) -> Result<Arc<Cast>> {
        if let Some((_, c)) = self
            .casts
            .lock()
            .map_err(|_| Error::usage("a thread panicked while preparing a VDIM cast"))?
            .iter()
            .find(|(l, _)| *l == level)
        {
            return Ok(c.clone());
        }
        let attrs = self.check_vdim_cast(level, true)?;
        let id = self.need_cast_layer(level)?;
        let spec = &self.arrays[id.0].spec;
        let is_mesh = spec.name == layers::VDIM_CAST_MESH;
        let (w, h) = self.reference_size(level);
        let rays = w
            .checked_mul(h)
            .and_then(|n| n.checked_mul(u64::from(attrs.rays) * u64::from(attrs.rays)))
            .unwrap_or(u64::MAX);
        Limits::check(
            rays,
            self.opts.limits.max_cast_rays,
            "max_cast_rays",
            || Location::array(spec.label()),
        )?;
        // the zenith map: two f64 per reference texel
        self.opts
            .limits
            .alloc(w.saturating_mul(h).saturating_mul(16), || {
                Location::array(spec.label())
            })?;
        let missing = |what: &str| {
            Error::format(
                FormatKind::LayerDependency,
                Location::array(spec.label()),
                format!("{} requires {what} (annex VC.1.4)", spec.name),
            )
        };
        let surface = if is_mesh {
            let mesh = self
                .read_mesh()?
                .ok_or_else(|| missing("the mesh at level 0"))?;
            crate::vdim_cast::CastSurface::mesh(&mesh, attrs.meso_uv)?
        } else {
            let hf = self
                .read_height(0)?
                .ok_or_else(|| missing("meso_height@0"))?;
            let mesh = if attrs.meso_uv {
                self.read_mesh()?
            } else {
                None
            };
            crate::vdim_cast::CastSurface::new(&hf, mesh.as_ref().map(|m| m.uv.as_slice()))?
        };
        // the work of the view whose rays meet the most periods (annex VC.2.2)
        let periods = self
            .meta
            .views
            .directions
            .iter()
            .map(|d| surface.periods_per_ray(*d))
            .max()
            .unwrap_or(1);
        Limits::check(
            rays.saturating_mul(periods),
            self.opts.limits.max_cast_rays,
            "max_cast_rays",
            || Location::array(spec.label()),
        )?;
        let grid = crate::vdim_cast::CastGrid::for_level_steps(
            &self.meta,
            level,
            attrs.rays,
            attrs.grid_steps,
        );
        let zenith = crate::vdim_cast::cast_map(&surface, crate::Direction::new(0.0, 0.0), &grid)?;
        let c = Arc::new(Cast {
            surface,
            grid,
            zenith,
            views: Mutex::new(vec![None; self.meta.views.len()]),
        });
        if let Ok(mut casts) = self.casts.lock() {
            casts.push((level, c.clone()));
        }
        Ok(c)
    }

    /// The tile mesh (`meso_vertices`, `meso_uv`, `meso_triangles`, spec §9.5) as
    /// [`crate::Writer::write_mesh`] writes it; `None` if the file has none. A file with some but
    /// not all three arrays, or with vertex counts that differ, is an error.
    pub fn read_mesh(&self) -> Result<Option<layers::Mesh>> {
        let ids = [
            layers::MESO_VERTICES,
            layers::MESO_UV,
            layers::MESO_TRIANGLES,
        ]
        .map(|n| self.array(n, 0));
        let [Some(v), Some(uv), Some(t)] = ids else {
            if ids.iter().any(Option::is_some) {
                return Err(Error::usage(
                    "the file has only some of meso_vertices, meso_uv and meso_triangles",
                ));
            }
            return Ok(None);
        };
        let rows = |id: ArrayId| self.arrays[id.0].grid.shape()[0] as usize;
        if rows(v) != rows(uv) {
            return Err(Error::usage(format!(
                "meso_vertices has {} rows and meso_uv {} (spec §9.5)",
                rows(v),
                rows(uv)
            )));
        }
        let mut p = vec![0f32; rows(v) * 3];
        self.read_region_as(v, &[0, 0], &[rows(v) as u64, 3], &mut p)?;
        let mut q = vec![0f32; rows(uv) * 2];
        self.read_region_as(uv, &[0, 0], &[rows(uv) as u64, 2], &mut q)?;
        let mut tri = vec![0u32; rows(t) * 3];
        self.read_region_as(t, &[0, 0], &[rows(t) as u64, 3], &mut tri)?;
        Ok(Some(layers::Mesh {
            positions: p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            uv: q.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
            triangles: tri.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        }))
    }

    /// The heightfield `meso_height` at a level (spec §9.5), `None` if the file has none.
    pub fn read_height(&self, level: u64) -> Result<Option<layers::Heightfield>> {
        let Some(id) = self.array(layers::MESO_HEIGHT, level) else {
            return Ok(None);
        };
        let s = self.arrays[id.0].grid.shape().to_vec();
        let mut values = vec![0f32; self.region_bytes(id, &[0, 0], &s)? / 4];
        self.read_region_as(id, &[0, 0], &s, &mut values)?;
        Ok(Some(layers::Heightfield {
            width: s[1] as usize,
            height: s[0] as usize,
            values,
        }))
    }

    /// The view-grid VDIM `vdim_grid` at a level (spec §9.4), `None` if the file has none.
    pub fn read_vdim_grid(&self, level: u64) -> Result<Option<layers::VdimGrid>> {
        let Some(id) = self.array(layers::VDIM_GRID, level) else {
            return Ok(None);
        };
        let a = &self.arrays[id.0];
        let s = a.grid.shape().to_vec();
        let theta_max_deg = match a.spec.attrs.get("theta_max_deg") {
            None => 80.0,
            Some(v) => v.as_f64().ok_or_else(|| {
                Error::usage(format!("{}: theta_max_deg is not a number", a.spec.label()))
            })?,
        };
        let mut values = vec![0f32; self.region_bytes(id, &[0; 5], &s)? / 4];
        self.read_region_as(id, &[0; 5], &s, &mut values)?;
        Ok(Some(layers::VdimGrid {
            g_theta: s[0] as usize,
            g_phi: s[1] as usize,
            height: s[2] as usize,
            width: s[3] as usize,
            theta_max_deg,
            values,
        }))
    }

    /// The full check of spec §11.4 in the order of §13.1 step 8: checksums of unknown sections,
    /// every tile of every understood array decoded, tile checksums of skipped arrays, padding of
    /// every DATA section (FB2008, FB5007–FB5011). Returns the first error.
    pub fn verify_data(&self) -> Result<()> {
        if let Some(e) = open::unknown_section_errors(&self.src, &self.sections)?
            .into_iter()
            .next()
        {
            return Err(e);
        }
        for (id, _) in self.arrays() {
            self.for_each_tile(id, |_, _| {})?;
        }
        if let Some(e) = open::skipped_tile_errors(&self.src, &self.skipped)?
            .into_iter()
            .next()
        {
            return Err(e);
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
    let mut out = vec![0f32; bytes.len() / dtype.size()];
    convert_f32(dtype, bytes, &mut out);
    out
}

/// [`to_f32`] into `out` (as many elements as both hold).
fn convert_f32(dtype: DType, bytes: &[u8], out: &mut [f32]) {
    let n = dtype.size();
    let it = out.iter_mut().zip(bytes.chunks_exact(n));
    match dtype {
        DType::U8 | DType::Bit => it.for_each(|(o, c)| *o = f32::from(c[0])),
        DType::U16 => it.for_each(|(o, c)| *o = f32::from(u16::from_le_bytes([c[0], c[1]]))),
        DType::U32 => {
            it.for_each(|(o, c)| *o = u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32)
        }
        DType::F16 => it.for_each(|(o, c)| *o = half::f16::from_le_bytes([c[0], c[1]]).to_f32()),
        DType::F32 => it.for_each(|(o, c)| *o = f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
    }
}

mod sealed {
    pub trait Sealed {}
}

/// An element type of a typed read ([`Reader::read_region_as`]): `u8`, `u16`, `u32`, `f32` and
/// [`half::f16`], the dtypes of spec §8.2 (`bit` reads as `u8`, one element per byte).
pub trait Element: bytemuck::Pod + sealed::Sealed {
    /// The dtype whose elements this type holds.
    const DTYPE: DType;
    /// Turn little-endian stored elements into native ones (a no-op on little-endian machines).
    fn from_le_in_place(v: &mut [Self]);
}

macro_rules! element {
    ($t:ty, $d:expr) => {
        impl sealed::Sealed for $t {}
        impl Element for $t {
            const DTYPE: DType = $d;
            fn from_le_in_place(v: &mut [Self]) {
                if cfg!(target_endian = "big") {
                    for x in v {
                        *x = <$t>::from_le_bytes(x.to_ne_bytes());
                    }
                }
            }
        }
    };
}
element!(u8, DType::U8);
element!(u16, DType::U16);
element!(u32, DType::U32);
element!(f32, DType::F32);
element!(half::f16, DType::F16);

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
pub(crate) fn check_data_padding<S: ReadAt>(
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

/// The transfer-domain values of a region `[v, l, b, a, c]` of a factorized reflectance (annex
/// FZ.2.1–2.2), C order; the region is inside the shape.
fn decode_factored(f: &Factors, start: &[u64; 5], extent: &[u64; 5], out: &mut [f32]) {
    let [v0, l0, b0, a0, c0] = start.map(|x| x as usize);
    let [ev, el, eh, ew, ec] = extent.map(|x| x as usize);
    let c = f.channels;
    if eh == 1 && ew == 1 {
        let mut x = vec![0f32; ev * el * c];
        f.abrdf_block((a0, b0), (v0, ev), (l0, el), &mut x);
        for (o, px) in out.chunks_exact_mut(ec).zip(x.chunks_exact(c)) {
            o.copy_from_slice(&px[c0..c0 + ec]);
        }
        return;
    }
    let per_image = eh * ew * ec;
    // each view's images at once (the spatial rows read once for all its lights)
    if c0 == 0 && ec == c {
        for (v, dst) in out.chunks_exact_mut(el * per_image).take(ev).enumerate() {
            f.view_block(v0 + v, (l0, el), (b0, eh), (a0, ew), dst);
        }
        return;
    }
    let mut x = vec![0f32; el * eh * ew * c];
    for v in 0..ev {
        f.view_block(v0 + v, (l0, el), (b0, eh), (a0, ew), &mut x);
        let o = v * el * per_image;
        for (dst, px) in out[o..o + el * per_image]
            .chunks_exact_mut(ec)
            .zip(x.chunks_exact(c))
        {
            dst.copy_from_slice(&px[c0..c0 + ec]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{SCRATCH_RETAIN, scatter, scratch_capacity};
    use crate::*;

    #[test]
    fn scratch_memory_is_bounded_after_a_large_tile() {
        // One 6 MiB raw tile (an incompressible f32 image), read on this thread: its scratch
        // buffers are released once the read is done, small ones are kept for reuse.
        let n = 1024u64;
        let meta = Metadata::new(
            "scratch",
            Resolution {
                width: n,
                height: 512,
            },
            Resolution {
                width: n,
                height: 512,
            },
            DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
            DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
            Samples::rgb(SampleEncoding::F32Linear),
            Provenance::this_tool("test", vec![]),
        );
        let mut w = Writer::in_memory(meta, WriterOptions::default()).unwrap();
        let shape = [1, 1, 512, n, 3];
        let id = w
            .add_array(ArraySpec::new("reflectance", 0, DType::F32, &shape, &shape))
            .unwrap();
        let mut x = 1u32;
        let data: Vec<u8> = (0..512 * n * 3)
            .flat_map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                f32::from_bits(0x3f00_0000 | (x >> 9)).to_le_bytes()
            })
            .collect();
        w.write_array(id, &data).unwrap();
        let r = Reader::from_bytes(w.finish().unwrap()).unwrap();
        let id = r.array("reflectance", 0).unwrap();
        assert_eq!(r.read_tile(id, &[0; 5]).unwrap(), data);
        r.read_image(0, 0, 0).unwrap();
        assert!(
            scratch_capacity() <= 3 * SCRATCH_RETAIN,
            "{} bytes kept",
            scratch_capacity()
        );
    }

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
