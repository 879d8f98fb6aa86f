//! Errors, split by who is at fault: the file (malformed or unsupported), the environment (I/O),
//! the reader's own limits, or the caller.
//!
//! Every error that concerns a file carries a [`Location`] and the validation code of the spec's
//! Appendix A ([`Error::code`]).

use std::fmt;
use std::io;

/// Where in a file a problem was found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Location {
    /// Section, e.g. `header`, `section index`, `section 3 (TIDX)`, `META`.
    pub section: Option<String>,
    /// Array, as `name@level`.
    pub array: Option<String>,
    /// Tile coordinates in the array's chunk grid.
    pub tile: Option<Vec<u64>>,
    /// Absolute byte offset in the file.
    pub offset: Option<u64>,
}

impl Location {
    /// A location in a named section.
    pub fn section(s: impl Into<String>) -> Self {
        Location {
            section: Some(s.into()),
            ..Default::default()
        }
    }

    /// A location in an array (`name@level`).
    pub fn array(a: impl Into<String>) -> Self {
        Location {
            array: Some(a.into()),
            ..Default::default()
        }
    }

    /// The same location at a byte offset.
    pub fn at(mut self, offset: u64) -> Self {
        self.offset = Some(offset);
        self
    }

    /// The same location in a tile.
    pub fn tile(mut self, t: &[u64]) -> Self {
        self.tile = Some(t.to_vec());
        self
    }
}

impl fmt::Display for Location {
    /// `tile (3, 7), array reflectance@0, byte 1234` — most specific first.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts: Vec<String> = Vec::new();
        if let Some(t) = &self.tile {
            let coords: Vec<String> = t.iter().map(|c| c.to_string()).collect();
            parts.push(format!("tile ({})", coords.join(", ")));
        }
        if let Some(a) = &self.array {
            parts.push(format!("array {a}"));
        }
        if let Some(s) = &self.section {
            parts.push(s.clone());
        }
        if let Some(o) = self.offset {
            parts.push(format!("byte {o}"));
        }
        if parts.is_empty() {
            f.write_str("file")
        } else {
            f.write_str(&parts.join(", "))
        }
    }
}

/// The ways a file can break the spec. Each maps to one code of spec Appendix A.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FormatKind {
    /// FB1001: identifier bytes differ.
    BadIdentifier,
    /// FB1003: shorter than the header.
    Truncated,
    /// FB1004: `file_length` differs from the real length.
    FileLength,
    /// FB1005: header checksum mismatch.
    HeaderChecksum,
    /// FB1006: reserved header field not zero.
    ReservedNonZero,
    /// FB2001: section index misaligned or outside the file.
    IndexOutOfBounds,
    /// FB2002: section index checksum mismatch.
    IndexChecksum,
    /// FB2003: section outside the file.
    SectionOutOfBounds,
    /// FB2004: regions overlap.
    Overlap,
    /// FB2005: section misaligned.
    Misaligned,
    /// FB2008: section checksum mismatch.
    SectionChecksum,
    /// FB2009: non-zero gap byte or oversized gap.
    Gap,
    /// FB2010: zero-length section with a non-zero offset.
    EmptySectionOffset,
    /// FB2011: bad section count.
    SectionCount,
    /// FB2012: bad section flags.
    SectionFlags,
    /// FB2013: missing or repeated `META`.
    MetaCount,
    /// FB2014: bad section type bytes.
    SectionType,
    /// FB3001: metadata is not a UTF-8 JSON object.
    MetadataSyntax,
    /// FB3002: metadata over 16 MiB.
    MetadataTooLong,
    /// FB3004: required metadata key missing or invalid.
    MetadataField,
    /// FB3005: invalid direction.
    Direction,
    /// FB3006: duplicate direction.
    DuplicateDirection,
    /// FB3007: preset and list disagree.
    Preset,
    /// FB3009: two members of one metadata object with the same name (spec §6.1).
    DuplicateKey,
    /// FB4001: malformed array descriptor.
    ArrayDescriptor,
    /// FB4002: size arithmetic overflows.
    SizeOverflow,
    /// FB4003: duplicate array.
    DuplicateArray,
    /// FB4007: codec pipeline not allowed.
    CodecPipeline,
    /// FB4008: bad `tile_index` reference.
    TileIndexRef,
    /// FB4009: tile index of the wrong length.
    TileIndexLength,
    /// FB4010: known layer with the wrong dtype or shape.
    LayerShape,
    /// FB4011: inconsistent level sizes.
    LevelSize,
    /// FB4012: no level-0 reflectance.
    MissingReflectance,
    /// FB4013: a layer without a layer it requires (spec §9.10).
    LayerDependency,
    /// FB4014: a layer of a later minor version than the file declares (annex FZ.1.2).
    LaterLayer,
    /// FB4015: `reflectance` and `factor_spatial` at one level (annex FZ.1.4).
    TwoReflectances,
    /// FB4016: `vdim_offset` and `vdim_cast` at one level (annex VC.1.4).
    TwoOffsets,
    /// FB6016: `vdim_cast` values or attributes wrong (annex VC.1.1, VC.1.2).
    CastAttrs,
    /// FB6014: `factor_angular` attributes missing or out of range (annex FZ.1.5).
    FactorAttrs,
    /// FB6015: a factor value not finite (annex FZ.1.6).
    FactorValue,
    /// FB5001: tile outside every DATA section.
    TileOutOfBounds,
    /// FB5002: tile misaligned.
    TileMisaligned,
    /// FB5003: tiles overlap.
    TileOverlap,
    /// FB5004: wrong raw length.
    RawLength,
    /// FB5005: stored length differs from raw length without compression.
    StoredLength,
    /// FB5006: malformed empty-tile entry.
    EmptyTile,
    /// FB5007: tile checksum mismatch.
    TileChecksum,
    /// FB5008: zstd frame malformed.
    Decompress,
    /// FB5009: decoded length differs from the raw length.
    DecodedLength,
    /// FB5010: non-zero padding in a DATA section.
    DataPadding,
    /// FB5011: unused bits of a bit tile not zero.
    BitPadding,
}

impl FormatKind {
    /// The spec's validation code.
    pub fn code(self) -> &'static str {
        use FormatKind::*;
        match self {
            BadIdentifier => "FB1001",
            Truncated => "FB1003",
            FileLength => "FB1004",
            HeaderChecksum => "FB1005",
            ReservedNonZero => "FB1006",
            IndexOutOfBounds => "FB2001",
            IndexChecksum => "FB2002",
            SectionOutOfBounds => "FB2003",
            Overlap => "FB2004",
            Misaligned => "FB2005",
            SectionChecksum => "FB2008",
            Gap => "FB2009",
            EmptySectionOffset => "FB2010",
            SectionCount => "FB2011",
            SectionFlags => "FB2012",
            MetaCount => "FB2013",
            SectionType => "FB2014",
            MetadataSyntax => "FB3001",
            MetadataTooLong => "FB3002",
            MetadataField => "FB3004",
            Direction => "FB3005",
            DuplicateDirection => "FB3006",
            Preset => "FB3007",
            DuplicateKey => "FB3009",
            ArrayDescriptor => "FB4001",
            SizeOverflow => "FB4002",
            DuplicateArray => "FB4003",
            CodecPipeline => "FB4007",
            TileIndexRef => "FB4008",
            TileIndexLength => "FB4009",
            LayerShape => "FB4010",
            LevelSize => "FB4011",
            MissingReflectance => "FB4012",
            LayerDependency => "FB4013",
            LaterLayer => "FB4014",
            TwoReflectances => "FB4015",
            TwoOffsets => "FB4016",
            CastAttrs => "FB6016",
            FactorAttrs => "FB6014",
            FactorValue => "FB6015",
            TileOutOfBounds => "FB5001",
            TileMisaligned => "FB5002",
            TileOverlap => "FB5003",
            RawLength => "FB5004",
            StoredLength => "FB5005",
            EmptyTile => "FB5006",
            TileChecksum => "FB5007",
            Decompress => "FB5008",
            DecodedLength => "FB5009",
            DataPadding => "FB5010",
            BitPadding => "FB5011",
        }
    }
}

/// Features a file uses that this reader does not implement.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UnsupportedKind {
    /// FB1002: a major version other than 1.
    MajorVersion,
    /// FB2006: an unknown critical section type.
    CriticalSection,
    /// FB3003: an unknown metadata schema version.
    MetadataSchema,
    /// FB4004: an unknown critical array.
    CriticalArray,
    /// FB4006: an unknown codec in a critical array, or in an optional one of a file not newer
    /// than this reader (spec §8.4).
    Codec,
}

impl UnsupportedKind {
    /// The spec's validation code.
    pub fn code(self) -> &'static str {
        match self {
            UnsupportedKind::MajorVersion => "FB1002",
            UnsupportedKind::CriticalSection => "FB2006",
            UnsupportedKind::MetadataSchema => "FB3003",
            UnsupportedKind::CriticalArray => "FB4004",
            UnsupportedKind::Codec => "FB4006",
        }
    }
}

/// A flat classification of [`Error`], convenient for tests and for mapping to exit codes.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// An I/O error.
    Io,
    /// The file breaks a rule of the spec.
    Format(FormatKind),
    /// The file uses a feature this reader does not implement.
    Unsupported(UnsupportedKind),
    /// A reader limit was exceeded; the file may be valid.
    LimitExceeded,
    /// The caller asked for something impossible (wrong array, out-of-range index, ...).
    Usage,
}

/// Every error of this crate.
#[non_exhaustive]
#[derive(Debug)]
pub enum Error {
    /// Reading or writing failed.
    Io {
        /// What was being done.
        context: String,
        /// The underlying error.
        source: io::Error,
    },
    /// The file breaks a rule of the spec.
    Format {
        /// Which rule.
        kind: FormatKind,
        /// Where (boxed to keep `Result` small).
        location: Box<Location>,
        /// What was found and what was expected.
        message: String,
    },
    /// The file needs a feature this reader does not implement.
    Unsupported {
        /// Which feature.
        kind: UnsupportedKind,
        /// Where.
        location: Box<Location>,
        /// Details.
        message: String,
    },
    /// A reader limit was exceeded (spec §11.2, FB9001).
    LimitExceeded {
        /// The limit, as its field name in [`crate::Limits`].
        limit: &'static str,
        /// The size the file asked for.
        found: u64,
        /// The limit's value.
        max: u64,
        /// Where.
        location: Box<Location>,
    },
    /// The caller misused the API.
    Usage(String),
}

impl Error {
    /// The flat kind of this error.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Io { .. } => ErrorKind::Io,
            Error::Format { kind, .. } => ErrorKind::Format(*kind),
            Error::Unsupported { kind, .. } => ErrorKind::Unsupported(*kind),
            Error::LimitExceeded { .. } => ErrorKind::LimitExceeded,
            Error::Usage(_) => ErrorKind::Usage,
        }
    }

    /// The spec's validation code (Appendix A), if the error is about the file.
    pub fn code(&self) -> Option<&'static str> {
        match self {
            Error::Format { kind, .. } => Some(kind.code()),
            Error::Unsupported { kind, .. } => Some(kind.code()),
            Error::LimitExceeded { .. } => Some("FB9001"),
            _ => None,
        }
    }

    /// The location, if the error is about the file.
    pub fn location(&self) -> Option<&Location> {
        match self {
            Error::Format { location, .. }
            | Error::Unsupported { location, .. }
            | Error::LimitExceeded { location, .. } => Some(location),
            _ => None,
        }
    }

    pub(crate) fn format(kind: FormatKind, location: Location, message: impl Into<String>) -> Self {
        Error::Format {
            kind,
            location: Box::new(location),
            message: message.into(),
        }
    }

    pub(crate) fn unsupported(
        kind: UnsupportedKind,
        location: Location,
        message: impl Into<String>,
    ) -> Self {
        Error::Unsupported {
            kind,
            location: Box::new(location),
            message: message.into(),
        }
    }

    pub(crate) fn io(context: impl Into<String>, source: io::Error) -> Self {
        Error::Io {
            context: context.into(),
            source,
        }
    }

    pub(crate) fn usage(message: impl Into<String>) -> Self {
        Error::Usage(message.into())
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Io { context, source } => write!(f, "{context}: {source}"),
            Error::Format {
                kind,
                location,
                message,
            } => write!(f, "{location}: {message} [{}]", kind.code()),
            Error::Unsupported {
                kind,
                location,
                message,
            } => write!(f, "{location}: unsupported: {message} [{}]", kind.code()),
            Error::LimitExceeded {
                limit,
                found,
                max,
                location,
            } => write!(
                f,
                "{location}: needs {found} but Limits::{limit} is {max} [FB9001]"
            ),
            Error::Usage(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
