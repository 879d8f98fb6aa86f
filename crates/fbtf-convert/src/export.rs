//! Flat-BTF → classic BTF images (thesis eq. 5.1), and dumps of the Flat-BTF slices.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use fbtf::{DType, Reader, layers};

use fbtf_classic::image_io::{self, Format, Image};
use fbtf_classic::{ubo_name, ubo_view_name};

use crate::Error;

/// Which views or lights to export.
#[derive(Clone, Debug, PartialEq)]
pub enum Select {
    /// By index into the file's direction list.
    Index(usize),
    /// By direction `(θ, φ)` in degrees (within 1e-6°).
    Angles(f64, f64),
}

impl Select {
    /// Parses `INDEX` or `THETA,PHI`.
    pub fn parse(s: &str) -> Result<Select, Error> {
        let bad = |m: String| Error::Request(m);
        if let Some((t, p)) = s.split_once(',') {
            let t: f64 = t
                .trim()
                .parse()
                .map_err(|_| bad(format!("bad θ in {s:?}")))?;
            let p: f64 = p
                .trim()
                .parse()
                .map_err(|_| bad(format!("bad φ in {s:?}")))?;
            Ok(Select::Angles(t, p))
        } else {
            s.trim()
                .parse()
                .map(Select::Index)
                .map_err(|_| bad(format!("{s:?} is neither an index nor THETA,PHI")))
        }
    }

    fn resolve(&self, dirs: &[fbtf::Direction]) -> Result<usize, Error> {
        match *self {
            Select::Index(k) if k < dirs.len() => Ok(k),
            Select::Index(k) => Err(Error::Request(format!(
                "index {k} is outside the {} directions",
                dirs.len()
            ))),
            Select::Angles(t, p) => dirs
                .iter()
                .position(|d| (d.theta - t).abs() < 1e-6 && ((d.phi - p).abs() < 1e-6 || t == 0.0))
                .ok_or_else(|| Error::Request(format!("no direction ({t}°, {p}°) in the file"))),
        }
    }
}

/// Options of [`export`].
#[derive(Clone, Debug, Default)]
pub struct ExportOptions {
    /// Dump the Flat-BTF slices and masks instead of rebuilding the classic BTF.
    pub flat: bool,
    /// Image format; by default the converted source's format (from the provenance), else PNG
    /// for 8-bit files and EXR for float files.
    pub format: Option<Format>,
    /// Views to export (all if empty).
    pub views: Vec<Select>,
    /// Lights to export (all if empty).
    pub lights: Vec<Select>,
}

/// What [`export`] wrote.
#[derive(Clone, Debug, Serialize)]
pub struct ExportSummary {
    /// Images written (not counting masks).
    pub images: usize,
    /// Mask images written.
    pub masks: usize,
    /// Format used.
    pub format: Format,
    /// Seconds.
    pub seconds: f64,
}

enum Sink {
    Folder(PathBuf),
    Zip(Box<zip::ZipWriter<File>>, PathBuf),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error {
    let path = path.to_path_buf();
    move |source| Error::Io { path, source }
}

impl Sink {
    fn put(&mut self, name: &str, bytes: &[u8]) -> Result<(), Error> {
        match self {
            Sink::Folder(root) => {
                let p = root.join(name);
                if let Some(d) = p.parent() {
                    std::fs::create_dir_all(d).map_err(io(d))?;
                }
                std::fs::write(&p, bytes).map_err(io(&p))
            }
            Sink::Zip(z, path) => {
                let o = zip::write::SimpleFileOptions::default()
                    .compression_method(zip::CompressionMethod::Stored);
                z.start_file(name, o).map_err(|source| Error::Zip {
                    path: path.clone(),
                    source,
                })?;
                z.write_all(bytes).map_err(io(path))
            }
        }
    }
}

/// Rebuilds the classic BTF images of a Flat-BTF, `BTF_{v,l}(i, j) = FlatBTF_{v,l}(VDIM_v(i, j))`
/// (eq. 5.1, bilinear in flat space with periodic wrap, interpolating linear values), and writes
/// them with UBO2003 names (`tl015 pl060 tv030 pv090.png`) into a folder or, if `out` ends in
/// `.zip`, a zip. With [`ExportOptions::flat`], writes the Flat-BTF slices themselves under the
/// same names plus `masks/tv030 pv090.png` per view (white = defined sample).
pub fn export(file: &Path, out: &Path, opts: &ExportOptions) -> Result<ExportSummary, Error> {
    let started = std::time::Instant::now();
    let r = Reader::open(file).map_err(|source| Error::Open {
        path: file.to_path_buf(),
        source,
    })?;
    let meta = r.meta().clone();
    // stored or factorized (spec §9.11): the reader decodes either
    let shape = r
        .reflectance_shape(0)
        .map_err(|_| Error::Request("the file has no reflectance at level 0".into()))?;
    let (nv, nl, hf, wf) = (
        shape[0] as usize,
        shape[1] as usize,
        shape[2] as usize,
        shape[3] as usize,
    );
    if shape[4] != 3 {
        return Err(Error::Request(format!(
            "export needs 3 channels, the file has {}",
            shape[4]
        )));
    }
    let dtype = meta.samples.encoding.dtype();
    let src_format = meta
        .provenance
        .extra
        .get("convert")
        .and_then(|c| c.get("source_format"))
        .and_then(|f| f.as_str())
        .and_then(Format::parse);
    let format = opts.format.or(src_format).unwrap_or(if dtype == DType::U8 {
        Format::Png
    } else {
        Format::Exr
    });
    let pick = |sel: &[Select], dirs: &[fbtf::Direction], n: usize| -> Result<Vec<usize>, Error> {
        if sel.is_empty() {
            Ok((0..n).collect())
        } else {
            sel.iter().map(|s| s.resolve(dirs)).collect()
        }
    };
    let views = pick(&opts.views, &meta.views.directions, nv)?;
    let lights = pick(&opts.lights, &meta.lights.directions, nl)?;
    let has_vdim = r.array(layers::VDIM_REF, 0).is_some() && r.has_vdim_offsets(0);
    if !opts.flat && !has_vdim {
        return Err(Error::Request(
            "the file has no VDIM (vdim_ref, vdim_offset): use --flat".into(),
        ));
    }
    let mut sink = if out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("zip"))
    {
        if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(io(d))?;
        }
        let f = File::create(out).map_err(io(out))?;
        Sink::Zip(Box::new(zip::ZipWriter::new(f)), out.to_path_buf())
    } else {
        std::fs::create_dir_all(out).map_err(io(out))?;
        Sink::Folder(out.to_path_buf())
    };
    let (mut images, mut masks) = (0, 0);
    for &v in &views {
        let vd = meta.views.directions[v];
        let view = if opts.flat {
            None
        } else {
            Some(r.classic_view(v as u64, 0)?)
        };
        // With several lights, the view's region is read once (each tile decoded once, not
        // once per light it holds); a single light reads only its own image.
        let whole = if lights.len() > 1 {
            Some(r.read_view_linear(v as u64, 0)?)
        } else {
            None
        };
        let encoded: Vec<(String, Result<Vec<u8>, Error>)> = lights
            .par_iter()
            .map(|&l| {
                let ld = meta.lights.directions[l];
                let name = format!("{}.{}", ubo_name(ld, vd), format.extension());
                let res = (|| {
                    let vals = match &whole {
                        Some(all) => all[l].clone(),
                        None => r.read_image_linear(v as u64, l as u64, 0)?,
                    };
                    let img = match &view {
                        None => Image {
                            width: wf,
                            height: hf,
                            rgb: vals,
                        },
                        Some(view) => Image {
                            width: view.width(),
                            height: view.height(),
                            rgb: view.rebuild(&vals),
                        },
                    };
                    image_io::encode(format, &img).map_err(|source| Error::Image {
                        file: name.clone(),
                        source,
                    })
                })();
                (name, res)
            })
            .collect();
        for (name, res) in encoded {
            sink.put(&name, &res?)?;
            images += 1;
        }
        if opts.flat {
            let m = r.read_mask(v as u64, 0)?;
            let px: Vec<u8> = m.iter().map(|&b| if b != 0 { 255 } else { 0 }).collect();
            let name = format!("masks/{}.png", ubo_view_name(vd));
            let png = image_io::encode_gray_png(wf, hf, &px).map_err(|source| Error::Image {
                file: name.clone(),
                source,
            })?;
            sink.put(&name, &png)?;
            masks += 1;
        }
    }
    if let Sink::Zip(z, path) = sink {
        z.finish().map_err(|source| Error::Zip { path, source })?;
    }
    Ok(ExportSummary {
        images,
        masks,
        format,
        seconds: started.elapsed().as_secs_f64(),
    })
}
