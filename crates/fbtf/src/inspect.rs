//! Inspection: what a validator, a rewriter or a dump tool needs beyond an engine's reads — the
//! section index, tile indexes, stored (undecoded) tiles, skipped unknown parts, per-tile errors,
//! and opening in collecting mode. Kept out of [`Reader`]'s own methods so that the reader an
//! engine sees stays small; bring the methods into scope with `use fbtf::inspect::Inspect`.
//!
//! ```
//! use fbtf::inspect::Inspect;
//! # use fbtf::*;
//! # let meta = Metadata::new("d", Resolution { width: 2, height: 2 }, Resolution { width: 2, height: 2 },
//! #     DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]), DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
//! #     Samples::rgb(SampleEncoding::U8Srgb), Provenance::this_tool("doc", vec![]));
//! # let mut w = Writer::in_memory(meta, WriterOptions::default())?;
//! # let id = w.add_array(ArraySpec::new("reflectance", 0, DType::U8, &[1, 1, 2, 2, 3], &[1, 1, 2, 2, 3]))?;
//! # w.write_array(id, &[9; 12])?;
//! let r = Reader::from_bytes(w.finish()?)?;
//! let id = r.array("reflectance", 0).unwrap();
//! assert_eq!(r.tile_entries(id).len(), 1);
//! assert!(r.tile_errors(id)?.is_empty());
//! # Ok::<(), fbtf::Error>(())
//! ```

use rayon::prelude::*;

use crate::array::ArrayId;
use crate::check::Checker;
use crate::error::{Error, FormatKind, Location, Result};
use crate::format::{SectionEntry, TileEntry};
use crate::open::{self, SkippedArray, read_section, section_label};
use crate::reader::{ReadOptions, Reader, check_data_padding};
use crate::source::ReadAt;

/// Open in collecting mode (the validator's structural pass): every finding is recorded in `chk`;
/// the reader is returned when the file is usable enough to go on checking its data.
pub fn open_collecting<S: ReadAt>(
    src: S,
    opts: ReadOptions,
    chk: &mut Checker,
) -> Result<Option<Reader<S>>> {
    let Some(o) = open::open(&src, &opts.limits, opts.reader_minor, chk)? else {
        return Ok(None);
    };
    // In collecting mode the notices are in `chk` with everything else.
    Ok(Some(Reader::from_opened(src, opts, o, Vec::new())))
}

/// The inspection methods of a [`Reader`].
pub trait Inspect {
    /// The source the reader reads from.
    type Source;
    /// The section index (spec §5).
    fn sections(&self) -> &[SectionEntry];
    /// The options in force.
    fn options(&self) -> &ReadOptions;
    /// The source.
    fn source(&self) -> &Self::Source;
    /// Arrays this reader skipped (unknown optional name, dtype or codec), kept for rewriting.
    fn skipped_arrays(&self) -> &[SkippedArray];
    /// Ordinals of unknown optional sections.
    fn unknown_sections(&self) -> &[usize];
    /// The bytes of a section, checksum verified (for copying unknown optional sections when
    /// rewriting).
    fn section_bytes(&self, k: usize) -> Result<Vec<u8>>;
    /// The tile index of an array (spec §8.5).
    fn tile_entries(&self, id: ArrayId) -> &[TileEntry];
    /// The stored bytes of a tile, checksum verified, not decoded (for copying).
    fn read_stored_tile(&self, id: ArrayId, lin: u64) -> Result<Vec<u8>>;
    /// Decode every tile of an array (in parallel) and return each tile's error (FB5007–FB5011),
    /// for the validator. I/O errors are returned as `Err`.
    fn tile_errors(&self, id: ArrayId) -> Result<Vec<Error>>;
    /// Non-zero padding bytes between tiles of DATA sections (FB5010), at most one error per gap.
    fn padding_errors(&self) -> Result<Vec<Error>>;
    /// Checksums of the sections of types this reader does not know (spec §5.2, FB2008), which
    /// open does not read. I/O errors are returned as `Err`.
    fn unknown_section_errors(&self) -> Result<Vec<Error>>;
    /// Tile checksums of the arrays this reader skipped (spec §8.1, FB5007). I/O errors are
    /// returned as `Err`.
    fn skipped_tile_errors(&self) -> Result<Vec<Error>>;
}

impl<S: ReadAt> Inspect for Reader<S> {
    type Source = S;

    fn sections(&self) -> &[SectionEntry] {
        &self.sections
    }

    fn options(&self) -> &ReadOptions {
        &self.opts
    }

    fn source(&self) -> &S {
        &self.src
    }

    fn skipped_arrays(&self) -> &[SkippedArray] {
        &self.skipped
    }

    fn unknown_sections(&self) -> &[usize] {
        &self.unknown_sections
    }

    fn section_bytes(&self, k: usize) -> Result<Vec<u8>> {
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

    fn tile_entries(&self, id: ArrayId) -> &[TileEntry] {
        &self.tiles[id.0]
    }

    fn read_stored_tile(&self, id: ArrayId, lin: u64) -> Result<Vec<u8>> {
        let a = &self.arrays[id.0];
        let t = *self.tiles[id.0]
            .get(lin as usize)
            .ok_or_else(|| Error::usage(format!("tile {lin} outside array {}", a.spec.label())))?;
        if t.is_empty() {
            return Ok(Vec::new());
        }
        let n = self.opts.limits.alloc(t.stored_length, || {
            Location::array(a.spec.label()).tile(&a.grid.coords(lin))
        })?;
        let mut buf = vec![0u8; n];
        self.fetch_verified(&a.spec.label(), &a.grid.coords(lin), &t, &mut buf)?;
        Ok(buf)
    }

    fn tile_errors(&self, id: ArrayId) -> Result<Vec<Error>> {
        let a = &self.arrays[id.0];
        let mut errs: Vec<Error> = (0..a.grid.tile_count())
            .into_par_iter()
            .filter_map(|lin| {
                let coords = a.grid.coords(lin);
                self.with_tile_elements(id, lin, &coords, |_| ()).err()
            })
            .collect();
        if let Some(pos) = errs.iter().position(|e| matches!(e, Error::Io { .. })) {
            return Err(errs.swap_remove(pos));
        }
        Ok(errs)
    }

    fn padding_errors(&self) -> Result<Vec<Error>> {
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

    fn unknown_section_errors(&self) -> Result<Vec<Error>> {
        open::unknown_section_errors(&self.src, &self.sections)
    }

    fn skipped_tile_errors(&self) -> Result<Vec<Error>> {
        open::skipped_tile_errors(&self.src, &self.skipped)
    }
}
