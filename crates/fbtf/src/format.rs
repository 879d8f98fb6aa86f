//! The fixed binary structures of spec §4–§5 and §8.5: identifier, header, section index, tile
//! index entries, and the checksum.

/// The identifier (spec §4.1): `«FBTF 1»\r\n\x1A\n`.
pub const IDENTIFIER: [u8; 12] = [
    0xAB, b'F', b'B', b'T', b'F', b' ', b'1', 0xBB, b'\r', b'\n', 0x1A, b'\n',
];
/// Byte index of the major-version digit inside the identifier.
pub const MAJOR_BYTE: usize = 6;
/// The major version this crate implements.
pub const MAJOR_VERSION: u8 = 1;
/// The minor version this crate implements (a writer declares the lowest one its layers need,
/// annex FZ.1.2).
pub const MINOR_VERSION: u16 = 4;
/// Header size in bytes (spec §4.2).
pub const HEADER_LEN: u64 = 64;
/// Section index entry size (spec §5.1).
pub const SECTION_ENTRY_LEN: u64 = 32;
/// Tile index entry size (spec §8.5).
pub const TILE_ENTRY_LEN: u64 = 32;
/// Alignment of tile payloads and DATA sections (spec §8.6).
pub const TILE_ALIGN: u64 = 256;
/// Alignment of every other region (spec §3.1).
pub const REGION_ALIGN: u64 = 8;
/// A gap between regions must be shorter than this (spec §3.2).
pub const MAX_GAP: u64 = 256;
/// Offset marking an empty tile (spec §8.5).
pub const EMPTY_TILE: u64 = u64::MAX;
/// Largest metadata section the format allows (spec §6.1).
pub const MAX_METADATA_BYTES: u64 = 16 << 20;
/// Largest section count the format allows (spec §5.4).
pub const MAX_SECTIONS: u64 = 65_536;

/// Section flag: a reader that does not know the type must refuse the file (spec §5.2).
pub const FLAG_CRITICAL: u32 = 1;
/// Section flag: payload covered by tile checksums (spec §5.3).
pub const FLAG_TILE_CHECKED: u32 = 2;

/// The checksum of the spec (§1.3): XXH3-64, seed 0.
pub fn checksum(bytes: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytes)
}

/// Round `x` up to a multiple of `align` (a power of two), or `None` on overflow.
pub fn align_up(x: u64, align: u64) -> Option<u64> {
    Some(x.checked_add(align - 1)? & !(align - 1))
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// The fixed header (spec §4.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// `minor_version`.
    pub minor_version: u16,
    /// `section_count`.
    pub section_count: u32,
    /// `section_index_offset`.
    pub section_index_offset: u64,
    /// `file_length`.
    pub file_length: u64,
    /// `section_index_checksum`.
    pub section_index_checksum: u64,
}

impl Header {
    /// Serialize, computing the header checksum.
    pub fn to_bytes(&self) -> [u8; 64] {
        let mut b = [0u8; 64];
        b[..12].copy_from_slice(&IDENTIFIER);
        b[12..14].copy_from_slice(&self.minor_version.to_le_bytes());
        b[16..20].copy_from_slice(&self.section_count.to_le_bytes());
        b[24..32].copy_from_slice(&self.section_index_offset.to_le_bytes());
        b[32..40].copy_from_slice(&self.file_length.to_le_bytes());
        b[40..48].copy_from_slice(&self.section_index_checksum.to_le_bytes());
        let c = checksum(&b[..56]);
        b[56..64].copy_from_slice(&c.to_le_bytes());
        b
    }

    /// Decode the fields of a 64-byte header (no rule checked here: the reader checks them in
    /// the order of spec §4).
    pub fn from_bytes(b: &[u8; 64]) -> Header {
        Header {
            minor_version: le_u16(b, 12),
            section_count: le_u32(b, 16),
            section_index_offset: le_u64(b, 24),
            file_length: le_u64(b, 32),
            section_index_checksum: le_u64(b, 40),
        }
    }
}

/// One section index entry (spec §5.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SectionEntry {
    /// Four-byte type, e.g. `*b"META"`.
    pub kind: [u8; 4],
    /// Flags ([`FLAG_CRITICAL`], [`FLAG_TILE_CHECKED`]).
    pub flags: u32,
    /// Offset.
    pub offset: u64,
    /// Length.
    pub length: u64,
    /// Checksum of the section's bytes (0 for tile-checked sections).
    pub checksum: u64,
}

impl SectionEntry {
    /// The type as text (non-printable bytes escaped).
    pub fn type_name(&self) -> String {
        self.kind.escape_ascii().to_string()
    }

    /// Serialize.
    pub fn to_bytes(&self) -> [u8; 32] {
        let mut b = [0u8; 32];
        b[..4].copy_from_slice(&self.kind);
        b[4..8].copy_from_slice(&self.flags.to_le_bytes());
        b[8..16].copy_from_slice(&self.offset.to_le_bytes());
        b[16..24].copy_from_slice(&self.length.to_le_bytes());
        b[24..32].copy_from_slice(&self.checksum.to_le_bytes());
        b
    }

    /// Parse (no rule checked here).
    pub fn from_bytes(b: &[u8]) -> SectionEntry {
        SectionEntry {
            kind: [b[0], b[1], b[2], b[3]],
            flags: le_u32(b, 4),
            offset: le_u64(b, 8),
            length: le_u64(b, 16),
            checksum: le_u64(b, 24),
        }
    }
}

/// One tile index entry (spec §8.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TileEntry {
    /// Offset of the stored bytes, or [`EMPTY_TILE`].
    pub offset: u64,
    /// Stored length.
    pub stored_length: u64,
    /// Raw (decoded) length.
    pub raw_length: u64,
    /// Checksum of the stored bytes.
    pub checksum: u64,
}

impl TileEntry {
    /// The entry of an empty tile.
    pub const EMPTY: TileEntry = TileEntry {
        offset: EMPTY_TILE,
        stored_length: 0,
        raw_length: 0,
        checksum: 0,
    };

    /// Whether this is the empty sentinel (offset all ones).
    pub fn is_empty(&self) -> bool {
        self.offset == EMPTY_TILE
    }

    /// Serialize.
    pub fn to_bytes(&self) -> [u8; 32] {
        let mut b = [0u8; 32];
        b[..8].copy_from_slice(&self.offset.to_le_bytes());
        b[8..16].copy_from_slice(&self.stored_length.to_le_bytes());
        b[16..24].copy_from_slice(&self.raw_length.to_le_bytes());
        b[24..32].copy_from_slice(&self.checksum.to_le_bytes());
        b
    }

    /// Parse.
    pub fn from_bytes(b: &[u8]) -> TileEntry {
        TileEntry {
            offset: le_u64(b, 0),
            stored_length: le_u64(b, 8),
            raw_length: le_u64(b, 16),
            checksum: le_u64(b, 24),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksum_of_empty_matches_spec() {
        assert_eq!(checksum(b""), 0x2d06800538d394c2);
    }

    #[test]
    fn header_round_trip() {
        let h = Header {
            minor_version: 0,
            section_count: 3,
            section_index_offset: 4096,
            file_length: 4192,
            section_index_checksum: 77,
        };
        let b = h.to_bytes();
        assert_eq!(Header::from_bytes(&b), h);
    }
}
