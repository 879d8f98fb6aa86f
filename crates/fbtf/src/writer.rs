//! The writer (spec §12): streaming, parallel compression, atomic commit.
//!
//! Tiles are written as they come: the caller submits raw tiles in any order, the writer compresses
//! batches of them in parallel and appends them to the `DATA` section; tile indices, metadata and
//! the section index are written at the end (spec §3.3). Memory is bounded by one batch.
//! A caller that makes its tiles on other threads can also compress them there
//! ([`Writer::tile_encoder`]) and hand the writer finished tiles ([`Writer::write_encoded`]).

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::array::ArrayId;
use crate::array::{ArraySpec, DType, Grid, check_pipeline};
use crate::codec;
use crate::error::{Error, FormatKind, Location, Result};
use crate::format::*;
use crate::inspect::Inspect;
use crate::layers;
use crate::meta::Metadata;
use crate::reader::Reader;
use crate::source::ReadAt;

/// Options of a writer. Non-exhaustive: start from `WriterOptions::default()` and set fields or
/// use the `with_*` methods, so that new options do not break callers.
#[non_exhaustive]
#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    /// Most tiles compressed together in one parallel batch.
    pub batch_tiles: usize,
    /// Most raw bytes held before a batch is compressed and written: with `batch_tiles`, the
    /// bound on the writer's memory.
    pub batch_bytes: usize,
    /// Store tiles whose raw bytes are all zero as empty tiles (spec §8.5).
    pub empty_zero_tiles: bool,
    /// Allow `finish` with tiles never written (they become empty, i.e. zero).
    pub allow_missing_tiles: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            // Small batches keep a tile in cache from gathering to compression (measured:
            // 1024-tile batches wrote 30% slower than 8-tile ones on 20 kB tiles).
            batch_tiles: 4 * rayon::current_num_threads().max(1),
            batch_bytes: 64 << 20,
            empty_zero_tiles: true,
            allow_missing_tiles: false,
        }
    }
}

impl WriterOptions {
    /// With at most `n` tiles (≥ 1) compressed together in one parallel batch.
    pub fn with_batch_tiles(mut self, n: usize) -> Self {
        self.batch_tiles = n.max(1);
        self
    }
    /// With at most `bytes` raw bytes held before a batch is compressed.
    pub fn with_batch_bytes(mut self, bytes: usize) -> Self {
        self.batch_bytes = bytes;
        self
    }
    /// Whether all-zero tiles are stored as empty tiles.
    pub fn with_empty_zero_tiles(mut self, on: bool) -> Self {
        self.empty_zero_tiles = on;
        self
    }
    /// Whether `finish` accepts tiles never written.
    pub fn with_allow_missing_tiles(mut self, on: bool) -> Self {
        self.allow_missing_tiles = on;
        self
    }
}

struct WArray {
    spec: ArraySpec,
    grid: Grid,
    entries: Vec<TileEntry>,
    written: Vec<bool>,
    copied: Option<crate::meta::ArrayDescriptor>,
}

struct Pending {
    array: usize,
    lin: u64,
    raw: Vec<u8>,
}

/// Writes a `.fbtf` file.
///
/// ```no_run
/// use fbtf::*;
/// let zenith = DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]);
/// let size = Resolution { width: 4, height: 4 };
/// let samples = Samples::rgb(SampleEncoding::U8Srgb);
/// let provenance = Provenance::this_tool("example", vec![]);
/// let meta = Metadata::new("m", size, size, zenith.clone(), zenith, samples, provenance);
/// let mut w = Writer::create("out.fbtf", meta)?;
/// let shape = [1, 1, 4, 4, 3];
/// let refl = w.add_array(ArraySpec::new("reflectance", 0, DType::U8, &shape, &[1, 1, 4, 4, 3]))?;
/// w.write_array(refl, &[0u8; 48])?;
/// w.finish()?; // atomic: the file appears complete or not at all
/// # Ok::<(), fbtf::Error>(())
/// ```
pub struct Writer<W: Write + Seek = AtomicFile> {
    out: W,
    pos: u64,
    meta: Metadata,
    opts: WriterOptions,
    arrays: Vec<WArray>,
    pending: Vec<Pending>,
    pending_bytes: usize,
    raw_sections: Vec<([u8; 4], u32, Vec<u8>)>,
    data_start: u64,
    data_end: u64,
}

impl Writer<AtomicFile> {
    /// Start writing `path` atomically with default options.
    pub fn create(path: impl AsRef<Path>, meta: Metadata) -> Result<Self> {
        Self::create_with(path, meta, WriterOptions::default())
    }

    /// Start writing `path` atomically.
    pub fn create_with(
        path: impl AsRef<Path>,
        meta: Metadata,
        opts: WriterOptions,
    ) -> Result<Self> {
        let f = AtomicFile::create(path.as_ref())?;
        Writer::new(f, meta, opts)
    }

    /// Write everything that is left, flush to stable storage and rename over the final name.
    pub fn finish(self) -> Result<()> {
        self.finish_inner()?.commit()
    }
}

impl Writer<Cursor<Vec<u8>>> {
    /// A writer that builds the file in memory.
    pub fn in_memory(meta: Metadata, opts: WriterOptions) -> Result<Self> {
        Writer::new(Cursor::new(Vec::new()), meta, opts)
    }

    /// Finish and return the file's bytes.
    pub fn finish(self) -> Result<Vec<u8>> {
        Ok(self.finish_inner()?.into_inner())
    }
}

fn werr(e: io::Error) -> Error {
    Error::io("writing", e)
}

impl<W: Write + Seek> Writer<W> {
    /// Start a file on any seekable sink. The metadata's `arrays` are ignored (the writer fills them).
    pub fn new(mut out: W, mut meta: Metadata, opts: WriterOptions) -> Result<Self> {
        meta.arrays.clear();
        meta.check(0).map_err(as_usage)?;
        // Header placeholder, then zero padding up to the first 256-aligned tile offset.
        out.write_all(&[0u8; TILE_ALIGN as usize]).map_err(werr)?;
        Ok(Writer {
            out,
            pos: TILE_ALIGN,
            meta,
            opts: WriterOptions {
                batch_tiles: opts.batch_tiles.max(1),
                ..opts
            },
            arrays: Vec::new(),
            pending: Vec::new(),
            pending_bytes: 0,
            raw_sections: Vec::new(),
            data_start: TILE_ALIGN,
            data_end: TILE_ALIGN,
        })
    }

    /// The metadata being written.
    pub fn meta(&self) -> &Metadata {
        &self.meta
    }

    /// Change the metadata before `finish` (e.g. provenance). Resolutions, directions and samples
    /// must stay consistent with the arrays already added.
    pub fn meta_mut(&mut self) -> &mut Metadata {
        &mut self.meta
    }

    /// Declare an array. Known layers get the criticality the table of spec §9 prescribes and are
    /// checked against the metadata.
    pub fn add_array(&mut self, mut spec: ArraySpec) -> Result<ArrayId> {
        if let Some(critical) = layers::known_critical(&spec.name) {
            spec.critical = critical;
        }
        let label = spec.label();
        if self
            .arrays
            .iter()
            .any(|a| a.spec.name == spec.name && a.spec.level == spec.level)
        {
            return Err(Error::usage(format!("array {label} added twice")));
        }
        let grid = Grid::new(&spec.shape, &spec.chunk_shape, spec.dtype, u64::MAX, &label)
            .map_err(as_usage)?;
        check_pipeline(&spec.codecs, spec.dtype)
            .map_err(|m| Error::usage(format!("{label}: {m}")))?;
        layers::check_layer(&spec, &self.meta).map_err(as_usage)?;
        let n = usize::try_from(grid.tile_count())
            .map_err(|_| Error::usage(format!("{label}: too many tiles")))?;
        self.arrays.push(WArray {
            spec,
            grid,
            entries: vec![TileEntry::EMPTY; n],
            written: vec![false; n],
            copied: None,
        });
        Ok(ArrayId(self.arrays.len() - 1))
    }

    /// The grid of an array.
    pub fn grid(&self, id: ArrayId) -> &Grid {
        &self.arrays[id.0].grid
    }

    /// Submit one tile's raw bytes (spec §8.3: C order over the clipped extent; `bit` packed).
    pub fn write_tile(&mut self, id: ArrayId, tile: &[u64], raw: &[u8]) -> Result<()> {
        let a = self
            .arrays
            .get(id.0)
            .ok_or_else(|| Error::usage("unknown array id"))?;
        let lin = check_raw_tile(&a.spec, &a.grid, tile, raw)?;
        self.claim(id.0, lin, tile)?;
        self.pending.push(Pending {
            array: id.0,
            lin,
            raw: raw.to_vec(),
        });
        self.pending_bytes += raw.len();
        if self.pending.len() >= self.opts.batch_tiles
            || self.pending_bytes >= self.opts.batch_bytes
        {
            self.flush_pending()?;
        }
        Ok(())
    }

    /// Marks tile `lin` of array `a` written (an error if it was).
    fn claim(&mut self, a: usize, lin: u64, tile: &[u64]) -> Result<()> {
        let arr = &mut self.arrays[a];
        if arr.written[lin as usize] {
            return Err(Error::usage(format!(
                "tile {tile:?} of {} written twice",
                arr.spec.label()
            )));
        }
        arr.written[lin as usize] = true;
        Ok(())
    }

    /// A compressor of array `id`'s tiles that needs no access to the writer: tiles can be
    /// compressed on other threads (in parallel, ahead of time) and appended by
    /// [`Writer::write_encoded`], with the same stored bytes as [`Writer::write_tile`] gives.
    pub fn tile_encoder(&self, id: ArrayId) -> Result<TileEncoder> {
        let a = self
            .arrays
            .get(id.0)
            .ok_or_else(|| Error::usage("unknown array id"))?;
        Ok(TileEncoder {
            array: id.0,
            spec: a.spec.clone(),
            grid: a.grid.clone(),
            skip_zero: self.opts.empty_zero_tiles,
        })
    }

    /// Appends a tile compressed by [`TileEncoder::encode`] (after the tiles submitted before
    /// it, so the file's order is the submission order).
    pub fn write_encoded(&mut self, id: ArrayId, t: EncodedTile) -> Result<()> {
        if t.array != id.0 || id.0 >= self.arrays.len() {
            return Err(Error::usage(
                "a tile encoded for another array (or an unknown array id)",
            ));
        }
        self.claim(id.0, t.lin, &t.tile)?;
        self.flush_pending()?;
        if let Some(stored) = t.stored {
            let e = self.append_stored(&stored, t.raw_length)?;
            self.arrays[id.0].entries[t.lin as usize] = e;
        }
        Ok(())
    }

    /// Write a whole array given in the API form (C order; `bit` as one byte 0/1 per element).
    /// Tiles are gathered and compressed in parallel batches.
    pub fn write_array(&mut self, id: ArrayId, data: &[u8]) -> Result<()> {
        let a = self
            .arrays
            .get(id.0)
            .ok_or_else(|| Error::usage("unknown array id"))?;
        let want = a.grid.elements() * a.spec.dtype.size() as u64;
        if data.len() as u64 != want {
            return Err(Error::usage(format!(
                "{}: {} bytes given, shape {:?} needs {want}",
                a.spec.label(),
                data.len(),
                a.grid.shape()
            )));
        }
        let count = a.grid.tile_count();
        let tile_bytes = a
            .spec
            .dtype
            .raw_len(a.grid.chunk_elements())
            .unwrap_or(1)
            .max(1);
        let by_bytes = (self.opts.batch_bytes as u64 / tile_bytes).max(1);
        let batch = (self.opts.batch_tiles as u64).min(by_bytes).max(1);
        let mut first = 0;
        while first < count {
            let last = (first + batch).min(count);
            let a = &self.arrays[id.0];
            let tiles: Vec<(Vec<u64>, Vec<u8>)> = (first..last)
                .into_par_iter()
                .map(|lin| {
                    let t = a.grid.coords(lin);
                    let raw = gather(data, &a.grid, &t, a.spec.dtype);
                    (t, raw)
                })
                .collect();
            for (t, raw) in tiles {
                self.write_tile(id, &t, &raw)?;
            }
            first = last;
        }
        Ok(())
    }

    /// Write a tile mesh as `meso_vertices` (`f32 [N, 3]`), `meso_uv` (`f32 [N, 2]`, its flat
    /// coordinates, the parameterization) and `meso_triangles` (`u32 [T, 3]`) at level 0 (spec
    /// §9.5), in chunks of at most 65536 rows. [`Reader::read_mesh`] reads it back.
    pub fn write_mesh(&mut self, mesh: &layers::Mesh) -> Result<()> {
        let (positions, uv, triangles) = (&mesh.positions, &mesh.uv, &mesh.triangles);
        if uv.len() != positions.len() {
            return Err(Error::usage(format!(
                "{} flat coordinates for {} mesh vertices",
                uv.len(),
                positions.len()
            )));
        }
        let (nv, nt) = (positions.len() as u64, triangles.len() as u64);
        let rows = |n: u64| n.clamp(1, 65536);
        let id = self.add_array(ArraySpec::new(
            layers::MESO_VERTICES,
            0,
            DType::F32,
            &[nv, 3],
            &[rows(nv), 3],
        ))?;
        let bytes: Vec<u8> = positions
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        self.write_array(id, &bytes)?;
        let id = self.add_array(ArraySpec::new(
            layers::MESO_UV,
            0,
            DType::F32,
            &[nv, 2],
            &[rows(nv), 2],
        ))?;
        let bytes: Vec<u8> = uv.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
        self.write_array(id, &bytes)?;
        let id = self.add_array(ArraySpec::new(
            layers::MESO_TRIANGLES,
            0,
            DType::U32,
            &[nt, 3],
            &[rows(nt), 3],
        ))?;
        let bytes: Vec<u8> = triangles
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        self.write_array(id, &bytes)
    }

    /// Write a heightfield as `meso_height` (`f32 [Hm, Wm]`, spec §9.5) at a level, one tile per
    /// 256 rows. [`Reader::read_height`] reads it back.
    pub fn write_height(&mut self, level: u64, h: &layers::Heightfield) -> Result<()> {
        if h.values.len() != h.width * h.height || h.width == 0 || h.height == 0 {
            return Err(Error::usage(format!(
                "{} heights for a {} x {} heightfield",
                h.values.len(),
                h.width,
                h.height
            )));
        }
        let (w, hh) = (h.width as u64, h.height as u64);
        let id = self.add_array(ArraySpec::new(
            layers::MESO_HEIGHT,
            level,
            DType::F32,
            &[hh, w],
            &[hh.min(256), w],
        ))?;
        let bytes: Vec<u8> = h.values.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.write_array(id, &bytes)
    }

    /// Copy an array from a reader, tile by tile, without decoding (checksums are verified).
    /// Works for skipped unknown arrays too (pass their index in `reader.skipped_arrays()` via
    /// [`Writer::copy_skipped_array`]).
    pub fn copy_array<S: ReadAt>(&mut self, reader: &Reader<S>, src: ArrayId) -> Result<ArrayId> {
        let info = reader.info(src);
        let id = self.add_array(info.spec.clone())?;
        self.flush_pending()?;
        for (lin, t) in reader.tile_entries(src).iter().enumerate() {
            let stored = reader.read_stored_tile(src, lin as u64)?;
            self.arrays[id.0].written[lin] = true;
            if !t.is_empty() {
                let e = self.append_stored(&stored, t.raw_length)?;
                self.arrays[id.0].entries[lin] = e;
            }
        }
        Ok(id)
    }

    /// Copy an unknown optional array the reader skipped, unchanged (spec §8.1: keep when
    /// rewriting).
    pub fn copy_skipped_array<S: ReadAt>(&mut self, reader: &Reader<S>, k: usize) -> Result<()> {
        let s = reader
            .skipped_arrays()
            .get(k)
            .ok_or_else(|| Error::usage(format!("no skipped array {k}")))?;
        self.flush_pending()?;
        let mut entries = Vec::with_capacity(s.tiles.len());
        for t in &s.tiles {
            if t.is_empty() {
                entries.push(TileEntry::EMPTY);
                continue;
            }
            let mut buf = vec![0u8; t.stored_length as usize];
            reader
                .source()
                .read_exact_at(t.offset, &mut buf)
                .map_err(|e| Error::io("copying a skipped array", e))?;
            if checksum(&buf) != t.checksum {
                return Err(Error::format(
                    FormatKind::TileChecksum,
                    Location::array(s.descriptor.name.clone()).at(t.offset),
                    "tile checksum mismatch while copying",
                ));
            }
            entries.push(self.append_stored(&buf, t.raw_length)?);
        }
        // A placeholder spec keeps the bookkeeping uniform; the stored descriptor is written as is.
        let n = entries.len();
        let spec = ArraySpec::new(
            &s.descriptor.name,
            s.descriptor.level,
            DType::U8,
            &[n as u64],
            &[1],
        );
        let grid =
            Grid::new(&[n.max(1) as u64], &[1], DType::U8, u64::MAX, "copy").map_err(as_usage)?;
        self.arrays.push(WArray {
            spec,
            grid,
            entries,
            written: vec![true; n],
            copied: Some(s.descriptor.clone()),
        });
        Ok(())
    }

    /// Add a section of another type (an extension), written unchanged. Critical unknown types
    /// make readers refuse the file (spec §5.2).
    pub fn add_raw_section(&mut self, kind: [u8; 4], flags: u32, bytes: Vec<u8>) -> Result<()> {
        if matches!(&kind, b"META" | b"TIDX" | b"DATA")
            || !kind
                .iter()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit())
            || flags & !FLAG_CRITICAL != 0
        {
            return Err(Error::usage(format!(
                "raw section type {:?} flags {flags}: expected a new A-Z0-9 type and only the critical flag",
                kind.escape_ascii().to_string()
            )));
        }
        self.raw_sections.push((kind, flags, bytes));
        Ok(())
    }

    fn append_stored(&mut self, stored: &[u8], raw_length: u64) -> Result<TileEntry> {
        let at = align_up(self.pos, TILE_ALIGN).ok_or_else(|| Error::usage("file too large"))?;
        self.pad_to(at)?;
        self.out.write_all(stored).map_err(werr)?;
        self.pos += stored.len() as u64;
        self.data_end = self.pos;
        Ok(TileEntry {
            offset: at,
            stored_length: stored.len() as u64,
            raw_length,
            checksum: checksum(stored),
        })
    }

    fn pad_to(&mut self, at: u64) -> Result<()> {
        const ZEROS: [u8; 256] = [0; 256];
        while self.pos < at {
            let n = ((at - self.pos) as usize).min(ZEROS.len());
            self.out.write_all(&ZEROS[..n]).map_err(werr)?;
            self.pos += n as u64;
        }
        Ok(())
    }

    /// Compress the pending tiles in parallel and append them in submission order.
    fn flush_pending(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let pending = std::mem::take(&mut self.pending);
        self.pending_bytes = 0;
        let arrays = &self.arrays;
        let skip_zero = self.opts.empty_zero_tiles;
        let encoded: Vec<io::Result<Option<Vec<u8>>>> = pending
            .par_iter()
            .map(|p| stored_form(&arrays[p.array].spec, skip_zero, &p.raw))
            .collect();
        for (p, enc) in pending.iter().zip(encoded) {
            let stored = enc.map_err(|e| Error::io("compressing a tile", e))?;
            if let Some(stored) = stored {
                let e = self.append_stored(&stored, p.raw.len() as u64)?;
                self.arrays[p.array].entries[p.lin as usize] = e;
            }
        }
        Ok(())
    }

    fn write_section(&mut self, kind: [u8; 4], flags: u32, bytes: &[u8]) -> Result<SectionEntry> {
        let at = align_up(self.pos, REGION_ALIGN).ok_or_else(|| Error::usage("file too large"))?;
        self.pad_to(at)?;
        self.out.write_all(bytes).map_err(werr)?;
        self.pos += bytes.len() as u64;
        Ok(SectionEntry {
            kind,
            flags,
            offset: if bytes.is_empty() { 0 } else { at },
            length: bytes.len() as u64,
            checksum: checksum(bytes),
        })
    }

    fn finish_inner(mut self) -> Result<W> {
        self.flush_pending()?;
        if !self.opts.allow_missing_tiles {
            for a in &self.arrays {
                let missing = a.written.iter().filter(|w| !**w).count();
                if missing > 0 {
                    return Err(Error::usage(format!(
                        "{}: {missing} of {} tiles were never written",
                        a.spec.label(),
                        a.written.len()
                    )));
                }
            }
        }
        if !self.arrays.iter().any(|a| {
            matches!(
                a.spec.name.as_str(),
                layers::REFLECTANCE | layers::FACTOR_SPATIAL
            ) && a.spec.level == 0
                && a.copied.is_none()
        }) {
            return Err(Error::usage(
                "a file needs a reflectance (or factor_spatial) array at level 0 (spec §9, §9.11)",
            ));
        }
        // Spec §9.8 and §9.10: what a reader refuses across arrays (FB4011, FB4013).
        let planned: Vec<crate::meta::ArrayDescriptor> = self
            .arrays
            .iter()
            .map(|a| match &a.copied {
                Some(d) => d.clone(),
                None => a.spec.descriptor(0),
            })
            .collect();
        let understood: Vec<&ArraySpec> = self
            .arrays
            .iter()
            .filter(|a| a.copied.is_none())
            .map(|a| &a.spec)
            .collect();
        let planned_meta = Metadata {
            arrays: planned,
            ..self.meta.clone()
        };
        if let Some(e) = layers::level_and_dependency_errors(&planned_meta, &understood)
            .into_iter()
            .next()
        {
            return Err(as_usage(e));
        }
        let mut sections: Vec<SectionEntry> = Vec::new();
        if self.data_end > self.data_start {
            sections.push(SectionEntry {
                kind: *b"DATA",
                flags: FLAG_CRITICAL | FLAG_TILE_CHECKED,
                offset: self.data_start,
                length: self.data_end - self.data_start,
                checksum: 0,
            });
        }
        let mut descriptors = Vec::new();
        let arrays = std::mem::take(&mut self.arrays);
        for a in &arrays {
            let bytes: Vec<u8> = a.entries.iter().flat_map(|e| e.to_bytes()).collect();
            let k = sections.len() as u64;
            sections.push(self.write_section(*b"TIDX", FLAG_CRITICAL, &bytes)?);
            descriptors.push(match &a.copied {
                Some(d) => crate::meta::ArrayDescriptor {
                    tile_index: k,
                    ..d.clone()
                },
                None => a.spec.descriptor(k),
            });
        }
        let raw = std::mem::take(&mut self.raw_sections);
        for (kind, flags, bytes) in &raw {
            sections.push(self.write_section(*kind, *flags, bytes)?);
        }
        self.meta.arrays = descriptors;
        let json = self.meta.to_json_bytes()?;
        if json.len() as u64 > MAX_METADATA_BYTES {
            return Err(Error::usage(format!(
                "metadata serializes to {} bytes, the format allows {MAX_METADATA_BYTES}",
                json.len()
            )));
        }
        sections.push(self.write_section(*b"META", FLAG_CRITICAL, &json)?);
        let index: Vec<u8> = sections.iter().flat_map(|s| s.to_bytes()).collect();
        let idx = self.write_section(*b"INDX", 0, &index)?;
        // Annex FZ.1.2: the lowest minor version whose layers the file uses.
        let minor_version = arrays
            .iter()
            .map(|a| layers::since_minor(&a.spec.name))
            .max()
            .unwrap_or(0);
        let header = Header {
            minor_version,
            section_count: sections.len() as u32,
            section_index_offset: idx.offset,
            file_length: self.pos,
            section_index_checksum: checksum(&index),
        };
        self.out.seek(SeekFrom::Start(0)).map_err(werr)?;
        self.out.write_all(&header.to_bytes()).map_err(werr)?;
        self.out.flush().map_err(werr)?;
        Ok(self.out)
    }
}

/// Errors in what the caller gave the writer are usage errors, not format errors of a file.
fn as_usage(e: Error) -> Error {
    match e {
        Error::Format {
            location, message, ..
        } => Error::usage(format!("{location}: {message}")),
        Error::LimitExceeded { .. } => Error::usage(e.to_string()),
        e => e,
    }
}

/// Gather one tile's raw bytes from a whole array in the API form.
fn gather(data: &[u8], grid: &Grid, tile: &[u64], dtype: DType) -> Vec<u8> {
    let elem = dtype.size();
    let origin = grid.origin(tile);
    let ext = grid.extent(tile);
    let shape = grid.shape();
    let rank = shape.len();
    let last = ext[rank - 1] as usize * elem;
    let n: u64 = ext.iter().product();
    let mut out = Vec::with_capacity(n as usize * elem);
    let mut idx = vec![0u64; rank - 1];
    loop {
        let mut off = 0u64;
        for k in 0..rank {
            let i = if k < rank - 1 { idx[k] } else { 0 };
            off = off * shape[k] + origin[k] + i;
        }
        let o = off as usize * elem;
        out.extend_from_slice(&data[o..o + last]);
        let mut k = rank - 1;
        let done = loop {
            if k == 0 {
                break true;
            }
            k -= 1;
            if idx[k] + 1 < ext[k] {
                idx[k] += 1;
                break false;
            }
            idx[k] = 0;
        };
        if done {
            break;
        }
    }
    if dtype == DType::Bit {
        let mut packed = vec![0u8; n.div_ceil(8) as usize];
        for (k, &b) in out.iter().enumerate() {
            if b != 0 {
                packed[k / 8] |= 1 << (k % 8);
            }
        }
        packed
    } else {
        out
    }
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A file written under a temporary name beside its destination and renamed over it on commit
/// (spec §12.2). Dropped without commit, it removes the temporary file; a crash leaves at most a
/// temporary file, never a partial file under the final name.
#[derive(Debug)]
pub struct AtomicFile {
    file: Option<BufWriter<File>>,
    tmp: PathBuf,
    dest: PathBuf,
}

impl AtomicFile {
    /// Create the temporary file for `dest`.
    pub fn create(dest: &Path) -> Result<Self> {
        let dir = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = dest
            .file_name()
            .ok_or_else(|| Error::usage(format!("{} is not a file name", dest.display())))?
            .to_string_lossy()
            .into_owned();
        for _ in 0..100 {
            let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
            let tmp = dir.join(format!(".{name}.tmp-{}-{n}", std::process::id()));
            match OpenOptions::new().write(true).create_new(true).open(&tmp) {
                Ok(f) => {
                    return Ok(AtomicFile {
                        file: Some(BufWriter::with_capacity(1 << 20, f)),
                        tmp,
                        dest: dest.to_path_buf(),
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(Error::io(
                        format!("creating a temporary file in {}", dir.display()),
                        e,
                    ));
                }
            }
        }
        Err(Error::usage("could not find a free temporary file name"))
    }

    /// The temporary file's path.
    pub fn temp_path(&self) -> &Path {
        &self.tmp
    }

    /// Flush to stable storage and rename over the destination.
    pub fn commit(mut self) -> Result<()> {
        let Some(w) = self.file.take() else {
            return Err(Error::usage("already committed"));
        };
        let f = w
            .into_inner()
            .map_err(|e| Error::io("flushing", e.into_error()))?;
        f.sync_all().map_err(|e| Error::io("syncing", e))?;
        drop(f);
        fs::rename(&self.tmp, &self.dest)
            .map_err(|e| Error::io(format!("renaming onto {}", self.dest.display()), e))?;
        #[cfg(unix)]
        if let Some(dir) = self.dest.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }

    fn inner(&mut self) -> io::Result<&mut BufWriter<File>> {
        self.file
            .as_mut()
            .ok_or_else(|| io::Error::other("file already committed"))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner()?.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.inner()?.seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// The checks of a raw tile against its array (spec §8.3): inside the grid, the extent's byte
/// length, zero unused bits of a `bit` tile. Returns the tile's linear index.
fn check_raw_tile(spec: &ArraySpec, grid: &Grid, tile: &[u64], raw: &[u8]) -> Result<u64> {
    let label = spec.label();
    let lin = grid.linear(tile).ok_or_else(|| {
        Error::usage(format!(
            "tile {tile:?} outside the grid {:?} of {label}",
            grid.counts()
        ))
    })?;
    let n = grid.tile_elements(tile);
    let want = spec.dtype.raw_len(n).unwrap_or(u64::MAX);
    if raw.len() as u64 != want {
        return Err(Error::usage(format!(
            "tile {tile:?} of {label}: {} bytes given, its extent needs {want}",
            raw.len()
        )));
    }
    if spec.dtype == DType::Bit
        && !n.is_multiple_of(8)
        && raw.last().is_some_and(|&b| b >> (n % 8) != 0)
    {
        return Err(Error::usage(format!(
            "tile {tile:?} of {label}: unused bits of the last byte must be zero"
        )));
    }
    Ok(lin)
}

/// A raw tile's stored bytes through its array's codecs, or `None` for an all-zero tile stored as
/// an empty tile (spec §8.5) when `skip_zero`.
fn stored_form(spec: &ArraySpec, skip_zero: bool, raw: &[u8]) -> io::Result<Option<Vec<u8>>> {
    if skip_zero && raw.iter().all(|&b| b == 0) {
        return Ok(None);
    }
    codec::encode(&spec.codecs, spec.dtype, raw).map(Some)
}

/// Compresses one array's tiles as its [`Writer`] does, on any thread ([`Writer::tile_encoder`]).
#[derive(Clone, Debug)]
pub struct TileEncoder {
    array: usize,
    spec: ArraySpec,
    grid: Grid,
    skip_zero: bool,
}

/// A tile compressed by a [`TileEncoder`], waiting for [`Writer::write_encoded`].
#[derive(Debug)]
pub struct EncodedTile {
    array: usize,
    tile: Vec<u64>,
    lin: u64,
    raw_length: u64,
    /// `None`: an all-zero tile stored as an empty tile (spec §8.5).
    stored: Option<Vec<u8>>,
}

impl TileEncoder {
    /// The array's chunk grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Checks and compresses one tile's raw bytes (the form of [`Writer::write_tile`]).
    pub fn encode(&self, tile: &[u64], raw: &[u8]) -> Result<EncodedTile> {
        let lin = check_raw_tile(&self.spec, &self.grid, tile, raw)?;
        let stored = stored_form(&self.spec, self.skip_zero, raw)
            .map_err(|e| Error::io("compressing a tile", e))?;
        Ok(EncodedTile {
            array: self.array,
            tile: tile.to_vec(),
            lin,
            raw_length: raw.len() as u64,
            stored,
        })
    }
}
