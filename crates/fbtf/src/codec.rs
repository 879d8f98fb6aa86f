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

/// What a zstd frame header declares (RFC 8878 §3.1.1.1).
#[derive(Debug, PartialEq, Eq)]
struct FrameHeader {
    /// `Window_Size` (for a single-segment frame, its content size).
    window: u64,
    /// `Frame_Content_Size`, if present.
    content_size: Option<u64>,
    /// `Dictionary_ID` (0 if absent).
    dictionary: u32,
}

/// Parse the header of the frame at the start of `src` (magic number already checked).
fn frame_header(src: &[u8]) -> Result<FrameHeader, DecodeError> {
    let short = || DecodeError::Malformed("zstd frame header is truncated".into());
    let fhd = *src.get(4).ok_or_else(short)?;
    if fhd & 0x08 != 0 {
        return Err(DecodeError::Malformed(
            "zstd frame header has its reserved bit set".into(),
        ));
    }
    let single = fhd & 0x20 != 0;
    let mut pos = 5;
    let mut window = None;
    if !single {
        let wd = *src.get(pos).ok_or_else(short)?;
        let base = 1u64 << (10 + (wd >> 3));
        window = Some(base + (base / 8) * u64::from(wd & 7));
        pos += 1;
    }
    let le = |bytes: &[u8]| {
        bytes
            .iter()
            .rev()
            .fold(0u64, |v, &b| (v << 8) | u64::from(b))
    };
    let dict_len = [0, 1, 2, 4][usize::from(fhd & 3)];
    let dictionary = le(src.get(pos..pos + dict_len).ok_or_else(short)?) as u32;
    pos += dict_len;
    let fcs_len = match fhd >> 6 {
        0 => usize::from(single),
        1 => 2,
        2 => 4,
        _ => 8,
    };
    let content_size = (fcs_len > 0)
        .then(|| {
            let v = le(src.get(pos..pos + fcs_len).ok_or_else(short)?);
            Ok(if fcs_len == 2 { v + 256 } else { v })
        })
        .transpose()?;
    Ok(FrameHeader {
        window: window.or(content_size).unwrap_or(0),
        content_size,
        dictionary,
    })
}

/// Decode one zstd frame into `dst` (the tile's raw length), with the checks of spec §8.4 in
/// their order: one frame, header (reserved bit, dictionary, declared window), no trailing bytes,
/// declared content size, then decoding.
fn zstd_decompress(src: &[u8], dst: &mut [u8]) -> Result<(), DecodeError> {
    // Exactly one frame, no skippable frames (spec §8.4 rule 1).
    if src.len() < 4 || src[..4] != [0x28, 0xB5, 0x2F, 0xFD] {
        return Err(DecodeError::Malformed(
            "stored bytes do not start with a zstd frame magic number".into(),
        ));
    }
    // Rule 2: no dictionary (data outside the file).
    let h = frame_header(src)?;
    if h.dictionary != 0 {
        return Err(DecodeError::Malformed(format!(
            "zstd frame needs dictionary {}, expected none",
            h.dictionary
        )));
    }
    // Rule 3: the declared window counts, whatever the frame references (one-shot decoding
    // does not check it, so only the header can).
    if h.window > 1 << ZSTD_WINDOW_LOG_MAX {
        return Err(DecodeError::Malformed(format!(
            "zstd frame declares a window of {} bytes, expected at most 2^{ZSTD_WINDOW_LOG_MAX}",
            h.window
        )));
    }
    // Rule 4: the frame ends at the end of the stored bytes.
    match zstd::zstd_safe::find_frame_compressed_size(src) {
        Ok(n) if n == src.len() => {}
        Ok(n) => {
            return Err(DecodeError::Malformed(format!(
                "zstd frame is {n} bytes, the tile stores {}: {} bytes after the frame",
                src.len(),
                src.len() - n.min(src.len())
            )));
        }
        Err(code) => {
            return Err(DecodeError::Malformed(format!(
                "zstd frame is malformed: {}",
                zstd::zstd_safe::get_error_name(code)
            )));
        }
    }
    // Rule 5: a declared content size is the raw length.
    if let Some(size) = h.content_size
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

    /// A frame of one raw block: header descriptor `fhd`, then `fields` (window descriptor,
    /// dictionary id, content size), then the block.
    fn raw_frame(fhd: u8, fields: &[u8], payload: &[u8]) -> Vec<u8> {
        let mut f = vec![0x28, 0xB5, 0x2F, 0xFD, fhd];
        f.extend_from_slice(fields);
        f.extend_from_slice(&(((payload.len() as u32) << 3) | 1).to_le_bytes()[..3]);
        f.extend_from_slice(payload);
        f
    }

    fn zstd(stored: &[u8], raw_len: usize) -> Result<Vec<u8>, DecodeError> {
        let mut out = vec![0u8; raw_len];
        decode(&[Codec::Zstd { level: 3 }], DType::U8, stored, &mut out).map(|_| out)
    }

    #[test]
    fn frame_rules_of_spec_8_4() {
        let p = [7u8; 48];
        // A declared window of 2^27 decodes; 2^28 does not, although 48 bytes are used.
        assert_eq!(zstd(&raw_frame(0, &[17 << 3], &p), 48).unwrap(), p);
        assert!(matches!(
            zstd(&raw_frame(0, &[18 << 3], &p), 48),
            Err(DecodeError::Malformed(m)) if m.contains("window")
        ));
        // Single segment: the window is the content size.
        assert_eq!(zstd(&raw_frame(0x20, &[48], &p), 48).unwrap(), p);
        assert!(matches!(
            zstd(&raw_frame(0x20, &[47], &p), 48),
            Err(DecodeError::Length { .. })
        ));
        // A dictionary id, even on a raw block that needs none.
        assert!(matches!(
            zstd(&raw_frame(0x01, &[10 << 3, 9], &p), 48),
            Err(DecodeError::Malformed(m)) if m.contains("dictionary 9")
        ));
        // Dictionary_ID present but 0: no dictionary.
        assert_eq!(zstd(&raw_frame(0x01, &[10 << 3, 0], &p), 48).unwrap(), p);
        // The reserved bit.
        assert!(matches!(
            zstd(&raw_frame(0x08, &[10 << 3], &p), 48),
            Err(DecodeError::Malformed(m)) if m.contains("reserved")
        ));
        // Two frames of 24 bytes each, and one frame with a trailing byte.
        let mut two = raw_frame(0, &[10 << 3], &p[..24]);
        two.extend(raw_frame(0, &[10 << 3], &p[24..]));
        assert!(matches!(zstd(&two, 48), Err(DecodeError::Malformed(m)) if m.contains("after")));
        let mut trailing = raw_frame(0, &[10 << 3], &p);
        trailing.push(0);
        assert!(matches!(
            zstd(&trailing, 48),
            Err(DecodeError::Malformed(_))
        ));
        // A skippable frame is not a frame of this format.
        let mut skippable = vec![0x50, 0x2A, 0x4D, 0x18, 0, 0, 0, 0];
        skippable.extend(raw_frame(0, &[10 << 3], &p));
        assert!(matches!(
            zstd(&skippable, 48),
            Err(DecodeError::Malformed(_))
        ));
        // Truncated headers never panic.
        for n in 0..7 {
            assert!(zstd(&raw_frame(0xC1, &[10 << 3, 1, 2], &p)[..n], 48).is_err());
        }
        // A content checksum, when present, must match.
        let mut ck = raw_frame(0x04, &[10 << 3], &p);
        ck.extend_from_slice(&[1, 2, 3, 4]);
        assert!(matches!(zstd(&ck, 48), Err(DecodeError::Malformed(_))));
    }

    #[test]
    fn matches_beyond_the_declared_window_decode_inside_the_tile() {
        // Spec §8.4 rule 6: the tile is decoded whole, so a match 20000 bytes back in a frame
        // that declares a 16 KiB window is not refused (one-shot decoding, as every reader does).
        use std::io::Write;
        let mut s = 12345u64;
        let half: Vec<u8> = (0..20000)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s as u8
            })
            .collect();
        let raw = [half.clone(), half].concat();
        let mut e = zstd::stream::Encoder::new(Vec::new(), 3).unwrap();
        e.include_contentsize(false).unwrap();
        e.window_log(17).unwrap();
        for c in raw.chunks(4000) {
            e.write_all(c).unwrap();
            e.flush().unwrap();
        }
        let mut frame = e.finish().unwrap();
        assert_eq!(frame[4], 0, "a frame with a window descriptor");
        frame[5] = 4 << 3; // declare 2^14 bytes
        assert!(
            frame.len() < raw.len() / 2 + 1000,
            "the second half is matches"
        );
        assert_eq!(zstd(&frame, raw.len()).unwrap(), raw);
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
