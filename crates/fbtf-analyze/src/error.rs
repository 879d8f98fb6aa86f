//! The errors of the analyses: the container's own error ([`fbtf::Error`], with its validation
//! code and location) kept as the source, wrapped in what was being read.

use std::path::Path;

/// An error of another crate of the workspace, kept with its source chain.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Every error of this crate. The message names the file and what was wrong; [`source`] leads
/// to the underlying error ([`fbtf::Error`], [`std::io::Error`], [`image::ImageError`], ...).
///
/// [`source`]: std::error::Error::source
#[non_exhaustive]
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The container refused a file or an operation (spec Appendix A code and location kept).
    #[error("{0}")]
    Fbtf(#[from] fbtf::Error),
    /// The factorized codec failed.
    #[error("{0}")]
    Compress(#[from] fbtf_compress::Error),
    /// An error in a named file or step: `CONTEXT: ERROR`.
    #[error("{context}: {source}")]
    Context {
        /// The file (or the step) the error belongs to.
        context: String,
        /// The error.
        #[source]
        source: Box<Error>,
    },
    /// Reading or writing a file failed.
    #[error("{what}: {source}")]
    Io {
        /// The file's path (or what was being made, such as a temporary folder).
        what: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// Encoding, decoding or saving an image failed.
    #[error("{what}: {source}")]
    Image {
        /// The image (a file name or the format).
        what: String,
        /// The underlying error.
        #[source]
        source: image::ImageError,
    },
    /// An error of the classic-BTF reader, the image codecs or the converter (`fbtf-classic`,
    /// `fbtf-convert`: several error types, kept with their sources).
    #[error("{0}")]
    Classic(#[source] BoxError),
    /// An error of the material synthesizer (`fbtf-synth`).
    #[error("{0}")]
    Synth(#[source] fbtf_synth::SynthError),
    /// The input cannot be analysed as asked (a missing array, other channels, directions of one
    /// input missing from the other, ...).
    #[error("{0}")]
    Input(String),
    /// An option outside its range.
    #[error("{0}")]
    Options(String),
}

impl Error {
    /// This error in `context` (a file, a view, a step): `CONTEXT: ERROR`.
    pub fn context(context: impl Into<String>, e: impl Into<Error>) -> Self {
        Error::Context {
            context: context.into(),
            source: Box::new(e.into()),
        }
    }

    /// This error in the file `path`.
    pub fn in_file(path: &Path, e: impl Into<Error>) -> Self {
        Self::context(path.display().to_string(), e)
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            what: path.display().to_string(),
            source,
        }
    }

    /// An input that cannot be analysed as asked.
    pub fn input(message: impl Into<String>) -> Self {
        Error::Input(message.into())
    }

    /// An option outside its range.
    pub fn options(message: impl Into<String>) -> Self {
        Error::Options(message.into())
    }

    /// An error of the classic-BTF reader or image codecs.
    pub fn classic(e: impl Into<BoxError>) -> Self {
        Error::Classic(e.into())
    }

    /// The container error at the end of the chain, if there is one.
    pub fn fbtf(&self) -> Option<&fbtf::Error> {
        match self {
            Error::Fbtf(e) => Some(e),
            Error::Context { source, .. } => source.fbtf(),
            _ => None,
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn the_container_error_survives_the_context() {
        let inner = fbtf::Reader::open(Path::new("/nonexistent/dir/x.fbtf")).unwrap_err();
        let e = Error::in_file(Path::new("x.fbtf"), inner);
        assert!(e.to_string().starts_with("x.fbtf: "), "{e}");
        assert_eq!(e.fbtf().map(fbtf::Error::kind), Some(fbtf::ErrorKind::Io));
        // through the standard chain too: Context -> Fbtf -> fbtf::Error -> io::Error
        let mut chain = Vec::new();
        let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(&e);
        while let Some(c) = cur {
            chain.push(c);
            cur = c.source();
        }
        assert_eq!(chain.len(), 4, "{chain:?}");
        assert!(chain[2].downcast_ref::<fbtf::Error>().is_some());
        assert!(chain[3].downcast_ref::<std::io::Error>().is_some());
    }

    #[test]
    fn a_boxed_error_keeps_its_own_sources() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = Error::classic(Error::io(Path::new("a.png"), io));
        assert_eq!(e.to_string(), "a.png: gone");
        let src = e.source().unwrap();
        assert!(src.downcast_ref::<Error>().is_some());
        assert!(
            src.source()
                .unwrap()
                .downcast_ref::<std::io::Error>()
                .is_some()
        );
    }
}
