//! `fbtf convert`: a classic BTF (folder, zip or manifest of images) to a Flat-BTF.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use fbtf::SampleEncoding;
use fbtf_convert::{ChosenMeso, ConvertOptions, Frame, Relief};

use crate::CliResult;

/// How to estimate the mesostructure from the BTF itself.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Estimate {
    /// Ambient-occlusion estimator of the zenith view (relative heights; needs --height-scale).
    Ao,
    /// Lambertian normals from the zenith view's lights, integrated by Frankot–Chellappa.
    Photometric,
    /// Recommended: the photometric shape, scaled and placed by the parallax between views
    /// (absolute heights; refuses --height-scale).
    Auto,
}

/// Output sample encoding.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Encoding {
    /// 8-bit sRGB.
    U8,
    /// Half-float linear.
    F16,
}

/// Arguments of `fbtf convert`.
#[derive(clap::Args)]
#[command(after_help = "Examples:\n  \
  fbtf convert UBO_CORDUROY256.zip -o corduroy.fbtf --estimate-height auto\n  \
  fbtf convert UBO_CORDUROY256.zip -o corduroy.fbtf --estimate-height ao --height-scale 0.05\n  \
  fbtf convert btf-folder/ -o out.fbtf --height height.png --height-scale 0.08 --json\n  \
  fbtf convert images.csv -o out.fbtf --mesh tile.obj --encoding f16 --levels 2\n  \
  fbtf convert btf-folder/ -o small.fbtf --height height.png --compress 32\n  \
  fbtf convert carpet05_W400xH400_L151xV151.btf -o carpet.fbtf --estimate-height ao --height-scale 0.05\n  \
  fbtf convert resampled_fmf12.btf -o out.fbtf --stored-height --height-scale 0.01\n\n\
A Bonn UBO2014 .btf file (DFMF, FMF, PVF, BDI) is decoded view by view (f16 output by default).\n\
Inputs: a folder or zip of images named by their angles (`tl015 pl060 tv030 pv090.jpg`, per-view\n\
folders, UTIA underscores, decimal angles, any case), or a manifest (.csv or .json:\n\
path,theta_l,phi_l,theta_v,phi_v). JPEG/PNG are read as sRGB, EXR/HDR as linear (EXR with X, Y, Z channels,\n\
as UTIA stores them, as CIE XYZ converted to linear sRGB).\n\
Without --height, --mesh or --estimate-height the relief is taken as flat (no parallax; a warning\n\
says so).\n\n\
Orientation (spec §2.7): data made elsewhere may store image rows from y = 0 at the top, or turn φ\n\
clockwise. With a relief, --orientation auto (the default) converts a few views and lights under\n\
each frame (spec, rows-flipped, phi-clockwise, rows-flipped-phi-clockwise) and keeps the one whose\n\
Flat-BTF is the most coherent across views; a flat sample or a symmetric relief is ambiguous and\n\
keeps spec. The choice and its margin are printed, in --json, and in the file's\n\
provenance.source_frame. With an estimated relief only the sense of φ can be told.\n\
  fbtf convert renders/ -o out.fbtf --height h.exr --orientation rows-flipped")]
pub struct Args {
    /// A .btf file, or a folder, .zip, or manifest (.csv/.json) of the classic BTF images.
    input: PathBuf,
    /// Output .fbtf file. Written to a temporary name and renamed when complete; the conversion
    /// keeps its first pass in an anonymous temporary file in the same folder, about the raw size
    /// of the output samples (1.3 GB for 256² × 81 × 81 in 8 bits).
    #[arg(short, long)]
    output: PathBuf,
    /// Height map (8/16-bit PNG, or EXR: its only channel, else Y, else R; pixels at texel
    /// centres, top row first).
    #[arg(long, conflicts_with_all = ["mesh", "estimate_height"])]
    height: Option<PathBuf>,
    /// Height in tile widths of the map's full-scale value (255 or 65535; float maps default to
    /// 1, heights given in tile widths), or of the estimate's highest point; with
    /// --stored-height, tile widths per unit of the stored values (required).
    #[arg(long)]
    height_scale: Option<f64>,
    /// A .btf input of variant FMF12 (header version 2): take the relief from the height map
    /// stored in the file (f16 values, file row 0 at the top, as btflib's writer stores them;
    /// btflib gives them no unit, so --height-scale S is required: height in tile widths =
    /// value × S, e.g. S = ppmm / width for heights in millimetres). Refused by name for other
    /// inputs and for files that store no height map.
    #[arg(long, conflicts_with_all = ["height", "mesh", "estimate_height"])]
    stored_height: bool,
    /// Tile mesh as Wavefront OBJ (positions in tile widths; its UVs are the parameterization).
    #[arg(long, conflicts_with = "estimate_height")]
    mesh: Option<PathBuf>,
    /// Estimate the relief from the BTF.
    #[arg(long, value_enum)]
    estimate_height: Option<Estimate>,
    /// Sample encoding of the output (default: u8 for JPEG/PNG sources, f16 for EXR/HDR).
    #[arg(long, value_enum)]
    encoding: Option<Encoding>,
    /// Fill missing (view, light) images from the nearest light of the same view.
    #[arg(long)]
    allow_missing: bool,
    /// A .btf whose views have their own light sets: blend every view onto the largest set
    /// (barycentric over each view's lights) instead of refusing.
    #[arg(long)]
    resample_lights: bool,
    /// Extra resolution levels (1..=N, each half the size of the previous).
    #[arg(long, default_value_t = 0)]
    levels: u32,
    /// Rays per texel and axis for the VDIM (1: the pixel's centre; 2: 2×2, averaged).
    #[arg(long, default_value_t = 1)]
    rays: u32,
    /// Passes of back-projection after resampling: each pixel's difference from its rebuild
    /// (the bilinear lookup at its VDIM target) is spread back onto the flat texels it reads.
    /// A lower rebuild error, slightly less coherent across views; 0 turns it off. Default: 1,
    /// or 0 for a mesh that folds (has overhangs), where it costs more coherence at the
    /// overhangs' rims than it gains (docs/masks.md).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=8))]
    refine: Option<u32>,
    /// A flat texel counts as defined only where at least PIXELS classic pixels are resampled
    /// into it (each pixel's splat spread over its footprint): leaves out surface a view sees so
    /// obliquely that a texel holds a fraction of a pixel. 0 turns the test off. Default: 0, or
    /// 0.4 for a mesh that folds (docs/masks.md).
    #[arg(long, value_name = "PIXELS", value_parser = min_pixels)]
    min_pixels: Option<f32>,
    /// Resample a flat texel's values with one-texel tents where they gather at least this
    /// weight, instead of tents as wide as the VDIM's stretch (which texels are defined does not
    /// change): sharper, a lower rebuild error, slightly less coherent (docs/masks.md). 'off'
    /// for the wide tents only. Default: 0.25 for a heightfield relief, off for a mesh.
    #[arg(long, value_name = "WEIGHT|off")]
    sharp_weight: Option<String>,
    /// Resample a defined flat texel's values by the linear interpolant of the view's pixels
    /// (the reference pixel grid mapped into flat space by the VDIM, as triangles; the blend of
    /// the three pixels around the texel) where a triangle covers it; a triangle with an edge
    /// longer than FACTOR times the view's tent radius (1/cos θ, at most 4 texels), or turned
    /// over, spans an occlusion and is not used. Which texels are defined does not change.
    /// 'off' for the tents only (docs/masks.md).
    #[arg(long, value_name = "FACTOR|off", default_value = "1.5")]
    linear_edge: String,
    /// How far a pixel's splat may reach: its radius is the VDIM's local stretch, at most
    /// FACTOR times the view's 1/cos θ (itself at most 4 texels). Above 1, a wall tilted away
    /// from the view is defined where its pixels land (docs/masks.md).
    #[arg(long, value_name = "FACTOR", default_value_t = fbtf_convert::TENT_REACH,
          value_parser = tent_reach)]
    tent_reach: f64,
    /// Height (tile widths) of the plane the images are registered to: 0 is the sample's base
    /// (spec §2.2); e.g. the relief's top for data rectified at the surface.
    #[arg(long, default_value_t = 0.0)]
    reference_plane: f64,
    /// Material name (default: the input's name).
    #[arg(long)]
    name: Option<String>,
    /// Compress the output: its reflectance as N luminance components (chroma N/4, at least 2)
    /// of the factorized codec (spec §9.11, as 'fbtf compress --components N').
    #[arg(long, value_name = "N")]
    compress: Option<usize>,
    /// Print a machine-readable summary (stage timings, masked fraction per view) on stdout.
    #[arg(long)]
    json: bool,
    /// The frame the images and their angles are in (spec §2.7): auto finds it from the data
    /// with a relief given or estimated (spec's kept when ambiguous), or name it.
    #[arg(long, value_enum, default_value_t = Orientation::Auto)]
    orientation: Orientation,
}

/// `--orientation`: the source frames of spec §2.7, or `auto`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Orientation {
    /// Find it from the data: each frame's Flat-BTF of a few views and lights, the most
    /// coherent wins; the spec's frame when ambiguous or without a relief.
    Auto,
    /// Spec §2.3/§2.4: the top image row is y = 1, φ counter-clockwise seen from above.
    Spec,
    /// Image rows run the other way: the top row is y = 0.
    RowsFlipped,
    /// φ turns clockwise seen from above.
    PhiClockwise,
    /// Both.
    RowsFlippedPhiClockwise,
}

impl Orientation {
    fn frame(self) -> Option<Frame> {
        match self {
            Orientation::Auto => None,
            Orientation::Spec => Some(Frame::Spec),
            Orientation::RowsFlipped => Some(Frame::RowsFlipped),
            Orientation::PhiClockwise => Some(Frame::PhiClockwise),
            Orientation::RowsFlippedPhiClockwise => Some(Frame::RowsFlippedPhiClockwise),
        }
    }
}

/// The relief and the source frame (spec §2.7): forced, or found by
/// [`fbtf_analyze::orientation::detect`] among the frames that the relief can tell apart (all
/// four with a given height map or mesh; with an estimated relief only the sense of φ, as
/// flipped rows then flip the relief with them). Warnings go to stderr.
fn relief_and_frame(
    args: &Args,
    relief: &Relief,
    catalog: &fbtf_classic::Catalog,
    probe: &ConvertOptions,
) -> Result<(ChosenMeso, Frame, serde_json::Value), Box<dyn std::error::Error>> {
    if let Some(frame) = args.orientation.frame() {
        let chosen = relief.build_in(catalog, frame, args.reference_plane)?;
        let note = serde_json::json!({"chosen": frame, "method": "given"});
        return Ok((chosen, frame, note));
    }
    let frames: &[Frame] = match relief {
        Relief::Flat => {
            let note = serde_json::json!({
                "chosen": Frame::Spec,
                "method": "spec (no relief: the frame cannot be found)",
            });
            return Ok((relief.build(catalog)?, Frame::Spec, note));
        }
        Relief::HeightMap { .. } | Relief::Heights { .. } | Relief::Mesh(_) => &Frame::ALL,
        Relief::Estimate { .. } => &[Frame::Spec, Frame::PhiClockwise],
    };
    let mut built = Vec::with_capacity(frames.len());
    for &f in frames {
        match relief.build_in(catalog, f, args.reference_plane) {
            Ok(m) => built.push((f, m)),
            // The automatic estimate falls back to a flat relief rather than stopping.
            Err(e)
                if matches!(
                    relief,
                    Relief::Estimate {
                        method: fbtf_convert::Estimate::Auto,
                        ..
                    }
                ) =>
            {
                eprintln!(
                    "warning: the relief estimate failed ({e}): the relief is taken as flat and \
                     parallax is not removed"
                );
                let note = serde_json::json!({
                    "chosen": Frame::Spec,
                    "method": "spec (the relief estimate failed)",
                });
                let mut flat = Relief::Flat.build(catalog)?;
                flat.note = format!("flat (the auto estimate failed: {e})");
                return Ok((flat, Frame::Spec, note));
            }
            Err(e) => return Err(e.into()),
        }
    }
    let candidates: Vec<(Frame, &fbtf_convert::Meso)> =
        built.iter().map(|(f, m)| (*f, &m.meso)).collect();
    let det = fbtf_analyze::orientation::detect(catalog, &candidates, probe)?;
    if det.ambiguous {
        eprintln!("warning: {}", det.note);
    } else if !args.json {
        eprintln!("{}", det.note);
    }
    let frame = det.chosen;
    let note = serde_json::json!({"method": "detected", "detection": det, "chosen": frame});
    let chosen = built
        .into_iter()
        .find(|(f, _)| *f == frame)
        .map(|(_, m)| m)
        .ok_or("the spec's frame is always a candidate")?;
    Ok((chosen, frame, note))
}

/// `--stored-height`: the height map an FMF12 `.btf` input stores (docs/ubo2014.md §7.2).
fn stored_height(
    args: &Args,
    catalog: &fbtf_classic::Catalog,
) -> Result<Relief, Box<dyn std::error::Error>> {
    let relief = Relief::stored_in(
        &args.input,
        args.height_scale,
        "--stored-height",
        "--height-scale",
    )?;
    if let Relief::Heights { width, height, .. } = &relief
        && (*width, *height) != (catalog.width, catalog.height)
    {
        eprintln!(
            "warning: the stored height map is {width}×{height}, the images {}×{}",
            catalog.width, catalog.height
        );
    }
    Ok(relief)
}

pub fn run(args: Args) -> CliResult {
    let started = Instant::now();
    if args.stored_height && !fbtf_classic::ubo::is_btf_path(&args.input) {
        return Err(format!(
            "--stored-height: {} is not a .btf file (only UBO FMF12 .btf files store a height \
             map; give an image with --height)",
            args.input.display()
        )
        .into());
    }
    let catalog = crate::btf::scan_input(&args.input, args.allow_missing, args.resample_lights)?;
    let scan_s = started.elapsed().as_secs_f64();
    if !args.json {
        eprintln!(
            "{}: {} images, {} views × {} lights, {}×{} {:?}{}",
            catalog.source_name,
            catalog.names.len(),
            catalog.view_count(),
            catalog.light_count(),
            catalog.width,
            catalog.height,
            catalog.format,
            if catalog.filled.is_empty() {
                String::new()
            } else {
                format!(", {} pairs filled", catalog.filled.len())
            }
        );
    }
    let t = Instant::now();
    let relief = if args.stored_height {
        stored_height(&args, &catalog)?
    } else if let Some(p) = &args.height {
        Relief::HeightMap {
            path: p.clone(),
            scale: args.height_scale,
        }
    } else if let Some(p) = &args.mesh {
        Relief::Mesh(p.clone())
    } else if let Some(est) = args.estimate_height {
        if matches!(est, Estimate::Auto) && args.height_scale.is_some() {
            return Err(
                "--height-scale conflicts with --estimate-height auto, which measures the \
                        heights from the parallax between views"
                    .into(),
            );
        }
        Relief::Estimate {
            method: match est {
                Estimate::Ao => fbtf_convert::Estimate::Ao,
                Estimate::Photometric => fbtf_convert::Estimate::Photometric,
                Estimate::Auto => fbtf_convert::Estimate::Auto,
            },
            scale: args.height_scale,
        }
    } else {
        eprintln!(
            "warning: no --height, --mesh or --estimate-height: the relief is taken as flat and \
             parallax is not removed"
        );
        Relief::Flat
    };
    let sharp_weight = match args.sharp_weight.as_deref() {
        None => None,
        Some("off") => Some(f32::INFINITY),
        Some(w) => match w.parse::<f32>() {
            Ok(x) if x.is_finite() && x > 0.0 => Some(x),
            _ => {
                return Err(
                    format!("--sharp-weight {w:?}: expected a weight above 0 or 'off'").into(),
                );
            }
        },
    };
    let linear_edge = match args.linear_edge.as_str() {
        "off" => f64::INFINITY,
        w => match w.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => x,
            _ => {
                return Err(
                    format!("--linear-edge {w:?}: expected a factor above 0 or 'off'").into(),
                );
            }
        },
    };
    let probe = ConvertOptions {
        sharp_weight,
        linear_edge,
        rays_per_axis: args.rays,
        reference_plane: args.reference_plane,
        ..ConvertOptions::default()
    };
    let (ChosenMeso { meso, note }, frame, frame_note) =
        relief_and_frame(&args, &relief, &catalog, &probe)?;
    let meso_s = t.elapsed().as_secs_f64();
    let height_range = match &meso {
        fbtf_convert::Meso::Height(hf) => Some(hf.min_max()),
        fbtf_convert::Meso::Mesh(..) => None,
    };
    if !args.json {
        eprintln!("relief: {note}");
    }
    let encoding = match args.encoding {
        Some(Encoding::U8) => SampleEncoding::U8Srgb,
        Some(Encoding::F16) => SampleEncoding::F16Linear,
        None if catalog.format.is_srgb() => SampleEncoding::U8Srgb,
        None => SampleEncoding::F16Linear,
    };
    let command: Vec<String> = std::env::args()
        .skip(1)
        .map(|a| {
            std::path::Path::new(&a).file_name().map_or(a.clone(), |n| {
                if a.contains('/') {
                    n.to_string_lossy().to_string()
                } else {
                    a.clone()
                }
            })
        })
        .collect();
    let opts = ConvertOptions {
        encoding,
        levels: args.levels.min(12),
        rays_per_axis: args.rays,
        material: args.name.clone().unwrap_or_else(|| {
            let s = catalog.source_name.clone();
            s.rsplit_once('.').map_or(s.clone(), |(a, _)| a.to_string())
        }),
        command: format!("fbtf {}", command.join(" ")),
        meso_note: note,
        reference_plane: args.reference_plane,
        frame,
        frame_note: Some(frame_note),
        sharp_weight,
        linear_edge,
        refine: args.refine.map(|r| r as usize),
        min_pixels: args.min_pixels,
        tent_reach: args.tent_reach,
        ..ConvertOptions::default()
    };
    let bar = ViewBar::new(!args.json);
    // With --compress the lossless conversion goes to a temporary file beside the output.
    let lossless = match args.compress {
        Some(_) => {
            let dir = args
                .output
                .parent()
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or(std::path::Path::new("."));
            Some(
                tempfile::Builder::new()
                    .prefix(".fbtf-lossless-")
                    .suffix(".fbtf")
                    .tempfile_in(dir)?
                    .into_temp_path(),
            )
        }
        None => None,
    };
    let target = lossless.as_deref().unwrap_or(&args.output).to_path_buf();
    let summary = fbtf_convert::convert(&catalog, &meso, &target, &opts, &|_, done, all| {
        bar.update(done, all)
    })?;
    bar.finish();
    let compressed = match (args.compress, &lossless) {
        (Some(n), Some(tmp)) => {
            let t = std::time::Instant::now();
            let copts = fbtf_compress::Options::default().with_components(n);
            let command = std::env::args().collect::<Vec<_>>().join(" ");
            let quiet = args.json;
            let rep = fbtf_compress::compress_file(
                tmp,
                &args.output,
                &copts,
                |m| m.provenance.command = command,
                &move |stage: &str, done: usize, all: usize| {
                    if !quiet && done == all {
                        eprintln!("  compress: {stage} done");
                    }
                },
            )?;
            Some((rep, t.elapsed().as_secs_f64()))
        }
        _ => None,
    };
    drop(lossless);
    if args.json {
        let v = serde_json::json!({
            "output": args.output.display().to_string(),
            "scan_s": scan_s,
            "mesostructure_s": meso_s,
            "mesostructure": opts.meso_note,
            "orientation": opts.frame_note,
            "height_range": height_range.map(|(a, b)| [a, b]),
            "total_s": started.elapsed().as_secs_f64(),
            "convert": summary,
            "compress": compressed.as_ref().map(|(r, _)| r),
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let masked = summary
            .per_view
            .iter()
            .map(|v| v.masked_fraction)
            .sum::<f64>()
            / summary.per_view.len().max(1) as f64;
        eprintln!(
            "wrote {} in {:.1} s (scan {:.1} s, decode {:.1} s, VDIM {:.1} s, scatter {:.1} s, push-pull {:.1} s, write {:.1} s); {:.1}% of flat samples undefined on average",
            args.output.display(),
            started.elapsed().as_secs_f64(),
            scan_s,
            summary.times.decode_s,
            summary.times.vdim_s,
            summary.times.scatter_s,
            summary.times.pushpull_s,
            summary.times.write_s,
            masked * 100.0
        );
        if let Some((rep, secs)) = &compressed {
            eprintln!(
                "compressed in {secs:.1} s: {:.2} MiB ({:.1}:1 against the 8-bit raw classic BTF), \
                 components {:?}",
                rep.output_bytes as f64 / (1024.0 * 1024.0),
                rep.ratio_raw8(),
                rep.components
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The conversion's progress bar on standard error: views done of all, elapsed time and an
/// estimate of what is left; hidden with `--json` (and by indicatif when stderr is no terminal).
struct ViewBar(indicatif::ProgressBar);

impl ViewBar {
    fn new(shown: bool) -> Self {
        if !shown {
            return ViewBar(indicatif::ProgressBar::hidden());
        }
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} views, {elapsed} (eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_prefix("converting");
        ViewBar(b)
    }

    fn update(&self, done: usize, all: usize) {
        self.0.set_length(all as u64);
        self.0.set_position(done as u64);
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// `--tent-reach`: a factor in [1, 4].
fn tent_reach(v: &str) -> Result<f64, String> {
    match v.parse::<f64>() {
        Ok(x) if (1.0..=4.0).contains(&x) => Ok(x),
        _ => Err(format!("expected a factor from 1 to 4, found {v:?}")),
    }
}

fn min_pixels(v: &str) -> Result<f32, String> {
    match v.parse::<f32>() {
        Ok(x) if (0.0..=16.0).contains(&x) => Ok(x),
        _ => Err(format!("expected a pixel count from 0 to 16, found {v:?}")),
    }
}
