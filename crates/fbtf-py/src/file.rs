//! `fbtf.open(path)`: an opened `.fbtf` file and its reads as NumPy arrays.

use std::sync::{Arc, Mutex};

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use fbtf::colour::linear_f32_to_srgb8;
use fbtf::rebuild::ClassicView;
use fbtf::{DType, Direction, ReadOptions, Reader, SampleEncoding, layers};
use half::f16;

use crate::errors::{IntoPy, usage};

/// How samples are handed back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Output {
    /// `float32`, linear (spec §9.1: `u8_srgb` decoded through the sRGB curve).
    Linear,
    /// `uint8` sRGB codes (linear values encoded by [`linear_f32_to_srgb8`], the one transfer
    /// `fbtf export` uses for PNG and JPEG).
    Srgb,
    /// The samples as stored: `uint8`, `float16` or `float32` after the file's encoding.
    Stored,
}

impl Output {
    pub(crate) fn parse(py: Python<'_>, s: &str) -> PyResult<Self> {
        match s {
            "linear" => Ok(Output::Linear),
            "srgb" => Ok(Output::Srgb),
            "stored" => Ok(Output::Stored),
            _ => Err(usage(
                py,
                format!("output {s:?}: expected \"linear\", \"srgb\" or \"stored\""),
            )),
        }
    }
}

/// A NumPy array of `shape` that takes `v` over (no copy).
pub(crate) fn ndarray<'py, T: numpy::Element>(
    py: Python<'py>,
    v: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), v).map_err(|e| usage(py, e.to_string()))?;
    let arr: Bound<'py, PyArrayDyn<T>> = a.into_pyarray(py);
    Ok(arr.into_any())
}

/// Linear values as `float32` or 8-bit sRGB codes.
pub(crate) fn linear_out<'py>(
    py: Python<'py>,
    v: Vec<f32>,
    shape: &[usize],
    out: Output,
) -> PyResult<Bound<'py, PyAny>> {
    match out {
        Output::Linear => ndarray(py, v, shape),
        Output::Srgb => {
            let b: Vec<u8> = py.detach(|| v.iter().map(|&x| linear_f32_to_srgb8(x)).collect());
            ndarray(py, b, shape)
        }
        Output::Stored => Err(usage(
            py,
            "output=\"stored\" is for flat reads (the classic values are computed, not stored)",
        )),
    }
}

/// Little-endian elements of `encoding` as a NumPy array of the matching dtype.
fn stored_out<'py>(
    py: Python<'py>,
    encoding: SampleEncoding,
    raw: Vec<u8>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    match encoding {
        SampleEncoding::U8Srgb => ndarray(py, raw, shape),
        SampleEncoding::F16Linear => {
            let v: Vec<f16> = raw
                .chunks_exact(2)
                .map(|c| f16::from_le_bytes([c[0], c[1]]))
                .collect();
            ndarray(py, v, shape)
        }
        SampleEncoding::F32Linear => ndarray(py, fbtf::to_f32(DType::F32, &raw), shape),
    }
}

/// `(θ, φ)` rows of a direction list.
pub(crate) fn degrees<'py>(py: Python<'py>, d: &[Direction]) -> PyResult<Bound<'py, PyAny>> {
    let v: Vec<f64> = d.iter().flat_map(|d| [d.theta, d.phi]).collect();
    ndarray(py, v, &[d.len(), 2])
}

/// Unit vectors (spec §2.4) of a direction list.
pub(crate) fn vectors<'py>(py: Python<'py>, d: &[Direction]) -> PyResult<Bound<'py, PyAny>> {
    let v: Vec<f64> = d.iter().flat_map(|d| d.to_vector()).collect();
    ndarray(py, v, &[d.len(), 3])
}

/// The index of a direction given in degrees: within 1e-6° of θ and φ, φ free at the zenith
/// (the rule of `fbtf export --view θ,φ`).
pub(crate) fn find_direction(dirs: &[Direction], theta: f64, phi: f64) -> Option<usize> {
    let dphi = |a: f64, b: f64| {
        let d = (a - b).rem_euclid(360.0);
        d.min(360.0 - d)
    };
    dirs.iter()
        .position(|d| (d.theta - theta).abs() < 1e-6 && (theta == 0.0 || dphi(d.phi, phi) < 1e-6))
}

/// Rows of an `[H][W][C]` texel-order image reversed: row 0 at the top, as image files and
/// OpenCV have them; with `bgr`, the channels reversed too.
pub(crate) fn to_image_order<T: Copy>(v: &[T], w: usize, h: usize, c: usize, bgr: bool) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len());
    for row in v.chunks_exact(w * c).rev().take(h) {
        if bgr {
            for px in row.chunks_exact(c) {
                out.extend(px.iter().rev());
            }
        } else {
            out.extend_from_slice(row);
        }
    }
    out
}

/// An opened `.fbtf` file (`fbtf.open`). Every structural rule was checked on open; reads decode
/// only the tiles they need.
#[pyclass(frozen, module = "fbtf._native")]
pub struct File {
    r: Reader,
    path: String,
    /// The last view's classic lookup, `(view, level, lookup)`.
    view_cache: Mutex<Option<(u64, u64, Arc<ClassicView>)>>,
}

impl File {
    fn encoding(&self) -> SampleEncoding {
        self.r.meta().samples.encoding
    }

    fn shape(&self, py: Python<'_>, level: u64) -> PyResult<[usize; 5]> {
        let s = self.r.reflectance_shape(level).py(py)?;
        Ok(s.map(|x| x as usize))
    }

    fn classic_view(&self, py: Python<'_>, view: u64, level: u64) -> PyResult<Arc<ClassicView>> {
        if let Ok(c) = self.view_cache.lock()
            && let Some((v, l, cv)) = c.as_ref()
            && (*v, *l) == (view, level)
        {
            return Ok(cv.clone());
        }
        let cv = Arc::new(py.detach(|| self.r.classic_view(view, level)).py(py)?);
        if let Ok(mut c) = self.view_cache.lock() {
            *c = Some((view, level, cv.clone()));
        }
        Ok(cv)
    }

    /// The classic image as linear values `[H·W·C]`, and `(W, H, C)`.
    fn classic_linear(
        &self,
        py: Python<'_>,
        view: u64,
        light: u64,
        level: u64,
    ) -> PyResult<(Vec<f32>, (usize, usize, usize))> {
        let cv = self.classic_view(py, view, level)?;
        let flat = py
            .detach(|| self.r.read_image_linear(view, light, level))
            .py(py)?;
        let img = py.detach(|| cv.rebuild(&flat));
        Ok((img, (cv.width(), cv.height(), cv.channels())))
    }

    fn dir_index(&self, py: Python<'_>, which: &str, theta: f64, phi: f64) -> PyResult<usize> {
        let m = self.r.meta();
        let dirs = if which == "view" {
            &m.views.directions
        } else {
            &m.lights.directions
        };
        find_direction(dirs, theta, phi).ok_or_else(|| {
            usage(
                py,
                format!("no {which} direction ({theta}°, {phi}°) in the file"),
            )
        })
    }

    fn optional_u32<'py>(
        &self,
        py: Python<'py>,
        name: &str,
        level: u64,
    ) -> PyResult<Option<Bound<'py, PyAny>>> {
        match self.r.array(name, level) {
            None => Ok(None),
            Some(_) => self.region(py, name, None, None, level).map(Some),
        }
    }
}

#[pymethods]
impl File {
    fn __repr__(&self) -> String {
        let m = self.r.meta();
        format!(
            "<fbtf.File {:?}: {} views x {} lights, flat {}x{}, reference {}x{}, {}{}>",
            self.path,
            m.views.len(),
            m.lights.len(),
            m.flat.width,
            m.flat.height,
            m.reference.width,
            m.reference.height,
            m.samples.encoding.name(),
            if self.r.is_factorized(0) {
                ", factorized"
            } else {
                ""
            }
        )
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&self, _args: &Bound<'_, pyo3::types::PyTuple>) {}

    /// The path the file was opened from.
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    /// The material's name.
    #[getter]
    fn name(&self) -> &str {
        &self.r.meta().material.name
    }

    /// `(major, minor)` format version of the file.
    #[getter]
    fn version(&self) -> (u16, u16) {
        (1, self.r.header().minor_version)
    }

    /// The metadata document (spec §7) as a dict.
    #[getter]
    fn metadata<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(self.r.meta()).py(py)?;
        py.import("json")?.call_method1("loads", (text,))
    }

    /// Number of views `V`.
    #[getter]
    fn view_count(&self) -> usize {
        self.r.meta().views.len()
    }

    /// Number of lights `L`.
    #[getter]
    fn light_count(&self) -> usize {
        self.r.meta().lights.len()
    }

    /// View directions `[V, 2]`, `(θ, φ)` in degrees.
    #[getter]
    fn views<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        degrees(py, &self.r.meta().views.directions)
    }

    /// Light directions `[L, 2]`, `(θ, φ)` in degrees.
    #[getter]
    fn lights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        degrees(py, &self.r.meta().lights.directions)
    }

    /// View directions as unit vectors `[V, 3]` (spec §2.4, `+z` out of the surface).
    #[getter]
    fn view_vectors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors(py, &self.r.meta().views.directions)
    }

    /// Light directions as unit vectors `[L, 3]`.
    #[getter]
    fn light_vectors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors(py, &self.r.meta().lights.directions)
    }

    /// Reference (classic image) size `(W, H)` at level 0.
    #[getter]
    fn reference_size(&self) -> (u64, u64) {
        let m = self.r.meta();
        (m.reference.width, m.reference.height)
    }

    /// Flat size `(Wf, Hf)` at level 0.
    #[getter]
    fn flat_size(&self) -> (u64, u64) {
        let m = self.r.meta();
        (m.flat.width, m.flat.height)
    }

    /// Channel names, e.g. `["R", "G", "B"]`.
    #[getter]
    fn channels(&self) -> Vec<String> {
        self.r.meta().samples.channels.clone()
    }

    /// Sample encoding: `"u8_srgb"`, `"f16_linear"` or `"f32_linear"`.
    #[getter]
    fn encoding_name(&self) -> &'static str {
        self.encoding().name()
    }

    /// Resolution levels of the reflectance (stored or factorized), finest first.
    #[getter]
    fn levels(&self) -> Vec<u64> {
        self.r.reflectance_levels()
    }

    /// Whether the file has a VDIM (`vdim_ref` and offsets, stored or cast) at `level`.
    #[pyo3(signature = (level = 0))]
    fn has_vdim(&self, level: u64) -> bool {
        self.r.array(layers::VDIM_REF, level).is_some() && self.r.has_vdim_offsets(level)
    }

    /// Whether the reflectance at `level` is stored as factors (spec §9.11).
    #[pyo3(signature = (level = 0))]
    fn is_factorized(&self, level: u64) -> bool {
        self.r.is_factorized(level)
    }

    /// `[V, L, Hf, Wf, C]` of the reflectance at `level` (stored or factorized).
    #[pyo3(signature = (level = 0))]
    fn reflectance_shape(&self, py: Python<'_>, level: u64) -> PyResult<[usize; 5]> {
        self.shape(py, level)
    }

    /// The arrays of the file: dicts with `name`, `level`, `dtype`, `shape`, `chunk_shape`,
    /// `critical`, `stored_bytes`, `raw_bytes`.
    #[getter]
    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for (_, a) in self.r.arrays() {
            let d = PyDict::new(py);
            d.set_item("name", &a.spec.name)?;
            d.set_item("level", a.spec.level)?;
            d.set_item("dtype", a.spec.dtype.name())?;
            d.set_item("shape", a.spec.shape.clone())?;
            d.set_item("chunk_shape", a.grid.chunk_shape().to_vec())?;
            d.set_item("critical", a.spec.critical)?;
            d.set_item("stored_bytes", a.stored_bytes)?;
            d.set_item("raw_bytes", a.raw_bytes)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The classic image of `(view, light)` rebuilt through the VDIM (eq. 5.1, `fbtf::rebuild`),
    /// `[H, W, C]` in texel order (row `j = 0` first, the bottom of an image file).
    #[pyo3(signature = (view, light, level = 0, output = "linear"))]
    fn image<'py>(
        &self,
        py: Python<'py>,
        view: u64,
        light: u64,
        level: u64,
        output: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let (img, (w, h, c)) = self.classic_linear(py, view, light, level)?;
        linear_out(py, img, &[h, w, c], out)
    }

    /// The flat image of `(view, light)`: `[Hf, Wf, C]`, texel order.
    #[pyo3(signature = (view, light, level = 0, output = "linear"))]
    fn flat_image<'py>(
        &self,
        py: Python<'py>,
        view: u64,
        light: u64,
        level: u64,
        output: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let s = self.shape(py, level)?;
        let shape = [s[2], s[3], s[4]];
        self.reflectance_region(
            py,
            [view as usize, light as usize, 0, 0, 0],
            [1, 1, s[2], s[3], s[4]],
            level,
            out,
            &shape,
        )
    }

    /// The classic ABRDF of reference texel `(i, j)` (column, row): `[V, L, C]`, each view's
    /// samples looked up through its VDIM exactly as [`File::image`] does.
    #[pyo3(signature = (i, j, level = 0, output = "linear"))]
    fn abrdf<'py>(
        &self,
        py: Python<'py>,
        i: u64,
        j: u64,
        level: u64,
        output: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let s = self.shape(py, level)?;
        let v = py
            .detach(|| self.r.read_classic_abrdf_linear(i, j, level))
            .py(py)?;
        linear_out(py, v, &[s[0], s[1], s[4]], out)
    }

    /// The ABRDF of flat texel `(x, y)` (column, row): `[V, L, C]`.
    #[pyo3(signature = (x, y, level = 0, output = "linear"))]
    fn flat_abrdf<'py>(
        &self,
        py: Python<'py>,
        x: usize,
        y: usize,
        level: u64,
        output: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let s = self.shape(py, level)?;
        let shape = [s[0], s[1], s[4]];
        self.reflectance_region(
            py,
            [0, 0, y, x, 0],
            [s[0], s[1], 1, 1, s[4]],
            level,
            out,
            &shape,
        )
    }

    /// A box of the reflectance `[V, L, Hf, Wf, C]` from `start` of size `extent`, shaped as
    /// `extent` (or `shape`).
    #[pyo3(signature = (start, extent, level = 0, output = "linear", shape = None))]
    fn read_reflectance<'py>(
        &self,
        py: Python<'py>,
        start: [usize; 5],
        extent: [usize; 5],
        level: u64,
        output: &str,
        shape: Option<Vec<usize>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let shape = shape.unwrap_or_else(|| extent.to_vec());
        self.reflectance_region(py, start, extent, level, out, &shape)
    }

    /// The visibility mask of `view`: `bool [Hf, Wf]` (true = defined sample); all true without
    /// a `mask` array (spec §9.2).
    #[pyo3(signature = (view, level = 0))]
    fn mask<'py>(&self, py: Python<'py>, view: u64, level: u64) -> PyResult<Bound<'py, PyAny>> {
        let s = self.shape(py, level)?;
        let m = py.detach(|| self.r.read_mask(view, level)).py(py)?;
        let b: Vec<bool> = m.into_iter().map(|x| x != 0).collect();
        ndarray(py, b, &[s[2], s[3]])
    }

    /// `R(i, j) + Δ_view(i, j)`: the flat coordinates each reference texel shows in `view`,
    /// `float32 [H, W, 2]` (unwrapped; spec §9.3).
    #[pyo3(signature = (view, level = 0))]
    fn vdim<'py>(&self, py: Python<'py>, view: u64, level: u64) -> PyResult<Bound<'py, PyAny>> {
        let (r, d, h, w) = py
            .detach(|| -> fbtf::Result<_> {
                let id = self.r.array(layers::VDIM_REF, level).ok_or_else(|| {
                    fbtf::Error::Usage(format!("no vdim_ref array at level {level}"))
                })?;
                let s = &self.r.info(id).spec.shape;
                Ok((
                    self.r.read_vdim_ref(level)?,
                    self.r.read_vdim_offset(view, level)?,
                    s[0] as usize,
                    s[1] as usize,
                ))
            })
            .py(py)?;
        let sum: Vec<f32> = r.iter().zip(&d).map(|(a, b)| a + b).collect();
        ndarray(py, sum, &[h, w, 2])
    }

    /// `vdim_ref`: `float32 [H, W, 2]`, or None.
    #[pyo3(signature = (level = 0))]
    fn vdim_ref<'py>(&self, py: Python<'py>, level: u64) -> PyResult<Option<Bound<'py, PyAny>>> {
        match self.r.array(layers::VDIM_REF, level) {
            None => Ok(None),
            Some(_) => self
                .region(py, layers::VDIM_REF, None, None, level)
                .map(Some),
        }
    }

    /// `vdim_offset` of one view as `float32 [H, W, 2]` (stored `f16` offsets widened).
    #[pyo3(signature = (view, level = 0))]
    fn vdim_offset<'py>(
        &self,
        py: Python<'py>,
        view: u64,
        level: u64,
    ) -> PyResult<Bound<'py, PyAny>> {
        if !self.r.has_vdim_offsets(level) {
            return Err(usage(
                py,
                format!("no vdim_offset (stored or cast) at level {level}"),
            ));
        }
        let v = py.detach(|| self.r.read_vdim_offset(view, level)).py(py)?;
        let m = self.r.meta();
        let (w, h) = (
            layers::level_size(m.reference.width, level) as usize,
            layers::level_size(m.reference.height, level) as usize,
        );
        ndarray(py, v, &[h, w, 2])
    }

    /// `vdim_grid` (spec §9.4) as `(values float32 [Gθ, Gφ, H, W, 3], theta_max_deg)`, or None.
    #[pyo3(signature = (level = 0))]
    fn vdim_grid<'py>(
        &self,
        py: Python<'py>,
        level: u64,
    ) -> PyResult<Option<(Bound<'py, PyAny>, f64)>> {
        let g = py.detach(|| self.r.read_vdim_grid(level)).py(py)?;
        match g {
            None => Ok(None),
            Some(g) => Ok(Some((
                ndarray(py, g.values, &[g.g_theta, g.g_phi, g.height, g.width, 3])?,
                g.theta_max_deg,
            ))),
        }
    }

    /// The heightfield `meso_height` (`float32 [Hm, Wm]`, tile widths), or None.
    #[pyo3(signature = (level = 0))]
    fn height<'py>(&self, py: Python<'py>, level: u64) -> PyResult<Option<Bound<'py, PyAny>>> {
        let h = py.detach(|| self.r.read_height(level)).py(py)?;
        h.map(|h| ndarray(py, h.values, &[h.height, h.width]))
            .transpose()
    }

    /// The tile mesh as a dict `vertices float32 [N, 3]`, `uv float32 [N, 2]`,
    /// `triangles uint32 [T, 3]`, or None.
    fn mesh<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(m) = py.detach(|| self.r.read_mesh()).py(py)? else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        let n = m.positions.len();
        let t = m.triangles.len();
        d.set_item(
            "vertices",
            ndarray(py, m.positions.into_iter().flatten().collect(), &[n, 3])?,
        )?;
        d.set_item(
            "uv",
            ndarray(py, m.uv.into_iter().flatten().collect(), &[n, 2])?,
        )?;
        d.set_item(
            "triangles",
            ndarray(py, m.triangles.into_iter().flatten().collect(), &[t, 3])?,
        )?;
        Ok(Some(d))
    }

    /// The quantized appearance words `appearance_q` (`uint32 [Hf, Wf]`), or None.
    #[pyo3(signature = (level = 0))]
    fn appearance_q<'py>(
        &self,
        py: Python<'py>,
        level: u64,
    ) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.optional_u32(py, layers::APPEARANCE_Q, level)
    }

    /// A box of any array, as stored (`bit` arrays as `bool`): `start` and `extent` default to the
    /// whole array.
    #[pyo3(signature = (name, start = None, extent = None, level = 0))]
    fn region<'py>(
        &self,
        py: Python<'py>,
        name: &str,
        start: Option<Vec<u64>>,
        extent: Option<Vec<u64>>,
        level: u64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let id = self
            .r
            .array(name, level)
            .ok_or_else(|| usage(py, format!("no array {name}@{level} in the file")))?;
        let info = self.r.info(id);
        let full = info.spec.shape.clone();
        let start = start.unwrap_or_else(|| vec![0; full.len()]);
        let extent = extent.unwrap_or_else(|| full.clone());
        let shape: Vec<usize> = extent.iter().map(|&x| x as usize).collect();
        let dtype = info.spec.dtype;
        let raw = py
            .detach(|| self.r.read_region(id, &start, &extent))
            .py(py)?;
        let le = |n: usize| raw.chunks_exact(n);
        match dtype {
            DType::U8 => ndarray(py, raw, &shape),
            DType::Bit => ndarray(py, raw.iter().map(|&b| b != 0).collect(), &shape),
            DType::U16 => ndarray(
                py,
                le(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect(),
                &shape,
            ),
            DType::U32 => ndarray(
                py,
                le(4)
                    .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                &shape,
            ),
            DType::F16 => ndarray(
                py,
                le(2).map(|c| f16::from_le_bytes([c[0], c[1]])).collect(),
                &shape,
            ),
            DType::F32 => ndarray(py, fbtf::to_f32(DType::F32, &raw), &shape),
        }
    }

    /// The classic image for light `(tl, pl)` and view `(tv, pv)` in degrees, as
    /// btf-extractor's `angles_to_image(tl, pl, tv, pv)` takes them: `uint8 [H, W, 3]`, row 0 at
    /// the top; RGB, or BGR (OpenCV's order, as btf-extractor returns) with `bgr=True`.
    #[pyo3(signature = (tl, pl, tv, pv, bgr = false, output = "srgb", level = 0))]
    #[allow(clippy::too_many_arguments)] // btf-extractor's four angles plus the options
    fn angles_to_image<'py>(
        &self,
        py: Python<'py>,
        tl: f64,
        pl: f64,
        tv: f64,
        pv: f64,
        bgr: bool,
        output: &str,
        level: u64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let v = self.dir_index(py, "view", tv, pv)? as u64;
        let l = self.dir_index(py, "light", tl, pl)? as u64;
        let (img, (w, h, c)) = self.classic_linear(py, v, l, level)?;
        let img = to_image_order(&img, w, h, c, bgr);
        linear_out(py, img, &[h, w, c], out)
    }

    /// The index of the view `(θ, φ)` (degrees, within 1e-6°, φ free at θ = 0).
    fn view_index(&self, py: Python<'_>, theta: f64, phi: f64) -> PyResult<usize> {
        self.dir_index(py, "view", theta, phi)
    }

    /// The index of the light `(θ, φ)`.
    fn light_index(&self, py: Python<'_>, theta: f64, phi: f64) -> PyResult<usize> {
        self.dir_index(py, "light", theta, phi)
    }

    /// Every tile of every array decoded and checksummed (spec §11.4); raises on the first
    /// error.
    fn verify(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.r.verify_data()).py(py)
    }

    /// A BTF sampler over one level (the renderer's 3 × 3 direction blending, `fbtf_gpu::cpu`).
    #[pyo3(signature = (level = None, max_bytes = None))]
    fn sampler(
        &self,
        py: Python<'_>,
        level: Option<u64>,
        max_bytes: Option<u64>,
    ) -> PyResult<crate::sampler::Sampler> {
        crate::sampler::Sampler::load(py, &self.r, level, max_bytes)
    }
}

impl File {
    fn reflectance_region<'py>(
        &self,
        py: Python<'py>,
        start: [usize; 5],
        extent: [usize; 5],
        level: u64,
        out: Output,
        shape: &[usize],
    ) -> PyResult<Bound<'py, PyAny>> {
        let (s, e) = (start.map(|x| x as u64), extent.map(|x| x as u64));
        let enc = self.encoding();
        match out {
            Output::Linear => {
                let n = checked_len(py, &extent)?;
                let mut v = vec![0f32; n];
                py.detach(|| self.r.read_reflectance_linear_into(level, &s, &e, &mut v))
                    .py(py)?;
                ndarray(py, v, shape)
            }
            Output::Srgb if enc == SampleEncoding::U8Srgb => {
                let raw = py
                    .detach(|| self.r.read_reflectance_region(level, &s, &e))
                    .py(py)?;
                ndarray(py, raw, shape)
            }
            Output::Srgb => {
                let n = checked_len(py, &extent)?;
                let mut v = vec![0f32; n];
                py.detach(|| self.r.read_reflectance_linear_into(level, &s, &e, &mut v))
                    .py(py)?;
                linear_out(py, v, shape, Output::Srgb)
            }
            Output::Stored => {
                let raw = py
                    .detach(|| self.r.read_reflectance_region(level, &s, &e))
                    .py(py)?;
                stored_out(py, enc, raw, shape)
            }
        }
    }
}

/// Elements of a box; the reader checks it against the array and the limits before anything is
/// allocated for real, so this only guards the multiplication.
fn checked_len(py: Python<'_>, extent: &[usize]) -> PyResult<usize> {
    let n = extent
        .iter()
        .try_fold(1usize, |a, &b| a.checked_mul(b))
        .ok_or_else(|| usage(py, "region size overflows"))?;
    // the reader refuses boxes over Limits::max_decoded_bytes; refuse before allocating
    if n > (1usize << 31) {
        return Err(usage(py, format!("a region of {n} samples is too large")));
    }
    Ok(n)
}

/// Opens a `.fbtf` file. Every structural rule of the spec is checked now, under the reader's
/// limits; with `verify_checksums=False` tile checksums are not checked on reads.
#[pyfunction]
#[pyo3(signature = (path, verify_checksums = true))]
pub fn open(py: Python<'_>, path: std::path::PathBuf, verify_checksums: bool) -> PyResult<File> {
    let opts = ReadOptions::default().with_verify_checksums(verify_checksums);
    let r = py.detach(|| Reader::open_with(&path, opts)).py(py)?;
    Ok(File {
        r,
        path: path.display().to_string(),
        view_cache: Mutex::new(None),
    })
}

/// Times `n` calls of one read made from Rust (no Python in the loop): the baseline of the
/// Python-call overhead in `bench/bench.py`. `what` is `"flat_abrdf"`, `"abrdf"`,
/// `"flat_image"` or `"image"`; returns seconds per call.
#[pyfunction]
pub fn bench_rust_calls(
    py: Python<'_>,
    file: &File,
    what: &str,
    a: u64,
    b: u64,
    n: usize,
) -> PyResult<f64> {
    let r = &file.r;
    let what = what.to_string();
    py.detach(move || -> fbtf::Result<f64> {
        // `File.image` keeps the last view's lookup: so does the baseline
        let view = match what.as_str() {
            "image" => Some(r.classic_view(a, 0)?),
            _ => None,
        };
        let t = std::time::Instant::now();
        for _ in 0..n.max(1) {
            let len = match what.as_str() {
                "flat_abrdf" => {
                    let s = r.reflectance_shape(0)?;
                    let mut v = vec![0f32; (s[0] * s[1] * s[4]) as usize];
                    r.read_abrdf_linear_into(a, b, 0, &mut v)?;
                    v.len()
                }
                "abrdf" => r.read_classic_abrdf_linear(a, b, 0)?.len(),
                "flat_image" => r.read_image_linear(a, b, 0)?.len(),
                "image" => match &view {
                    Some(cv) => cv.rebuild(&r.read_image_linear(a, b, 0)?).len(),
                    None => 0,
                },
                other => return Err(fbtf::Error::Usage(format!("unknown read {other:?}"))),
            };
            std::hint::black_box(len);
        }
        Ok(t.elapsed().as_secs_f64() / n.max(1) as f64)
    })
    .py(py)
}
