//! Opening a file: every structural and metadata rule of spec §3–§9 that needs no tile decoding,
//! in an order where each check relies only on what was already proven. Used strictly by the
//! reader (first error stops) and collecting by the validator (every finding, going on wherever
//! the rest can still be checked).

use std::collections::HashMap;

use crate::array::{ArraySpec, DType, Grid, Interpreted, interpret};
use crate::check::{Checker, Finding, Severity};
use crate::error::{Error, FormatKind, Location, Result, UnsupportedKind};
use crate::format::*;
use crate::layers;
use crate::limits::Limits;
use crate::meta::{ArrayDescriptor, Metadata};
use crate::source::ReadAt;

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

/// Everything proven on open.
pub(crate) struct Opened {
    pub header: Header,
    pub sections: Vec<SectionEntry>,
    pub meta: Metadata,
    pub arrays: Vec<ArrayInfo>,
    pub tiles: Vec<Vec<TileEntry>>,
    pub skipped: Vec<SkippedArray>,
    pub unknown_sections: Vec<usize>,
}

pub(crate) fn section_label(k: usize, e: &SectionEntry) -> String {
    format!("section {k} ({})", e.type_name())
}

pub(crate) fn read<S: ReadAt>(src: &S, offset: u64, buf: &mut [u8], what: &str) -> Result<()> {
    src.read_exact_at(offset, buf)
        .map_err(|e| Error::io(format!("{what} at byte {offset}"), e))
}

fn le64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// The header (spec §4): identifier and major version first, then the fields.
fn header<S: ReadAt>(src: &S, chk: &mut Checker) -> Result<Option<Header>> {
    let len = src.size();
    let mut prefix = vec![0u8; len.min(HEADER_LEN) as usize];
    read(src, 0, &mut prefix, "reading the header")?;
    let hdr = || Location::section("header");
    let n = prefix.len().min(12);
    for (k, (&got, &want)) in prefix[..n].iter().zip(IDENTIFIER.iter()).enumerate() {
        if k != MAJOR_BYTE && got != want {
            return chk.fatal(Error::format(
                FormatKind::BadIdentifier,
                hdr().at(k as u64),
                format!(
                    "identifier byte {k} is 0x{got:02x}, expected 0x{want:02x} (not an .fbtf file)"
                ),
            ));
        }
    }
    if n > MAJOR_BYTE && prefix[MAJOR_BYTE] != b'0' + MAJOR_VERSION {
        let got = prefix[MAJOR_BYTE];
        let shown = if got.is_ascii_graphic() {
            format!("'{}'", got as char)
        } else {
            format!("0x{got:02x}")
        };
        return chk.fatal(Error::unsupported(
            UnsupportedKind::MajorVersion,
            hdr().at(MAJOR_BYTE as u64),
            format!("major version {shown}, this reader implements major version 1"),
        ));
    }
    if (prefix.len() as u64) < HEADER_LEN {
        return chk.fatal(Error::format(
            FormatKind::Truncated,
            hdr(),
            format!("file is {len} bytes, shorter than the 64-byte header"),
        ));
    }
    let b = &prefix[..64];
    let stored = le64(b, 56);
    let computed = checksum(&b[..56]);
    if stored != computed {
        chk.report(Error::format(
            FormatKind::HeaderChecksum,
            hdr().at(56),
            format!("header checksum is 0x{stored:016x}, bytes 0-55 hash to 0x{computed:016x}"),
        ))?;
    }
    for (what, at, v) in [
        (
            "header_flags",
            14usize,
            u16::from_le_bytes([b[14], b[15]]) as u64,
        ),
        (
            "reserved u32",
            20,
            u32::from_le_bytes([b[20], b[21], b[22], b[23]]) as u64,
        ),
        ("reserved u64", 48, le64(b, 48)),
    ] {
        if v != 0 {
            chk.report(Error::format(
                FormatKind::ReservedNonZero,
                hdr().at(at as u64),
                format!("{what} is {v}, expected 0"),
            ))?;
        }
    }
    let mut bytes = [0u8; 64];
    bytes.copy_from_slice(b);
    let h = Header::from_bytes(&bytes);
    if h.file_length != len {
        chk.report(Error::format(
            FormatKind::FileLength,
            hdr().at(32),
            format!(
                "file_length says {} bytes, the file has {len} (truncated or appended)",
                h.file_length
            ),
        ))?;
    }
    Ok(Some(h))
}

/// Open and check as a reader of minor version `reader_minor` (at most [`MINOR_VERSION`]).
/// `None` only in collecting mode, after a finding that stops checking.
pub(crate) fn open<S: ReadAt>(
    src: &S,
    lim: &Limits,
    reader_minor: u16,
    chk: &mut Checker,
) -> Result<Option<Opened>> {
    let reader_minor = reader_minor.min(MINOR_VERSION);
    let Some(header) = header(src, chk)? else {
        return Ok(None);
    };
    if header.minor_version > reader_minor {
        chk.note(Finding {
            code: "FB1007",
            severity: Severity::Warning,
            location: Location::section("header").at(12),
            message: format!(
                "file is version 1.{}, this reader implements 1.{reader_minor}: unknown optional parts are skipped",
                header.minor_version
            ),
        });
    }

    let Some(sections) = section_index(src, &header, lim, chk)? else {
        return Ok(None);
    };
    let Some(entries) = section_entries(src, &header, &sections, chk)? else {
        return Ok(None);
    };
    let Some(meta) = metadata(src, &sections, &entries, lim, chk)? else {
        return Ok(None);
    };
    let versions = Versions {
        file_minor: header.minor_version,
        reader_minor,
    };
    let Some(a) = arrays(src, versions, &sections, &entries, &meta, lim, chk)? else {
        return Ok(None);
    };
    Ok(Some(Opened {
        header,
        sections,
        meta,
        arrays: a.arrays,
        tiles: a.tiles,
        skipped: a.skipped,
        unknown_sections: entries.unknown_sections,
    }))
}

/// The section index (spec §5): its range, its checksum, its entries.
fn section_index<S: ReadAt>(
    src: &S,
    header: &Header,
    lim: &Limits,
    chk: &mut Checker,
) -> Result<Option<Vec<SectionEntry>>> {
    let len = src.size();
    let count = header.section_count as u64;
    let idx_loc = || Location::section("section index").at(header.section_index_offset);
    if count == 0 || count > MAX_SECTIONS {
        return chk.fatal(Error::format(
            FormatKind::SectionCount,
            Location::section("header").at(16),
            format!("section_count is {count}, expected 1 to {MAX_SECTIONS}"),
        ));
    }
    if let Err(e) = Limits::check(count, lim.max_sections, "max_sections", || {
        Location::section("header").at(16)
    }) {
        return chk.fatal(e);
    }
    let idx_len = count * SECTION_ENTRY_LEN;
    let idx_end = header.section_index_offset.checked_add(idx_len);
    if !header.section_index_offset.is_multiple_of(REGION_ALIGN)
        || header.section_index_offset < HEADER_LEN
        || idx_end.is_none_or(|e| e > len)
    {
        return chk.fatal(Error::format(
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
        src,
        header.section_index_offset,
        &mut idx,
        "reading the section index",
    )?;
    let c = checksum(&idx);
    if c != header.section_index_checksum {
        chk.report(Error::format(
            FormatKind::IndexChecksum,
            idx_loc(),
            format!(
                "section index hashes to 0x{c:016x}, header says 0x{:016x}",
                header.section_index_checksum
            ),
        ))?;
    }
    let sections: Vec<SectionEntry> = idx
        .chunks_exact(SECTION_ENTRY_LEN as usize)
        .map(SectionEntry::from_bytes)
        .collect();

    Ok(Some(sections))
}

/// What [`section_entries`] found in the index.
struct Entries {
    /// `usable[k]`: section `k`'s range is inside the file.
    usable: Vec<bool>,
    /// Ordinals of unknown optional sections.
    unknown_sections: Vec<usize>,
    /// Ordinals of `META` sections.
    metas: Vec<usize>,
}

/// Each entry of the index (spec §5.1–5.5) and the regions of the file (§3.2).
fn section_entries<S: ReadAt>(
    src: &S,
    header: &Header,
    sections: &[SectionEntry],
    chk: &mut Checker,
) -> Result<Option<Entries>> {
    let len = src.size();
    // Each entry (spec §5.1–5.4). `usable[k]`: its range is inside the file.
    let mut usable = vec![true; sections.len()];
    let mut unknown_sections = Vec::new();
    let mut metas = Vec::new();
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
            chk.report(Error::format(
                FormatKind::SectionType,
                eloc(),
                format!("type {:?}, expected four bytes of A-Z, 0-9", e.type_name()),
            ))?;
        }
        if e.flags & !(FLAG_CRITICAL | FLAG_TILE_CHECKED) != 0 {
            chk.report(Error::format(
                FormatKind::SectionFlags,
                eloc(),
                format!("flags 0x{:08x}, only bits 0 and 1 are defined", e.flags),
            ))?;
        }
        if e.length == 0 && e.offset != 0 {
            chk.report(Error::format(
                FormatKind::EmptySectionOffset,
                eloc(),
                format!("length 0 with offset {}, expected offset 0", e.offset),
            ))?;
        }
        if e.offset.checked_add(e.length).is_none_or(|x| x > len) {
            usable[k] = false;
            chk.report(Error::format(
                FormatKind::SectionOutOfBounds,
                eloc(),
                format!(
                    "range [{}, +{}) ends past the file's {len} bytes",
                    e.offset, e.length
                ),
            ))?;
        }
        let align = if &e.kind == b"DATA" {
            TILE_ALIGN
        } else {
            REGION_ALIGN
        };
        if e.offset % align != 0 {
            chk.report(Error::format(
                FormatKind::Misaligned,
                eloc(),
                format!("offset {} is not a multiple of {align}", e.offset),
            ))?;
        }
        let expected_flags = match &e.kind {
            b"META" | b"TIDX" => Some(FLAG_CRITICAL),
            b"DATA" => Some(FLAG_CRITICAL | FLAG_TILE_CHECKED),
            _ => None,
        };
        match expected_flags {
            Some(f) if f != e.flags => {
                chk.report(Error::format(
                    FormatKind::SectionFlags,
                    eloc(),
                    format!(
                        "flags 0x{:x}, expected 0x{f:x} for {}",
                        e.flags,
                        e.type_name()
                    ),
                ))?;
            }
            Some(_) => {}
            None if e.flags & FLAG_CRITICAL != 0 => {
                chk.report(Error::unsupported(
                    UnsupportedKind::CriticalSection,
                    eloc(),
                    format!(
                        "critical section type {:?} is not defined by this version",
                        e.type_name()
                    ),
                ))?;
            }
            // Spec §5.3: no checksum would cover an optional tile-checked section of unknown type.
            None if e.flags & FLAG_TILE_CHECKED != 0 => {
                chk.report(Error::format(
                    FormatKind::SectionFlags,
                    eloc(),
                    format!(
                        "TILE_CHECKED on optional section {:?} of a type this version does not define",
                        e.type_name()
                    ),
                ))?;
            }
            None => {
                unknown_sections.push(k);
                chk.note(Finding {
                    code: "FB2007",
                    severity: Severity::Info,
                    location: eloc(),
                    message: format!("optional section {:?} skipped", e.type_name()),
                });
            }
        }
        if e.flags & FLAG_TILE_CHECKED != 0 && e.checksum != 0 {
            chk.report(Error::format(
                FormatKind::SectionChecksum,
                eloc(),
                format!(
                    "checksum 0x{:016x} on a tile-checked section, expected 0",
                    e.checksum
                ),
            ))?;
        }
        if &e.kind == b"META" {
            metas.push(k);
        }
    }
    check_regions(src, header, sections, &usable, chk)?;

    Ok(Some(Entries {
        usable,
        unknown_sections,
        metas,
    }))
}

/// The metadata (spec §6.1, §7).
fn metadata<S: ReadAt>(
    src: &S,
    sections: &[SectionEntry],
    entries: &Entries,
    lim: &Limits,
    chk: &mut Checker,
) -> Result<Option<Metadata>> {
    let (usable, metas) = (&entries.usable, &entries.metas);
    if metas.len() != 1 {
        return chk.fatal(Error::format(
            FormatKind::MetaCount,
            Location::section("section index"),
            format!("{} META sections, expected exactly one", metas.len()),
        ));
    }
    let mk = metas[0];
    let me = sections[mk];
    let mloc = || Location::section("META").at(me.offset);
    if !usable[mk] {
        return Ok(None);
    }
    if me.length > MAX_METADATA_BYTES {
        return chk.fatal(Error::format(
            FormatKind::MetadataTooLong,
            mloc(),
            format!(
                "metadata is {} bytes, the format allows {MAX_METADATA_BYTES}",
                me.length
            ),
        ));
    }
    if let Err(e) = Limits::check(
        me.length,
        lim.max_metadata_bytes,
        "max_metadata_bytes",
        mloc,
    ) {
        return chk.fatal(e);
    }
    let Some(meta_bytes) = read_section(src, mk, &me, chk)? else {
        return Ok(None);
    };
    let (meta, unknown_keys) = match Metadata::parse_checked(&meta_bytes, me.offset, chk) {
        Ok(Some(m)) => m,
        Ok(None) => return Ok(None),
        Err(e) => return chk.fatal(e),
    };
    for k in unknown_keys {
        chk.note(Finding {
            code: "FB3008",
            severity: Severity::Info,
            location: mloc(),
            message: format!("unknown metadata key {k} kept"),
        });
    }

    Ok(Some(meta))
}

/// The minor version a file declares and the one the reader implements.
#[derive(Clone, Copy)]
struct Versions {
    file_minor: u16,
    reader_minor: u16,
}

/// The arrays of a file, as [`arrays`] proved them.
struct OpenedArrays {
    arrays: Vec<ArrayInfo>,
    tiles: Vec<Vec<TileEntry>>,
    skipped: Vec<SkippedArray>,
}

/// The arrays (spec §8, §9): descriptors, tile indexes, layers and levels, tile placement.
fn arrays<S: ReadAt>(
    src: &S,
    versions: Versions,
    sections: &[SectionEntry],
    entries: &Entries,
    meta: &Metadata,
    lim: &Limits,
    chk: &mut Checker,
) -> Result<Option<OpenedArrays>> {
    let Versions {
        file_minor,
        reader_minor,
    } = versions;
    // `metadata` proved there is exactly one META section
    let meta_offset = sections[entries.metas[0]].offset;
    let mloc = || Location::section("META").at(meta_offset);
    if let Err(e) = Limits::check(meta.arrays.len() as u64, lim.max_arrays, "max_arrays", mloc) {
        return chk.fatal(e);
    }
    let mut walk = ArrayWalk {
        src,
        sections,
        usable: &entries.usable,
        meta,
        lim,
        // A file of a newer minor version may use codecs this reader does not know (spec §8.4).
        newer_file: file_minor > reader_minor,
        minor_version: file_minor,
        reader_minor,
        used_tidx: HashMap::new(),
        names: HashMap::new(),
        total_tiles: 0,
    };
    let mut arrays = Vec::new();
    let mut tiles = Vec::new();
    let mut skipped = Vec::new();
    for desc in &meta.arrays {
        match walk.descriptor(desc, chk)? {
            Described::Known(info, entries) => {
                arrays.push(info);
                tiles.push(entries);
            }
            Described::Skipped(s) => skipped.push(s),
            Described::Dropped => {}
            Described::Fatal => return Ok(None),
        }
    }
    for (k, s) in sections.iter().enumerate() {
        if &s.kind == b"TIDX" && !walk.used_tidx.contains_key(&(k as u64)) {
            chk.report(Error::format(
                FormatKind::TileIndexRef,
                Location::section(section_label(k, s)),
                "TIDX section referenced by no array",
            ))?;
        }
    }
    // Spec §9, annex FZ.1.4: the reflectance at level 0, stored or (from minor 1) factorized.
    let factorized_ok = reader_minor >= layers::since_minor(layers::FACTOR_SPATIAL);
    if !meta.arrays.iter().any(|a| {
        a.level == 0
            && (a.name == layers::REFLECTANCE
                || (factorized_ok && a.name == layers::FACTOR_SPATIAL))
    }) {
        chk.report(Error::format(
            FormatKind::MissingReflectance,
            mloc(),
            if factorized_ok {
                "no reflectance or factor_spatial array at level 0"
            } else {
                "no reflectance array at level 0"
            },
        ))?;
    }
    let specs: Vec<&ArraySpec> = arrays.iter().map(|a| &a.spec).collect();
    for e in layers::level_and_dependency_errors(meta, &specs) {
        chk.report(e)?;
    }
    for (ai, lin) in check_tile_placement(sections, &arrays, &tiles, &skipped, chk)? {
        match tiles.get_mut(ai) {
            Some(t) => t[lin] = TileEntry::EMPTY,
            None => skipped[ai - tiles.len()].tiles[lin] = TileEntry::EMPTY,
        }
    }
    Ok(Some(OpenedArrays {
        arrays,
        tiles,
        skipped,
    }))
}

/// What one array descriptor became.
enum Described {
    /// Understood: its interpretation, grid and checked tile index.
    Known(ArrayInfo, Vec<TileEntry>),
    /// Skipped and kept (spec §8.1).
    Skipped(SkippedArray),
    /// Left out after a collected finding.
    Dropped,
    /// A limit was exceeded: nothing more is checked.
    Fatal,
}

/// The state of the walk over the descriptors: what earlier descriptors claimed.
struct ArrayWalk<'a, S> {
    src: &'a S,
    sections: &'a [SectionEntry],
    usable: &'a [bool],
    meta: &'a Metadata,
    lim: &'a Limits,
    newer_file: bool,
    minor_version: u16,
    reader_minor: u16,
    /// TIDX ordinal → the label of the array that uses it.
    used_tidx: HashMap<u64, String>,
    /// (name, level) pairs seen so far.
    names: HashMap<(String, u64), ()>,
    /// Tiles of every array so far, against `max_tiles`.
    total_tiles: u64,
}

impl<S: ReadAt> ArrayWalk<'_, S> {
    /// One descriptor: its name and tile index (§8.1), its interpretation (§8.2–8.4), then
    /// either the skipped or the understood path.
    fn descriptor(&mut self, desc: &ArrayDescriptor, chk: &mut Checker) -> Result<Described> {
        let label = format!("{}@{}", desc.name, desc.level);
        let Some(tk) = self.tile_index(desc, &label, chk)? else {
            return Ok(Described::Dropped);
        };
        let known_layer = layers::known_critical_in(&desc.name, self.reader_minor).is_some();
        let since = layers::since_minor(&desc.name);
        if known_layer && since > self.minor_version {
            // Annex FZ.1.2: a layer the file's declared version does not define.
            chk.report(Error::format(
                FormatKind::LaterLayer,
                Location::array(label),
                format!(
                    "{} is defined from version 1.{since}, the file declares 1.{}",
                    desc.name, self.minor_version
                ),
            ))?;
            return Ok(Described::Dropped);
        }
        match interpret(desc, known_layer, self.reader_minor) {
            Err(e) => {
                chk.report(e)?;
                Ok(Described::Dropped)
            }
            Ok(Interpreted::Known(spec)) => self.known(spec, tk, &label, chk),
            // Spec §8.4: a known layer is skipped only for a codec of a newer minor version; in a
            // file that claims this version, an undefined codec id is an error.
            Ok(Interpreted::Skipped(reason)) if known_layer && !self.newer_file => {
                chk.report(Error::unsupported(
                    UnsupportedKind::Codec,
                    Location::array(label),
                    format!("{reason}, in a file of version 1.{}", self.minor_version),
                ))?;
                Ok(Described::Dropped)
            }
            Ok(Interpreted::Skipped(reason)) => self.skipped(desc, reason, tk, &label, chk),
        }
    }

    /// The name is not repeated (FB4003) and `tile_index` names a TIDX section no other array
    /// uses (FB4008). `Some(ordinal)` when the section is also inside the file.
    fn tile_index(
        &mut self,
        desc: &ArrayDescriptor,
        label: &str,
        chk: &mut Checker,
    ) -> Result<Option<usize>> {
        let aloc = || Location::array(label.to_string());
        if self
            .names
            .insert((desc.name.clone(), desc.level), ())
            .is_some()
        {
            chk.report(Error::format(
                FormatKind::DuplicateArray,
                aloc(),
                "a second array with this name and level",
            ))?;
            return Ok(None);
        }
        let tk = desc.tile_index;
        let count = self.sections.len();
        let Some(k) = usize::try_from(tk)
            .ok()
            .filter(|&k| k < count && &self.sections[k].kind == b"TIDX")
        else {
            chk.report(Error::format(
                FormatKind::TileIndexRef,
                aloc(),
                format!("tile_index {tk} is not a TIDX section of the {count} sections"),
            ))?;
            return Ok(None);
        };
        if let Some(other) = self.used_tidx.insert(tk, label.to_string()) {
            chk.report(Error::format(
                FormatKind::TileIndexRef,
                aloc(),
                format!("tile_index {tk} is already the tile index of {other}"),
            ))?;
            return Ok(None);
        }
        Ok(self.usable[k].then_some(k))
    }

    /// Counts the grid's tiles against `max_tiles`: false when the limit is exceeded.
    fn count_tiles(&mut self, grid: &Grid, label: &str, chk: &mut Checker) -> Result<bool> {
        self.total_tiles = self.total_tiles.saturating_add(grid.tile_count());
        let aloc = || Location::array(label.to_string());
        if let Err(e) = Limits::check(self.total_tiles, self.lim.max_tiles, "max_tiles", aloc) {
            chk.fatal::<()>(e)?;
            return Ok(false);
        }
        Ok(true)
    }

    /// The TIDX section of `grid`'s array: its length (FB4009), its bytes (FB2008), its entries.
    fn tile_entries(
        &self,
        tk: usize,
        grid: &Grid,
        label: &str,
        chk: &mut Checker,
    ) -> Result<Option<Vec<TileEntry>>> {
        let tsec = self.sections[tk];
        if grid.tile_count().checked_mul(TILE_ENTRY_LEN) != Some(tsec.length) {
            chk.report(Error::format(
                FormatKind::TileIndexLength,
                Location::array(label.to_string()).at(tsec.offset),
                format!(
                    "TIDX is {} bytes, expected {} tiles x 32 = {}",
                    tsec.length,
                    grid.tile_count(),
                    grid.tile_count() as u128 * 32
                ),
            ))?;
            return Ok(None);
        }
        let Some(bytes) = read_section(self.src, tk, &tsec, chk)? else {
            return Ok(None);
        };
        Ok(Some(
            bytes
                .chunks_exact(TILE_ENTRY_LEN as usize)
                .map(TileEntry::from_bytes)
                .collect(),
        ))
    }

    /// Spec §8.1, skipped arrays: what needs neither the element type nor the codecs.
    fn skipped(
        &mut self,
        desc: &ArrayDescriptor,
        reason: String,
        tk: usize,
        label: &str,
        chk: &mut Checker,
    ) -> Result<Described> {
        let grid = match Grid::new(
            &desc.shape,
            &desc.chunk_shape,
            DType::U8,
            self.lim.max_dimension,
            label,
        ) {
            Ok(g) => g,
            Err(e) => {
                chk.report(e)?;
                return Ok(Described::Dropped);
            }
        };
        if !self.count_tiles(&grid, label, chk)? {
            return Ok(Described::Fatal);
        }
        let Some(mut tiles) = self.tile_entries(tk, &grid, label, chk)? else {
            return Ok(Described::Dropped);
        };
        let tidx_offset = self.sections[tk].offset;
        for (lin, t) in tiles.iter_mut().enumerate() {
            if t.is_empty() && *t != TileEntry::EMPTY {
                chk.report(empty_tile_error(tile_location(
                    label,
                    &grid,
                    lin,
                    tidx_offset,
                )))?;
                *t = TileEntry::EMPTY;
            }
        }
        chk.note(Finding {
            code: "FB4005",
            severity: Severity::Info,
            location: Location::array(label.to_string()),
            message: format!("{reason}; skipped and kept"),
        });
        Ok(Described::Skipped(SkippedArray {
            descriptor: desc.clone(),
            reason,
            tiles,
        }))
    }

    /// An understood array: its grid, its layer's rules (§9), the tile-size limit, its tile
    /// index and each entry's lengths (§8.5).
    fn known(
        &mut self,
        spec: ArraySpec,
        tk: usize,
        label: &str,
        chk: &mut Checker,
    ) -> Result<Described> {
        let aloc = || Location::array(label.to_string());
        let grid = match Grid::new(
            &spec.shape,
            &spec.chunk_shape,
            spec.dtype,
            self.lim.max_dimension,
            label,
        ) {
            Ok(g) => g,
            Err(e) => {
                chk.report(e)?;
                return Ok(Described::Dropped);
            }
        };
        if let Err(e) = layers::check_layer(&spec, self.meta) {
            chk.report(e)?;
            return Ok(Described::Dropped);
        }
        let full_tile = spec
            .dtype
            .raw_len(grid.chunk_elements())
            .unwrap_or(u64::MAX);
        if let Err(e) = Limits::check(full_tile, self.lim.max_tile_bytes, "max_tile_bytes", aloc) {
            chk.report(e)?;
            return Ok(Described::Dropped);
        }
        if !self.count_tiles(&grid, label, chk)? {
            return Ok(Described::Fatal);
        }
        let Some(mut entries) = self.tile_entries(tk, &grid, label, chk)? else {
            return Ok(Described::Dropped);
        };
        let tsec = self.sections[tk];
        let totals = tile_lengths(&spec, &grid, &mut entries, tsec.offset, label, chk)?;
        Ok(Described::Known(
            ArrayInfo {
                spec,
                grid,
                tile_index_section: tk as u64,
                stored_bytes: totals.stored,
                raw_bytes: totals.raw,
                empty_tiles: totals.empty,
            },
            entries,
        ))
    }
}

/// The byte totals of an array's non-empty tiles.
struct TileTotals {
    stored: u64,
    raw: u64,
    empty: u64,
}

/// Each entry in C order (spec §8.5, §13 step 6): an empty entry in its one fixed form (FB5006),
/// then `raw_length` against the tile's extent (FB5004) and `stored_length` against the codecs
/// (FB5005). A bad entry is reported and made empty, so that it is left out of every later check.
fn tile_lengths(
    spec: &ArraySpec,
    grid: &Grid,
    entries: &mut [TileEntry],
    tidx_offset: u64,
    label: &str,
    chk: &mut Checker,
) -> Result<TileTotals> {
    let mut totals = TileTotals {
        stored: 0,
        raw: 0,
        empty: 0,
    };
    let compressed = spec
        .codecs
        .iter()
        .any(|c| matches!(c, crate::Codec::Zstd { .. }));
    for (lin, t) in entries.iter_mut().enumerate() {
        let tloc = || tile_location(label, grid, lin, tidx_offset);
        if t.is_empty() {
            // One fixed entry, whatever the extent (raw_length 0 included).
            if *t != TileEntry::EMPTY {
                chk.report(empty_tile_error(tloc()))?;
                *t = TileEntry::EMPTY;
            }
            totals.empty += 1;
            continue;
        }
        let coords = grid.coords(lin as u64);
        let raw = spec
            .dtype
            .raw_len(grid.tile_elements(&coords))
            .unwrap_or(u64::MAX);
        let mut bad = false;
        if t.raw_length != raw {
            chk.report(Error::format(
                FormatKind::RawLength,
                tloc(),
                format!("raw_length {}, the tile's extent needs {raw}", t.raw_length),
            ))?;
            bad = true;
        }
        if t.stored_length == 0 || (!compressed && t.stored_length != raw) {
            chk.report(Error::format(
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
            ))?;
            bad = true;
        }
        if bad {
            *t = TileEntry::EMPTY;
            continue;
        }
        totals.stored = totals.stored.saturating_add(t.stored_length);
        totals.raw = totals.raw.saturating_add(raw);
    }
    Ok(totals)
}

/// Where tile `lin` of an array is described: its grid coordinates and its TIDX entry's offset.
fn tile_location(label: &str, grid: &Grid, lin: usize, tidx_offset: u64) -> Location {
    Location::array(label.to_string())
        .tile(&grid.coords(lin as u64))
        .at(tidx_offset + lin as u64 * TILE_ENTRY_LEN)
}

fn empty_tile_error(loc: Location) -> Error {
    Error::format(
        FormatKind::EmptyTile,
        loc,
        "empty tile with non-zero lengths or checksum, expected all zero",
    )
}

/// The checksums a full check verifies beyond those of open (spec §5.2, §11.4): each section of
/// a type this version does not define that is not `TILE_CHECKED` and lies inside the file
/// (FB2008), in index order. Streams the bytes: nothing is allocated by a section's length.
pub(crate) fn unknown_section_errors<S: ReadAt>(
    src: &S,
    sections: &[SectionEntry],
) -> Result<Vec<Error>> {
    let mut out = Vec::new();
    for (k, e) in sections.iter().enumerate() {
        let known = matches!(&e.kind, b"META" | b"TIDX" | b"DATA");
        let inside = e
            .offset
            .checked_add(e.length)
            .is_some_and(|x| x <= src.size());
        if known || e.flags & FLAG_TILE_CHECKED != 0 || !inside {
            continue;
        }
        let c = streamed_checksum(src, e.offset, e.length, "reading a section")?;
        if c != e.checksum {
            out.push(Error::format(
                FormatKind::SectionChecksum,
                Location::section(section_label(k, e)).at(e.offset),
                format!(
                    "section bytes hash to 0x{c:016x}, the index says 0x{:016x}",
                    e.checksum
                ),
            ));
        }
    }
    Ok(out)
}

/// Tile checksums of the arrays a reader skipped (spec §8.1, §11.4, FB5007), array by array,
/// tile by tile; tiles found unusable on open are empty and left out.
pub(crate) fn skipped_tile_errors<S: ReadAt>(
    src: &S,
    skipped: &[SkippedArray],
) -> Result<Vec<Error>> {
    let mut out = Vec::new();
    for s in skipped {
        let d = &s.descriptor;
        let label = format!("{}@{}", d.name, d.level);
        // The grid was built on open; it cannot fail here, but an error only drops coordinates.
        let grid = Grid::new(&d.shape, &d.chunk_shape, DType::U8, u64::MAX, &label).ok();
        for (lin, t) in s.tiles.iter().enumerate() {
            if t.is_empty() {
                continue;
            }
            let c = streamed_checksum(src, t.offset, t.stored_length, "reading a tile")?;
            if c != t.checksum {
                let mut loc = Location::array(label.clone()).at(t.offset);
                if let Some(g) = &grid {
                    loc = loc.tile(&g.coords(lin as u64));
                }
                out.push(Error::format(
                    FormatKind::TileChecksum,
                    loc,
                    format!(
                        "stored bytes hash to 0x{c:016x}, tile index says 0x{:016x}",
                        t.checksum
                    ),
                ));
            }
        }
    }
    Ok(out)
}

/// XXH3-64 of `[offset, offset + len)`, read in 64 KiB pieces (the range is inside the file).
fn streamed_checksum<S: ReadAt>(src: &S, offset: u64, len: u64, what: &str) -> Result<u64> {
    let mut h = xxhash_rust::xxh3::Xxh3Default::new();
    let mut buf = vec![0u8; len.min(1 << 16) as usize];
    let mut done = 0u64;
    while done < len {
        let n = (len - done).min(buf.len() as u64) as usize;
        read(src, offset + done, &mut buf[..n], what)?;
        h.update(&buf[..n]);
        done += n as u64;
    }
    Ok(h.digest())
}

/// Read a section already proven inside the file, and verify its checksum (FB2008).
pub(crate) fn read_section<S: ReadAt>(
    src: &S,
    k: usize,
    e: &SectionEntry,
    chk: &mut Checker,
) -> Result<Option<Vec<u8>>> {
    let mut buf = vec![0u8; e.length as usize];
    read(src, e.offset, &mut buf, "reading a section")?;
    if e.flags & FLAG_TILE_CHECKED == 0 {
        let c = checksum(&buf);
        if c != e.checksum {
            chk.report(Error::format(
                FormatKind::SectionChecksum,
                Location::section(section_label(k, e)).at(e.offset),
                format!(
                    "section bytes hash to 0x{c:016x}, the index says 0x{:016x}",
                    e.checksum
                ),
            ))?;
            // Its content cannot be trusted: nothing depending on it is checked further.
            return Ok(None);
        }
    }
    Ok(Some(buf))
}

/// Regions must not overlap; gaps must be zero and shorter than 256 bytes (spec §3.2).
fn check_regions<S: ReadAt>(
    src: &S,
    h: &Header,
    sections: &[SectionEntry],
    usable: &[bool],
    chk: &mut Checker,
) -> Result<()> {
    let mut regions: Vec<(u64, u64, String)> = vec![
        (0, HEADER_LEN, "header".into()),
        (
            h.section_index_offset,
            h.section_index_offset + h.section_count as u64 * SECTION_ENTRY_LEN,
            "section index".into(),
        ),
    ];
    for (k, e) in sections.iter().enumerate() {
        if e.length > 0 && usable[k] {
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
            chk.report(Error::format(
                FormatKind::Overlap,
                Location::section(name.clone()).at(s),
                format!("starts at {s}, inside {prev_name} which ends at {prev_end}"),
            ))?;
            if e > prev_end {
                prev_end = e;
                prev_name = name;
            }
            continue;
        }
        let gap = s - prev_end;
        if gap >= MAX_GAP {
            chk.report(Error::format(
                FormatKind::Gap,
                Location::section(name.clone()).at(prev_end),
                format!("{gap} unused bytes between {prev_name} and {name}, expected fewer than {MAX_GAP}"),
            ))?;
        } else if gap > 0 {
            let mut buf = vec![0u8; gap as usize];
            read(src, prev_end, &mut buf, "reading padding")?;
            if let Some(p) = buf.iter().position(|&b| b != 0) {
                chk.report(Error::format(
                    FormatKind::Gap,
                    Location::default().at(prev_end + p as u64),
                    format!(
                        "padding byte 0x{:02x} after {prev_name}, expected 0",
                        buf[p]
                    ),
                ))?;
            }
        }
        prev_end = e;
        prev_name = name;
    }
    Ok(())
}

/// Tiles lie in DATA sections, are aligned and do not overlap (spec §8.5, FB5001–FB5003).
/// Returns the tiles found unusable (array ordinal, skipped arrays after the understood ones).
fn check_tile_placement(
    sections: &[SectionEntry],
    arrays: &[ArrayInfo],
    tiles: &[Vec<TileEntry>],
    skipped: &[SkippedArray],
    chk: &mut Checker,
) -> Result<Vec<(usize, usize)>> {
    let mut bad = Vec::new();
    let mut data: Vec<(u64, u64)> = sections
        .iter()
        .filter(|s| &s.kind == b"DATA" && s.length > 0)
        .map(|s| (s.offset, s.offset.saturating_add(s.length)))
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
    let tile_loc = |ai: usize, lin: usize, offset: u64| {
        let mut l = Location::array(labels[ai].clone()).at(offset);
        if let Some(a) = arrays.get(ai) {
            l = l.tile(&a.grid.coords(lin as u64));
        }
        l
    };
    for (ai, entries) in all.enumerate() {
        for (lin, t) in entries.iter().enumerate() {
            if t.is_empty() {
                continue;
            }
            if t.offset % TILE_ALIGN != 0 {
                chk.report(Error::format(
                    FormatKind::TileMisaligned,
                    tile_loc(ai, lin, t.offset),
                    format!("offset {} is not a multiple of {TILE_ALIGN}", t.offset),
                ))?;
                bad.push((ai, lin));
                continue;
            }
            let end = t.offset.checked_add(t.stored_length);
            let inside = end.is_some_and(|end| {
                let k = data.partition_point(|d| d.0 <= t.offset);
                k > 0 && end <= data[k - 1].1
            });
            if !inside {
                chk.report(Error::format(
                    FormatKind::TileOutOfBounds,
                    tile_loc(ai, lin, t.offset),
                    format!(
                        "stored range [{}, +{}) is not inside a DATA section",
                        t.offset, t.stored_length
                    ),
                ))?;
                bad.push((ai, lin));
                continue;
            }
            ranges.push((t.offset, t.offset + t.stored_length, ai, lin as u64));
        }
    }
    ranges.sort_unstable();
    let mut furthest: Option<(u64, usize)> = None;
    for r in &ranges {
        if let Some((end, owner)) = furthest
            && r.0 < end
        {
            chk.report(Error::format(
                FormatKind::TileOverlap,
                tile_loc(r.2, r.3 as usize, r.0),
                format!(
                    "starts inside a tile of {} that ends at {end}",
                    labels[owner]
                ),
            ))?;
            bad.push((r.2, r.3 as usize));
        }
        if furthest.is_none_or(|(end, _)| r.1 > end) {
            furthest = Some((r.1, r.2));
        }
    }
    Ok(bad)
}
