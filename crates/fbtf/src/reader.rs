//! The reader (spec §4–§9, §11): every structural rule is checked once on open, then accessors slice
//! without re-checking.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::Path;

use rayon::prelude::*;

use crate::array::{ArraySpec, DType, Grid, Interpreted, interpret};
use crate::codec::{self, DecodeError};
use crate::error::{Error, FormatKind, Location, Result, UnsupportedKind};
use crate::format::*;
use crate::layers;
use crate::limits::Limits;
use crate::meta::{ArrayDescriptor, Metadata};
use crate::source::{FileSource, ReadAt};

/// Severity of a [`Notice`] (spec Appendix A).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// Informational.
    Info,
    /// Worth a look; the file is still readable.
    Warning,
    /// A rule is broken.
    Error,
}

/// Something the reader noticed but did not refuse: a newer minor version, skipped unknown
/// sections, arrays or metadata keys.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Notice {
    /// Code of spec Appendix A.
    pub code: &'static str,
    /// Severity.
    pub severity: Severity,
    /// Where.
    pub location: Location,
    /// What.
    pub message: String,
}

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
    notices: Vec<Notice>,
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

fn section_label(k: usize, e: &SectionEntry) -> String {
    format!("section {k} ({})", e.type_name())
}

impl<S: ReadAt> Reader<S> {
    /// Open any source, checking every structural rule of the spec (§3–§9) that needs no tile
    /// decoding.
    pub fn from_source(src: S, opts: ReadOptions) -> Result<Self> {
        let lim = opts.limits;
        let len = src.size();
        let mut prefix = vec![0u8; len.min(HEADER_LEN) as usize];
        read(&src, 0, &mut prefix, "reading the header")?;
        let header = Header::parse(&prefix, len)?;
        let mut notices = Vec::new();
        if header.minor_version > MINOR_VERSION {
            notices.push(Notice {
                code: "FB1007",
                severity: Severity::Warning,
                location: Location::section("header").at(12),
                message: format!(
                    "file is version 1.{}, this reader implements 1.{MINOR_VERSION}: unknown optional parts are skipped",
                    header.minor_version
                ),
            });
        }

        // Section index (spec §5).
        let count = header.section_count as u64;
        let idx_loc = || Location::section("section index").at(header.section_index_offset);
        if count == 0 || count > MAX_SECTIONS {
            return Err(Error::format(
                FormatKind::SectionCount,
                Location::section("header").at(16),
                format!("section_count is {count}, expected 1 to {MAX_SECTIONS}"),
            ));
        }
        Limits::check(count, lim.max_sections, "max_sections", || {
            Location::section("header").at(16)
        })?;
        let idx_len = count * SECTION_ENTRY_LEN;
        let idx_end = header.section_index_offset.checked_add(idx_len);
        if header.section_index_offset % REGION_ALIGN != 0
            || header.section_index_offset < HEADER_LEN
            || idx_end.is_none_or(|e| e > len)
        {
            return Err(Error::format(
                FormatKind::IndexOutOfBounds,
                idx_loc(),
                format!(
                    "section index of {count} entries at offset {}, expected an 8-aligned range inside [64, {len})",
                    header.section_index_offset
                ),
            ));
        }
        let mut idx = vec![0u8; idx_len as usize];
        read(
            &src,
            header.section_index_offset,
            &mut idx,
            "reading the section index",
        )?;
        let c = checksum(&idx);
        if c != header.section_index_checksum {
            return Err(Error::format(
                FormatKind::IndexChecksum,
                idx_loc(),
                format!(
                    "section index hashes to 0x{c:016x}, header says 0x{:016x}",
                    header.section_index_checksum
                ),
            ));
        }
        let sections: Vec<SectionEntry> = idx
            .chunks_exact(SECTION_ENTRY_LEN as usize)
            .map(SectionEntry::from_bytes)
            .collect();

        let mut unknown_sections = Vec::new();
        let mut meta_at = None;
        for (k, e) in sections.iter().enumerate() {
            let eloc = || {
                Location::section(section_label(k, e))
                    .at(header.section_index_offset + k as u64 * SECTION_ENTRY_LEN)
            };
            if !e
                .kind
                .iter()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit())
            {
                return Err(Error::format(
                    FormatKind::SectionType,
                    eloc(),
                    format!("type {:?}, expected four bytes of A-Z, 0-9", e.type_name()),
                ));
            }
            if e.flags & !(FLAG_CRITICAL | FLAG_TILE_CHECKED) != 0 {
                return Err(Error::format(
                    FormatKind::SectionFlags,
                    eloc(),
                    format!("flags 0x{:08x}, only bits 0 and 1 are defined", e.flags),
                ));
            }
            if e.length == 0 && e.offset != 0 {
                return Err(Error::format(
                    FormatKind::EmptySectionOffset,
                    eloc(),
                    format!("length 0 with offset {}, expected offset 0", e.offset),
                ));
            }
            let end = e.offset.checked_add(e.length);
            if end.is_none_or(|x| x > len) {
                return Err(Error::format(
                    FormatKind::SectionOutOfBounds,
                    eloc(),
                    format!(
                        "range [{}, +{}) ends past the file's {len} bytes",
                        e.offset, e.length
                    ),
                ));
            }
            let align = if &e.kind == b"DATA" {
                TILE_ALIGN
            } else {
                REGION_ALIGN
            };
            if e.offset % align != 0 {
                return Err(Error::format(
                    FormatKind::Misaligned,
                    eloc(),
                    format!("offset {} is not a multiple of {align}", e.offset),
                ));
            }
            let expected_flags = match &e.kind {
                b"META" | b"TIDX" => Some(FLAG_CRITICAL),
                b"DATA" => Some(FLAG_CRITICAL | FLAG_TILE_CHECKED),
                _ => None,
            };
            match expected_flags {
                Some(f) if f != e.flags => {
                    return Err(Error::format(
                        FormatKind::SectionFlags,
                        eloc(),
                        format!(
                            "flags 0x{:x}, expected 0x{f:x} for {}",
                            e.flags,
                            e.type_name()
                        ),
                    ));
                }
                Some(_) => {}
                None if e.flags & FLAG_CRITICAL != 0 => {
                    return Err(Error::unsupported(
                        UnsupportedKind::CriticalSection,
                        eloc(),
                        format!(
                            "critical section type {:?} is not defined by this version",
                            e.type_name()
                        ),
                    ));
                }
                None => {
                    unknown_sections.push(k);
                    notices.push(Notice {
                        code: "FB2007",
                        severity: Severity::Info,
                        location: eloc(),
                        message: format!("optional section {:?} skipped", e.type_name()),
                    });
                }
            }
            if e.flags & FLAG_TILE_CHECKED != 0 && e.checksum != 0 {
                return Err(Error::format(
                    FormatKind::SectionChecksum,
                    eloc(),
                    format!(
                        "checksum 0x{:016x} on a tile-checked section, expected 0",
                        e.checksum
                    ),
                ));
            }
            if &e.kind == b"META" {
                if meta_at.is_some() {
                    return Err(Error::format(
                        FormatKind::MetaCount,
                        eloc(),
                        "a second META section, expected exactly one",
                    ));
                }
                meta_at = Some(k);
            }
        }
        check_regions(&src, &header, &sections)?;

        // Metadata (spec §6.1, §7).
        let Some(mk) = meta_at else {
            return Err(Error::format(
                FormatKind::MetaCount,
                Location::section("section index"),
                "no META section, expected exactly one",
            ));
        };
        let me = sections[mk];
        let mloc = || Location::section("META").at(me.offset);
        if me.length > MAX_METADATA_BYTES {
            return Err(Error::format(
                FormatKind::MetadataTooLong,
                mloc(),
                format!(
                    "metadata is {} bytes, the format allows {MAX_METADATA_BYTES}",
                    me.length
                ),
            ));
        }
        Limits::check(
            me.length,
            lim.max_metadata_bytes,
            "max_metadata_bytes",
            mloc,
        )?;
        let meta_bytes = read_section(&src, mk, &me)?;
        let (meta, unknown_keys) = Metadata::parse(&meta_bytes, me.offset)?;
        for k in unknown_keys {
            notices.push(Notice {
                code: "FB3008",
                severity: Severity::Info,
                location: mloc(),
                message: format!("unknown metadata key {k} kept"),
            });
        }

        // Arrays (spec §8, §9).
        Limits::check(meta.arrays.len() as u64, lim.max_arrays, "max_arrays", mloc)?;
        let mut arrays = Vec::new();
        let mut tiles = Vec::new();
        let mut skipped = Vec::new();
        let mut used_tidx: HashMap<u64, String> = HashMap::new();
        let mut names: HashMap<(String, u64), ()> = HashMap::new();
        let mut total_tiles: u64 = 0;
        for desc in &meta.arrays {
            let label = format!("{}@{}", desc.name, desc.level);
            let aloc = || Location::array(label.clone());
            if names.insert((desc.name.clone(), desc.level), ()).is_some() {
                return Err(Error::format(
                    FormatKind::DuplicateArray,
                    aloc(),
                    "a second array with this name and level",
                ));
            }
            // The tile index reference is checked for every array, understood or not.
            let tk = desc.tile_index;
            let tsec = usize::try_from(tk).ok().and_then(|k| sections.get(k));
            let Some(tsec) = tsec.filter(|s| &s.kind == b"TIDX") else {
                return Err(Error::format(
                    FormatKind::TileIndexRef,
                    aloc(),
                    format!("tile_index {tk} is not a TIDX section of the {count} sections"),
                ));
            };
            if let Some(other) = used_tidx.insert(tk, label.clone()) {
                return Err(Error::format(
                    FormatKind::TileIndexRef,
                    aloc(),
                    format!("tile_index {tk} is already the tile index of {other}"),
                ));
            }
            let interp = interpret(desc)?;
            let spec = match interp {
                Interpreted::Known(spec) => spec,
                Interpreted::Skipped(reason) => {
                    let n = tsec.length / TILE_ENTRY_LEN;
                    if tsec.length % TILE_ENTRY_LEN != 0 {
                        return Err(Error::format(
                            FormatKind::TileIndexLength,
                            aloc(),
                            format!(
                                "TIDX of {} bytes is not a whole number of 32-byte entries",
                                tsec.length
                            ),
                        ));
                    }
                    total_tiles = total_tiles.saturating_add(n);
                    Limits::check(total_tiles, lim.max_tiles, "max_tiles", aloc)?;
                    let bytes = read_section(&src, tk as usize, tsec)?;
                    let entries = bytes
                        .chunks_exact(TILE_ENTRY_LEN as usize)
                        .map(TileEntry::from_bytes)
                        .collect();
                    notices.push(Notice {
                        code: "FB4005",
                        severity: Severity::Info,
                        location: aloc(),
                        message: format!("{reason}; skipped and kept"),
                    });
                    skipped.push(SkippedArray {
                        descriptor: desc.clone(),
                        reason,
                        tiles: entries,
                    });
                    continue;
                }
            };
            let grid = Grid::new(
                &spec.shape,
                &spec.chunk_shape,
                spec.dtype,
                lim.max_dimension,
                &label,
            )?;
            layers::check_layer(&spec, &meta)?;
            let full_tile = spec
                .dtype
                .raw_len(grid.chunk_elements())
                .unwrap_or(u64::MAX);
            Limits::check(full_tile, lim.max_tile_bytes, "max_tile_bytes", aloc)?;
            total_tiles = total_tiles.saturating_add(grid.tile_count());
            Limits::check(total_tiles, lim.max_tiles, "max_tiles", aloc)?;
            let want = grid.tile_count().checked_mul(TILE_ENTRY_LEN);
            if want != Some(tsec.length) {
                return Err(Error::format(
                    FormatKind::TileIndexLength,
                    Location::array(label.clone()).at(tsec.offset),
                    format!(
                        "TIDX is {} bytes, expected {} tiles x 32 = {}",
                        tsec.length,
                        grid.tile_count(),
                        grid.tile_count() as u128 * 32
                    ),
                ));
            }
            let bytes = read_section(&src, tk as usize, tsec)?;
            let entries: Vec<TileEntry> = bytes
                .chunks_exact(TILE_ENTRY_LEN as usize)
                .map(TileEntry::from_bytes)
                .collect();
            let (mut stored_bytes, mut raw_bytes, mut empty) = (0u64, 0u64, 0u64);
            for (lin, t) in entries.iter().enumerate() {
                let coords = grid.coords(lin as u64);
                let tloc = || {
                    Location::array(label.clone())
                        .tile(&coords)
                        .at(tsec.offset + lin as u64 * TILE_ENTRY_LEN)
                };
                if t.is_empty() {
                    if t.stored_length != 0 || t.raw_length != 0 || t.checksum != 0 {
                        return Err(Error::format(
                            FormatKind::EmptyTile,
                            tloc(),
                            "empty tile with non-zero lengths or checksum, expected all zero",
                        ));
                    }
                    empty += 1;
                    continue;
                }
                let raw = spec
                    .dtype
                    .raw_len(grid.tile_elements(&coords))
                    .unwrap_or(u64::MAX);
                if t.raw_length != raw {
                    return Err(Error::format(
                        FormatKind::RawLength,
                        tloc(),
                        format!("raw_length {}, the tile's extent needs {raw}", t.raw_length),
                    ));
                }
                let compressed = spec
                    .codecs
                    .iter()
                    .any(|c| matches!(c, crate::Codec::Zstd { .. }));
                if t.stored_length == 0 || (!compressed && t.stored_length != raw) {
                    return Err(Error::format(
                        FormatKind::StoredLength,
                        tloc(),
                        format!(
                            "stored_length {}, expected {}",
                            t.stored_length,
                            if compressed {
                                "at least 1".to_string()
                            } else {
                                raw.to_string()
                            }
                        ),
                    ));
                }
                stored_bytes = stored_bytes.saturating_add(t.stored_length);
                raw_bytes = raw_bytes.saturating_add(raw);
            }
            arrays.push(ArrayInfo {
                spec,
                grid,
                tile_index_section: tk,
                stored_bytes,
                raw_bytes,
                empty_tiles: empty,
            });
            tiles.push(entries);
        }
        for (k, s) in sections.iter().enumerate() {
            if &s.kind == b"TIDX" && !used_tidx.contains_key(&(k as u64)) {
                return Err(Error::format(
                    FormatKind::TileIndexRef,
                    Location::section(section_label(k, s)),
                    "TIDX section referenced by no array",
                ));
            }
        }
        if !arrays
            .iter()
            .any(|a| a.spec.name == layers::REFLECTANCE && a.spec.level == 0)
        {
            return Err(Error::format(
                FormatKind::MissingReflectance,
                Location::section("META").at(me.offset),
                "no reflectance array at level 0",
            ));
        }
        let specs: Vec<&ArraySpec> = arrays.iter().map(|a| &a.spec).collect();
        layers::check_self_sized_levels(&specs)?;
        check_tile_placement(&sections, &arrays, &tiles, &skipped)?;

        Ok(Reader {
            src,
            opts,
            header,
            sections,
            meta,
            arrays,
            tiles,
            skipped,
            unknown_sections,
            notices,
        })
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
    pub fn notices(&self) -> &[Notice] {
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
        read_section(&self.src, k, e)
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
        (0..a.grid.tile_count())
            .into_par_iter()
            .try_for_each(|lin| {
                let coords = a.grid.coords(lin);
                self.with_tile_elements(id, lin, &coords, |e| f(&coords, e))
            })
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
                slabs.into_par_iter().try_for_each(|(t, slab)| {
                    let mut s_start = start.to_vec();
                    let mut s_ext = extent.to_vec();
                    s_start[k] = (t * chunk[k]).max(start[k]);
                    s_ext[k] = ((t + 1) * chunk[k]).min(start[k] + extent[k]) - s_start[k];
                    let mut tlo = lo.clone();
                    let mut thi = hi.clone();
                    tlo[k] = t;
                    thi[k] = t;
                    self.fill_box(id, &tlo, &thi, &s_start, &s_ext, slab)
                })?;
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

    /// Decode every tile of every understood array and check the padding of every DATA section:
    /// the rules of `validate --deep` (FB5007–FB5011). Returns the first error.
    pub fn verify_data(&self) -> Result<()> {
        for (id, _) in self.arrays() {
            self.for_each_tile(id, |_, _| {})?;
        }
        check_data_padding(&self.src, &self.sections, &self.tiles, &self.skipped)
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

fn read<S: ReadAt>(src: &S, offset: u64, buf: &mut [u8], what: &str) -> Result<()> {
    src.read_exact_at(offset, buf)
        .map_err(|e| Error::io(format!("{what} at byte {offset}"), e))
}

/// Read a section already proven inside the file, and verify its checksum (FB2008).
fn read_section<S: ReadAt>(src: &S, k: usize, e: &SectionEntry) -> Result<Vec<u8>> {
    let mut buf = vec![0u8; e.length as usize];
    read(src, e.offset, &mut buf, "reading a section")?;
    if e.flags & FLAG_TILE_CHECKED == 0 {
        let c = checksum(&buf);
        if c != e.checksum {
            return Err(Error::format(
                FormatKind::SectionChecksum,
                Location::section(section_label(k, e)).at(e.offset),
                format!(
                    "section bytes hash to 0x{c:016x}, the index says 0x{:016x}",
                    e.checksum
                ),
            ));
        }
    }
    Ok(buf)
}

/// Regions must not overlap; gaps must be zero and shorter than 256 bytes (spec §3.2).
fn check_regions<S: ReadAt>(src: &S, h: &Header, sections: &[SectionEntry]) -> Result<()> {
    let mut regions: Vec<(u64, u64, String)> = vec![
        (0, HEADER_LEN, "header".into()),
        (
            h.section_index_offset,
            h.section_index_offset + h.section_count as u64 * SECTION_ENTRY_LEN,
            "section index".into(),
        ),
    ];
    for (k, e) in sections.iter().enumerate() {
        if e.length > 0 {
            regions.push((e.offset, e.offset + e.length, section_label(k, e)));
        }
    }
    regions.sort();
    let mut prev_end = 0u64;
    let mut prev_name = String::from("start of file");
    let len = src.size();
    for (s, e, name) in regions
        .iter()
        .cloned()
        .chain([(len, len, "end of file".to_string())])
    {
        if s < prev_end {
            return Err(Error::format(
                FormatKind::Overlap,
                Location::section(name.clone()).at(s),
                format!("starts at {s}, inside {prev_name} which ends at {prev_end}"),
            ));
        }
        let gap = s - prev_end;
        if gap >= MAX_GAP {
            return Err(Error::format(
                FormatKind::Gap,
                Location::section(name.clone()).at(prev_end),
                format!(
                    "{gap} unused bytes between {prev_name} and {name}, expected fewer than {MAX_GAP}"
                ),
            ));
        }
        if gap > 0 {
            let mut buf = vec![0u8; gap as usize];
            read(src, prev_end, &mut buf, "reading padding")?;
            if let Some(p) = buf.iter().position(|&b| b != 0) {
                return Err(Error::format(
                    FormatKind::Gap,
                    Location::default().at(prev_end + p as u64),
                    format!(
                        "padding byte 0x{:02x} after {prev_name}, expected 0",
                        buf[p]
                    ),
                ));
            }
        }
        prev_end = e;
        prev_name = name;
    }
    Ok(())
}

/// Tiles lie in DATA sections, are aligned and do not overlap (spec §8.5, FB5001–FB5003).
fn check_tile_placement(
    sections: &[SectionEntry],
    arrays: &[ArrayInfo],
    tiles: &[Vec<TileEntry>],
    skipped: &[SkippedArray],
) -> Result<()> {
    let mut data: Vec<(u64, u64)> = sections
        .iter()
        .filter(|s| &s.kind == b"DATA" && s.length > 0)
        .map(|s| (s.offset, s.offset + s.length))
        .collect();
    data.sort();
    let mut ranges: Vec<(u64, u64, usize, u64)> = Vec::new();
    let labels: Vec<String> = arrays
        .iter()
        .map(|a| a.spec.label())
        .chain(
            skipped
                .iter()
                .map(|s| format!("{}@{}", s.descriptor.name, s.descriptor.level)),
        )
        .collect();
    let all = tiles.iter().chain(skipped.iter().map(|s| &s.tiles));
    for (ai, entries) in all.enumerate() {
        for (lin, t) in entries.iter().enumerate() {
            if t.is_empty() {
                continue;
            }
            let loc = || {
                let mut l = Location::array(labels[ai].clone()).at(t.offset);
                if let Some(a) = arrays.get(ai) {
                    l = l.tile(&a.grid.coords(lin as u64));
                }
                l
            };
            if t.offset % TILE_ALIGN != 0 {
                return Err(Error::format(
                    FormatKind::TileMisaligned,
                    loc(),
                    format!("offset {} is not a multiple of {TILE_ALIGN}", t.offset),
                ));
            }
            let end = t.offset.checked_add(t.stored_length);
            let inside = end.is_some_and(|end| {
                let k = data.partition_point(|d| d.0 <= t.offset);
                k > 0 && end <= data[k - 1].1
            });
            if !inside {
                return Err(Error::format(
                    FormatKind::TileOutOfBounds,
                    loc(),
                    format!(
                        "stored range [{}, +{}) is not inside a DATA section",
                        t.offset, t.stored_length
                    ),
                ));
            }
            ranges.push((t.offset, t.offset + t.stored_length, ai, lin as u64));
        }
    }
    ranges.sort_unstable();
    for w in ranges.windows(2) {
        if w[1].0 < w[0].1 {
            let mut loc = Location::array(labels[w[1].2].clone()).at(w[1].0);
            if let Some(a) = arrays.get(w[1].2) {
                loc = loc.tile(&a.grid.coords(w[1].3));
            }
            return Err(Error::format(
                FormatKind::TileOverlap,
                loc,
                format!(
                    "starts inside a tile of {} that ends at {}",
                    labels[w[0].2], w[0].1
                ),
            ));
        }
    }
    Ok(())
}

/// Bytes of DATA sections outside every tile must be zero (spec §6.3, FB5010).
fn check_data_padding<S: ReadAt>(
    src: &S,
    sections: &[SectionEntry],
    tiles: &[Vec<TileEntry>],
    skipped: &[SkippedArray],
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
                    return Err(Error::format(
                        FormatKind::DataPadding,
                        Location::section("DATA").at(a + p as u64),
                        format!("byte 0x{:02x} between tiles, expected 0", buf[p]),
                    ));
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
