//! Random access reads only the tiles it needs; every single-bit flip is detected; hostile
//! truncations never panic.

use std::collections::BTreeSet;

use fbtf::inspect::Inspect;
use fbtf::*;
use fbtf_testkit::fixtures;

fn material(v: u64, l: u64, n: u64, chunks: [u64; 5]) -> Vec<u8> {
    let dirs = |k: u64| {
        DirectionSet::from_list(
            (0..k)
                .map(|i| Direction::new(5.0 * i as f64, 0.0))
                .collect(),
        )
    };
    let meta = Metadata::new(
        "access",
        Resolution {
            width: n,
            height: n,
        },
        Resolution {
            width: n,
            height: n,
        },
        dirs(v),
        dirs(l),
        Samples::rgb(SampleEncoding::U8Srgb),
        Provenance::this_tool("test", vec![]),
    );
    let mut w = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    let shape = [v, l, n, n, 3];
    let id = w
        .add_array(ArraySpec::new("reflectance", 0, DType::U8, &shape, &chunks))
        .unwrap();
    let data: Vec<u8> = (0..shape.iter().product::<u64>())
        .map(|k| (k % 253) as u8 + 1)
        .collect();
    w.write_array(id, &data).unwrap();
    w.finish().unwrap()
}

/// Stored bytes of the tiles whose boxes meet `start + extent`.
fn needed(r: &Reader<Counting<Vec<u8>>>, start: &[u64], ext: &[u64]) -> (u64, usize) {
    let id = r.array("reflectance", 0).unwrap();
    let g = &r.info(id).grid;
    let mut tiles = BTreeSet::new();
    for (lin, t) in r.tile_entries(id).iter().enumerate() {
        let c = g.coords(lin as u64);
        let o = g.origin(&c);
        let e = g.extent(&c);
        if (0..5).all(|k| o[k] < start[k] + ext[k] && start[k] < o[k] + e[k]) {
            tiles.insert((lin, t.stored_length));
        }
    }
    (tiles.iter().map(|t| t.1).sum(), tiles.len())
}

#[test]
fn image_and_abrdf_read_only_their_tiles() {
    let (v, l, n) = (12u64, 12u64, 64u64);
    let file = material(v, l, n, [3, 9, 16, 16, 3]);
    let total = file.len() as u64;
    let r = Reader::from_source(Counting::new(file), ReadOptions::default()).unwrap();
    let opened = r.source().bytes();
    assert!(opened < 8 * 1024, "open read {opened} bytes");

    r.source().reset();
    let abrdf = r.read_abrdf(17, 40, 0).unwrap();
    assert_eq!(abrdf.len() as u64, v * l * 3);
    let (want, tiles) = needed(&r, &[0, 0, 40, 17, 0], &[v, l, 1, 1, 3]);
    assert_eq!(tiles, 4 * 2, "an ABRDF crosses 4 x 2 angular tiles");
    assert_eq!(r.source().bytes(), want, "ABRDF read exactly its tiles");
    assert_eq!(r.source().calls(), tiles as u64);

    r.source().reset();
    let img = r.read_image(5, 7, 0).unwrap();
    assert_eq!(img.len() as u64, n * n * 3);
    let (want, tiles) = needed(&r, &[5, 7, 0, 0, 0], &[1, 1, n, n, 3]);
    assert_eq!(tiles, 16);
    assert_eq!(r.source().bytes(), want, "image read exactly its tiles");
    assert!(want * 6 < total, "an image is one eighth of this file");
}

#[test]
fn chunk_grid_chosen_for_one_access_pattern() {
    // ABRDF-major: one tile per texel; image-major: one tile per image.
    let (v, l, n) = (9u64, 9u64, 16u64);
    for (chunks, abrdf_tiles, image_tiles) in
        [([v, l, 1, 1, 3], 1, n * n), ([1, 1, n, n, 3], v * l, 1)]
    {
        let r = Reader::from_source(
            Counting::new(material(v, l, n, chunks)),
            ReadOptions::default(),
        )
        .unwrap();
        r.source().reset();
        r.read_abrdf(3, 4, 0).unwrap();
        assert_eq!(r.source().calls(), abrdf_tiles, "{chunks:?}");
        r.source().reset();
        r.read_image(2, 3, 0).unwrap();
        assert_eq!(r.source().calls(), image_tiles, "{chunks:?}");
    }
}

fn valid_small() -> Vec<u8> {
    fixtures::valid_small()
}

fn check(bytes: Vec<u8>) -> Result<()> {
    let r = Reader::from_source(bytes, ReadOptions::default())?;
    r.verify_data()?;
    for (id, _) in r.arrays() {
        r.read_array(id)?;
    }
    Ok(())
}

#[test]
fn every_single_bit_flip_is_detected() {
    // Spec Appendix B: every byte is covered by a checksum, a must-be-zero rule or a structural
    // rule, so open + deep verification refuses every single-bit change.
    let file = valid_small();
    check(file.clone()).unwrap();
    let mut undetected = Vec::new();
    for byte in 0..file.len() {
        for bit in 0..8 {
            let mut f = file.clone();
            f[byte] ^= 1 << bit;
            if check(f).is_ok() {
                undetected.push((byte, bit));
            }
        }
    }
    assert!(
        undetected.is_empty(),
        "undetected flips at (byte, bit): {undetected:?}"
    );
}

#[test]
fn truncations_and_insertions_fail_cleanly() {
    let file = valid_small();
    for len in 0..file.len() {
        let e = check(file[..len].to_vec()).unwrap_err();
        assert!(e.code().is_some(), "truncation at {len}: {e}");
    }
    for at in (0..file.len()).step_by(7) {
        let mut f = file.clone();
        f.insert(at, 0);
        assert!(check(f).is_err(), "insertion at {at} accepted");
    }
}

#[test]
fn huge_claims_do_not_allocate() {
    // A tile index claiming 2^40 tiles, a metadata length of 2^62: refused from the numbers alone.
    let mut m = fixtures::Model::parse(&valid_small());
    let mut v = m.meta();
    v["arrays"][0]["shape"] = serde_json::json!([2, 2, 1u64 << 20, 1u64 << 20, 3]);
    v["arrays"][0]["chunk_shape"] = serde_json::json!([1, 1, 1, 1, 1]);
    m.set_meta(&v);
    let e = Reader::from_bytes(m.assemble()).unwrap_err();
    assert!(
        matches!(e.kind(), ErrorKind::LimitExceeded | ErrorKind::Format(_)),
        "{e}"
    );
    let f = m.assemble_with(|e| {
        if let Some(meta) = e.iter_mut().find(|s| &s.kind == b"META") {
            meta.length = 1 << 62;
        }
    });
    let e = Reader::from_bytes(f).unwrap_err();
    assert_eq!(e.code(), Some("FB2003"), "{e}");
}

#[test]
fn parallel_decoding_reports_the_first_bad_tile_every_time() {
    let f = fixtures::all()
        .into_iter()
        .find(|f| f.name == "two-tile-checksums.fbtf")
        .unwrap();
    let r = Reader::from_bytes(f.bytes).unwrap();
    let id = r.array("reflectance", 0).unwrap();
    for _ in 0..50 {
        let e = r.verify_data().unwrap_err();
        assert_eq!(
            e.location().and_then(|l| l.tile.clone()),
            Some(vec![0, 1, 0, 0, 0]),
            "{e}"
        );
        let e = r.read_array(id).unwrap_err();
        assert_eq!(
            e.location().and_then(|l| l.tile.clone()),
            Some(vec![0, 1, 0, 0, 0]),
            "{e}"
        );
    }
}
