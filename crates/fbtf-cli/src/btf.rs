//! Bonn UBO2014 `.btf` files in the commands: `info` describes one, `convert` reads one as a
//! classic BTF, `export` writes its images, or writes a `.fbtf` back as a DFMF or BDI `.btf`
//! (docs/ubo2014.md).

use std::path::Path;
use std::time::Instant;

use fbtf::{Direction, Reader};
use fbtf_classic::image_io::{self, Format, Image};
use fbtf_classic::ubo::{UboBtf, UboInfo};
use fbtf_classic::ubo_write::{self, UboHeader};
use fbtf_classic::{Catalog, ImportError, ImportOptions, ubo_name};
use serde_json::json;

/// Whether `path` names a `.btf` file (by its extension; it need not exist yet).
pub fn is_btf(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("btf"))
}

/// The catalogue of `convert`'s input: a `.btf` file (with `resample_lights`) or a classic
/// source.
pub fn scan_input(
    input: &Path,
    allow_missing: bool,
    resample_lights: bool,
) -> Result<Catalog, ImportError> {
    if fbtf_classic::ubo::is_btf_path(input) {
        let c = fbtf_classic::ubo_source::scan_btf(
            input,
            &fbtf_classic::ubo_source::BtfImport { resample_lights },
        )?;
        if let Some(u) = c.ubo() {
            let r = u.resampled_views();
            if !r.is_empty() {
                eprintln!(
                    "{}: {} of {} views resampled onto one set of {} lights",
                    c.source_name,
                    r.len(),
                    c.view_count(),
                    c.light_count()
                );
            }
        }
        return Ok(c);
    }
    fbtf_classic::scan(input, &ImportOptions { allow_missing })
}

fn dir_json(d: Direction) -> serde_json::Value {
    json!([d.theta, d.phi])
}

/// `fbtf info` of a `.btf` file, as JSON.
pub fn info_json(path: &Path, b: &UboBtf) -> serde_json::Value {
    let i = &b.info;
    json!({
        "file": path.display().to_string(),
        "signature": i.signature,
        "format": i.format,
        "width": i.width,
        "height": i.height,
        "channels": i.channels,
        "channel_names": i.meta.channel_names,
        "views": i.views.iter().map(|&d| dir_json(d)).collect::<Vec<_>>(),
        "lights": if i.uniform_lights() {
            json!(i.lights[0].iter().map(|&d| dir_json(d)).collect::<Vec<_>>())
        } else {
            json!(i.lights.iter().map(|ls| ls.iter().map(|&d| dir_json(d)).collect::<Vec<_>>()).collect::<Vec<_>>())
        },
        "uniform_lights": i.uniform_lights(),
        "pairs": i.pairs(),
        "color_model": {"code": i.color_model.code(), "name": i.color_model.name()},
        "components": i.components,
        "scalar_sizes": i.scalar_sizes,
        "angular_rows": i.angular_rows,
        "cosine_flag": i.meta.cosine_flag,
        "dynamic_range_reduction": i.dynamic_range_reduction,
        "height_map": i.height_map.as_ref().map(|h| json!([h.width, h.height])),
        "rotations": i.rotations.len(),
        "meta": {
            "version": i.meta.version,
            "measurement_setup": i.meta.measurement_setup,
            "image_sensor": i.meta.image_sensor,
            "light_source": i.meta.light_source,
            "ppmm": i.meta.ppmm,
            "rgb_scale_factor": i.meta.rgb_scale_factor,
            "xml_bytes": i.meta.xml.len(),
        },
        "legacy_pvf": i.legacy_pvf,
        "bdi": i.bdi_compression.map(|c| json!({
            "compression": c,
            "scan_lines_per_chunk": i.bdi_scan_lines,
            "stored_texels": i.bdi_stored,
        })),
        "trailing_bytes": i.trailing_bytes,
    })
}

fn ring_summary(dirs: &[Direction]) -> String {
    let mut rings: Vec<(f64, usize)> = Vec::new();
    for d in dirs {
        match rings.iter_mut().find(|r| (r.0 - d.theta).abs() < 1e-6) {
            Some(r) => r.1 += 1,
            None => rings.push((d.theta, 1)),
        }
    }
    rings.sort_by(|a, b| a.0.total_cmp(&b.0));
    rings
        .iter()
        .map(|(t, n)| format!("{t}°×{n}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `fbtf info` of a `.btf` file, as text.
pub fn info_text(path: &Path, b: &UboBtf) -> String {
    let i: &UboInfo = &b.info;
    let mut s = format!(
        "{}\n  {} ({}), {}×{} texels, {} channels ({})\n",
        path.display(),
        i.signature.text(),
        i.format,
        i.width,
        i.height,
        i.channels,
        i.meta.channel_names.join(", ")
    );
    s += &format!("  views: {} ({})\n", i.views.len(), ring_summary(&i.views));
    if i.uniform_lights() {
        s += &format!(
            "  lights: {} per view ({})\n",
            i.lights[0].len(),
            ring_summary(&i.lights[0])
        );
    } else {
        let counts: Vec<String> = i.lights.iter().map(|l| l.len().to_string()).collect();
        s += &format!(
            "  lights: a set per view ({} pairs; per view {})\n",
            i.pairs(),
            counts.join(", ")
        );
    }
    if i.format != "BDI" {
        s += &format!(
            "  components: {:?} ({} scalars of {:?} bytes), {}\n",
            i.components,
            if i.angular_rows == Some(true) {
                "U angular"
            } else {
                "U spatial"
            },
            i.scalar_sizes,
            if i.format == "PVF" {
                "per view"
            } else {
                "shared"
            }
        );
    } else {
        s += &format!(
            "  chunks: {} scan lines each, compression {}, {} of {} texels stored\n",
            i.bdi_scan_lines.unwrap_or(0),
            i.bdi_compression.unwrap_or(0),
            i.bdi_stored.unwrap_or(0),
            i.width * i.height
        );
    }
    s += &format!(
        "  colour model: {} (code {}), cosine flag {}, dynamic-range reduction {}\n",
        i.color_model.name(),
        i.color_model.code(),
        i.meta.cosine_flag,
        i.dynamic_range_reduction
    );
    if let Some(h) = &i.height_map {
        s += &format!("  height map: {}×{}\n", h.width, h.height);
    }
    s += &format!(
        "  meta v{}: setup {:?}, sensor {:?}, light {:?}, {} px/mm, {} bytes of XML, {} rotations\n",
        i.meta.version,
        i.meta.measurement_setup,
        i.meta.image_sensor,
        i.meta.light_source,
        i.meta.ppmm,
        i.meta.xml.len(),
        i.rotations.len()
    );
    s
}

/// `fbtf export X.btf -o DIR`: its images, named like UBO2003 (`tl… pl… tv… pv….exr`), view by
/// view; `views`/`lights`: indices (empty: all). Returns the number of images written.
pub fn export_images(
    input: &Path,
    out: &Path,
    format: Option<Format>,
    views: &[usize],
    lights: &[usize],
    progress: &dyn Fn(usize, usize),
) -> Result<usize, Box<dyn std::error::Error>> {
    let b = UboBtf::open(input)?;
    let i = &b.info;
    if i.channels != 3 {
        return Err(format!(
            "{} channels ({}): image export writes RGB images; `fbtf info` lists the file",
            i.channels,
            i.meta.channel_names.join(", ")
        )
        .into());
    }
    let format = format.unwrap_or(Format::Exr);
    std::fs::create_dir_all(out)?;
    let vs: Vec<usize> = if views.is_empty() {
        (0..i.views.len()).collect()
    } else {
        views.to_vec()
    };
    let mut n = 0;
    let (w, h) = (i.width, i.height);
    for (done, &v) in vs.iter().enumerate() {
        if v >= i.views.len() {
            return Err(format!("view {v}: the file has {} views", i.views.len()).into());
        }
        let vals = b.read_view(v)?;
        let ls: Vec<usize> = if lights.is_empty() {
            (0..i.lights[v].len()).collect()
        } else {
            lights.to_vec()
        };
        for &l in &ls {
            if l >= i.lights[v].len() {
                return Err(
                    format!("light {l} of view {v}: it has {} lights", i.lights[v].len()).into(),
                );
            }
            let img = Image {
                width: w,
                height: h,
                rgb: vals[l * w * h * 3..(l + 1) * w * h * 3].to_vec(),
            };
            let name = format!(
                "{}.{}",
                ubo_name(i.lights[v][l], i.views[v]),
                format.extension()
            );
            std::fs::write(out.join(&name), image_io::encode(format, &img)?)?;
            n += 1;
        }
        progress(done + 1, vs.len());
    }
    Ok(n)
}

/// Which `.btf` variant `export` writes.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum BtfKind {
    /// Uncompressed chunked ABRDFs (btflib's `write_ubo_bdi`).
    Bdi,
    /// Per-channel SVD in half floats (btflib's `write_ubo_dfmf`), RGB colour model.
    Dfmf,
}

/// `fbtf export Y.fbtf -o Y.btf`: the classic images rebuilt through the VDIM (eq. 5.1), written
/// as a BDI or a rank-`components` DFMF. Returns a JSON summary.
pub fn export_to_btf(
    input: &Path,
    out: &Path,
    kind: BtfKind,
    components: usize,
    progress: &dyn Fn(usize, usize),
) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let started = Instant::now();
    let r = Reader::open(input)?;
    let meta = r.meta().clone();
    let shape = r.reflectance_shape(0)?;
    if shape[4] != 3 {
        return Err(format!("export needs 3 channels, the file has {}", shape[4]).into());
    }
    let nv = shape[0] as usize;
    let first = r.classic_view(0, 0)?;
    let (w, h) = (first.width(), first.height());
    let mut header = UboHeader::new(&meta.views.directions, &meta.lights.directions, w, h);
    header.meta.measurement_setup = "fbtf export".into();
    let passes = match kind {
        BtfKind::Bdi => 1,
        BtfKind::Dfmf => 2,
    };
    let done = std::cell::Cell::new(0usize);
    let mut read_view = |v: usize| -> Result<Vec<f32>, String> {
        let cv = r.classic_view(v as u64, 0).map_err(|e| e.to_string())?;
        let flats = r.read_view_linear(v as u64, 0).map_err(|e| e.to_string())?;
        let mut out = Vec::with_capacity(flats.len() * w * h * 3);
        for f in &flats {
            out.extend(cv.rebuild(f));
        }
        done.set(done.get() + 1);
        progress(done.get(), nv * passes);
        Ok(out)
    };
    match kind {
        BtfKind::Bdi => ubo_write::write_bdi(out, &header, &mut read_view)?,
        BtfKind::Dfmf => {
            let ch = ubo_write::factorize(&header, components, &mut read_view)?;
            ubo_write::write_dfmf(
                out,
                &header,
                fbtf_classic::ubo::ColorModel::Rgb,
                &fbtf_classic::ubo::ColorTransform {
                    mean: [0.0; 3],
                    matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                },
                &ch,
            )?;
        }
    }
    Ok(json!({
        "output": out.display().to_string(),
        "format": match kind { BtfKind::Bdi => "BDI", BtfKind::Dfmf => "DFMF" },
        "views": nv,
        "lights": meta.lights.directions.len(),
        "width": w,
        "height": h,
        "components": match kind { BtfKind::Bdi => None, BtfKind::Dfmf => Some(components) },
        "bytes": std::fs::metadata(out)?.len(),
        "seconds": started.elapsed().as_secs_f64(),
    }))
}

/// `fbtf export` where the input or the output is a `.btf` file.
#[allow(clippy::too_many_arguments)]
pub fn export_run(
    input: &Path,
    out: &Path,
    format: Option<Format>,
    views: &[String],
    lights: &[String],
    kind: BtfKind,
    components: usize,
    json_out: bool,
) -> crate::CliResult {
    let bar = if json_out {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "exporting [{bar:30}] {pos}/{len} views, {elapsed} (eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let progress = |d: usize, n: usize| {
        bar.set_length(n as u64);
        bar.set_position(d as u64);
    };
    let summary = if is_btf(input) {
        let idx = |v: &[String]| {
            v.iter()
                .map(|s| {
                    s.trim()
                        .parse::<usize>()
                        .map_err(|_| format!("{s:?}: a .btf input takes view and light indices"))
                })
                .collect::<Result<Vec<_>, _>>()
        };
        let started = Instant::now();
        let n = export_images(input, out, format, &idx(views)?, &idx(lights)?, &progress)?;
        json!({"images": n, "output": out.display().to_string(), "seconds": started.elapsed().as_secs_f64()})
    } else {
        if !views.is_empty() || !lights.is_empty() {
            return Err("a .btf output holds every view and light (no --view/--light)".into());
        }
        export_to_btf(input, out, kind, components, &progress)?
    };
    bar.finish_and_clear();
    if json_out {
        outln!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        eprintln!("wrote {}", summary);
    }
    Ok(std::process::ExitCode::SUCCESS)
}
