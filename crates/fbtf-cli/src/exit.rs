//! The exit codes of `fbtf`: one table for every subcommand.
//!
//! A subcommand's error is classified by the first error of its [`source`] chain that the table
//! knows: a container error ([`fbtf::Error`], by its kind), a command-line error ([`clap::Error`]),
//! an I/O error ([`std::io::Error`], or an image or JSON error that is one). Anything else (a
//! bad argument value, a PLY or classic-BTF input the command cannot use) is a usage error.
//!
//! [`source`]: std::error::Error::source

use std::error::Error;
use std::fmt;
use std::process::ExitCode;

/// The table as `fbtf --help` and the README print it.
pub const TABLE: &str = "\
Exit codes (every command):
  0  success (also when the reader of the standard output stops early, as `| head` does)
  1  a .fbtf input was refused: it breaks a rule of the spec, needs a feature this reader does
     not implement, or exceeds a reader limit (the FB code is printed); validate: some file
     has an error (or a warning, with --warnings-as-errors)
  2  usage: a bad flag or argument, or an input the command cannot use
  3  I/O: a file (or the standard output) could not be opened, read or written";

/// An exit code of the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Exit {
    /// 0: the command did what it was asked.
    Success = 0,
    /// 1: a `.fbtf` input breaks a rule of the spec (FB1xxx–FB8xxx), needs an unsupported feature,
    /// or exceeds a reader limit (FB9001); `validate` found errors.
    Invalid = 1,
    /// 2: the command line is wrong, or an argument or input cannot be used.
    Usage = 2,
    /// 3: a file could not be opened, read or written.
    Io = 3,
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> Self {
        ExitCode::from(e as u8)
    }
}

/// The code of an error: that of the first error of its chain the table knows, else
/// [`Exit::Usage`].
pub fn classify(e: &(dyn Error + 'static)) -> Exit {
    let mut cur = Some(e);
    while let Some(err) = cur {
        if let Some(code) = known(err) {
            return code;
        }
        cur = err.source();
    }
    Exit::Usage
}

fn known(e: &(dyn Error + 'static)) -> Option<Exit> {
    if let Some(f) = e.downcast_ref::<fbtf::Error>() {
        use fbtf::ErrorKind as K;
        return Some(match f.kind() {
            K::Format(_) | K::Unsupported(_) | K::LimitExceeded => Exit::Invalid,
            K::Io => Exit::Io,
            _ => Exit::Usage,
        });
    }
    if e.is::<clap::Error>() {
        return Some(Exit::Usage);
    }
    if e.is::<std::io::Error>() {
        return Some(Exit::Io);
    }
    if let Some(i) = e.downcast_ref::<image::ImageError>() {
        return matches!(i, image::ImageError::IoError(_)).then_some(Exit::Io);
    }
    if let Some(j) = e.downcast_ref::<serde_json::Error>() {
        return j.is_io().then_some(Exit::Io);
    }
    None
}

/// An error with what was being done (`CONTEXT: ERROR`); the error stays the source, so
/// [`classify`] still sees it.
#[derive(Debug)]
pub struct Context {
    context: String,
    source: Box<dyn Error + Send + Sync>,
}

impl fmt::Display for Context {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.context, self.source)
    }
}

impl Error for Context {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        Some(self.source.as_ref())
    }
}

/// `e` in `context`.
pub fn context(context: impl Into<String>, e: impl Into<Box<dyn Error + Send + Sync>>) -> Context {
    Context {
        context: context.into(),
        source: e.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_first_known_error_of_the_chain_decides() {
        let missing = fbtf::Reader::open(Path::new("/nonexistent/x.fbtf")).unwrap_err();
        assert_eq!(classify(&missing), Exit::Io);
        // wrapped twice, as a subcommand reports it
        let wrapped = context("x.fbtf", context("reading", missing));
        assert_eq!(classify(&wrapped), Exit::Io);
        assert!(wrapped.to_string().starts_with("x.fbtf: reading: "));

        let bytes = std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../fixtures/conformance/FB2008-section-checksum.fbtf"),
        )
        .unwrap();
        let bad = fbtf::Reader::from_bytes(bytes).unwrap_err();
        assert_eq!(bad.code(), Some("FB2008"));
        assert_eq!(classify(&context("f", bad)), Exit::Invalid);

        let plain: Box<dyn Error> = "--size must be in 8..=128".into();
        assert_eq!(classify(plain.as_ref()), Exit::Usage);
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "no");
        assert_eq!(classify(&context("out.png", io)), Exit::Io);
        let img = image::ImageError::IoError(std::io::Error::other("disk full"));
        assert_eq!(classify(&img), Exit::Io);
        let quant = fbtf_quant::Error::Ply {
            offset: 3,
            line: Some(1),
            message: "bad".into(),
        };
        assert_eq!(classify(&quant), Exit::Usage);
        let quant_io = fbtf_quant::Error::Io(std::io::Error::other("broken pipe"));
        assert_eq!(classify(&quant_io), Exit::Io);
        assert_eq!(ExitCode::from(Exit::Io), ExitCode::from(3));
    }
}
