//! Reader limits (spec §11.2). Every allocation whose size comes from a file is checked against them.

use crate::error::{Error, Location, Result};

/// Caps a reader applies before allocating or reading anything a file merely claims.
///
/// `Limits::default()` holds the spec's defaults; `Limits::no_limits()` lifts every cap (for trusted
/// files); fields can be set one by one.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest `META` section, in bytes.
    pub max_metadata_bytes: u64,
    /// Most sections in the index.
    pub max_sections: u64,
    /// Most arrays in the metadata.
    pub max_arrays: u64,
    /// Most tiles over all arrays.
    pub max_tiles: u64,
    /// Largest raw (decoded) tile, in bytes.
    pub max_tile_bytes: u64,
    /// Most bytes one read request may allocate (a region, an image, a whole array).
    pub max_alloc_bytes: u64,
    /// Largest size of one array axis.
    pub max_dimension: u64,
    /// Most ray–period tests one view's cast may make, `W·H·k²` rays times the periods one ray
    /// may meet (spec §11.2, annex VC.2.2): a file that casts its offsets stores no data for
    /// them, so this bounds the work such a file can ask for.
    pub max_cast_rays: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_metadata_bytes: 16 << 20,
            max_sections: 4096,
            max_arrays: 1024,
            max_tiles: 1 << 22,
            max_tile_bytes: 256 << 20,
            max_alloc_bytes: 4 << 30,
            max_dimension: 1 << 24,
            max_cast_rays: 1 << 28,
        }
    }
}

impl Limits {
    /// No caps beyond what the format itself allows.
    pub fn no_limits() -> Self {
        Limits {
            max_metadata_bytes: 16 << 20,
            max_sections: 65_536,
            max_arrays: u64::MAX,
            max_tiles: u64::MAX,
            max_tile_bytes: u64::MAX,
            max_alloc_bytes: u64::MAX,
            max_dimension: u64::MAX,
            max_cast_rays: u64::MAX,
        }
    }

    /// Tight caps for fuzzing and for untrusted files in constrained processes.
    pub fn tight() -> Self {
        Limits {
            max_metadata_bytes: 1 << 20,
            max_sections: 64,
            max_arrays: 32,
            max_tiles: 1 << 14,
            max_tile_bytes: 1 << 22,
            max_alloc_bytes: 1 << 24,
            max_dimension: 1 << 16,
            max_cast_rays: 1 << 20,
        }
    }

    pub(crate) fn check(
        found: u64,
        max: u64,
        limit: &'static str,
        location: impl FnOnce() -> Location,
    ) -> Result<()> {
        if found > max {
            Err(Error::LimitExceeded {
                limit,
                found,
                max,
                location: Box::new(location()),
            })
        } else {
            Ok(())
        }
    }

    /// Check an allocation of `bytes` for one read request.
    pub(crate) fn alloc(&self, bytes: u64, location: impl FnOnce() -> Location) -> Result<usize> {
        Self::check(bytes, self.max_alloc_bytes, "max_alloc_bytes", location)?;
        usize::try_from(bytes).map_err(|_| Error::LimitExceeded {
            limit: "max_alloc_bytes",
            found: bytes,
            max: usize::MAX as u64,
            location: Box::default(),
        })
    }
}
