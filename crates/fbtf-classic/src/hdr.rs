//! Radiance HDR (RGBE) reading and writing, with bounds checks.
//!
//! Accepted resolution lines: the standard `-Y H +X W` (top row first), `+Y H +X W` (bottom row
//! first), the mirrored `±Y H -X W`, and ATRIUM's non-standard `+X W -Y H`, which is read as the
//! existing readers of those files do: `H` scanlines of `W` pixels, bottom row first. Scanlines may
//! be flat, old-style run-length encoded or new-style (per channel) run-length encoded. `FORMAT`
//! must be `32-bit_rle_rgbe` (or absent); `EXPOSURE` lines are ignored (values are returned as
//! stored). Pixel values are `m · 2^(e − 136)` for mantissa `m` and exponent byte `e` (0 for
//! `e = 0`), as the common readers compute them.

/// A problem with a Radiance HDR file: what is wrong, in words.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct HdrError(pub String);

impl From<String> for HdrError {
    fn from(s: String) -> Self {
        HdrError(s)
    }
}

impl From<&str> for HdrError {
    fn from(s: &str) -> Self {
        HdrError(s.to_string())
    }
}

/// A decoded HDR image: `width × height` RGB linear values, **top row first** (as in the file
/// after orientation is resolved).
#[derive(Clone, Debug, PartialEq)]
pub struct HdrImage {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `[height][width][3]`, top row first.
    pub rgb: Vec<f32>,
}

/// Reads the header of an HDR file: its width and height, and where the pixel data starts.
///
/// `max_pixels` caps `width·height`; nothing is allocated from the header before this check.
pub fn read_header(
    bytes: &[u8],
    max_pixels: u64,
) -> Result<(usize, usize, Orientation, usize), HdrError> {
    let mut pos = 0;
    let mut line_no = 0;
    let next_line = |pos: &mut usize| -> Option<&[u8]> {
        if *pos >= bytes.len() {
            return None;
        }
        let rest = &bytes[*pos..];
        let end = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        // Header lines are short; a long "line" means binary data, not a header.
        if end > 4096 {
            return None;
        }
        *pos += (end + 1).min(rest.len());
        Some(&rest[..end])
    };
    let first = next_line(&mut pos).ok_or("empty HDR file")?;
    if !first.starts_with(b"#?") {
        return Err("not a Radiance HDR file (no #? signature)".into());
    }
    loop {
        line_no += 1;
        if line_no > 1000 {
            return Err("HDR header has too many lines".into());
        }
        let line = next_line(&mut pos).ok_or("HDR header ends before the resolution line")?;
        let line = trim(line);
        if line.is_empty() {
            break;
        }
        if let Some(f) = line.strip_prefix(b"FORMAT=") {
            let f = trim(f);
            if f != b"32-bit_rle_rgbe" {
                return Err(HdrError(format!(
                    "HDR pixel format {:?} is not supported (only 32-bit_rle_rgbe)",
                    String::from_utf8_lossy(f)
                )));
            }
        }
    }
    let res = next_line(&mut pos).ok_or("HDR file has no resolution line")?;
    let res = String::from_utf8_lossy(trim(res)).to_string();
    let parts: Vec<&str> = res.split_ascii_whitespace().collect();
    if parts.len() != 4 {
        return Err(HdrError(format!(
            "HDR resolution line {res:?} is not understood"
        )));
    }
    let num = |s: &str| -> Result<usize, HdrError> {
        s.parse::<usize>()
            .ok()
            .filter(|n| (1..=1 << 20).contains(n))
            .ok_or_else(|| HdrError(format!("HDR resolution line {res:?}: bad size {s:?}")))
    };
    let (a, na, b, nb) = (parts[0], num(parts[1])?, parts[2], num(parts[3])?);
    let (w, h, orient) = match (a, b) {
        ("-Y", "+X") => (nb, na, Orientation::TopFirst),
        ("+Y", "+X") => (nb, na, Orientation::BottomFirst),
        ("-Y", "-X") => (nb, na, Orientation::TopFirstMirrored),
        ("+Y", "-X") => (nb, na, Orientation::BottomFirstMirrored),
        ("+X", "-Y") => (na, nb, Orientation::BottomFirst),
        _ => {
            return Err(HdrError(format!(
                "HDR resolution line {res:?}: orientation not supported"
            )));
        }
    };
    if (w as u64) * (h as u64) > max_pixels {
        return Err(HdrError(format!(
            "HDR image of {w}×{h} is larger than the limit of {max_pixels} pixels"
        )));
    }
    Ok((w, h, orient, pos))
}

/// How scanlines are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Orientation {
    /// Top row first, left to right (the standard `-Y H +X W`).
    TopFirst,
    /// Bottom row first.
    BottomFirst,
    /// Top row first, right to left.
    TopFirstMirrored,
    /// Bottom row first, right to left.
    BottomFirstMirrored,
}

fn trim(s: &[u8]) -> &[u8] {
    let s = s.strip_suffix(b"\r").unwrap_or(s);
    let start = s
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(s.len());
    let end = s
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(start, |e| e + 1);
    &s[start..end.max(start)]
}

fn rgbe_to_f32(p: [u8; 4]) -> [f32; 3] {
    if p[3] == 0 {
        return [0.0; 3];
    }
    let f = 2f32.powi(i32::from(p[3]) - 136);
    [
        f32::from(p[0]) * f,
        f32::from(p[1]) * f,
        f32::from(p[2]) * f,
    ]
}

/// Decodes an HDR file. `max_pixels` caps the image size. Never panics; truncated or corrupt
/// data is an error.
pub fn decode(bytes: &[u8], max_pixels: u64) -> Result<HdrImage, HdrError> {
    let (w, h, orient, start) = read_header(bytes, max_pixels)?;
    let mut data = &bytes[start..];
    // Run-length coding expands at most ~64×, so a short file cannot make us allocate much.
    let cap = (w * h).min(data.len().saturating_mul(64) + 1024);
    let mut px: Vec<[u8; 4]> = Vec::with_capacity(cap);
    let mut line: Vec<[u8; 4]> = vec![[0; 4]; w];
    for row in 0..h {
        read_scanline(&mut data, &mut line)
            .map_err(|e| HdrError(format!("HDR scanline {row}: {e}")))?;
        px.extend_from_slice(&line);
    }
    let mut rgb = vec![0f32; w * h * 3];
    for r in 0..h {
        for c in 0..w {
            let (sr, sc) = match orient {
                Orientation::TopFirst => (r, c),
                Orientation::BottomFirst => (h - 1 - r, c),
                Orientation::TopFirstMirrored => (r, w - 1 - c),
                Orientation::BottomFirstMirrored => (h - 1 - r, w - 1 - c),
            };
            let v = rgbe_to_f32(px[sr * w + sc]);
            rgb[(r * w + c) * 3..(r * w + c) * 3 + 3].copy_from_slice(&v);
        }
    }
    Ok(HdrImage {
        width: w,
        height: h,
        rgb,
    })
}

fn take<'a>(data: &mut &'a [u8], n: usize) -> Result<&'a [u8], HdrError> {
    if data.len() < n {
        return Err("data ends early".into());
    }
    let (a, b) = data.split_at(n);
    *data = b;
    Ok(a)
}

fn read_scanline(data: &mut &[u8], line: &mut [[u8; 4]]) -> Result<(), HdrError> {
    let w = line.len();
    if data.len() >= 4
        && data[0] == 2
        && data[1] == 2
        && data[2] & 0x80 == 0
        && (8..=0x7fff).contains(&w)
    {
        let n = (usize::from(data[2]) << 8) | usize::from(data[3]);
        if n != w {
            return Err(HdrError(format!(
                "run-length scanline of width {n}, expected {w}"
            )));
        }
        take(data, 4)?;
        for ch in 0..4 {
            let mut x = 0;
            while x < w {
                let count = usize::from(take(data, 1)?[0]);
                if count > 128 {
                    let run = count - 128;
                    if x + run > w {
                        return Err("run overflows the scanline".into());
                    }
                    let v = take(data, 1)?[0];
                    for p in &mut line[x..x + run] {
                        p[ch] = v;
                    }
                    x += run;
                } else {
                    if count == 0 || x + count > w {
                        return Err("bad literal count".into());
                    }
                    let vals = take(data, count)?;
                    for (p, &v) in line[x..x + count].iter_mut().zip(vals) {
                        p[ch] = v;
                    }
                    x += count;
                }
            }
        }
        return Ok(());
    }
    // Flat or old-style run-length scanline.
    let mut x = 0;
    let mut shift = 0u32;
    while x < w {
        let p = take(data, 4)?;
        let p = [p[0], p[1], p[2], p[3]];
        if p[0] == 1 && p[1] == 1 && p[2] == 1 {
            if x == 0 || shift > 24 {
                return Err("old-style run without a previous pixel".into());
            }
            let run = usize::from(p[3]) << shift;
            if x + run > w {
                return Err("run overflows the scanline".into());
            }
            let prev = line[x - 1];
            for q in &mut line[x..x + run] {
                *q = prev;
            }
            x += run;
            shift += 8;
        } else {
            line[x] = p;
            x += 1;
            shift = 0;
        }
    }
    Ok(())
}

fn f32_to_rgbe(c: [f32; 3]) -> [u8; 4] {
    let v = c[0].max(c[1]).max(c[2]);
    if v.is_nan() || v < 1e-32 || !v.is_finite() {
        return [0; 4];
    }
    // v = m · 2^e with m in [0.5, 1).
    let e = v.log2().floor() as i32 + 1;
    let e = e.clamp(-128, 127);
    let scale = 2f32.powi(8 - e);
    let q = |x: f32| (x.max(0.0) * scale).floor().min(255.0) as u8;
    [q(c[0]), q(c[1]), q(c[2]), (e + 128) as u8]
}

/// Encodes a standard (`-Y H +X W`) run-length encoded HDR file from RGB values, top row first.
pub fn encode(width: usize, height: usize, rgb: &[f32]) -> Vec<u8> {
    let mut out =
        format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n").into_bytes();
    for r in 0..height {
        let px: Vec<[u8; 4]> = (0..width)
            .map(|c| {
                let k = (r * width + c) * 3;
                f32_to_rgbe([rgb[k], rgb[k + 1], rgb[k + 2]])
            })
            .collect();
        if (8..=0x7fff).contains(&width) {
            out.extend_from_slice(&[2, 2, (width >> 8) as u8, (width & 0xff) as u8]);
            for ch in 0..4 {
                for chunk in px.chunks(128) {
                    out.push(chunk.len() as u8);
                    out.extend(chunk.iter().map(|p| p[ch]));
                }
            }
        } else {
            for p in px {
                out.extend_from_slice(&p);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_atrium_header() {
        let (w, h) = (9, 3);
        let rgb: Vec<f32> = (0..w * h * 3).map(|k| 0.25 * (k % 7) as f32).collect();
        let bytes = encode(w, h, &rgb);
        let img = decode(&bytes, 1 << 20).unwrap();
        assert_eq!((img.width, img.height), (w, h));
        assert_eq!(img.rgb, rgb);
        // The same pixels under ATRIUM's "+X W -Y H": bottom row first.
        let header_end = bytes.windows(2).position(|p| p == b"\n-").unwrap() + 1;
        let mut atrium = bytes[..header_end].to_vec();
        atrium.extend_from_slice(format!("+X {w} -Y {h}\n").as_bytes());
        let data_start = header_end
            + bytes[header_end..]
                .iter()
                .position(|&b| b == b'\n')
                .unwrap()
            + 1;
        atrium.extend_from_slice(&bytes[data_start..]);
        let img2 = decode(&atrium, 1 << 20).unwrap();
        assert_eq!((img2.width, img2.height), (w, h));
        for r in 0..h {
            assert_eq!(
                img2.rgb[r * w * 3..(r + 1) * w * 3],
                rgb[(h - 1 - r) * w * 3..(h - r) * w * 3]
            );
        }
    }

    #[test]
    fn hostile_headers() {
        assert!(decode(b"", 100).is_err());
        assert!(decode(b"#?RADIANCE\n\n-Y 100000 +X 100000\n", 1 << 20).is_err());
        assert!(decode(b"#?RADIANCE\n\n-Y 4 +X 4\n\x01\x02", 1 << 20).is_err());
        assert!(
            decode(
                b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\0\0\0\0",
                100
            )
            .is_err()
        );
        assert!(decode(b"#?RADIANCE\n\n+Z 1 +X 1\n\0\0\0\0", 100).is_err());
        let mut seed = 1u64;
        let good = encode(16, 4, &vec![0.5; 16 * 4 * 3]);
        for _ in 0..3000 {
            let mut b = good.clone();
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let k = (seed >> 33) as usize % b.len();
            b[k] = (seed >> 20) as u8;
            b.truncate(b.len() - (seed >> 40) as usize % 8);
            let _ = decode(&b, 1 << 12);
        }
    }
}
