//! The native part of the Python package `fbtf` (`fbtf._native`), built by maturin.
//!
//! The Python API is documented in `python/fbtf/` (docstrings, `.pyi` stubs) and `docs/python.md`;
//! everything here is a thin layer over the workspace crates: [`fbtf::Reader`] and
//! [`fbtf::Writer`] for `.fbtf` files, [`fbtf_classic`] for Bonn-style image sets,
//! [`fbtf_convert`], [`fbtf_compress`], [`fbtf_validate`], and [`fbtf_gpu::cpu`] for the BTF
//! sampling of the Mitsuba plugin. Long calls release the GIL; arrays handed to Python are
//! moved into NumPy, not copied.

use pyo3::exceptions::PyException;
use pyo3::prelude::*;

mod classic;
mod convert;
mod errors;
mod file;
mod sampler;
mod write;

pyo3::create_exception!(
    _native,
    FbtfError,
    PyException,
    "An error of the fbtf tool chain. `code` is the rule of spec Appendix A (e.g. \"FB2008\") \
     when the error is about a file, else None; `kind` is one of \"format\", \"unsupported\", \
     \"limit\", \"io\", \"usage\", \"import\", \"image\"; `location` names the section, array, \
     tile and byte offset when known."
);

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FbtfError", m.py().get_type::<FbtfError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<file::File>()?;
    m.add_class::<classic::ClassicSet>()?;
    m.add_class::<sampler::Sampler>()?;
    m.add_function(wrap_pyfunction!(file::open, m)?)?;
    m.add_function(wrap_pyfunction!(classic::open_classic, m)?)?;
    m.add_function(wrap_pyfunction!(write::write, m)?)?;
    m.add_function(wrap_pyfunction!(convert::convert, m)?)?;
    m.add_function(wrap_pyfunction!(convert::compress, m)?)?;
    m.add_function(wrap_pyfunction!(convert::validate, m)?)?;
    m.add_function(wrap_pyfunction!(file::bench_rust_calls, m)?)?;
    m.add_function(wrap_pyfunction!(sampler::linear_to_srgb8, m)?)?;
    m.add_function(wrap_pyfunction!(sampler::srgb8_to_linear, m)?)?;
    Ok(())
}
