//! The reader's error classes (committed in the conformance suite as `FBnnnn-NAME.fbtf`): each
//! invalid file gives exactly its error kind; valid files read fully; the generator reproduces the
//! committed bytes.

use std::fs;
use std::path::PathBuf;

use fbtf::inspect::Inspect;
use fbtf::{ErrorKind, ReadOptions, Reader};
use fbtf_testkit::fixtures;

fn root() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/conformance"
    ))
}

/// Open and deep-verify; the first error's code.
fn first_code(bytes: Vec<u8>) -> Result<(), (Option<&'static str>, String)> {
    let r = Reader::from_source(bytes, ReadOptions::default())
        .map_err(|e| (e.code(), e.to_string()))?;
    r.verify_data().map_err(|e| (e.code(), e.to_string()))
}

#[test]
fn fixtures_are_reproducible() {
    for f in fixtures::all() {
        let name = match f.code {
            Some(code) => format!("{code}-{}", f.name),
            None => f.name.to_string(),
        };
        let path = root().join(name);
        let committed = fs::read(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e}; run `cargo run -p fbtf-testkit --example make_fixtures -- fixtures/conformance`",
                path.display()
            )
        });
        assert!(
            committed == f.bytes,
            "{} differs from its generator",
            path.display()
        );
    }
}

#[test]
fn every_invalid_fixture_gives_its_code() {
    let all = fixtures::all();
    let mut seen = std::collections::HashSet::new();
    for f in &all {
        let Some(code) = f.code else { continue };
        match first_code(f.bytes.clone()) {
            Ok(()) => panic!("{} ({}) was accepted, expected {code}", f.name, f.what),
            Err((got, msg)) => assert_eq!(got, Some(code), "{}: {msg}", f.name),
        }
        seen.insert(code);
    }
    assert!(seen.len() >= 40, "only {} codes covered", seen.len());
}

#[test]
fn valid_fixtures_read() {
    for f in fixtures::all().into_iter().filter(|f| f.code.is_none()) {
        first_code(f.bytes.clone()).unwrap_or_else(|e| panic!("{}: {e:?}", f.name));
    }
    let r = Reader::from_bytes(fs::read(root().join("valid-newer-minor.fbtf")).unwrap()).unwrap();
    let codes: Vec<&str> = r.notices().iter().map(|n| n.code).collect();
    assert_eq!(
        codes,
        vec!["FB1007", "FB2007", "FB3008", "FB4005"],
        "{:?}",
        r.notices()
    );
    assert_eq!(r.skipped_arrays().len(), 1);
}

#[test]
fn unsupported_is_distinct_from_malformed() {
    let f = fixtures::all()
        .into_iter()
        .find(|f| f.name == "future-major.fbtf")
        .unwrap();
    let e = Reader::from_bytes(f.bytes).unwrap_err();
    assert_eq!(
        e.kind(),
        ErrorKind::Unsupported(fbtf::UnsupportedKind::MajorVersion)
    );
    assert!(e.to_string().contains("major version '2'"), "{e}");
}

#[test]
fn metadata_over_the_format_cap() {
    // 16 MiB + 1 of metadata: refused from the index entry alone, before allocating for it.
    let base = fixtures::Model::parse(&fixtures::valid_small());
    let mut m = base.clone();
    let k = m.find(b"META");
    m.sections[k].bytes = vec![b' '; (16 << 20) + 1];
    let e = Reader::from_bytes(m.assemble()).unwrap_err();
    assert_eq!(e.code(), Some("FB3002"), "{e}");
    // Under the cap but over a tighter reader limit: a limit error, not a format error.
    let mut opts = ReadOptions::default();
    opts.limits.max_metadata_bytes = 100;
    let e = Reader::from_source(fixtures::valid_small(), opts).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::LimitExceeded, "{e}");
    assert!(e.to_string().contains("max_metadata_bytes"), "{e}");
}

/// The valid cast files (annex VC) give offsets: zeros for the zenith-most view, and the ridge
/// moves some texels in the other view (both files' second view is not at the zenith).
#[test]
fn the_valid_cast_files_cast_their_offsets() {
    for (name, layer) in [
        ("valid-vdim-cast.fbtf", "vdim_cast"),
        ("valid-vdim-cast-mesh.fbtf", "vdim_cast_mesh"),
    ] {
        let r = Reader::from_bytes(fs::read(root().join(name)).unwrap()).unwrap();
        assert!(r.array(layer, 0).is_some(), "{name}");
        assert!(r.has_vdim_offsets(0) && r.array("vdim_offset", 0).is_none());
        assert_eq!(r.vdim_cast_is_mesh(0), layer == "vdim_cast_mesh");
        let dirs = r.meta().views.directions.clone();
        let mut moved = 0;
        for (v, d) in dirs.iter().enumerate() {
            let off = r.read_vdim_offset(v as u64, 0).unwrap();
            assert_eq!(off.len(), 4 * 4 * 2);
            assert!(off.iter().all(|x| x.is_finite() && x.abs() <= 4.0));
            if d.theta == 0.0 {
                assert!(off.iter().all(|&x| x == 0.0), "{name}: the zenith view");
            } else {
                moved += off.iter().filter(|&&x| x != 0.0).count();
            }
        }
        assert!(
            moved > 0,
            "{name}: the relief moves some offsets ({dirs:?})"
        );
    }
}
