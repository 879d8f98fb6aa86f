//! Helpers shared by the end-to-end tests: run the built `fbtf` binary and read its output.
#![allow(dead_code)] // each test file uses the helpers it needs

use std::path::Path;
use std::process::{Command, Output};

/// Runs `fbtf ARGS...` and waits for it.
pub fn fbtf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fbtf"))
        .args(args)
        .output()
        .expect("run fbtf")
}

/// Standard output followed by standard error, for assertions and failure messages.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A path as the `&str` argument of a command line.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
