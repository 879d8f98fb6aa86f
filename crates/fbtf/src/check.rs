//! Findings and the checker that either stops at the first error (the reader) or collects every
//! finding (the validator).

use crate::error::{Error, Location, Result};

/// Severity of a [`Finding`] (spec Appendix A).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// Informational.
    Info,
    /// Worth a look; the file is still valid.
    Warning,
    /// A rule is broken.
    Error,
}

impl Severity {
    /// `info`, `warning` or `error`.
    pub fn name(self) -> &'static str {
        match self {
            Severity::Info => "info",
            Severity::Warning => "warning",
            Severity::Error => "error",
        }
    }
}

/// One finding: a rule's code (spec Appendix A), its severity, where, and what was found against
/// what was expected.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Finding {
    /// Code of spec Appendix A.
    pub code: &'static str,
    /// Severity.
    pub severity: Severity,
    /// Where.
    #[serde(serialize_with = "location_text")]
    pub location: Location,
    /// What.
    pub message: String,
}

fn location_text<S: serde::Serializer>(l: &Location, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&l.to_string())
}

impl Finding {
    /// The finding an error stands for (severity error).
    pub fn from_error(e: &Error) -> Finding {
        let message = match e {
            Error::Format { message, .. } | Error::Unsupported { message, .. } => message.clone(),
            Error::LimitExceeded {
                limit, found, max, ..
            } => format!("needs {found} but Limits::{limit} is {max}"),
            other => other.to_string(),
        };
        Finding {
            code: e.code().unwrap_or("FB0000"),
            severity: Severity::Error,
            location: e.location().cloned().unwrap_or_default(),
            message,
        }
    }
}

/// Either strict (the first error stops) or collecting (every finding kept, up to a cap).
#[derive(Debug)]
pub struct Checker {
    collect: bool,
    cap: usize,
    /// Findings so far (errors only in collecting mode; infos and warnings in both).
    pub findings: Vec<Finding>,
    /// Whether findings were dropped because of the cap.
    pub truncated: bool,
}

impl Checker {
    /// Stop at the first error.
    pub fn strict() -> Self {
        Checker {
            collect: false,
            cap: usize::MAX,
            findings: Vec::new(),
            truncated: false,
        }
    }

    /// Collect every finding, keeping at most `cap`.
    pub fn collecting(cap: usize) -> Self {
        Checker {
            collect: true,
            cap,
            findings: Vec::new(),
            truncated: false,
        }
    }

    /// Whether this checker collects.
    pub fn is_collecting(&self) -> bool {
        self.collect
    }

    fn push(&mut self, f: Finding) {
        if self.findings.len() < self.cap {
            self.findings.push(f);
        } else {
            self.truncated = true;
        }
    }

    /// Report an error: strict mode returns it, collecting mode records it and goes on.
    pub fn report(&mut self, e: Error) -> Result<()> {
        if !self.collect || matches!(e, Error::Io { .. } | Error::Usage(_)) {
            return Err(e);
        }
        self.push(Finding::from_error(&e));
        Ok(())
    }

    /// Record an info or a warning.
    pub fn note(&mut self, f: Finding) {
        self.push(f);
    }

    /// Report an error after which nothing more can be checked: `Err` in strict mode, `Ok(None)`
    /// after recording it otherwise.
    pub fn fatal<T>(&mut self, e: Error) -> Result<Option<T>> {
        self.report(e)?;
        Ok(None)
    }

    /// Number of error findings.
    pub fn errors(&self) -> usize {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Error)
            .count()
    }
}
