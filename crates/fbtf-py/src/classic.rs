//! `fbtf.open_classic(source)`: a classic BTF (Bonn-style image set) with the image and ABRDF
//! reads of `fbtf.open`, over `fbtf_classic`'s catalogue.
//!
//! Everything goes through [`fbtf_classic::Catalog`]'s public reads ([`Catalog::read_image`]
//! decodes one image): any source the catalogue learns to read (a folder, a zip, a manifest, or
//! a kind added to `fbtf_classic::scan` later, such as UBO2014 `.btf` files) is read here with
//! no change.

use std::path::PathBuf;

use pyo3::prelude::*;
use rayon::prelude::*;

use fbtf_classic::{Catalog, ImportOptions};

use crate::errors::{IntoPy, usage};
use crate::file::{Output, degrees, find_direction, linear_out, to_image_order, vectors};

/// A classic BTF: one image per (view, light), read lazily. The scan has read every image's
/// header and built the (view, light) → file index once; an image read decodes one file, an
/// ABRDF read decodes each file once (in parallel) and keeps only the texels asked for.
#[pyclass(frozen, module = "fbtf._native")]
pub struct ClassicSet {
    cat: Catalog,
}

impl ClassicSet {
    fn dir_index(&self, py: Python<'_>, which: &str, theta: f64, phi: f64) -> PyResult<usize> {
        let dirs = if which == "view" {
            &self.cat.views
        } else {
            &self.cat.lights
        };
        find_direction(dirs, theta, phi).ok_or_else(|| {
            usage(
                py,
                format!("no {which} direction ({theta}°, {phi}°) in the set"),
            )
        })
    }

    /// `[N][V][L][3]` linear values of the texels `(i, j)`, every image decoded once.
    fn gather(&self, py: Python<'_>, texels: &[(usize, usize)]) -> PyResult<Vec<f32>> {
        let (w, h) = (self.cat.width, self.cat.height);
        if let Some(&(i, j)) = texels.iter().find(|&&(i, j)| i >= w || j >= h) {
            return Err(usage(
                py,
                format!("texel ({i}, {j}) outside the {w}x{h} images"),
            ));
        }
        let (nv, nl) = (self.cat.view_count(), self.cat.light_count());
        let pairs: Vec<(usize, usize)> =
            (0..nv).flat_map(|v| (0..nl).map(move |l| (v, l))).collect();
        let per_pair = py
            .detach(|| {
                pairs
                    .par_iter()
                    .map(|&(v, l)| {
                        let img = self.cat.read_image(v, l)?;
                        Ok(texels
                            .iter()
                            .flat_map(|&(i, j)| {
                                let k = (j * w + i) * 3;
                                [img.rgb[k], img.rgb[k + 1], img.rgb[k + 2]]
                            })
                            .collect::<Vec<f32>>())
                    })
                    .collect::<Result<Vec<Vec<f32>>, fbtf_classic::Error>>()
            })
            .py_err(py, "image")?;
        let n = texels.len();
        let mut out = vec![0f32; n * nv * nl * 3];
        for (p, vals) in per_pair.iter().enumerate() {
            for t in 0..n {
                let dst = (t * nv * nl + p) * 3;
                out[dst..dst + 3].copy_from_slice(&vals[t * 3..t * 3 + 3]);
            }
        }
        Ok(out)
    }
}

#[pymethods]
impl ClassicSet {
    fn __repr__(&self) -> String {
        format!(
            "<fbtf.ClassicSet {:?}: {} views x {} lights, {}x{} {:?}>",
            self.cat.source_name,
            self.cat.view_count(),
            self.cat.light_count(),
            self.cat.width,
            self.cat.height,
            self.cat.format
        )
    }

    /// The source's name (its file or folder name).
    #[getter]
    fn name(&self) -> &str {
        &self.cat.source_name
    }

    /// Number of views `V`.
    #[getter]
    fn view_count(&self) -> usize {
        self.cat.view_count()
    }

    /// Number of lights `L`.
    #[getter]
    fn light_count(&self) -> usize {
        self.cat.light_count()
    }

    /// View directions `[V, 2]`, `(θ, φ)` in degrees, θ then φ increasing.
    #[getter]
    fn views<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        degrees(py, &self.cat.views)
    }

    /// Light directions `[L, 2]`, `(θ, φ)` in degrees.
    #[getter]
    fn lights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        degrees(py, &self.cat.lights)
    }

    /// View directions as unit vectors `[V, 3]`.
    #[getter]
    fn view_vectors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors(py, &self.cat.views)
    }

    /// Light directions as unit vectors `[L, 3]`.
    #[getter]
    fn light_vectors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        vectors(py, &self.cat.lights)
    }

    /// Image size `(W, H)`.
    #[getter]
    fn reference_size(&self) -> (usize, usize) {
        (self.cat.width, self.cat.height)
    }

    /// The images' format: `"jpg"`, `"png"`, `"exr"` or `"hdr"`.
    #[getter]
    fn format(&self) -> &'static str {
        self.cat.format.extension()
    }

    /// Pairs filled from another light (`allow_missing=True`): `(view, light, from_light)`.
    #[getter]
    fn filled(&self) -> Vec<(usize, usize, usize)> {
        self.cat
            .filled
            .iter()
            .map(|f| (f.view, f.light, f.from_light))
            .collect()
    }

    /// Files of the source that were neither images nor named by angles.
    #[getter]
    fn ignored(&self) -> Vec<String> {
        self.cat.ignored.clone()
    }

    /// The file name of image `(view, light)` inside the source.
    fn file_name(&self, py: Python<'_>, view: usize, light: usize) -> PyResult<String> {
        if view >= self.cat.view_count() || light >= self.cat.light_count() {
            return Err(usage(
                py,
                format!("(view {view}, light {light}) outside the set"),
            ));
        }
        Ok(self.cat.name(view, light).to_string())
    }

    /// The image of `(view, light)`: `[H, W, 3]` in texel order (row `j = 0` first, the bottom
    /// of the image file), linear `float32` or `uint8` sRGB codes (8-bit sources give their own
    /// codes back exactly).
    #[pyo3(signature = (view, light, output = "linear"))]
    fn image<'py>(
        &self,
        py: Python<'py>,
        view: usize,
        light: usize,
        output: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let img = py
            .detach(|| self.cat.read_image(view, light))
            .py_err(py, "image")?;
        linear_out(py, img.rgb, &[img.height, img.width, 3], out)
    }

    /// The ABRDF of texel `(i, j)` (column, row from the bottom): `[V, L, 3]`.
    #[pyo3(signature = (i, j, output = "linear"))]
    fn abrdf<'py>(
        &self,
        py: Python<'py>,
        i: usize,
        j: usize,
        output: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let v = self.gather(py, &[(i, j)])?;
        linear_out(
            py,
            v,
            &[self.cat.view_count(), self.cat.light_count(), 3],
            out,
        )
    }

    /// The ABRDFs of several texels `[(i, j), ...]` in one pass over the images:
    /// `[N, V, L, 3]`.
    #[pyo3(signature = (texels, output = "linear"))]
    fn abrdfs<'py>(
        &self,
        py: Python<'py>,
        texels: Vec<(usize, usize)>,
        output: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let v = self.gather(py, &texels)?;
        linear_out(
            py,
            v,
            &[
                texels.len(),
                self.cat.view_count(),
                self.cat.light_count(),
                3,
            ],
            out,
        )
    }

    /// The image for light `(tl, pl)` and view `(tv, pv)` in degrees (btf-extractor's
    /// arguments): `[H, W, 3]`, row 0 at the top, RGB or (`bgr=True`) BGR.
    #[pyo3(signature = (tl, pl, tv, pv, bgr = false, output = "srgb"))]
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
    ) -> PyResult<Bound<'py, PyAny>> {
        let out = Output::parse(py, output)?;
        let v = self.dir_index(py, "view", tv, pv)?;
        let l = self.dir_index(py, "light", tl, pl)?;
        let img = py
            .detach(|| self.cat.read_image(v, l))
            .py_err(py, "image")?;
        let top = to_image_order(&img.rgb, img.width, img.height, 3, bgr);
        linear_out(py, top, &[img.height, img.width, 3], out)
    }

    /// The index of the view `(θ, φ)`.
    fn view_index(&self, py: Python<'_>, theta: f64, phi: f64) -> PyResult<usize> {
        self.dir_index(py, "view", theta, phi)
    }

    /// The index of the light `(θ, φ)`.
    fn light_index(&self, py: Python<'_>, theta: f64, phi: f64) -> PyResult<usize> {
        self.dir_index(py, "light", theta, phi)
    }
}

/// Opens a classic BTF: a folder or zip of images named by their angles, or a manifest
/// (`.csv`/`.json`). Every problem of the source (missing pairs, duplicates, mixed sizes,
/// unreadable files) is reported together, by file name, in one `FbtfError` of kind `import`.
#[pyfunction]
#[pyo3(signature = (source, allow_missing = false))]
pub fn open_classic(py: Python<'_>, source: PathBuf, allow_missing: bool) -> PyResult<ClassicSet> {
    let cat = py
        .detach(|| fbtf_classic::scan(&source, &ImportOptions { allow_missing }))
        .py_err(py, "import")?;
    Ok(ClassicSet { cat })
}
