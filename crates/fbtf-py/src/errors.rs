//! Rust errors as `fbtf.FbtfError`, carrying the spec's FB code (Appendix A).

use pyo3::prelude::*;

use crate::FbtfError;

/// The first [`fbtf::Error`] of an error's source chain: it holds the code and the location.
fn container_error<'a>(e: &'a (dyn std::error::Error + 'static)) -> Option<&'a fbtf::Error> {
    let mut cur = Some(e);
    while let Some(x) = cur {
        if let Some(f) = x.downcast_ref::<fbtf::Error>() {
            return Some(f);
        }
        cur = x.source();
    }
    None
}

fn kind_name(e: &fbtf::Error) -> &'static str {
    match e.kind() {
        fbtf::ErrorKind::Io => "io",
        fbtf::ErrorKind::Format(_) => "format",
        fbtf::ErrorKind::Unsupported(_) => "unsupported",
        fbtf::ErrorKind::LimitExceeded => "limit",
        _ => "usage",
    }
}

/// `FbtfError(message)` with `code`, `kind` and `location` set.
pub(crate) fn raise(
    py: Python<'_>,
    message: String,
    code: Option<&str>,
    kind: &str,
    location: Option<String>,
) -> PyErr {
    let err = FbtfError::new_err(message);
    let v = err.value(py);
    // setting attributes on a fresh exception instance cannot fail short of memory exhaustion;
    // the error is raised without them then
    let _ = v.setattr("code", code);
    let _ = v.setattr("kind", kind);
    let _ = v.setattr("location", location);
    err
}

/// Any error of the workspace crates: the code and location of the container error it wraps,
/// the given kind otherwise.
pub(crate) fn to_py(
    py: Python<'_>,
    e: &(dyn std::error::Error + 'static),
    fallback: &str,
) -> PyErr {
    let message = e.to_string();
    match container_error(e) {
        Some(f) => raise(
            py,
            message,
            f.code(),
            kind_name(f),
            f.location().map(ToString::to_string),
        ),
        None => {
            let kind = if e.downcast_ref::<std::io::Error>().is_some() {
                "io"
            } else {
                fallback
            };
            raise(py, message, None, kind, None)
        }
    }
}

/// [`to_py`] for results.
pub(crate) trait IntoPy<T> {
    /// The error as an `FbtfError` whose kind, when no container error says, is `fallback`.
    fn py_err(self, py: Python<'_>, fallback: &str) -> PyResult<T>;
    /// The same with kind `usage`.
    fn py(self, py: Python<'_>) -> PyResult<T>;
}

impl<T, E: std::error::Error + 'static> IntoPy<T> for Result<T, E> {
    fn py_err(self, py: Python<'_>, fallback: &str) -> PyResult<T> {
        self.map_err(|e| to_py(py, &e, fallback))
    }

    fn py(self, py: Python<'_>) -> PyResult<T> {
        self.py_err(py, "usage")
    }
}

/// A usage error (bad argument) as `FbtfError` of kind `usage`.
pub(crate) fn usage(py: Python<'_>, message: impl Into<String>) -> PyErr {
    raise(py, message.into(), None, "usage", None)
}
