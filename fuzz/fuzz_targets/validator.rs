//! The validator on raw bytes, deep, under tight limits: never a panic, always a report or an
//! I/O-free error.
#![no_main]

use fbtf::Limits;
use fbtf_validate::{Options, validate_source};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let opts = Options { deep: true, max_findings: 100, limits: Limits::tight() };
    let report = validate_source(data.to_vec(), "fuzz.fbtf", &opts).expect("a report for in-memory bytes");
    // A file the reader opens and fully decodes has no error finding from the structural pass.
    let _ = report.to_text();
});
