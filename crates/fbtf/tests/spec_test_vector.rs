//! The spec's test vector (Appendix C) is parsed byte for byte, and the writer reproduces it.

use fbtf::inspect::Inspect;
use fbtf::{DType, Reader, layers};
use fbtf_testkit::test_vector;

fn spec_dump() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../spec/fbtf-1.md");
    let spec = std::fs::read_to_string(path).expect("spec/fbtf-1.md");
    let a = spec
        .find("<!-- test-vector-begin -->")
        .expect("begin marker");
    let b = spec.find("<!-- test-vector-end -->").expect("end marker");
    let block = &spec[a..b];
    let start = block.find("```text\n").expect("code fence") + "```text\n".len();
    let end = block[start..].find("```").expect("closing fence") + start;
    block[start..end].to_string()
}

#[test]
fn spec_test_vector() {
    let dump = spec_dump();
    let bytes = test_vector::parse_dump(&dump).expect("the spec's dump parses");
    // The writer reproduces the spec's bytes exactly, and the dump is what the example prints.
    assert_eq!(
        bytes,
        test_vector::build(),
        "writer output differs from spec Appendix C"
    );
    assert_eq!(dump, test_vector::dump(&bytes));

    let r = Reader::from_bytes(bytes.clone()).unwrap();
    assert_eq!(r.header().minor_version, 0);
    assert_eq!(r.header().file_length, bytes.len() as u64);
    assert_eq!(&bytes[..12], &fbtf::format::IDENTIFIER);
    let m = r.meta();
    assert_eq!(m.material.name, "tv");
    assert_eq!(m.views.len(), 1);
    assert_eq!(m.lights.directions[1].theta, 45.0);
    assert_eq!(m.lights.directions[1].phi, 90.0);
    let refl = r.array(layers::REFLECTANCE, 0).unwrap();
    assert_eq!(r.info(refl).spec.dtype, DType::U8);
    assert_eq!(r.read_image(0, 0, 0).unwrap(), vec![10, 20, 30, 40]);
    assert_eq!(r.read_image(0, 1, 0).unwrap(), vec![50, 60, 70, 80]);
    assert_eq!(r.read_abrdf(1, 0, 0).unwrap(), vec![20, 60]);
    assert_eq!(r.read_mask(0, 0).unwrap(), vec![1, 1, 1, 0]);
    // Checksums in the dump are recomputable by any XXH3-64 implementation.
    let t = r.tile_entries(refl)[0];
    assert_eq!(t.offset, 256);
    assert_eq!(
        t.checksum,
        fbtf::format::checksum(&bytes[256..260]),
        "tile 0 checksum"
    );
    r.verify_data().unwrap();
}
