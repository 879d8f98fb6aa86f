//! Validator of `.fbtf` files (spec `spec/fbtf-1.md`, Appendix A and D).
//!
//! The structural pass is the reader's own open procedure in collecting mode (every rule of §3–§9
//! that needs no tile decoding); the data pass decodes tiles (all of them with `deep`, all but
//! `reflectance` without) and checks the values of each layer (FB6xxx).
//!
//! ```
//! use fbtf::*;
//! let meta = Metadata::new(
//!     "doc",
//!     Resolution { width: 2, height: 2 },
//!     Resolution { width: 2, height: 2 },
//!     DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
//!     DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
//!     Samples::rgb(SampleEncoding::U8Srgb),
//!     Provenance::this_tool("doc example", vec![]),
//! );
//! let mut w = Writer::in_memory(meta, WriterOptions::default())?;
//! let id = w.add_array(ArraySpec::new("reflectance", 0, DType::U8, &[1, 1, 2, 2, 3], &[1, 1, 2, 2, 3]))?;
//! w.write_array(id, &[7; 12])?;
//! let bytes = w.finish()?;
//! let report = fbtf_validate::validate_source(bytes, "small.fbtf", &fbtf_validate::Options::default())?;
//! assert!(report.valid);
//! # Ok::<(), fbtf::Error>(())
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

use std::path::Path;

use fbtf::inspect::Inspect;
use fbtf::{
    ArrayId, Checker, Error, Finding, Limits, Location, ReadAt, ReadOptions, Severity, layers,
};
use serde::Serialize;

mod values;

/// What to check.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Decode every tile, `reflectance` included, and check DATA padding.
    pub deep: bool,
    /// Most findings kept per file.
    pub max_findings: usize,
    /// Reader limits.
    pub limits: Limits,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            deep: false,
            max_findings: 1000,
            limits: Limits::default(),
        }
    }
}

/// Counts per severity.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Errors.
    pub error: usize,
    /// Warnings.
    pub warning: usize,
    /// Infos.
    pub info: usize,
}

/// The report of one file (spec Appendix D).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The file's name as given.
    pub file: String,
    /// No error findings.
    pub valid: bool,
    /// Counts per severity.
    pub counts: Counts,
    /// Whether findings were dropped at the cap.
    pub truncated: bool,
    /// The findings, in the order the checks ran.
    pub findings: Vec<Finding>,
}

impl Report {
    fn new(file: &str, chk: Checker) -> Report {
        let mut counts = Counts::default();
        for f in &chk.findings {
            match f.severity {
                Severity::Error => counts.error += 1,
                Severity::Warning => counts.warning += 1,
                Severity::Info => counts.info += 1,
            }
        }
        Report {
            file: file.to_string(),
            valid: counts.error == 0,
            counts,
            truncated: chk.truncated,
            findings: chk.findings,
        }
    }

    /// Valid, and with `warnings_as_errors` also free of warnings.
    pub fn passes(&self, warnings_as_errors: bool) -> bool {
        self.valid && !(warnings_as_errors && self.counts.warning > 0)
    }

    /// The text form: a summary line, then one line per finding.
    pub fn to_text(&self) -> String {
        let state = if self.valid { "valid" } else { "invalid" };
        let mut s = format!(
            "{}: {state} ({} errors, {} warnings, {} infos)\n",
            self.file, self.counts.error, self.counts.warning, self.counts.info
        );
        for f in &self.findings {
            s.push_str(&format!(
                "  {:<7} {} {}: {}\n",
                f.severity.name(),
                f.code,
                f.location,
                f.message
            ));
        }
        if self.truncated {
            s.push_str("  (more findings were dropped at the cap)\n");
        }
        s
    }
}

/// The JSON document of spec Appendix D for a set of reports.
pub fn to_json(reports: &[Report], deep: bool) -> serde_json::Value {
    serde_json::json!({
        "validator": format!("fbtf {}", env!("CARGO_PKG_VERSION")),
        "spec": "fbtf-1.0",
        "deep": deep,
        "files": reports,
    })
}

/// Validate a file. Only I/O errors (the file cannot be read) are `Err`.
pub fn validate_path(path: &Path, opts: &Options) -> Result<Report, Error> {
    let src = fbtf::FileSource::open(path)
        .map_err(|e| Error::Usage(format!("opening {}: {e}", path.display())))?;
    validate_source(src, &path.display().to_string(), opts)
}

/// Validate any source; `name` is what the report calls it.
pub fn validate_source<S: ReadAt>(src: S, name: &str, opts: &Options) -> Result<Report, Error> {
    let mut chk = Checker::collecting(opts.max_findings);
    let ropts = ReadOptions::default()
        .with_limits(opts.limits)
        .with_verify_checksums(true);
    let Some(reader) = fbtf::inspect::open_collecting(src, ropts, &mut chk)? else {
        return Ok(Report::new(name, chk));
    };
    // Padding between tiles means something only when every tile index was understood.
    let structure_ok = chk.errors() == 0;
    // Spec §5.2, §11.4: skipping a section's meaning is not skipping its checksum.
    for e in reader.unknown_section_errors()? {
        chk.report(e)?;
    }
    // Data pass (spec §13.1 step 8): decode tiles; value checks only on arrays whose tiles all
    // decode.
    let mut clean: Vec<ArrayId> = Vec::new();
    for (id, info) in reader.arrays() {
        if info.spec.name == layers::REFLECTANCE && !opts.deep {
            continue;
        }
        let errs = reader.tile_errors(id)?;
        if errs.is_empty() {
            clean.push(id);
        }
        for e in errs {
            chk.report(e)?;
        }
    }
    // The tiles of skipped arrays are read for their checksums only (spec §8.1).
    for e in reader.skipped_tile_errors()? {
        chk.report(e)?;
    }
    if opts.deep && structure_ok {
        for e in reader.padding_errors()? {
            chk.report(e)?;
        }
    }
    values::check(&reader, &clean, opts.deep, &mut chk)?;
    Ok(Report::new(name, chk))
}

pub(crate) fn finding(
    code: &'static str,
    severity: Severity,
    location: Location,
    message: String,
) -> Finding {
    Finding {
        code,
        severity,
        location,
        message,
    }
}
