//! The codec pipeline (spec §8.4): byte shuffle and Zstandard, with exact-size decoding.

use std::cell::RefCell;

use crate::array::{Codec, DType};

/// Largest zstd window a reader accepts (spec §8.4): 2^27 bytes.
pub const ZSTD_WINDOW_LOG_MAX: u32 = 27;

/// Why decoding failed; the reader turns it into an error with a location.
#[derive(Debug)]
pub(crate) enum DecodeError {
    /// FB5008: not exactly one well-formed frame.
    Malformed(String),
    /// FB5009: decodes to another length than declared.
    Length { declared: u64, found: String },
}

/// Byte shuffle: encoded byte `b·n + e` is byte `b` of element `e` (spec §8.4).
pub fn shuffle(src: &[u8], elem: usize, dst: &mut [u8]) {
    let n = src.len() / elem;
    for (e, chunk) in src.chunks_exact(elem).enumerate() {
        for (b, &byte) in chunk.iter().enumerate() {
            dst[b * n + e] = byte;
        }
    }
}

/// Inverse of [`shuffle`].
pub fn unshuffle(src: &[u8], elem: usize, dst: &mut [u8]) {
    let n = src.len() / elem;
    for (e, chunk) in dst.chunks_exact_mut(elem).enumerate() {
        for (b, byte) in chunk.iter_mut().enumerate() {
            *byte = src[b * n + e];
        }
    }
}

thread_local! {
    static DCTX: RefCell<Option<zstd::bulk::Decompressor<'static>>> = const { RefCell::new(None) };
    static CCTX: RefCell<Option<(i32, zstd::bulk::Compressor<'static>)>> = const { RefCell::new(None) };
    static SCRATCH: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
}

fn zstd_decompress(src: &[u8], dst: &mut [u8]) -> Result<(), DecodeError> {
    // Exactly one frame, no skippable frames, no trailing bytes.
    if src.len() < 4 || src[..4] != [0x28, 0xB5, 0x2F, 0xFD] {
        return Err(DecodeError::Malformed(
            "stored bytes do not start with a zstd frame magic number".into(),
        ));
    }
    match zstd::zstd_safe::find_frame_compressed_size(src) {
        Ok(n) if n == src.len() => {}
        Ok(n) => {
            return Err(DecodeError::Malformed(format!(
                "zstd frame is {n} bytes, the tile stores {} (trailing bytes)",
                src.len()
            )));
        }
        Err(code) => {
            return Err(DecodeError::Malformed(format!(
                "zstd frame is malformed: {}",
                zstd::zstd_safe::get_error_name(code)
            )));
        }
    }
    if let Ok(Some(size)) = zstd::zstd_safe::get_frame_content_size(src)
        && size != dst.len() as u64
    {
        return Err(DecodeError::Length {
            declared: dst.len() as u64,
            found: format!("the zstd frame declares {size} bytes"),
        });
    }
    DCTX.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            let mut d = zstd::bulk::Decompressor::new()
                .map_err(|e| DecodeError::Malformed(format!("zstd context: {e}")))?;
            d.window_log_max(ZSTD_WINDOW_LOG_MAX)
                .map_err(|e| DecodeError::Malformed(format!("zstd context: {e}")))?;
            *slot = Some(d);
        }
        let Some(d) = slot.as_mut() else {
            return Err(DecodeError::Malformed("zstd context unavailable".into()));
        };
        match d.decompress_to_buffer(src, dst) {
            Ok(n) if n == dst.len() => Ok(()),
            Ok(n) => Err(DecodeError::Length {
                declared: dst.len() as u64,
                found: format!("the zstd frame decodes to {n} bytes"),
            }),
            Err(e) => {
                let msg = e.to_string();
                if msg.contains("too small") {
                    Err(DecodeError::Length {
                        declared: dst.len() as u64,
                        found: "the zstd frame decodes to more bytes".into(),
                    })
                } else {
                    Err(DecodeError::Malformed(format!("zstd: {msg}")))
                }
            }
        }
    })
}

/// Decode stored bytes through a pipeline into `dst`, whose length is the tile's raw length.
pub(crate) fn decode(
    codecs: &[Codec],
    dtype: DType,
    stored: &[u8],
    dst: &mut [u8],
) -> Result<(), DecodeError> {
    match codecs {
        [] => copy_exact(stored, dst),
        [Codec::Zstd { .. }] => zstd_decompress(stored, dst),
        [Codec::Shuffle] => {
            if stored.len() != dst.len() {
                return Err(length(dst, stored.len()));
            }
            unshuffle(stored, dtype.size(), dst);
            Ok(())
        }
        [Codec::Shuffle, Codec::Zstd { .. }] => SCRATCH.with(|s| {
            let mut tmp = s.borrow_mut();
            tmp.clear();
            tmp.resize(dst.len(), 0);
            zstd_decompress(stored, &mut tmp)?;
            unshuffle(&tmp, dtype.size(), dst);
            Ok(())
        }),
        _ => Err(DecodeError::Malformed("codec pipeline not allowed".into())),
    }
}

fn length(dst: &[u8], found: usize) -> DecodeError {
    DecodeError::Length {
        declared: dst.len() as u64,
        found: format!("{found} bytes are stored without compression"),
    }
}

fn copy_exact(stored: &[u8], dst: &mut [u8]) -> Result<(), DecodeError> {
    if stored.len() != dst.len() {
        return Err(length(dst, stored.len()));
    }
    dst.copy_from_slice(stored);
    Ok(())
}

/// Encode raw tile bytes through a pipeline.
pub(crate) fn encode(codecs: &[Codec], dtype: DType, raw: &[u8]) -> std::io::Result<Vec<u8>> {
    // Pipelines are checked by `check_pipeline`: shuffle can only come first, zstd only last.
    let shuffled = (codecs.first() == Some(&Codec::Shuffle)).then(|| {
        let mut v = vec![0u8; raw.len()];
        shuffle(raw, dtype.size(), &mut v);
        v
    });
    let data = shuffled.as_deref().unwrap_or(raw);
    let Some(&Codec::Zstd { level }) = codecs.last() else {
        return Ok(data.to_vec());
    };
    CCTX.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.as_ref().map(|(l, _)| *l) != Some(level) {
            let mut c = zstd::bulk::Compressor::new(level)?;
            c.include_contentsize(true)?;
            c.include_checksum(false)?;
            c.window_log(ZSTD_WINDOW_LOG_MAX.min(24))?;
            *slot = Some((level, c));
        }
        match slot.as_mut() {
            Some((_, c)) => c.compress(data),
            None => Err(std::io::Error::other("zstd context unavailable")),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shuffle_round_trip() {
        let src: Vec<u8> = (0..24).collect();
        let mut a = vec![0; 24];
        let mut b = vec![0; 24];
        shuffle(&src, 4, &mut a);
        assert_eq!(&a[..6], &[0, 4, 8, 12, 16, 20]);
        unshuffle(&a, 4, &mut b);
        assert_eq!(src, b);
    }

    #[test]
    fn zstd_bomb_is_refused() {
        let raw = vec![7u8; 10_000];
        let stored = encode(&[Codec::Zstd { level: 3 }], DType::U8, &raw).unwrap();
        let mut small = vec![0u8; 100];
        assert!(matches!(
            decode(&[Codec::Zstd { level: 3 }], DType::U8, &stored, &mut small),
            Err(DecodeError::Length { .. })
        ));
        let mut ok = vec![0u8; 10_000];
        decode(&[Codec::Zstd { level: 3 }], DType::U8, &stored, &mut ok).unwrap();
        assert_eq!(ok, raw);
    }
}
