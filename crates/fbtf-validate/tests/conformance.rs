//! The conformance suite: every code of spec Appendix A has a file; codes are unique; every
//! committed file and golden output is what the generator and the validator produce now; each
//! finding carries the severity the spec gives its code.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::PathBuf;

use fbtf_testkit::{conformance, conformance_outputs};
use fbtf_validate::{Options, validate_source};

fn dir() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/conformance"
    ))
}

/// Code → severity, from the spec's Appendix A table; panics on a repeated code.
fn spec_codes() -> BTreeMap<String, String> {
    let spec =
        fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../spec/fbtf-1.md")).unwrap();
    let a = spec.find("## Appendix A.").expect("Appendix A");
    let b = spec[a..].find("## Appendix B.").expect("Appendix B") + a;
    let mut codes = BTreeMap::new();
    for line in spec[a..b].lines().filter(|l| l.starts_with("| FB")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (code, severity) = (cells[1].to_string(), cells[2].to_string());
        assert!(
            codes.insert(code.clone(), severity).is_none(),
            "code {code} used by two rules"
        );
    }
    codes
}

#[test]
fn every_code_has_a_conformance_file() {
    let codes = spec_codes();
    assert!(codes.len() >= 60, "{} codes", codes.len());
    let cases = conformance::all();
    let covered: BTreeSet<&str> = cases.iter().filter_map(|c| c.code).collect();
    let missing: Vec<&String> = codes
        .keys()
        .filter(|c| !covered.contains(c.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "codes without a conformance file: {missing:?}"
    );
    let names: BTreeSet<&str> = cases.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names.len(), cases.len(), "two cases share a file name");
}

#[test]
fn each_file_reports_its_code_with_the_spec_severity() {
    let codes = spec_codes();
    let opts = Options {
        deep: true,
        ..Options::default()
    };
    for c in conformance::all() {
        let r = validate_source(c.bytes.clone(), &c.name, &opts).unwrap();
        for f in &r.findings {
            let sev = codes
                .get(f.code)
                .unwrap_or_else(|| panic!("{}: code {} is not in the spec", c.name, f.code));
            assert_eq!(
                sev,
                f.severity.name(),
                "{}: {} has severity {}",
                c.name,
                f.code,
                f.severity.name()
            );
        }
        match c.code {
            None => assert!(r.valid, "{} should be valid: {}", c.name, r.to_text()),
            Some(code) => {
                assert!(
                    r.findings.iter().any(|f| f.code == code),
                    "{} does not report {code}: {}",
                    c.name,
                    r.to_text()
                );
                if codes[code] == "error" {
                    assert!(!r.valid, "{}", c.name);
                } else {
                    assert!(
                        r.valid,
                        "{} only has a {} to report: {}",
                        c.name,
                        codes[code],
                        r.to_text()
                    );
                }
            }
        }
    }
}

#[test]
fn committed_files_and_golden_outputs_match() {
    let update = std::env::var_os("FBTF_UPDATE_GOLDEN").is_some();
    let mut expected = BTreeSet::new();
    for c in conformance::all() {
        if c.generated_only {
            continue;
        }
        let stem = c.name.trim_end_matches(".fbtf").to_string();
        let (text, json) = conformance_outputs(&c);
        for (name, bytes) in [
            (c.name.clone(), c.bytes.clone()),
            (format!("{stem}.txt"), text.into_bytes()),
            (format!("{stem}.json"), json.into_bytes()),
        ] {
            let path = dir().join(&name);
            if update {
                fs::create_dir_all(dir()).unwrap();
                fs::write(&path, &bytes).unwrap();
            }
            let committed = fs::read(&path).unwrap_or_else(|e| {
                panic!("{}: {e}; regenerate with `cargo run -p fbtf-testkit --example make_fixtures -- fixtures/conformance`", path.display())
            });
            assert!(
                committed == bytes,
                "{} differs from what the validator prints now",
                path.display()
            );
            expected.insert(name);
        }
    }
    for e in fs::read_dir(dir()).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(
            name == "README.md" || expected.contains(&name),
            "stale conformance file {name}"
        );
    }
}

/// Spec §13: the strict reader (open, then the full check of §11.4) stops at the first error the
/// validator reports, for every file of the suite; value rules (FB6xxx) are the validator's only.
#[test]
fn the_strict_reader_stops_at_the_validators_first_error() {
    let opts = Options {
        deep: true,
        ..Options::default()
    };
    for c in conformance::all() {
        let r = validate_source(c.bytes.clone(), &c.name, &opts).unwrap();
        let first = r
            .findings
            .iter()
            .find(|f| f.severity.name() == "error")
            .map(|f| f.code)
            .filter(|code| !code.starts_with("FB6"));
        let strict = fbtf::Reader::from_source(c.bytes.clone(), fbtf::ReadOptions::default())
            .and_then(|reader| reader.verify_data());
        let got = strict.as_ref().err().map(|e| e.code().unwrap_or("none"));
        assert_eq!(
            got,
            first,
            "{}: the reader says {strict:?}, the validator {}",
            c.name,
            r.to_text()
        );
    }
}
