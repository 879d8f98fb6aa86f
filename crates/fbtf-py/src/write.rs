//! `fbtf.write(...)`: a `.fbtf` file from NumPy arrays through the atomic Rust writer (spec §12).

use std::path::PathBuf;

use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use fbtf::{
    ArraySpec, DType, Direction, DirectionSet, Mesostructure, Metadata, Provenance, Resolution,
    SampleEncoding, Samples, Writer, layers,
};
use half::f16;

use crate::errors::{IntoPy, usage};

/// One array to write: its layer name, level, element type, shape, chunk shape, attributes and
/// its elements as little-endian bytes (`bit` as one byte 0/1 per element, the API form).
struct Layer {
    name: String,
    level: u64,
    dtype: DType,
    shape: Vec<u64>,
    chunks: Vec<u64>,
    attrs: Vec<(String, serde_json::Value)>,
    bytes: Vec<u8>,
}

/// The elements of a C-contiguous NumPy array as `(dtype, shape, little-endian bytes)`.
fn array_bytes(
    py: Python<'_>,
    name: &str,
    obj: &Bound<'_, PyAny>,
) -> PyResult<(DType, Vec<u64>, Vec<u8>)> {
    fn take<'py, T: numpy::Element + Copy>(
        py: Python<'py>,
        name: &str,
        a: &PyReadonlyArrayDyn<'py, T>,
        le: impl Fn(T, &mut Vec<u8>),
    ) -> PyResult<(Vec<u64>, Vec<u8>)> {
        let shape: Vec<u64> = a.shape().iter().map(|&x| x as u64).collect();
        let s = a
            .as_slice()
            .map_err(|_| usage(py, format!("{name}: the array is not C-contiguous")))?;
        let mut out = Vec::with_capacity(std::mem::size_of_val(s));
        for &x in s {
            le(x, &mut out);
        }
        Ok((shape, out))
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, u8>>() {
        let (s, b) = take(py, name, &a, |x, o| o.push(x))?;
        return Ok((DType::U8, s, b));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, bool>>() {
        let (s, b) = take(py, name, &a, |x, o| o.push(u8::from(x)))?;
        return Ok((DType::Bit, s, b));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, u16>>() {
        let (s, b) = take(py, name, &a, |x, o| o.extend(x.to_le_bytes()))?;
        return Ok((DType::U16, s, b));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, u32>>() {
        let (s, b) = take(py, name, &a, |x, o| o.extend(x.to_le_bytes()))?;
        return Ok((DType::U32, s, b));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f16>>() {
        let (s, b) = take(py, name, &a, |x, o| o.extend(x.to_le_bytes()))?;
        return Ok((DType::F16, s, b));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        let (s, b) = take(py, name, &a, |x, o| o.extend(x.to_le_bytes()))?;
        return Ok((DType::F32, s, b));
    }
    Err(usage(
        py,
        format!(
            "{name}: expected a NumPy array of uint8, bool, uint16, uint32, float16 or float32"
        ),
    ))
}

/// The default chunk shape of a layer: the reflectance's of spec §9.9, one view per tile and 64
/// texels per side for per-view and spatial layers, 65536 rows for mesh arrays.
fn default_chunks(name: &str, shape: &[u64]) -> Vec<u64> {
    let c = |n: u64, m: u64| n.clamp(1, m);
    match (name, shape) {
        (layers::REFLECTANCE, &[v, l, h, w, ch]) => {
            layers::default_reflectance_chunks([v, l, h, w, ch]).to_vec()
        }
        (layers::MASK, &[_, h, w]) => vec![1, c(h, 64), c(w, 64)],
        (layers::VDIM_OFFSET, &[_, h, w, k]) => vec![1, c(h, 64), c(w, 64), k],
        (layers::VDIM_GRID, &[_, _, h, w, k]) => vec![1, 1, c(h, 64), c(w, 64), k],
        (layers::MESO_VERTICES | layers::MESO_UV | layers::MESO_TRIANGLES, &[n, k]) => {
            vec![c(n, 65536), k]
        }
        (layers::MESO_HEIGHT, &[h, w]) => vec![c(h, 256), w],
        _ => shape
            .iter()
            .enumerate()
            .map(|(k, &n)| if k < 2 { c(n, 64) } else { c(n, n) })
            .collect(),
    }
}

fn directions(py: Python<'_>, what: &str, d: Vec<(f64, f64)>) -> PyResult<DirectionSet> {
    if d.is_empty() {
        return Err(usage(py, format!("no {what} directions")));
    }
    Ok(DirectionSet::from_list(
        d.into_iter().map(|(t, p)| Direction::new(t, p)).collect(),
    ))
}

/// One array as the Python wrapper hands it over: `(layer name, level, NumPy array, chunk shape
/// or None, attributes as JSON text or None)`.
type ArrayArg<'py> = (
    String,
    u64,
    Bound<'py, PyAny>,
    Option<Vec<u64>>,
    Option<String>,
);

/// Writes a `.fbtf` file atomically (a temporary file renamed over `path` once complete). The
/// Python wrapper `fbtf.write` turns its keyword arguments into `arrays` ([`ArrayArg`]).
#[pyfunction]
#[pyo3(signature = (path, arrays, views, lights, name, channels = None, reference_size = None, max_height = None, description = None))]
#[allow(clippy::too_many_arguments)] // the Python wrapper's keyword arguments
pub fn write(
    py: Python<'_>,
    path: PathBuf,
    arrays: Vec<ArrayArg<'_>>,
    views: Vec<(f64, f64)>,
    lights: Vec<(f64, f64)>,
    name: String,
    channels: Option<Vec<String>>,
    reference_size: Option<(u64, u64)>,
    max_height: Option<f64>,
    description: Option<String>,
) -> PyResult<()> {
    let mut list = Vec::with_capacity(arrays.len());
    for (lname, level, obj, chunks, attrs) in arrays {
        let (dtype, shape, bytes) = array_bytes(py, &lname, &obj)?;
        let chunks = chunks.unwrap_or_else(|| default_chunks(&lname, &shape));
        let attrs = match attrs {
            None => Vec::new(),
            Some(t) => {
                let v: serde_json::Map<String, serde_json::Value> =
                    serde_json::from_str(&t).py(py)?;
                v.into_iter().collect()
            }
        };
        list.push(Layer {
            name: lname,
            level,
            dtype,
            shape,
            chunks,
            attrs,
            bytes,
        });
    }
    let refl = list
        .iter()
        .find(|l| l.name == layers::REFLECTANCE && l.level == 0)
        .ok_or_else(|| {
            usage(
                py,
                "a reflectance array [V, L, Hf, Wf, C] at level 0 is required",
            )
        })?;
    let &[_, _, hf, wf, c] = refl.shape.as_slice() else {
        return Err(usage(
            py,
            format!(
                "reflectance of shape {:?}, expected [V, L, Hf, Wf, C]",
                refl.shape
            ),
        ));
    };
    let encoding = match refl.dtype {
        DType::U8 => SampleEncoding::U8Srgb,
        DType::F16 => SampleEncoding::F16Linear,
        DType::F32 => SampleEncoding::F32Linear,
        other => {
            return Err(usage(
                py,
                format!(
                    "reflectance of {}: expected uint8 (u8_srgb), float16 (f16_linear) or float32 (f32_linear)",
                    other.name()
                ),
            ));
        }
    };
    let mut samples = Samples::rgb(encoding);
    match channels {
        Some(ch) => samples.channels = ch,
        None if c == 3 => {}
        None if c == 1 => samples.channels = vec!["Y".into()],
        None => {
            return Err(usage(
                py,
                format!("{c} channels: give their names (channels=[...])"),
            ));
        }
    }
    let reference = match reference_size {
        Some((w, h)) => Resolution {
            width: w,
            height: h,
        },
        None => match list
            .iter()
            .find(|l| l.name == layers::VDIM_REF && l.level == 0)
            .map(|l| l.shape.as_slice())
        {
            Some(&[h, w, _]) => Resolution {
                width: w,
                height: h,
            },
            _ => Resolution {
                width: wf,
                height: hf,
            },
        },
    };
    let mut meta = Metadata::new(
        name,
        reference,
        Resolution {
            width: wf,
            height: hf,
        },
        directions(py, "view", views)?,
        directions(py, "light", lights)?,
        samples,
        Provenance::this_tool("fbtf.write (Python)", vec![]),
    );
    meta.material.description = description;
    let has_meso = list
        .iter()
        .any(|l| matches!(l.name.as_str(), layers::MESO_HEIGHT | layers::MESO_VERTICES));
    if has_meso || max_height.is_some() {
        meta.mesostructure = Some(Mesostructure {
            units: "tile_width".into(),
            max_height,
            tile_size_mm: None,
            reference_plane: None,
            extra: Default::default(),
        });
    }
    py.detach(move || -> fbtf::Result<()> {
        let mut w = Writer::create(&path, meta)?;
        for l in list {
            let mut spec = ArraySpec::new(&l.name, l.level, l.dtype, &l.shape, &l.chunks);
            for (k, v) in l.attrs {
                spec = spec.with_attr(&k, v);
            }
            let id = w.add_array(spec)?;
            w.write_array(id, &l.bytes)?;
        }
        w.finish()
    })
    .py(py)
}
