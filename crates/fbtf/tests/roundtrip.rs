//! Property tests: random shapes, encodings, chunk grids and codecs come back bit-identical.

use fbtf::inspect::Inspect;
use fbtf::*;
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Case {
    v: u64,
    l: u64,
    h: u64,
    w: u64,
    c: u64,
    encoding: SampleEncoding,
    chunks: [u64; 5],
    mask_chunks: [u64; 3],
    codec: usize,
    offset_f16: bool,
    shuffled_order: bool,
    seed: u64,
}

fn case() -> impl Strategy<Value = Case> {
    (1u64..5, 1u64..5, 1u64..13, 1u64..13, 1u64..4).prop_flat_map(|(v, l, h, w, c)| {
        (
            prop_oneof![
                Just(SampleEncoding::U8Srgb),
                Just(SampleEncoding::F16Linear),
                Just(SampleEncoding::F32Linear)
            ],
            (1..=v, 1..=l, 1..=h, 1..=w, 1..=c),
            (1..=v, 1..=h, 1..=w),
            0usize..4,
            any::<bool>(),
            any::<bool>(),
            any::<u64>(),
        )
            .prop_map(
                move |(encoding, ch, mc, codec, offset_f16, shuffled_order, seed)| Case {
                    v,
                    l,
                    h,
                    w,
                    c,
                    encoding,
                    chunks: [ch.0, ch.1, ch.2, ch.3, ch.4],
                    mask_chunks: [mc.0, mc.1, mc.2],
                    codec,
                    offset_f16,
                    shuffled_order,
                    seed,
                },
            )
    })
}

fn bytes(n: usize, seed: u64, zero_runs: bool) -> Vec<u8> {
    let mut x = seed | 1;
    (0..n)
        .map(|k| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Some all-zero stretches exercise empty tiles.
            if zero_runs && (k / 37) % 3 == 0 {
                0
            } else {
                x as u8
            }
        })
        .collect()
}

fn codecs(k: usize, dtype: DType) -> Vec<Codec> {
    let multi = dtype.size() >= 2;
    match k {
        0 => vec![],
        1 => vec![Codec::Zstd { level: 1 }],
        2 if multi => vec![Codec::Shuffle],
        3 if multi => vec![Codec::Shuffle, Codec::Zstd { level: 3 }],
        _ => vec![Codec::Zstd { level: -1 }],
    }
}

fn dirs(n: u64) -> DirectionSet {
    DirectionSet::from_list(
        (0..n)
            .map(|k| Direction::new(10.0 * k as f64, 0.0))
            .collect(),
    )
}

fn write(case: &Case) -> (Vec<u8>, Vec<(String, Vec<u8>)>) {
    let meta = Metadata::new(
        "prop",
        Resolution {
            width: case.w,
            height: case.h,
        },
        Resolution {
            width: case.w,
            height: case.h,
        },
        dirs(case.v),
        dirs(case.l),
        Samples {
            channels: (0..case.c).map(|k| format!("c{k}")).collect(),
            ..Samples::rgb(case.encoding)
        },
        Provenance::this_tool("proptest", vec![]),
    );
    let mut w = Writer::in_memory(meta, WriterOptions::default().with_batch_tiles(3)).unwrap();
    let dt = case.encoding.dtype();
    let mut arrays = Vec::new();
    let specs = vec![
        ArraySpec::new(
            "reflectance",
            0,
            dt,
            &[case.v, case.l, case.h, case.w, case.c],
            &case.chunks,
        )
        .with_codecs(codecs(case.codec, dt)),
        ArraySpec::new(
            "mask",
            0,
            DType::Bit,
            &[case.v, case.h, case.w],
            &case.mask_chunks,
        )
        .with_codecs(codecs(case.codec, DType::Bit)),
        ArraySpec::new(
            "vdim_offset",
            0,
            if case.offset_f16 {
                DType::F16
            } else {
                DType::F32
            },
            &[case.v, case.h, case.w, 2],
            &[1, case.mask_chunks[1], case.mask_chunks[2], 2],
        )
        .with_codecs(codecs(3 - case.codec, DType::F32)),
        // vdim_offset requires vdim_ref (spec §9.10).
        ArraySpec::new(
            "vdim_ref",
            0,
            DType::F32,
            &[case.h, case.w, 2],
            &[case.mask_chunks[1], case.mask_chunks[2], 2],
        )
        .with_codecs(codecs(case.codec, DType::F32)),
        ArraySpec::new(
            "appearance_q",
            0,
            DType::U32,
            &[case.h, case.w],
            &[case.mask_chunks[1], case.mask_chunks[2]],
        )
        .with_codecs(codecs(case.codec + 1, DType::U32))
        .with_attr("scheme", "test"),
    ];
    for (k, spec) in specs.into_iter().enumerate() {
        let n: u64 = spec.shape.iter().product();
        let mut data = bytes(n as usize * spec.dtype.size(), case.seed ^ k as u64, true);
        if spec.dtype == DType::Bit {
            data.iter_mut().for_each(|b| *b &= 1);
        }
        let name = spec.name.clone();
        let id = w.add_array(spec).unwrap();
        if case.shuffled_order && k == 0 {
            // Submit tiles in reverse order, one by one.
            let grid = w.grid(id).clone();
            let r0 = Reader::from_bytes(build_single(&data, &grid, dt, case)).unwrap();
            let src = r0.array("reflectance", 0).unwrap();
            for lin in (0..grid.tile_count()).rev() {
                let t = grid.coords(lin);
                w.write_tile(id, &t, &r0.read_tile(src, &t).unwrap())
                    .unwrap();
            }
        } else {
            w.write_array(id, &data).unwrap();
        }
        arrays.push((name, data));
    }
    (w.finish().unwrap(), arrays)
}

/// A file with only reflectance, to get raw tiles from a whole array.
fn build_single(data: &[u8], grid: &Grid, dt: DType, case: &Case) -> Vec<u8> {
    let meta = Metadata::new(
        "single",
        Resolution {
            width: case.w,
            height: case.h,
        },
        Resolution {
            width: case.w,
            height: case.h,
        },
        dirs(case.v),
        dirs(case.l),
        Samples {
            channels: (0..case.c).map(|k| format!("c{k}")).collect(),
            ..Samples::rgb(case.encoding)
        },
        Provenance::this_tool("proptest", vec![]),
    );
    let mut w = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    let id = w
        .add_array(
            ArraySpec::new("reflectance", 0, dt, grid.shape(), grid.chunk_shape())
                .with_codecs(vec![]),
        )
        .unwrap();
    w.write_array(id, data).unwrap();
    w.finish().unwrap()
}

/// Reference slicing of a C-order array.
fn slice(data: &[u8], shape: &[u64], start: &[u64], ext: &[u64], elem: usize) -> Vec<u8> {
    let n: u64 = ext.iter().product();
    let mut out = Vec::new();
    for k in 0..n {
        let mut rem = k;
        let mut idx = vec![0u64; shape.len()];
        for a in (0..shape.len()).rev() {
            idx[a] = start[a] + rem % ext[a];
            rem /= ext[a];
        }
        let mut off = 0u64;
        for a in 0..shape.len() {
            off = off * shape[a] + idx[a];
        }
        let o = off as usize * elem;
        out.extend_from_slice(&data[o..o + elem]);
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn write_read_round_trip(case in case(), region_seed in any::<u64>()) {
        let (file, arrays) = write(&case);
        let r = Reader::from_bytes(file.clone()).unwrap();
        r.verify_data().unwrap();
        for (name, data) in &arrays {
            let id = r.array(name, 0).unwrap();
            let info = r.info(id);
            prop_assert_eq!(&r.read_array(id).unwrap(), data, "array {}", name);
            // Every tile payload is 256-aligned (spec §8.6).
            for t in r.tile_entries(id) {
                prop_assert!(t.is_empty() || t.offset % 256 == 0);
            }
            // A random region equals reference slicing.
            let shape = info.grid.shape().to_vec();
            let mut x = region_seed | 1;
            let mut next = |m: u64| { x ^= x << 13; x ^= x >> 7; x ^= x << 17; x % m };
            let start: Vec<u64> = shape.iter().map(|&s| next(s)).collect();
            let ext: Vec<u64> = shape.iter().zip(&start).map(|(&s, &b)| 1 + next(s - b)).collect();
            let want = slice(data, &shape, &start, &ext, info.spec.dtype.size());
            prop_assert_eq!(r.read_region(id, &start, &ext).unwrap(), want);
        }
        // Images and ABRDFs agree with slicing too.
        let refl = &arrays[0].1;
        let shape = [case.v, case.l, case.h, case.w, case.c];
        let e = case.encoding.dtype().size();
        prop_assert_eq!(r.read_image(case.v - 1, 0, 0).unwrap(),
            slice(refl, &shape, &[case.v - 1, 0, 0, 0, 0], &[1, 1, case.h, case.w, case.c], e));
        prop_assert_eq!(r.read_abrdf(case.w - 1, 0, 0).unwrap(),
            slice(refl, &shape, &[0, 0, 0, case.w - 1, 0], &[case.v, case.l, 1, 1, case.c], e));
        // The writer is deterministic.
        prop_assert_eq!(write(&case).0, file);
    }
}

#[test]
fn rewrite_keeps_unknown_optional_parts() {
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/conformance/valid-newer-minor.fbtf"
    ))
    .unwrap();
    let r = Reader::from_bytes(bytes).unwrap();
    let mut meta = r.meta().clone();
    meta.arrays.clear();
    let mut w = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    for (id, _) in r.arrays() {
        w.copy_array(&r, id).unwrap();
    }
    for k in 0..r.skipped_arrays().len() {
        w.copy_skipped_array(&r, k).unwrap();
    }
    for &k in r.unknown_sections() {
        let e = r.sections()[k];
        w.add_raw_section(e.kind, e.flags, r.section_bytes(k).unwrap())
            .unwrap();
    }
    let out = w.finish().unwrap();
    let r2 = Reader::from_bytes(out).unwrap();
    r2.verify_data().unwrap();
    assert_eq!(r2.skipped_arrays().len(), 1);
    assert_eq!(r2.skipped_arrays()[0].descriptor.name, "future_layer");
    assert_eq!(r2.unknown_sections().len(), 1);
    assert_eq!(
        r2.section_bytes(r2.unknown_sections()[0]).unwrap(),
        b"hello"
    );
    assert!(r2.meta().extra.contains_key("future_key"));
    let (a, b) = (
        r.array("reflectance", 0).unwrap(),
        r2.array("reflectance", 0).unwrap(),
    );
    assert_eq!(r.read_array(a).unwrap(), r2.read_array(b).unwrap());
}
