//! The streaming PLY quantizer: round trips, pass-through, bad samples and malformed input.

use fbtf_quant::ply::{DecodeOptions, InvalidPolicy, Options, parse_header};
use fbtf_quant::rng::SplitMix64;
use fbtf_quant::{AppearanceScheme, Error, NormalEncoder, decode_ply, quantize_ply, unpack};
use proptest::prelude::*;

struct V {
    p: [f32; 3],
    n: [f32; 3],
    c: [f32; 3],
}

fn vertices(count: usize, seed: u64) -> Vec<V> {
    let mut r = SplitMix64::new(seed);
    (0..count)
        .map(|_| {
            let n = r.unit_vector();
            V {
                p: [
                    r.next_f64() as f32,
                    r.next_f64() as f32,
                    r.next_f64() as f32,
                ],
                n: [n[0] as f32 * 2.5, n[1] as f32 * 2.5, n[2] as f32 * 2.5],
                c: [
                    r.next_f64() as f32,
                    r.next_f64() as f32,
                    r.next_f64() as f32,
                ],
            }
        })
        .collect()
}

/// A PLY with float colours (`uchar == false`) or uchar colours, an extra property and a face
/// element after the vertices.
fn ply(vs: &[V], uchar: bool, faces: bool) -> Vec<u8> {
    let ct = if uchar { "uchar" } else { "float" };
    let mut h = format!(
        "ply\nformat binary_little_endian 1.0\ncomment made by a test\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nproperty float confidence\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property {ct} red\nproperty {ct} green\nproperty {ct} blue\n",
        vs.len()
    );
    if faces {
        h.push_str("element face 2\nproperty list uchar int vertex_indices\n");
    }
    h.push_str("end_header\n");
    let mut b = h.into_bytes();
    for v in vs {
        for x in v.p {
            b.extend(x.to_le_bytes());
        }
        b.extend(0.5f32.to_le_bytes());
        for x in v.n {
            b.extend(x.to_le_bytes());
        }
        for x in v.c {
            if uchar {
                b.push((x * 255.0).round() as u8);
            } else {
                b.extend(x.to_le_bytes());
            }
        }
    }
    if faces {
        for f in [[0i32, 1, 2], [2, 1, 0]] {
            b.push(3);
            for i in f {
                b.extend(i.to_le_bytes());
            }
        }
    }
    b
}

fn body(out: &[u8]) -> &[u8] {
    let k = out
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("header end");
    &out[k + 11..]
}

#[test]
fn quantize_then_decode_round_trip() {
    let vs = vertices(1000, 1);
    for uchar in [false, true] {
        for scheme in AppearanceScheme::all() {
            let input = ply(&vs, uchar, true);
            let mut q = Vec::new();
            let opts = Options {
                scheme,
                buffer_vertices: 7,
                ..Options::default()
            };
            let st = quantize_ply(&input[..], &mut q, &opts).expect("quantizes");
            assert_eq!(st.vertices, 1000);
            assert_eq!(st.dropped_properties, ["confidence"]);
            assert_eq!(st.passthrough_bytes, 2 * 13);
            let text = String::from_utf8_lossy(&q[..200.min(q.len())]).to_string();
            assert!(text.contains(&format!("comment fbtf-appearance-scheme {}", scheme.id())));
            assert!(text.contains("comment made by a test"));
            // Body: x y z float + uint word, then the faces unchanged.
            let b = body(&q);
            assert_eq!(b.len(), 1000 * 16 + 26);
            for (k, v) in vs.iter().enumerate() {
                let r = &b[16 * k..16 * k + 16];
                assert_eq!(f32::from_le_bytes(r[0..4].try_into().expect("4")), v.p[0]);
                let w = u32::from_le_bytes(r[12..16].try_into().expect("4"));
                let expected = if uchar {
                    scheme.encode_rgb8(v.n, v.c.map(|x| (x * 255.0).round() as u8))
                } else {
                    scheme.encode_rgbf_with(scheme.normal.default_encoder(), v.n, v.c)
                }
                .expect("valid sample");
                assert_eq!(w, expected, "vertex {k}");
            }
            assert_eq!(&b[16000..], &input[input.len() - 26..]);

            // And back.
            let mut d = Vec::new();
            let st = decode_ply(
                &q[..],
                &mut d,
                &DecodeOptions {
                    buffer_vertices: 13,
                    ..DecodeOptions::default()
                },
            )
            .expect("decodes");
            assert_eq!(st.scheme, scheme.id());
            let b = body(&d);
            assert_eq!(b.len(), 1000 * 27 + 26);
            for (k, v) in vs.iter().enumerate() {
                let r = &b[27 * k..27 * k + 27];
                let f = |o: usize| f32::from_le_bytes(r[o..o + 4].try_into().expect("4"));
                assert_eq!([f(0), f(4), f(8)], v.p);
                let n = [f(12) as f64, f(16) as f64, f(20) as f64];
                let err = fbtf_quant::angle_deg(n, v.n.map(f64::from));
                assert!(err < 0.5, "vertex {k}: {err}");
                for ch in 0..3 {
                    let want = v.c[ch] * 255.0;
                    let tol = if scheme.colour == fbtf_quant::ColourDecode::Shift {
                        8.5
                    } else {
                        4.6
                    };
                    assert!((r[24 + ch] as f32 - want).abs() <= tol, "vertex {k}");
                }
            }
        }
    }
}

#[test]
fn memory_does_not_grow_with_the_input() {
    let opts = Options {
        buffer_vertices: 64,
        ..Options::default()
    };
    let mut sizes = Vec::new();
    for n in [100, 5000] {
        let mut q = Vec::new();
        let st = quantize_ply(&ply(&vertices(n, 2), false, false)[..], &mut q, &opts).expect("ok");
        sizes.push(st.buffer_bytes);
    }
    assert_eq!(sizes[0], sizes[1]);
    assert_eq!(sizes[0], 64 * (40 + 16));
}

#[test]
fn bad_samples() {
    let mut vs = vertices(300, 3);
    vs[123].n = [f32::NAN, 0.0, 1.0];
    vs[200].c = [0.1, f32::NAN, 0.3];
    vs[201].c = [1.5, -2.0, 0.3];
    let input = ply(&vs, false, false);
    let err = quantize_ply(
        &input[..],
        Vec::new(),
        &Options {
            buffer_vertices: 50,
            ..Options::default()
        },
    )
    .expect_err("NaN normal");
    match err {
        Error::Sample {
            vertex,
            offset,
            source,
        } => {
            assert_eq!(vertex, 123);
            let header_len = input.len() as u64 - 300 * 40;
            assert_eq!(offset, header_len + 123 * 40);
            assert!(matches!(*source, Error::InvalidNormal { .. }));
        }
        e => panic!("unexpected {e}"),
    }
    let mut q = Vec::new();
    let st = quantize_ply(
        &input[..],
        &mut q,
        &Options {
            invalid: InvalidPolicy::Replace,
            encoder: Some(NormalEncoder::CubeDirect),
            ..Options::default()
        },
    )
    .expect("replaced");
    assert_eq!(
        (
            st.replaced_normals,
            st.replaced_colours,
            st.clamped_channels
        ),
        (1, 1, 2)
    );
    let b = body(&q);
    let w = u32::from_le_bytes(b[123 * 16 + 12..123 * 16 + 16].try_into().expect("4"));
    let plus_z = AppearanceScheme::default()
        .normal
        .encode([0.0, 0.0, 1.0])
        .expect("ok");
    assert_eq!(unpack(w).0, plus_z);
}

#[test]
fn truncated_body_reports_the_offset() {
    let input = ply(&vertices(10, 4), true, false);
    let cut = &input[..input.len() - 5];
    match quantize_ply(cut, Vec::new(), &Options::default()) {
        Err(Error::Ply {
            offset,
            line: None,
            message,
        }) => {
            assert_eq!(offset, cut.len() as u64);
            assert!(message.contains("vertex 9 of 10"), "{message}");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn malformed_headers_are_errors_with_lines() {
    let ok_props = "property float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n";
    let cases: Vec<(String, Option<usize>)> = vec![
        (String::new(), Some(1)),
        ("plx\n".into(), Some(1)),
        ("ply\nformat ascii 1.0\nend_header\n".into(), Some(2)),
        ("ply\nformat binary_big_endian 1.0\nend_header\n".into(), Some(2)),
        ("ply\nformat binary_little_endian 1.0\nelement vertex -3\n".into(), Some(3)),
        ("ply\nformat binary_little_endian 1.0\nelement vertex 99999999999999999999999\n".into(), Some(3)),
        ("ply\nformat binary_little_endian 1.0\nproperty float x\n".into(), Some(3)),
        ("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty quad x\n".into(), Some(4)),
        ("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float x\n".into(), Some(5)),
        ("ply\nformat binary_little_endian 1.0\nelement vertex 1\nbogus\n".into(), Some(4)),
        ("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x".into(), Some(4)),
        ("ply\nformat binary_little_endian 1.0\nelement vertex 1\n".into(), Some(4)),
        ("ply\ncomment first\nformat binary_little_endian 1.0\nend_header\n".into(), Some(2)),
        ("ply\nformat binary_little_endian 1.0\ncomment \u{e9}\nend_header\n".into(), Some(3)),
        // Semantic problems, found after the header: no line.
        ("ply\nformat binary_little_endian 1.0\nend_header\n".into(), None),
        ("ply\nformat binary_little_endian 1.0\nelement face 1\nproperty float x\nend_header\n".into(), None),
        ("ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n".into(), None),
        (format!("ply\nformat binary_little_endian 1.0\nelement vertex 1\n{}property list uchar int idx\nend_header\n", ok_props), None),
        (format!("ply\nformat binary_little_endian 1.0\nelement vertex 1\n{}end_header\n", ok_props.replace("uchar red", "float red")), None),
        (format!("ply\nformat binary_little_endian 1.0\nelement vertex 1\n{}end_header\n", ok_props.replace("float nz", "int nz")), None),
    ];
    for (text, line) in cases {
        match quantize_ply(text.as_bytes(), Vec::new(), &Options::default()) {
            Err(Error::Ply { line: l, .. }) => assert_eq!(l, line, "{text:?}"),
            other => panic!("{text:?}: unexpected {other:?}"),
        }
    }
    // A header that does not end within the limit.
    let mut long = b"ply\nformat binary_little_endian 1.0\n".to_vec();
    long.extend(std::iter::repeat_n(b'c', 2 << 20));
    assert!(matches!(
        quantize_ply(&long[..], Vec::new(), &Options::default()),
        Err(Error::Ply { line: Some(3), .. })
    ));
    // Decoding needs a scheme.
    let q = ply(&vertices(2, 5), true, false);
    assert!(matches!(
        decode_ply(&q[..], Vec::new(), &DecodeOptions::default()),
        Err(Error::Ply { .. })
    ));
}

#[test]
fn decode_flags_unused_header_words() {
    let mut b = b"ply\nformat binary_little_endian 1.0\ncomment fbtf-appearance-scheme cube17-rgb555-rep\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uint appearance\nend_header\n".to_vec();
    let hl = b.len() as u64;
    for w in [fbtf_quant::pack(5, 0), u32::MAX] {
        b.extend([0u8; 12]);
        b.extend(w.to_le_bytes());
    }
    match decode_ply(&b[..], Vec::new(), &DecodeOptions::default()) {
        Err(Error::Sample {
            vertex: 1,
            offset,
            source,
        }) => {
            assert_eq!(offset, hl + 16);
            assert!(matches!(*source, Error::UnusedNormalCode { .. }));
        }
        other => panic!("unexpected {other:?}"),
    }
    let mut d = Vec::new();
    let st = decode_ply(
        &b[..],
        &mut d,
        &DecodeOptions {
            invalid: InvalidPolicy::Replace,
            ..DecodeOptions::default()
        },
    )
    .expect("replaced");
    assert_eq!(st.replaced_normals, 1);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = quantize_ply(&bytes[..], Vec::new(), &Options::default());
        let _ = decode_ply(&bytes[..], Vec::new(), &DecodeOptions::default());
    }

    #[test]
    fn mutated_files_never_panic(pos in 0usize..600, byte: u8, cut in 0usize..700) {
        let mut input = ply(&vertices(8, 6), false, true);
        let p = pos % input.len();
        input[p] = byte;
        input.truncate(cut.max(1).min(input.len()));
        let _ = quantize_ply(&input[..], Vec::new(), &Options::default());
        let _ = parse_header(&mut &input[..]);
    }
}
