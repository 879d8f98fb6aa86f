//! Decoding and encoding of BTF images (JPEG, PNG 8/16-bit, OpenEXR, Radiance HDR).

use std::io::Cursor;

use image::{ImageFormat, ImageReader};

use crate::hdr::{self, HdrError};

/// Largest accepted image side, in pixels.
pub const MAX_SIDE: u32 = 8192;
/// Largest accepted image, in pixels.
pub const MAX_PIXELS: u64 = 1 << 25;

/// What is wrong with one image's bytes (the caller names the file, see
/// [`Error::Image`](crate::Error::Image)).
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The bytes are none of the four formats.
    #[error("not a JPEG, PNG, EXR or Radiance HDR image")]
    UnknownFormat,
    /// The image's size is outside [`MAX_SIDE`] and [`MAX_PIXELS`].
    #[error("image size {width}×{height} is outside the limits (1 to {MAX_SIDE} per side)")]
    Size {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// JPEG, PNG or EXR decoding or encoding failed (`what`: what was being done).
    #[error("{what}: {source}")]
    Codec {
        /// What was being done, e.g. `unreadable Png`.
        what: String,
        /// The codec's error.
        #[source]
        source: image::ImageError,
    },
    /// An EXR's header or channels could not be read.
    #[error("{what}: {source}")]
    Exr {
        /// What was being read.
        what: &'static str,
        /// The EXR reader's error.
        #[source]
        source: exr::error::Error,
    },
    /// A Radiance HDR problem.
    #[error("{0}")]
    Hdr(#[from] HdrError),
    /// The decoded content does not fit what is asked of it (channels, values, buffer sizes).
    #[error("{0}")]
    Content(String),
}

impl ImageError {
    fn content(s: impl Into<String>) -> Self {
        ImageError::Content(s.into())
    }
}

fn codec(what: impl Into<String>) -> impl FnOnce(image::ImageError) -> ImageError {
    let what = what.into();
    move |source| ImageError::Codec { what, source }
}

/// The file formats of BTF images.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// JPEG, 8-bit sRGB.
    Jpeg,
    /// PNG, 8- or 16-bit, sRGB.
    Png,
    /// OpenEXR, linear.
    Exr,
    /// Radiance RGBE, linear.
    Hdr,
}

impl Format {
    /// From a file name's extension (any case).
    pub fn from_name(name: &str) -> Option<Format> {
        let ext = name.rsplit_once('.')?.1.to_ascii_lowercase();
        match ext.as_str() {
            "jpg" | "jpeg" => Some(Format::Jpeg),
            "png" => Some(Format::Png),
            "exr" => Some(Format::Exr),
            "hdr" | "pic" | "rgbe" => Some(Format::Hdr),
            _ => None,
        }
    }

    /// From the first bytes of a file.
    pub fn sniff(bytes: &[u8]) -> Option<Format> {
        if bytes.starts_with(&[0xff, 0xd8, 0xff]) {
            Some(Format::Jpeg)
        } else if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            Some(Format::Png)
        } else if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
            Some(Format::Exr)
        } else if bytes.starts_with(b"#?") {
            Some(Format::Hdr)
        } else {
            None
        }
    }

    /// The usual extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Jpeg => "jpg",
            Format::Png => "png",
            Format::Exr => "exr",
            Format::Hdr => "hdr",
        }
    }

    /// Whether the format stores display-encoded (sRGB) values rather than linear ones.
    pub fn is_srgb(self) -> bool {
        matches!(self, Format::Jpeg | Format::Png)
    }

    /// Parses `png`, `jpg`/`jpeg`, `exr`, `hdr`.
    pub fn parse(s: &str) -> Option<Format> {
        Format::from_name(&format!("x.{s}"))
    }
}

/// A decoded image in **texel order**: row `j = 0` is the bottom row of the file (spec §2.3), RGB,
/// linear values (sRGB sources are decoded through the sRGB transfer function).
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Texels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `[height][width][3]` linear RGB, row `j = 0` first.
    pub rgb: Vec<f32>,
}

fn limits() -> image::Limits {
    let mut l = image::Limits::default();
    l.max_image_width = Some(MAX_SIDE);
    l.max_image_height = Some(MAX_SIDE);
    l.max_alloc = Some(1 << 30);
    l
}

fn reader(bytes: &[u8], f: Format) -> ImageReader<Cursor<&[u8]>> {
    let fmt = match f {
        Format::Jpeg => ImageFormat::Jpeg,
        Format::Png => ImageFormat::Png,
        Format::Exr => ImageFormat::OpenExr,
        Format::Hdr => ImageFormat::Hdr,
    };
    let mut r = ImageReader::with_format(Cursor::new(bytes), fmt);
    r.limits(limits());
    r
}

/// The format and size of an image, from its header only. The format comes from the content;
/// `name` is used in messages.
pub fn probe(bytes: &[u8]) -> Result<(Format, usize, usize), ImageError> {
    let f = Format::sniff(bytes).ok_or(ImageError::UnknownFormat)?;
    let (w, h) = match f {
        Format::Hdr => {
            let (w, h, _, _) = hdr::read_header(bytes, MAX_PIXELS)?;
            (w, h)
        }
        Format::Exr => {
            let (w, h, _) = exr_header(bytes)?;
            (w, h)
        }
        _ => {
            let (w, h) = reader(bytes, f)
                .into_dimensions()
                .map_err(codec(format!("unreadable {f:?} header")))?;
            (w as usize, h as usize)
        }
    };
    if w == 0
        || h == 0
        || w > MAX_SIDE as usize
        || h > MAX_SIDE as usize
        || (w * h) as u64 > MAX_PIXELS
    {
        return Err(ImageError::Size {
            width: w,
            height: h,
        });
    }
    Ok((f, w, h))
}

/// Decodes an image to linear RGB in texel order. 8- and 16-bit JPEG/PNG values are sRGB
/// encoded; EXR and HDR values are linear. An EXR with X, Y and Z channels but no R, G, B (the
/// UTIA database's float images) is CIE XYZ and converted to linear sRGB. Grey images are
/// expanded to RGB; alpha is dropped.
pub fn decode(bytes: &[u8]) -> Result<(Format, Image), ImageError> {
    let (f, w, h) = probe(bytes)?;
    let top_first: Vec<f32> = match f {
        Format::Hdr => hdr::decode(bytes, MAX_PIXELS)?.rgb,
        Format::Exr
            if exr_has(&exr_header(bytes)?.2, &["X", "Y", "Z"])
                && !exr_has(&exr_header(bytes)?.2, &["R", "G", "B"]) =>
        {
            xyz_to_linear_srgb(&exr_channels(bytes, &["X", "Y", "Z"])?)
        }
        Format::Exr if !exr_has(&exr_header(bytes)?.2, &["R", "G", "B"]) => {
            exr_single_channel(bytes)?
                .into_iter()
                .flat_map(|v| [v; 3])
                .collect()
        }
        Format::Exr => {
            let img = reader(bytes, f).decode().map_err(codec("unreadable EXR"))?;
            img.into_rgb32f().into_raw()
        }
        Format::Jpeg => {
            // Straight to texel order: one pass from the decoder's 8-bit rows.
            let rgb8 = decode_jpeg_rgb8(bytes, w, h)?;
            return Ok((f, srgb8_rows_to_texels(&rgb8, w, h)?));
        }
        Format::Png => {
            let img = reader(bytes, f)
                .decode()
                .map_err(codec(format!("unreadable {f:?}")))?;
            let sixteen = matches!(
                img.color(),
                image::ColorType::L16
                    | image::ColorType::La16
                    | image::ColorType::Rgb16
                    | image::ColorType::Rgba16
            );
            if sixteen {
                img.into_rgb16()
                    .into_raw()
                    .into_iter()
                    .map(|v| fbtf::colour::srgb_to_linear_f32(f32::from(v) / 65535.0))
                    .collect()
            } else {
                return Ok((f, srgb8_rows_to_texels(&img.into_rgb8().into_raw(), w, h)?));
            }
        }
    };
    if top_first.len() != w * h * 3 {
        return Err(ImageError::Content(format!(
            "decoded {} values, expected {}",
            top_first.len(),
            w * h * 3
        )));
    }
    Ok((
        f,
        Image {
            width: w,
            height: h,
            rgb: flip_rows(&top_first, w * 3, h),
        },
    ))
}

/// A JPEG of `w × h` pixels (from [`probe`]) as 8-bit RGB, top row first, decoded by zune-jpeg
/// with the options and colour spaces of the `image` crate's JPEG decoder (the same pixels, without
/// its copies): grey expands to RGB, alpha is dropped, other colour spaces (CMYK, YCCK) are
/// converted to RGB by the decoder.
pub fn decode_jpeg_rgb8(bytes: &[u8], w: usize, h: usize) -> Result<Vec<u8>, ImageError> {
    #[cfg(feature = "turbojpeg")]
    if let Some(px) = turbo_rgb8(bytes, w, h) {
        return Ok(px);
    }
    zune_rgb8(bytes, w, h)
}

/// libjpeg-turbo's decode to 8-bit RGB, top row first (feature `turbojpeg`), or `None` where it
/// declines (a header that disagrees with [`probe`]'s size, a colour space it does not turn into
/// RGB, a broken stream): zune-jpeg then decodes the image or names the error.
#[cfg(feature = "turbojpeg")]
fn turbo_rgb8(bytes: &[u8], w: usize, h: usize) -> Option<Vec<u8>> {
    let header = turbojpeg::read_header(bytes).ok()?;
    if (header.width, header.height) != (w, h) {
        return None;
    }
    let img = turbojpeg::decompress(bytes, turbojpeg::PixelFormat::RGB).ok()?;
    (img.width == w && img.height == h && img.pitch == w * 3 && img.pixels.len() == w * h * 3)
        .then_some(img.pixels)
}

/// zune-jpeg's decode of [`decode_jpeg_rgb8`].
fn zune_rgb8(bytes: &[u8], w: usize, h: usize) -> Result<Vec<u8>, ImageError> {
    use zune_core::colorspace::ColorSpace;
    let codec_err =
        |e: zune_jpeg::errors::DecodeErrors| ImageError::Content(format!("unreadable Jpeg: {e:?}"));
    let options = zune_core::options::DecoderOptions::default()
        .set_strict_mode(false)
        .set_max_width(MAX_SIDE as usize)
        .set_max_height(MAX_SIDE as usize);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(
        zune_core::bytestream::ZCursor::new(bytes),
        options,
    );
    dec.decode_headers().map_err(codec_err)?;
    let (dw, dh) = dec
        .dimensions()
        .ok_or_else(|| ImageError::content("JPEG without a frame header"))?;
    if (dw, dh) != (w, h) {
        return Err(ImageError::Content(format!(
            "JPEG frame is {dw}×{dh}, its header said {w}×{h}"
        )));
    }
    let out_cs = match dec.input_colorspace() {
        Some(cs @ (ColorSpace::RGB | ColorSpace::RGBA | ColorSpace::Luma | ColorSpace::LumaA)) => {
            cs
        }
        _ => ColorSpace::RGB,
    };
    dec.set_options(dec.options().jpeg_set_out_colorspace(out_cs));
    let n = out_cs.num_components();
    let len = w
        .checked_mul(h)
        .and_then(|p| p.checked_mul(n))
        .ok_or_else(|| ImageError::content("JPEG size overflows"))?;
    let mut px = vec![0u8; len];
    dec.decode_into(&mut px).map_err(codec_err)?;
    Ok(match n {
        3 => px,
        1 => px.iter().flat_map(|&l| [l; 3]).collect(),
        2 => px.chunks_exact(2).flat_map(|c| [c[0]; 3]).collect(),
        _ => px
            .chunks_exact(n)
            .flat_map(|c| [c[0], c[1], c[2]])
            .collect(),
    })
}

/// 8-bit sRGB RGB rows, top first, to a linear image in texel order (rows flipped, spec §2.3), in
/// one pass.
fn srgb8_rows_to_texels(rgb8: &[u8], w: usize, h: usize) -> Result<Image, ImageError> {
    if rgb8.len() != w * h * 3 {
        return Err(ImageError::Content(format!(
            "decoded {} values, expected {}",
            rgb8.len(),
            w * h * 3
        )));
    }
    let t = fbtf::colour::srgb8_table();
    let stride = w * 3;
    let mut rgb = Vec::with_capacity(rgb8.len());
    for row in rgb8.chunks_exact(stride).rev() {
        rgb.extend(row.iter().map(|&v| t[usize::from(v)]));
    }
    Ok(Image {
        width: w,
        height: h,
        rgb,
    })
}

/// The size and channel names of an EXR's first layer, from its header, within the size limits.
fn exr_header(bytes: &[u8]) -> Result<(usize, usize, Vec<String>), ImageError> {
    let meta =
        exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false).map_err(|source| {
            ImageError::Exr {
                what: "unreadable EXR header",
                source,
            }
        })?;
    let header = meta
        .headers
        .first()
        .ok_or_else(|| ImageError::content("EXR without layers"))?;
    let size = header.layer_size;
    let names = header
        .channels
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    Ok((size.x(), size.y(), names))
}

/// Whether an EXR layer's channels include all of `want` (any case).
fn exr_has(names: &[String], want: &[&str]) -> bool {
    want.iter()
        .all(|c| names.iter().any(|n| n.eq_ignore_ascii_case(c)))
}

/// CIE XYZ (D65 white, Y = 1 for white) to linear sRGB primaries, the inverse of the sRGB
/// matrix of IEC 61966-2-1. Out-of-gamut colours come out negative and are kept: a float output
/// stores them, an 8-bit one clamps when it encodes.
const XYZ_TO_SRGB: [[f32; 3]; 3] = [
    [3.240_454_2, -1.537_138_5, -0.498_531_4],
    [-0.969_266, 1.876_010_8, 0.041_556],
    [0.055_643_4, -0.204_025_9, 1.057_225_2],
];

/// Interleaved linear sRGB from three planes X, Y, Z (UTIA's float EXR images store XYZ).
fn xyz_to_linear_srgb(planes: &[Vec<f32>]) -> Vec<f32> {
    let [x, y, z] = [&planes[0], &planes[1], &planes[2]];
    let mut out = Vec::with_capacity(x.len() * 3);
    for k in 0..x.len() {
        let c = [x[k], y[k], z[k]];
        for row in XYZ_TO_SRGB {
            out.push(row[0] * c[0] + row[1] * c[1] + row[2] * c[2]);
        }
    }
    out
}

/// One channel of an EXR's first flat layer, top row first: the only channel if there is one,
/// else `Y`, else `R` (any case).
fn exr_single_channel(bytes: &[u8]) -> Result<Vec<f32>, ImageError> {
    let (_, _, names) = exr_header(bytes)?;
    let chosen = if names.len() == 1 {
        names[0].clone()
    } else {
        ["Y", "R"]
            .iter()
            .find(|want| names.iter().any(|n| n.eq_ignore_ascii_case(want)))
            .map(|s| (*s).to_string())
            .ok_or_else(|| {
                ImageError::Content(format!(
                    "EXR has no Y or R channel and more than one channel ({})",
                    names.join(", ")
                ))
            })?
    };
    Ok(exr_channels(bytes, &[chosen.as_str()])?.remove(0))
}

/// The named channels (any case) of an EXR's first flat layer, each top row first.
fn exr_channels(bytes: &[u8], want: &[&str]) -> Result<Vec<Vec<f32>>, ImageError> {
    use exr::prelude::*;
    let (w, h, _) = exr_header(bytes)?;
    if w == 0 || h == 0 || w > MAX_SIDE as usize || h > MAX_SIDE as usize {
        return Err(ImageError::Size {
            width: w,
            height: h,
        });
    }
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(Cursor::new(bytes))
        .map_err(|source| ImageError::Exr {
            what: "unreadable EXR",
            source,
        })?;
    let layer = &image.layer_data;
    let channels = &layer.channel_data.list;
    let (lw, lh) = (layer.size.x(), layer.size.y());
    want.iter()
        .map(|name| {
            let channel = channels
                .iter()
                .find(|c| c.name.to_string().eq_ignore_ascii_case(name))
                .ok_or_else(|| ImageError::Content(format!("EXR has no {name} channel")))?;
            let values: Vec<f32> = channel.sample_data.values_as_f32().collect();
            if values.len() != lw * lh || (lw, lh) != (w, h) {
                return Err(ImageError::Content(format!(
                    "EXR channel {} holds {} samples, expected {w}×{h}",
                    channel.name,
                    values.len()
                )));
            }
            Ok(values)
        })
        .collect()
}

/// Reverses the row order of a `rows × stride` buffer (file order ↔ texel order).
pub fn flip_rows<T: Copy>(data: &[T], stride: usize, rows: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(data.len());
    for r in (0..rows).rev() {
        out.extend_from_slice(&data[r * stride..(r + 1) * stride]);
    }
    out
}

/// A single-channel height map: width, height, values in texel order, and the largest value the
/// format can hold (255, 65535, or 1 for float formats).
pub fn decode_gray(bytes: &[u8]) -> Result<(usize, usize, Vec<f64>, f64), ImageError> {
    let (f, w, h) = probe(bytes)?;
    let mut full = 1.0;
    let top_first: Vec<f64> = match f {
        Format::Hdr => hdr::decode(bytes, MAX_PIXELS)?
            .rgb
            .chunks(3)
            .map(|p| f64::from(p[0]))
            .collect(),
        Format::Exr => exr_single_channel(bytes)?
            .into_iter()
            .map(f64::from)
            .collect(),
        _ => {
            let img = reader(bytes, f)
                .decode()
                .map_err(codec("unreadable height map"))?;
            match img.color() {
                image::ColorType::L8
                | image::ColorType::La8
                | image::ColorType::Rgb8
                | image::ColorType::Rgba8 => {
                    full = 255.0;
                    img.into_luma8()
                        .into_raw()
                        .into_iter()
                        .map(f64::from)
                        .collect()
                }
                image::ColorType::L16
                | image::ColorType::La16
                | image::ColorType::Rgb16
                | image::ColorType::Rgba16 => {
                    full = 65535.0;
                    img.into_luma16()
                        .into_raw()
                        .into_iter()
                        .map(f64::from)
                        .collect()
                }
                _ => img
                    .into_rgb32f()
                    .into_raw()
                    .chunks(3)
                    .map(|p| f64::from(p[0]))
                    .collect(),
            }
        }
    };
    if top_first.iter().any(|v| !v.is_finite()) {
        return Err(ImageError::content("height map holds non-finite values"));
    }
    Ok((w, h, flip_rows(&top_first, w, h), full))
}

/// Encodes an image given in texel order (linear RGB) to `format`: JPEG (quality 95) and PNG as
/// 8-bit sRGB, EXR as 32-bit float, HDR as RGBE.
pub fn encode(format: Format, img: &Image) -> Result<Vec<u8>, ImageError> {
    let (w, h) = (img.width, img.height);
    let top = flip_rows(&img.rgb, w * 3, h);
    let mut out = Vec::new();
    match format {
        Format::Hdr => return Ok(hdr::encode(w, h, &top)),
        Format::Png | Format::Jpeg => {
            let bytes: Vec<u8> = top
                .iter()
                .map(|&v| fbtf::colour::linear_f32_to_srgb8(v))
                .collect();
            let buf = image::RgbImage::from_raw(w as u32, h as u32, bytes)
                .ok_or_else(|| ImageError::content("bad image size"))?;
            if format == Format::Png {
                buf.write_to(&mut Cursor::new(&mut out), ImageFormat::Png)
                    .map_err(codec("encoding PNG"))?;
            } else {
                let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95);
                buf.write_with_encoder(enc)
                    .map_err(codec("encoding JPEG"))?;
            }
        }
        Format::Exr => {
            let buf = image::Rgb32FImage::from_raw(w as u32, h as u32, top)
                .ok_or_else(|| ImageError::content("bad image size"))?;
            buf.write_to(&mut Cursor::new(&mut out), ImageFormat::OpenExr)
                .map_err(codec("encoding EXR"))?;
        }
    }
    Ok(out)
}

/// Encodes an 8-bit grey image given in texel order as PNG.
pub fn encode_gray_png(w: usize, h: usize, texel_order: &[u8]) -> Result<Vec<u8>, ImageError> {
    let top = flip_rows(texel_order, w, h);
    let buf = image::GrayImage::from_raw(w as u32, h as u32, top)
        .ok_or_else(|| ImageError::content("bad image size"))?;
    let mut out = Vec::new();
    buf.write_to(&mut Cursor::new(&mut out), ImageFormat::Png)
        .map_err(codec("encoding PNG"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_codes_round_trip() {
        let t = fbtf::colour::srgb8_table();
        for (k, v) in t.iter().enumerate() {
            assert_eq!(fbtf::colour::linear_f32_to_srgb8(*v), k as u8);
            let h = half::f16::from_f32(*v).to_f32();
            assert_eq!(
                fbtf::colour::linear_f32_to_srgb8(h),
                k as u8,
                "through f16, code {k}"
            );
        }
    }

    #[test]
    fn png_exr_hdr_round_trip_in_texel_order() {
        let (w, h) = (5, 3);
        let t = fbtf::colour::srgb8_table();
        let rgb: Vec<f32> = (0..w * h * 3).map(|k| t[(k * 17) % 256]).collect();
        let img = Image {
            width: w,
            height: h,
            rgb,
        };
        for f in [Format::Png, Format::Exr, Format::Hdr] {
            let bytes = encode(f, &img).unwrap();
            let (g, back) = decode(&bytes).unwrap();
            assert_eq!(g, f);
            assert_eq!((back.width, back.height), (w, h));
            for (pa, pb) in img.rgb.chunks(3).zip(back.rgb.chunks(3)) {
                // RGBE shares one exponent per pixel: 8 bits relative to the largest channel.
                let m = pa.iter().copied().fold(0f32, f32::max);
                let tol = if f == Format::Hdr {
                    m / 128.0 + 1e-6
                } else {
                    1e-6
                };
                for (a, b) in pa.iter().zip(pb) {
                    assert!((a - b).abs() <= tol, "{f:?}: {a} vs {b}");
                }
            }
        }
        // Texel row 0 is the file's bottom row.
        let png = encode(Format::Png, &img).unwrap();
        let raw = image::load_from_memory(&png).unwrap().into_rgb8();
        assert_eq!(
            raw.get_pixel(0, (h - 1) as u32).0[0],
            fbtf::colour::linear_f32_to_srgb8(img.rgb[0])
        );
    }

    /// A one-channel float EXR written the way `fbtf synth` writes `height.exr`: channel `name`,
    /// top row first, value `f(x, row)`.
    fn one_channel_exr(
        name: &str,
        w: usize,
        h: usize,
        f: impl Fn(usize, usize) -> f32 + Sync,
    ) -> Vec<u8> {
        use exr::prelude::*;
        let channel = SpecificChannels::build()
            .with_channel(name)
            .with_pixel_fn(|p: Vec2<usize>| (f(p.x(), p.y()),));
        let mut out = Cursor::new(Vec::new());
        Image::from_channels((w, h), channel)
            .write()
            .to_buffered(&mut out)
            .unwrap();
        out.into_inner()
    }

    #[test]
    fn single_channel_exr_height_maps_and_images() {
        let (w, h) = (5, 3);
        let f = |x: usize, r: usize| 0.01 * x as f32 + 0.1 * r as f32;
        for name in ["Y", "Z", "height"] {
            let bytes = one_channel_exr(name, w, h, f);
            assert_eq!(probe(&bytes).unwrap(), (Format::Exr, w, h));
            let (gw, gh, v, full) = decode_gray(&bytes).unwrap();
            assert_eq!((gw, gh, full), (w, h, 1.0));
            // texel order: texel row j is file row h - 1 - j
            for j in 0..h {
                for i in 0..w {
                    assert_eq!(
                        v[j * w + i],
                        f64::from(f(i, h - 1 - j)),
                        "{name} ({i}, {j})"
                    );
                }
            }
            // as a BTF image: grey expanded to RGB
            let (fmt, img) = decode(&bytes).unwrap();
            assert_eq!((fmt, img.width, img.height), (Format::Exr, w, h));
            assert_eq!(&img.rgb[..3], &[f(0, h - 1); 3]);
        }
        // RGB EXRs still read as height maps (their R channel)
        let img = Image {
            width: 2,
            height: 1,
            rgb: vec![0.25, 0.5, 0.75, 0.125, 0.0, 1.0],
        };
        let bytes = encode(Format::Exr, &img).unwrap();
        assert_eq!(decode_gray(&bytes).unwrap().2, vec![0.25, 0.125]);
    }

    #[test]
    fn xyz_exr_reads_as_linear_srgb() {
        use exr::prelude::*;
        // D65 white, sRGB red, a dark grey, and a colour outside the sRGB gamut
        let px: [(f32, f32, f32); 4] = [
            (0.950_47, 1.0, 1.088_83),
            (0.412_456_4, 0.212_672_9, 0.019_333_9),
            (0.019, 0.02, 0.0218),
            (0.2, 0.5, 0.05),
        ];
        let channels = SpecificChannels::build()
            .with_channel("X")
            .with_channel("Y")
            .with_channel("Z")
            .with_pixel_fn(|p: Vec2<usize>| px[p.x()]);
        let mut out = Cursor::new(Vec::new());
        exr::prelude::Image::from_channels((4, 1), channels)
            .write()
            .to_buffered(&mut out)
            .unwrap();
        let bytes = out.into_inner();
        let (f, img) = decode(&bytes).unwrap();
        assert_eq!((f, img.width, img.height), (Format::Exr, 4, 1));
        let want = [[1.0, 1.0, 1.0], [1.0, 0.0, 0.0], [0.02, 0.02, 0.02]];
        for (k, w) in want.iter().enumerate() {
            for (c, want) in w.iter().enumerate() {
                let got = img.rgb[3 * k + c];
                assert!((got - want).abs() < 1e-4, "pixel {k} channel {c}: {got}");
            }
        }
        // out of gamut: negative red kept for float outputs
        assert!(img.rgb[9] < 0.0, "{:?}", &img.rgb[9..]);
        // as a height map the luminance Y is read
        assert_eq!(decode_gray(&bytes).unwrap().2[0], 1.0);
    }

    #[test]
    fn refuses_non_images_and_huge_headers() {
        assert!(decode(b"hello").is_err());
        assert!(decode(&[0xff, 0xd8, 0xff, 0, 1, 2]).is_err());
        assert!(probe(b"#?RADIANCE\n\n-Y 9000 +X 9000\n").is_err());
    }

    #[cfg(feature = "turbojpeg")]
    #[test]
    fn libjpeg_turbo_decodes_what_zune_jpeg_decodes_within_3_levels() {
        // a colourful 48 × 40 JPEG (quality 95, 4:4:4 as the `image` crate writes)
        let (w, h) = (48usize, 40usize);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|p| {
                let (x, y) = (p % w, p / w);
                [(x * 5) as u8, (y * 6) as u8, ((x * y) % 256) as u8]
            })
            .collect();
        let mut jpg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 95)
            .encode(&rgb, w as u32, h as u32, image::ExtendedColorType::Rgb8)
            .unwrap();
        let turbo = turbo_rgb8(&jpg, w, h).expect("libjpeg-turbo decodes it");
        let zune = zune_rgb8(&jpg, w, h).unwrap();
        let diff = turbo
            .iter()
            .zip(&zune)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(diff <= 3, "largest difference {diff} levels");
        assert_eq!(decode_jpeg_rgb8(&jpg, w, h).unwrap(), turbo);
        // a size that disagrees with the header: libjpeg-turbo declines, zune-jpeg names it
        assert!(turbo_rgb8(&jpg, w + 1, h).is_none());
        assert!(decode_jpeg_rgb8(&jpg, w + 1, h).is_err());
    }
}
