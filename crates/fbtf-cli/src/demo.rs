//! `fbtf demo`: the whole pipeline on a small synthetic material made on the spot, no input.
//!
//! It synthesizes a knit (`tricot`, see `fbtf synth`) on the 81 × 81 Bonn directions: the classic
//! BTF rendered from the reference plane and its ground-truth Flat-BTF with masks, VDIM and
//! mesostructure, written to one `.fbtf`. It then reads the file back (checksums), validates it,
//! rebuilds every classic image from the Flat-BTF through the VDIM (spec 9.3, thesis eq. 5.1) and
//! compares it with the rendered one, and writes a preview PNG a person can look at.

use std::path::{Path, PathBuf};
use std::time::Instant;

use fbtf::Reader;
use fbtf_synth::{
    Direction, ImageFormat, Material, MaterialKind, SynthOptions, ubo_name, write_material,
};

use crate::CliResult;

/// Arguments of `fbtf demo`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  fbtf demo\n  fbtf demo --size 64 /tmp/demo")]
pub struct Args {
    /// Output folder (created): classic/, demo.fbtf, preview.png, height map, README.txt.
    #[arg(default_value = "demo-out")]
    out: PathBuf,
    /// Reference and flat resolution of the demo material (texels per side, 8 to 128).
    #[arg(long, default_value_t = 40)]
    size: usize,
}

/// The view and light of the preview: an oblique view, where parallax and masking show.
const PREVIEW_VIEW: Direction = Direction {
    theta: 60.0,
    phi: 0.0,
};
const PREVIEW_LIGHT: Direction = Direction {
    theta: 45.0,
    phi: 120.0,
};

pub fn run(args: Args) -> CliResult {
    let n = args.size;
    if !(8..=128).contains(&n) {
        return Err("--size must be in 8..=128".into());
    }
    let started = Instant::now();
    let kind = MaterialKind::Tricot;
    let mut opts = SynthOptions::new(n);
    opts.push_pull = true;
    opts.file_stem = Some("demo".into());
    let (nv, nl) = (opts.views.len(), opts.lights.len());
    outln!(
        "fbtf demo: a synthetic {kind} ({}) at {n}x{n} texels, {nv} views x {nl} lights",
        kind.description()
    );

    // 1. synthesize and write
    let material = Material::new(kind, opts.relief(), opts.seed);
    let command = format!("fbtf demo --size {n}");
    let report = write_material(
        &material,
        &opts,
        ImageFormat::Png,
        &args.out,
        &command,
        &|_, _, _| {},
    )
    .map_err(|e| e.to_string())?;
    let path = report.fbtf.clone();
    let bytes = std::fs::metadata(&path)?.len();
    outln!(
        "  1. synthesized in {:.1} s: {} classic images rendered from the reference plane, and the \
         ground truth (Flat-BTF, masks, VDIM, mesostructure) in {} ({:.1} MiB)",
        started.elapsed().as_secs_f64(),
        report.images,
        path.display(),
        bytes as f64 / (1024.0 * 1024.0)
    );

    // 2. read back
    let t = Instant::now();
    let r = Reader::open(&path)?;
    r.verify_data()?;
    let valid = fbtf_validate::validate_path(
        &path,
        &fbtf_validate::Options {
            deep: true,
            ..Default::default()
        },
    )?;
    if !valid.valid {
        return Err(format!("the written file does not validate:\n{}", valid.to_text()).into());
    }
    let mut codes: Vec<(String, usize)> = Vec::new();
    for f in &valid.findings {
        match codes.iter_mut().find(|c| c.0 == f.code) {
            Some(c) => c.1 += 1,
            None => codes.push((f.code.to_string(), 1)),
        }
    }
    let codes: Vec<String> = codes.iter().map(|(c, k)| format!("{c} x{k}")).collect();
    outln!(
        "  2. read it back: every checksum verified; validation: valid ({} warnings, {} infos{}) in {:.1} s",
        valid.counts.warning,
        valid.counts.info,
        if codes.is_empty() {
            String::new()
        } else {
            format!(": {}; 'fbtf validate' explains them", codes.join(", "))
        },
        t.elapsed().as_secs_f64()
    );

    // 3. rebuild the classic images through the VDIM
    let t = Instant::now();
    let rendered = fbtf_analyze::source::Classic::open(&report.classic_dir)?;
    let rebuilt = fbtf_analyze::source::Classic::open(&path)?;
    let check = fbtf_analyze::reconstruction::reconstruction(&rendered, &rebuilt, &|_, _| {})?;
    outln!(
        "  3. rebuilt all {} classic images from the Flat-BTF through the VDIM \
         (BTF(v,l,x) = FlatBTF(v,l,VDIM_v(x)), bilinear) in {:.1} s:",
        nv * nl,
        t.elapsed().as_secs_f64()
    );
    outln!(
        "     rendered vs rebuilt: mean ΔE76 = {:.3}, 95th percentile {:.3} \
         ('fbtf analyze reconstruction'); mean per view elevation:",
        check.samples.mean,
        check.samples.p95
    );
    let rings: Vec<String> = check
        .per_theta
        .iter()
        .map(|(th, e)| format!("{th:.0}° {e:.3}"))
        .collect();
    outln!("     {}", rings.join("  "));
    outln!(
        "     masked (hidden from the view) flat texels: {:.1}% over all views, {:.1}% at 75°",
        100.0 * report.masked_fraction,
        100.0 * masked_fraction_at(&r, &opts, 75.0)?
    );

    // 4. preview
    let preview = args.out.join("preview.png");
    write_preview(&r, &opts, &report.classic_dir, &preview)?;
    outln!(
        "  4. preview {}: view θ {:.0}° φ {:.0}°, light θ {:.0}° φ {:.0}°, left to right: \
         the rendered classic image, the one rebuilt from the Flat-BTF, |difference| x4, the \
         Flat-BTF image (magenta: hidden from this view)",
        preview.display(),
        PREVIEW_VIEW.theta,
        PREVIEW_VIEW.phi,
        PREVIEW_LIGHT.theta,
        PREVIEW_LIGHT.phi
    );
    outln!("outputs in {}:", args.out.display());
    outln!(
        "  {:<16}{} classic images, UBO2003 names ('tl045 pl120 tv060 pv000.png')",
        "classic/",
        report.images
    );
    outln!(
        "  {:<16}the Flat-BTF ground truth ('fbtf info' below)",
        file_name(&path)
    );
    outln!("  {:<16}what you see above, side by side", "preview.png");
    if !report.height_files.is_empty() {
        let names: Vec<String> = report.height_files.iter().map(|p| file_name(p)).collect();
        outln!("  {:<16}the height map ({})", "height.*", names.join(", "));
    }
    outln!("  {:<16}what is where", "README.txt");
    outln!("done in {:.1} s\n", started.elapsed().as_secs_f64());
    crate::info::run_one(&path)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The classic image of one view rebuilt from the Flat-BTF (eq. 5.1): `[H, W, 3]` 8-bit sRGB,
/// row `j = 0` first.
fn rebuild(
    r: &Reader,
    view: &fbtf::rebuild::ClassicView,
    v: usize,
    light: usize,
) -> Result<Vec<u8>, fbtf::Error> {
    let flat = r.read_image_linear(v as u64, light as u64, 0)?;
    Ok(view
        .rebuild(&flat)
        .into_iter()
        .map(|x| fbtf::colour::linear_to_srgb8(f64::from(x)))
        .collect())
}

/// A classic image as `[H, W, 3]` 8-bit sRGB with row `j = 0` first, read by
/// [`fbtf_classic::read_image`] (linear, texel order) and encoded back to the file's 8-bit codes
/// (exact: every code's linear value encodes to that code).
fn read_classic(
    dir: &Path,
    light: Direction,
    view: Direction,
) -> Result<Vec<u8>, fbtf_classic::Error> {
    let img = fbtf_classic::read_image(&dir.join(ubo_name(light, view, "png")))?;
    Ok(img
        .rgb
        .iter()
        .map(|&x| fbtf::colour::linear_f32_to_srgb8(x))
        .collect())
}

/// Fraction of flat texels hidden (mask 0) from the views at elevation `theta`.
fn masked_fraction_at(r: &Reader, opts: &SynthOptions, theta: f64) -> Result<f64, fbtf::Error> {
    let (mut hidden, mut texels) = (0usize, 0usize);
    for (v, view) in opts.views.iter().enumerate() {
        if view.theta == theta {
            let mask = r.read_mask(v as u64, 0)?;
            hidden += mask.iter().filter(|&&m| m == 0).count();
            texels += mask.len();
        }
    }
    Ok(hidden as f64 / texels.max(1) as f64)
}

/// Four panels side by side, each scaled up: rendered, rebuilt, |difference| ×4, the flat image
/// with hidden texels in magenta. Every panel shows row `j = H−1` at the top.
fn write_preview(
    r: &Reader,
    opts: &SynthOptions,
    classic: &Path,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let n = opts.size;
    let find = |dirs: &[Direction], d: Direction| {
        dirs.iter()
            .position(|x| x.theta == d.theta && x.phi == d.phi)
            .ok_or("the preview direction is not in the direction set")
    };
    let (v, l) = (
        find(&opts.views, PREVIEW_VIEW)?,
        find(&opts.lights, PREVIEW_LIGHT)?,
    );
    let rendered = read_classic(classic, PREVIEW_LIGHT, PREVIEW_VIEW)?;
    let rebuilt = rebuild(r, &r.classic_view(v as u64, 0)?, v, l)?;
    let diff: Vec<u8> = rendered
        .iter()
        .zip(&rebuilt)
        .map(|(a, b)| a.abs_diff(*b).saturating_mul(4))
        .collect();
    let mask = r.read_mask(v as u64, 0)?;
    let mut flat = r.read_image(v as u64, l as u64, 0)?;
    for (k, m) in mask.iter().enumerate() {
        if *m == 0 {
            flat[k * 3..k * 3 + 3].copy_from_slice(&[255, 0, 255]);
        }
    }
    let scale = (256 / n).clamp(1, 8);
    let gap = 6;
    let side = n * scale;
    let panels = [&rendered, &rebuilt, &diff, &flat];
    let width = panels.len() * side + (panels.len() + 1) * gap;
    let height = side + 2 * gap;
    let mut img = image::RgbImage::from_pixel(width as u32, height as u32, image::Rgb([32; 3]));
    for (p, data) in panels.iter().enumerate() {
        let x0 = gap + p * (side + gap);
        for y in 0..side {
            let j = n - 1 - y / scale;
            for x in 0..side {
                let o = (j * n + x / scale) * 3;
                img.put_pixel(
                    (x0 + x) as u32,
                    (gap + y) as u32,
                    image::Rgb([data[o], data[o + 1], data[o + 2]]),
                );
            }
        }
    }
    img.save_with_format(path, image::ImageFormat::Png)?;
    Ok(())
}
