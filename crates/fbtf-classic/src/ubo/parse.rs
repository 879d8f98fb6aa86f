//! Reading the headers of a UBO2014 `.btf` file: a buffered, bounds-checked cursor over
//! positioned reads, and the blocks every variant shares (docs/ubo2014.md §2–§4).

use fbtf::ReadAt;

use super::{UboError, read_at};

/// A forward cursor over a file, reading ahead in blocks. Every read checks the file's end first
/// and names the field it reads.
pub(super) struct Cursor<'a> {
    file: &'a dyn ReadAt,
    /// The file's length.
    pub len: u64,
    /// Offset of the next byte to read.
    pub pos: u64,
    buf: Vec<u8>,
    buf_start: u64,
}

const BLOCK: u64 = 64 << 10;

impl<'a> Cursor<'a> {
    pub fn new(file: &'a dyn ReadAt, len: u64, pos: u64) -> Self {
        Cursor {
            file,
            len,
            pos,
            buf: Vec::new(),
            buf_start: 0,
        }
    }

    /// Checks that `n` bytes of `field` start at the cursor and the file holds them.
    pub fn need(&self, n: u64, field: &str) -> Result<(), UboError> {
        match self.pos.checked_add(n) {
            Some(end) if end <= self.len => Ok(()),
            _ => Err(UboError::Truncated {
                field: field.to_string(),
                offset: self.pos,
                needed: n,
                len: self.len,
            }),
        }
    }

    /// The next `n` bytes (`n` already checked against the file, at most the block size or what
    /// the caller bounded).
    fn take(&mut self, n: u64, field: &str) -> Result<&[u8], UboError> {
        self.need(n, field)?;
        let buf_end = self.buf_start + self.buf.len() as u64;
        if self.pos < self.buf_start || self.pos + n > buf_end {
            let want = n.max(BLOCK).min(self.len - self.pos);
            self.buf.resize(want as usize, 0);
            read_at(self.file, &mut self.buf, self.pos).map_err(|e| UboError::Io {
                what: field.to_string(),
                offset: self.pos,
                source: e,
            })?;
            self.buf_start = self.pos;
        }
        let s = (self.pos - self.buf_start) as usize;
        self.pos += n;
        Ok(&self.buf[s..s + n as usize])
    }

    pub fn skip(&mut self, n: u64, field: &str) -> Result<(), UboError> {
        self.need(n, field)?;
        self.pos += n;
        Ok(())
    }

    pub fn u8(&mut self, field: &str) -> Result<u8, UboError> {
        Ok(self.take(1, field)?[0])
    }

    pub fn u32(&mut self, field: &str) -> Result<u32, UboError> {
        let b = self.take(4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub fn i32(&mut self, field: &str) -> Result<i32, UboError> {
        Ok(self.u32(field)? as i32)
    }

    pub fn f32(&mut self, field: &str) -> Result<f32, UboError> {
        Ok(f32::from_bits(self.u32(field)?))
    }

    /// `n` bytes, `n` checked against the file and `max` before anything is allocated.
    pub fn bytes(&mut self, n: u64, max: u64, field: &str) -> Result<Vec<u8>, UboError> {
        if n > max {
            return Err(UboError::Limit {
                what: field.to_string(),
                offset: self.pos,
                found: n,
                max,
            });
        }
        self.need(n, field)?;
        let mut out = Vec::with_capacity(n as usize);
        let mut left = n;
        while left > 0 {
            let step = left.min(BLOCK);
            out.extend_from_slice(self.take(step, field)?);
            left -= step;
        }
        Ok(out)
    }
}

/// A fixed-length, NUL-padded string, up to its first NUL, as text (invalid UTF-8 replaced).
pub(super) fn c_string(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}
