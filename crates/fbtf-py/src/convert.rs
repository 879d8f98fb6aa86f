//! `fbtf.convert`, `fbtf.compress` and `fbtf.validate`: the library calls behind `fbtf
//! convert`, `fbtf compress` and `fbtf validate`, their summaries as dicts.

use std::path::PathBuf;

use pyo3::prelude::*;

use fbtf::SampleEncoding;
use fbtf_classic::ImportOptions;
use fbtf_convert::{ChosenMeso, ConvertOptions, Relief};

use crate::errors::{IntoPy, usage};

/// A serializable value as a Python object (through JSON).
pub(crate) fn to_python<'py>(
    py: Python<'py>,
    v: &impl serde::Serialize,
) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).py(py)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Converts a classic BTF (folder, zip or manifest of Bonn-style images) to a `.fbtf` file, as
/// `fbtf convert` does, and returns its summary (stage timings, masked fraction per view).
#[pyfunction]
#[pyo3(signature = (input, output, *, height = None, height_scale = None, stored_height = false, mesh = None, estimate_height = None, encoding = None, allow_missing = false, levels = 0, rays = 1, reference_plane = 0.0, name = None, compress = None))]
#[allow(clippy::too_many_arguments)] // the options of `fbtf convert`
pub fn convert<'py>(
    py: Python<'py>,
    input: PathBuf,
    output: PathBuf,
    height: Option<PathBuf>,
    height_scale: Option<f64>,
    stored_height: bool,
    mesh: Option<PathBuf>,
    estimate_height: Option<String>,
    encoding: Option<String>,
    allow_missing: bool,
    levels: u32,
    rays: u32,
    reference_plane: f64,
    name: Option<String>,
    compress: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let relief = match (height, mesh, estimate_height.as_deref()) {
        (None, None, None) if stored_height => {
            Relief::stored_in(&input, height_scale, "stored_height", "height_scale")
                .map_err(|e| usage(py, e))?
        }
        _ if stored_height => {
            return Err(usage(
                py,
                "stored_height: give none of height, mesh and estimate_height with it (the \
                 relief is the map the .btf file stores)",
            ));
        }
        (Some(path), None, None) => Relief::HeightMap {
            path,
            scale: height_scale,
        },
        (None, Some(p), None) => Relief::Mesh(p),
        (None, None, Some(m)) => Relief::Estimate {
            method: match m {
                "ao" => fbtf_convert::Estimate::Ao,
                "photometric" => fbtf_convert::Estimate::Photometric,
                _ => {
                    return Err(usage(
                        py,
                        format!("estimate_height {m:?}: expected \"ao\" or \"photometric\""),
                    ));
                }
            },
            scale: height_scale,
        },
        (None, None, None) => Relief::Flat,
        _ => {
            return Err(usage(
                py,
                "give at most one of height, mesh and estimate_height",
            ));
        }
    };
    let encoding = match encoding.as_deref() {
        None => None,
        Some("u8" | "u8_srgb") => Some(SampleEncoding::U8Srgb),
        Some("f16" | "f16_linear") => Some(SampleEncoding::F16Linear),
        Some(e) => {
            return Err(usage(
                py,
                format!("encoding {e:?}: expected \"u8_srgb\" or \"f16_linear\""),
            ));
        }
    };
    let result = py.detach(
        move || -> Result<serde_json::Value, Box<dyn std::error::Error + Send + Sync>> {
            let catalog = fbtf_classic::scan(&input, &ImportOptions { allow_missing })?;
            let ChosenMeso { meso, note } = relief.build(&catalog)?;
            let encoding = encoding.unwrap_or(if catalog.format.is_srgb() {
                SampleEncoding::U8Srgb
            } else {
                SampleEncoding::F16Linear
            });
            let opts = ConvertOptions {
                encoding,
                levels: levels.min(12),
                rays_per_axis: rays,
                material: name.unwrap_or_else(|| {
                    let s = catalog.source_name.clone();
                    s.rsplit_once('.').map_or(s.clone(), |(a, _)| a.to_string())
                }),
                command: "fbtf.convert (Python)".into(),
                meso_note: note,
                reference_plane,
                ..ConvertOptions::default()
            };
            let target = match compress {
                None => output.clone(),
                Some(_) => {
                    let mut t = output.clone().into_os_string();
                    t.push(".lossless.tmp");
                    PathBuf::from(t)
                }
            };
            let summary = fbtf_convert::convert(&catalog, &meso, &target, &opts, &|_, _, _| {});
            let summary = match summary {
                Ok(s) => s,
                Err(e) => {
                    let _ = std::fs::remove_file(&target);
                    return Err(e.into());
                }
            };
            let compressed = match compress {
                None => None,
                Some(n) => {
                    let copts = fbtf_compress::Options::default().with_components(n);
                    let rep = fbtf_compress::compress_file(
                        &target,
                        &output,
                        &copts,
                        |m| m.provenance.command = "fbtf.convert (Python), compressed".into(),
                        &|_, _, _| {},
                    );
                    let _ = std::fs::remove_file(&target);
                    Some(rep?)
                }
            };
            Ok(serde_json::json!({
                "output": output.display().to_string(),
                "mesostructure": opts.meso_note,
                "convert": summary,
                "compress": compressed,
            }))
        },
    );
    match result {
        Ok(v) => to_python(py, &v),
        Err(e) => Err(crate::errors::to_py(py, e.as_ref(), "import")),
    }
}

/// Compresses a `.fbtf` file with the factorized codec (spec §9.11), as `fbtf compress
/// --components N [--iterations I] [--quantization F] [--vdim cast] [--render-layers-only]
/// [--keep-vdim-grid] [--shadows M]` does; returns the codec's report.
#[pyfunction]
#[pyo3(signature = (input, output, *, components = 32, chroma_components = None, vdim = "stored", render_layers_only = false, keep_vdim_grid = false, shadows = "auto", iterations = 6, quantization = fbtf_compress::DEFAULT_QUANTIZATION))]
#[allow(clippy::too_many_arguments)]
pub fn compress<'py>(
    py: Python<'py>,
    input: PathBuf,
    output: PathBuf,
    components: usize,
    chroma_components: Option<usize>,
    vdim: &str,
    render_layers_only: bool,
    keep_vdim_grid: bool,
    shadows: &str,
    iterations: usize,
    quantization: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let shadows: fbtf_compress::Shadows = match shadows.parse() {
        Ok(m) => m,
        Err(e) => return Err(usage(py, format!("shadows {e}"))),
    };
    let cast = match vdim {
        "stored" => false,
        "cast" => true,
        v => {
            return Err(usage(
                py,
                format!("vdim {v:?}: expected \"stored\" or \"cast\""),
            ));
        }
    };
    let opts = fbtf_compress::Options::default()
        .with_components(components)
        .with_chroma_components(chroma_components)
        .with_iterations(iterations)
        .with_quantization(quantization)
        .with_vdim_cast(cast)
        .with_render_layers_only(render_layers_only)
        .with_keep_vdim_grid(keep_vdim_grid)
        .with_shadows_mode(shadows);
    let rep = py
        .detach(|| {
            fbtf_compress::compress_file(
                &input,
                &output,
                &opts,
                |m| m.provenance.command = "fbtf.compress (Python)".into(),
                &|_, _, _| {},
            )
        })
        .py(py)?;
    to_python(py, &rep)
}

/// Validates a `.fbtf` file (spec Appendix A) and returns its report as a dict: `file`, `valid`,
/// `counts`, `truncated` and `findings` (dicts with `code`, `severity`, `location`, `message`),
/// as `fbtf validate --format json` prints it per file.
#[pyfunction]
#[pyo3(signature = (path, *, deep = false, max_findings = 1000))]
pub fn validate<'py>(
    py: Python<'py>,
    path: PathBuf,
    deep: bool,
    max_findings: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let opts = fbtf_validate::Options {
        deep,
        max_findings,
        ..fbtf_validate::Options::default()
    };
    let rep = py
        .detach(|| fbtf_validate::validate_path(&path, &opts))
        .py_err(py, "io")?;
    to_python(py, &rep)
}
