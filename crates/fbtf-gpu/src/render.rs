//! The renderer: a plane (the rectified tile, repeated) or a sphere lit by one directional light,
//! shaded either by Phong on the quantized normal and albedo or by full BTF sampling; on the GPU
//! or through the CPU reference, pixel for pixel the same computation.

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use crate::gpu::{GpuContext, GpuMaterial, Kernel};
use fbtf::Direction;

use crate::material::Material;
use crate::{Error, cpu};

/// What is rendered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// The reference plane seen through the VDIM of one view, `tiles` tiles across the image,
    /// `x` to the right and `y` up (image top row = largest `y`, spec §2.3).
    Plane,
    /// A unit sphere seen orthographically from the view direction, the pole along `+z`,
    /// `tiles` tiles around the equator.
    Sphere,
}

/// How a pixel is shaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Phong on the quantized normal and albedo (the thesis's test renderer).
    Phong,
    /// The measured BTF: 3 neighbour views × 3 neighbour lights.
    Btf,
}

/// A frame to render.
#[derive(Clone, Copy, Debug)]
pub struct RenderParams {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Shape.
    pub shape: Shape,
    /// Shading.
    pub mode: Mode,
    /// View direction (towards the viewer).
    pub view: Direction,
    /// Light direction (towards the light).
    pub light: Direction,
    /// Tile repetitions across the image (plane) or around the equator (sphere).
    pub tiles: f32,
}

fn dir(d: Direction) -> [f32; 3] {
    d.to_vector().map(|x| x as f32)
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Camera direction, light, and the image-plane axes of the sphere camera.
struct Camera {
    cam: [f32; 3],
    light: [f32; 3],
    right: [f32; 3],
    up: [f32; 3],
}

fn camera(p: &RenderParams) -> Camera {
    let cam = dir(p.view);
    let light = dir(p.light);
    let r = cross([0.0, 0.0, 1.0], cam);
    let len = dot(r, r).sqrt();
    let right = if len < 1e-6 {
        [1.0, 0.0, 0.0]
    } else {
        r.map(|x| x / len)
    };
    let up = cross(cam, right);
    Camera {
        cam,
        light,
        right,
        up,
    }
}

fn to_srgb8(x: f32) -> u32 {
    u32::from(fbtf::colour::linear_f32_to_srgb8(x))
}

/// Background colour of the sphere renders (RGBA8, as a little-endian word).
pub const BACKGROUND: u32 = 0xFF1E_1E1E;

fn check(p: &RenderParams) -> Result<(), Error> {
    if p.width == 0 || p.height == 0 || p.width > 16384 || p.height > 16384 {
        return Err(Error::Material(format!(
            "image size {}x{} outside 1..=16384",
            p.width, p.height
        )));
    }
    if !(p.tiles.is_finite() && p.tiles > 0.0) {
        return Err(Error::Material("tiles must be positive".into()));
    }
    Ok(())
}

/// One pixel through the CPU reference, RGBA8 as a little-endian word.
fn pixel(m: &Material, p: &RenderParams, c: &Camera, gx: u32, gy: u32) -> u32 {
    let px = gx as f32 + 0.5;
    let py = gy as f32 + 0.5;
    let (x, y, vd, ld) = match p.shape {
        Shape::Plane => (
            px / p.width as f32 * p.tiles,
            (p.height as f32 - py) / p.width as f32 * p.tiles,
            c.cam,
            c.light,
        ),
        Shape::Sphere => {
            let half = 0.5 * p.width.min(p.height) as f32;
            let sx = (px - 0.5 * p.width as f32) / half * 1.05;
            let sy = (0.5 * p.height as f32 - py) / half * 1.05;
            let r2 = sx * sx + sy * sy;
            if r2 >= 1.0 {
                return BACKGROUND;
            }
            let z = (1.0 - r2).sqrt();
            let n = [0, 1, 2].map(|k| sx * c.right[k] + sy * c.up[k] + z * c.cam[k]);
            let lam = n[1].atan2(n[0]);
            let vth = n[2].clamp(-1.0, 1.0).acos();
            let x = lam / (2.0 * std::f32::consts::PI) * p.tiles;
            let y = (1.0 - vth / std::f32::consts::PI) * p.tiles * 0.5;
            let tg = [-lam.sin(), lam.cos(), 0.0];
            let bt = cross(n, tg);
            (
                x,
                y,
                [dot(c.cam, tg), dot(c.cam, bt), dot(c.cam, n)],
                [dot(c.light, tg), dot(c.light, bt), dot(c.light, n)],
            )
        }
    };
    let col = match p.mode {
        Mode::Phong => cpu::phong(m, x, y, vd, ld),
        Mode::Btf if ld[2] > 0.0 => cpu::btf_sample(m, x, y, vd, ld),
        Mode::Btf => [0.0; 3],
    };
    to_srgb8(col[0]) | to_srgb8(col[1]) << 8 | to_srgb8(col[2]) << 16 | 0xFF00_0000
}

/// Renders through the CPU reference (in parallel over rows): `width × height` RGBA8 words,
/// top row first.
pub fn render_cpu(m: &Material, p: &RenderParams) -> Result<Vec<u32>, Error> {
    check(p)?;
    let c = camera(p);
    let w = p.width as usize;
    let mut out = vec![0u32; w * p.height as usize];
    out.par_chunks_mut(w).enumerate().for_each(|(gy, row)| {
        for (gx, o) in row.iter_mut().enumerate() {
            *o = pixel(m, p, &c, gx as u32, gy as u32);
        }
    });
    Ok(out)
}

impl GpuContext {
    /// Renders on the device: `width × height` RGBA8 words, top row first.
    pub fn render(&self, g: &GpuMaterial, p: &RenderParams) -> Result<Vec<u32>, Error> {
        check(p)?;
        let c = camera(p);
        let v4 = |a: [f32; 3]| [a[0], a[1], a[2], 0.0];
        let params = crate::gpu::Params {
            out_w: p.width,
            out_h: p.height,
            shape: match p.shape {
                Shape::Plane => 0,
                Shape::Sphere => 1,
            },
            mode: match p.mode {
                Mode::Phong => 0,
                Mode::Btf => 1,
            },
            tiles: p.tiles,
            cam: v4(c.cam),
            light_dir: v4(c.light),
            right: v4(c.right),
            up: v4(c.up),
            ..GpuContext::base(g)
        };
        let n = (p.width * p.height) as usize;
        self.dispatch(
            g,
            Kernel::Render,
            &params,
            &[0],
            n,
            (p.width.div_ceil(8), p.height.div_ceil(8)),
        )
    }
}

/// Writes RGBA8 words (top row first) as an RGB PNG, atomically: a temporary file in the same
/// folder, renamed over `path` once complete.
pub fn write_png(path: &Path, width: u32, height: u32, pixels: &[u32]) -> Result<(), Error> {
    if pixels.len() != (width * height) as usize {
        return Err(Error::Material(
            "pixel count does not match the size".into(),
        ));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out.png".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| -> Result<(), Error> {
        let file = std::fs::File::create(&tmp)?;
        let mut bw = std::io::BufWriter::new(file);
        {
            let mut enc = png::Encoder::new(&mut bw, width, height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
            let mut wr = enc.write_header().map_err(|e| Error::Png(e.to_string()))?;
            let mut data = Vec::with_capacity(pixels.len() * 3);
            for &px in pixels {
                data.extend_from_slice(&px.to_le_bytes()[..3]);
            }
            wr.write_image_data(&data)
                .map_err(|e| Error::Png(e.to_string()))?;
            wr.finish().map_err(|e| Error::Png(e.to_string()))?;
        }
        bw.flush()?;
        bw.get_ref().sync_all()?;
        Ok(())
    })();
    match result {
        Ok(()) => {
            std::fs::rename(&tmp, path)?;
            Ok(())
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Reads an 8-bit RGB or RGBA PNG (as [`write_png`] writes them) into RGBA8 words, top row
/// first: `(width, height, pixels)`.
pub fn read_png(path: &Path) -> Result<(u32, u32, Vec<u32>), Error> {
    let file = std::io::BufReader::new(std::fs::File::open(path)?);
    let mut r = png::Decoder::new(file)
        .read_info()
        .map_err(|e| Error::Png(e.to_string()))?;
    let size = r
        .output_buffer_size()
        .ok_or_else(|| Error::Png("image too large".into()))?;
    let mut buf = vec![0; size];
    let info = r
        .next_frame(&mut buf)
        .map_err(|e| Error::Png(e.to_string()))?;
    let step = match (info.color_type, info.bit_depth) {
        (png::ColorType::Rgb, png::BitDepth::Eight) => 3,
        (png::ColorType::Rgba, png::BitDepth::Eight) => 4,
        other => return Err(Error::Png(format!("unsupported PNG layout {other:?}"))),
    };
    let px = buf[..info.buffer_size()]
        .chunks_exact(step)
        .map(|c| u32::from(c[0]) | u32::from(c[1]) << 8 | u32::from(c[2]) << 16 | 0xFF00_0000)
        .collect();
    Ok((info.width, info.height, px))
}
