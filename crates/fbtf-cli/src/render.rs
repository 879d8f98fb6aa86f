//! `fbtf render`: draw a Flat-BTF on a plane or a sphere with its parallax, on the GPU (wgpu) or
//! through the CPU reference, and write a PNG.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use fbtf_gpu::{AppearanceSource, GpuContext, LoadOptions, Material, Mode, RenderParams, Shape};

use crate::CliResult;

/// Arguments of `fbtf render`.
#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  fbtf render demo-out/demo.fbtf -o plane.png --view 45,30 --light 30,200\n  \
fbtf render demo-out/demo.fbtf -o sphere.png --shape sphere --size 800x800\n  \
fbtf render demo-out/demo.fbtf -o phong.png --mode phong\n  \
fbtf render demo-out/demo.fbtf -o cpu.png --cpu\n\n\
Btf mode (the default) shows the measured appearance: it blends the 3 nearest views x 3 nearest \
lights, each view through its VDIM; a compressed file (spec 9.11) is sampled from its factors, \
all views loaded. Phong mode shades the quantized normal and albedo of `appearance_q`; a file \
without that layer gets normals and albedo estimated from the reflectance of its most vertical \
view (said on stderr)."
)]
pub struct Args {
    /// The .fbtf file.
    file: PathBuf,
    /// Output PNG (written atomically).
    #[arg(short, long)]
    output: PathBuf,
    /// View direction θ,φ in degrees (towards the viewer).
    #[arg(long, default_value = "30,0", value_parser = parse_dir, allow_hyphen_values = true)]
    view: fbtf::Direction,
    /// Light direction θ,φ in degrees (towards the light).
    #[arg(long, default_value = "30,120", value_parser = parse_dir, allow_hyphen_values = true)]
    light: fbtf::Direction,
    /// Shape: the rectified plane or a sphere.
    #[arg(long, value_enum, default_value_t = ShapeArg::Plane)]
    shape: ShapeArg,
    /// Image size WxH.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    size: (u32, u32),
    /// Shading: full BTF sampling (the measured appearance), or Phong on the quantized normal +
    /// albedo.
    #[arg(long, value_enum, default_value_t = ModeArg::Btf)]
    mode: ModeArg,
    /// Tiles across the image (plane) or around the equator (sphere).
    #[arg(long, default_value_t = 2.0)]
    tiles: f32,
    /// Resolution level to load (default: the finest that fits the device).
    #[arg(long)]
    level: Option<u64>,
    /// Render through the CPU reference instead of the GPU.
    #[arg(long)]
    cpu: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ShapeArg {
    Plane,
    Sphere,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    Phong,
    Btf,
}

fn parse_dir(s: &str) -> Result<fbtf::Direction, String> {
    let (t, p) = s
        .split_once(',')
        .ok_or_else(|| format!("expected θ,φ in degrees, got {s:?}"))?;
    let t: f64 = t.trim().parse().map_err(|_| format!("bad θ in {s:?}"))?;
    let p: f64 = p.trim().parse().map_err(|_| format!("bad φ in {s:?}"))?;
    if !(0.0..=90.0).contains(&t) || !p.is_finite() {
        return Err(format!("θ must be in [0, 90] and φ finite, got {s:?}"));
    }
    Ok(fbtf::Direction::new(t, p))
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, got {s:?}"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("bad width in {s:?}"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("bad height in {s:?}"))?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("size must be within 1..=16384 per side, got {s:?}"));
    }
    Ok((w, h))
}

pub fn run(a: Args) -> CliResult {
    let started = Instant::now();
    let reader = fbtf::Reader::open(&a.file)?;
    let gpu = if a.cpu {
        None
    } else {
        Some(GpuContext::new().map_err(|e| format!("{e} (use --cpu to render without a GPU)"))?)
    };
    let opts = LoadOptions {
        level: a.level,
        views: None,
        max_bytes: gpu.as_ref().map(GpuContext::max_binding_bytes),
    };
    let mut m = Material::load(&reader, &opts)?;
    // The VDIM grid (spec §9.4) is optional: where its packed buffer exceeds the device's
    // limit, the views' own VDIMs are blended instead.
    if let (Some(g), Some(gpu)) = (&m.vdim_grid, &gpu) {
        let need = (m.width as u64)
            .saturating_mul(m.height as u64)
            .saturating_mul(g.n_theta as u64)
            .saturating_mul(g.n_phi as u64 + 1)
            .saturating_mul(16);
        if need > gpu.max_binding_bytes() {
            eprintln!(
                "note: vdim_grid ({:.0} MiB packed) exceeds the device's buffer limit ({:.0} MiB): \
                 the loaded views' VDIMs are blended instead",
                need as f64 / 1048576.0,
                gpu.max_binding_bytes() as f64 / 1048576.0
            );
            m.vdim_grid = None;
        }
    }
    let total_views = reader.meta().views.len();
    if m.views.len() < total_views {
        eprintln!(
            "note: {} of {} views loaded to fit the device's buffer limit",
            m.views.len(),
            total_views
        );
    }
    let mode = match a.mode {
        ModeArg::Phong => Mode::Phong,
        ModeArg::Btf => Mode::Btf,
    };
    if mode == Mode::Phong && m.appearance_source == AppearanceSource::Derived {
        eprintln!(
            "note: no appearance_q layer; Phong uses normals and albedo estimated from the reflectance of the most vertical view"
        );
    }
    let p = RenderParams {
        width: a.size.0,
        height: a.size.1,
        shape: match a.shape {
            ShapeArg::Plane => Shape::Plane,
            ShapeArg::Sphere => Shape::Sphere,
        },
        mode,
        view: a.view,
        light: a.light,
        tiles: a.tiles,
    };
    let t0 = Instant::now();
    let (pixels, device) = match &gpu {
        Some(g) => {
            let gm = g.upload(&m)?;
            (g.render(&gm, &p)?, g.describe())
        }
        None => (fbtf_gpu::render_cpu(&m, &p)?, "CPU reference".to_string()),
    };
    let frame = t0.elapsed();
    fbtf_gpu::write_png(&a.output, p.width, p.height, &pixels)?;
    outln!(
        "{}: {}x{} level {} ({} views x {} lights) on {} in {:.1} ms (total {:.1} ms)",
        a.output.display(),
        p.width,
        p.height,
        m.level,
        m.views.len(),
        m.lights.len(),
        device,
        frame.as_secs_f64() * 1e3,
        started.elapsed().as_secs_f64() * 1e3
    );
    Ok(ExitCode::SUCCESS)
}
