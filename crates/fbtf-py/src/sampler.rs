//! BTF sampling for renderers (the Mitsuba 3 plugin `fbtf.mitsuba`): the CPU reference of
//! `fbtf render`'s BTF mode, [`fbtf_gpu::cpu::btf_sample`], exposed as is so that Python
//! renders sample a material exactly as `fbtf render --cpu` does (3 nearest views × 3 nearest
//! lights of the Delaunay triangulations of `fbtf::directions`, each view through its VDIM,
//! bilinear in flat space).

use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use rayon::prelude::*;

use fbtf::Reader;
use fbtf_gpu::{LoadOptions, Material, cpu};

use crate::errors::{IntoPy, usage};
use crate::file::ndarray;

/// One resolution level of a Flat-BTF decoded for sampling (`File.sampler()`).
#[pyclass(frozen, module = "fbtf._native")]
pub struct Sampler {
    m: Material,
}

impl Sampler {
    pub(crate) fn load(
        py: Python<'_>,
        r: &Reader,
        level: Option<u64>,
        max_bytes: Option<u64>,
    ) -> PyResult<Self> {
        let opts = LoadOptions {
            level,
            views: None,
            max_bytes,
        };
        let m = py.detach(|| Material::load(r, &opts)).py(py)?;
        Ok(Sampler { m })
    }
}

fn unit(v: [f32; 3]) -> [f32; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n > 0.0 { v.map(|x| x / n) } else { v }
}

/// The renderer's BTF value (linear RGB): zero for a light below the surface, as `fbtf render`.
fn sample_one(m: &Material, x: f32, y: f32, wi: [f32; 3], wo: [f32; 3]) -> [f32; 3] {
    let (vd, ld) = (unit(wi), unit(wo));
    if ld[2] > 0.0 {
        cpu::btf_sample(m, x, y, vd, ld)
    } else {
        [0.0; 3]
    }
}

#[pymethods]
impl Sampler {
    fn __repr__(&self) -> String {
        format!(
            "<fbtf.Sampler level {}: {} of the views, {} lights, reference {}x{}>",
            self.m.level,
            self.m.views.len(),
            self.m.lights.len(),
            self.m.width,
            self.m.height
        )
    }

    /// The level loaded.
    #[getter]
    fn level(&self) -> u64 {
        self.m.level
    }

    /// Views loaded (file indices; all of them unless `max_bytes` forced a subset).
    #[getter]
    fn view_indices(&self) -> Vec<usize> {
        self.m.view_indices.clone()
    }

    /// The BTF at reference-plane point `(x, y)` (tile units, periodic) for the local view
    /// direction `wi` and light direction `wo` (towards the viewer and the light, `+z` out of
    /// the surface): linear RGB `(r, g, b)`, as `fbtf render --mode btf` computes each pixel.
    fn sample(&self, x: f32, y: f32, wi: [f32; 3], wo: [f32; 3]) -> (f32, f32, f32) {
        let c = sample_one(&self.m, x, y, wi, wo);
        (c[0], c[1], c[2])
    }

    /// [`Sampler::sample`] for `N` points at once: `xy [N, 2]`, `wi [N, 3]`, `wo [N, 3]`
    /// (`float32`) → `float32 [N, 3]`, in parallel, without the GIL.
    fn sample_many<'py>(
        &self,
        py: Python<'py>,
        xy: PyReadonlyArray2<'py, f32>,
        wi: PyReadonlyArray2<'py, f32>,
        wo: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = xy.shape()[0];
        if xy.shape() != [n, 2] || wi.shape() != [n, 3] || wo.shape() != [n, 3] {
            return Err(usage(
                py,
                format!(
                    "shapes {:?}, {:?}, {:?}: expected [N, 2], [N, 3], [N, 3]",
                    xy.shape(),
                    wi.shape(),
                    wo.shape()
                ),
            ));
        }
        let contiguous = || usage(py, "arrays must be C-contiguous");
        let (p, a, b) = (
            xy.as_slice().map_err(|_| contiguous())?,
            wi.as_slice().map_err(|_| contiguous())?,
            wo.as_slice().map_err(|_| contiguous())?,
        );
        let m = &self.m;
        let out: Vec<f32> = py.detach(|| {
            (0..n)
                .into_par_iter()
                .flat_map_iter(|k| {
                    sample_one(
                        m,
                        p[2 * k],
                        p[2 * k + 1],
                        [a[3 * k], a[3 * k + 1], a[3 * k + 2]],
                        [b[3 * k], b[3 * k + 1], b[3 * k + 2]],
                    )
                })
                .collect()
        });
        ndarray(py, out, &[n, 3])
    }
}

/// Linear values to 8-bit sRGB codes (`fbtf::colour`, the transfer of every fbtf PNG):
/// `float32` array in, `uint8` array of the same shape out.
#[pyfunction]
pub fn linear_to_srgb8<'py>(
    py: Python<'py>,
    values: numpy::PyReadonlyArrayDyn<'py, f32>,
) -> PyResult<Bound<'py, PyAny>> {
    let shape = values.shape().to_vec();
    let v: Vec<u8> = values
        .as_array()
        .iter()
        .map(|&x| fbtf::colour::linear_f32_to_srgb8(x))
        .collect();
    ndarray(py, v, &shape)
}

/// 8-bit sRGB codes to linear values (the table of `fbtf::colour`): `uint8` in, `float32` out.
#[pyfunction]
pub fn srgb8_to_linear<'py>(
    py: Python<'py>,
    codes: numpy::PyReadonlyArrayDyn<'py, u8>,
) -> PyResult<Bound<'py, PyAny>> {
    let shape = codes.shape().to_vec();
    let t = fbtf::colour::srgb8_table();
    let v: Vec<f32> = codes
        .as_array()
        .iter()
        .map(|&c| t[usize::from(c)])
        .collect();
    ndarray(py, v, &shape)
}
