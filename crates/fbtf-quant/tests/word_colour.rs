//! Colours, the 32-bit word and the scheme ids.

use fbtf_quant::colour::delta_e76;
use fbtf_quant::{AppearanceScheme, ColourDecode, Error, NormalScheme, pack, unpack};
use proptest::prelude::*;

#[test]
fn decode_rules() {
    let rep = ColourDecode::Replicate;
    let shl = ColourDecode::Shift;
    assert_eq!(rep.decode_level(31), 255);
    assert_eq!(shl.decode_level(31), 248);
    assert_eq!(rep.decode_level(0), 0);
    assert_eq!(rep.decode_level(16), 132);
    assert_eq!(shl.decode_level(16), 128);
    for q in 0..32u8 {
        assert_eq!(rep.decode_level(q), q << 3 | q >> 2);
        assert_eq!(shl.decode_level(q), q << 3);
    }
}

#[test]
fn encoding_picks_the_nearest_level() {
    for rule in ColourDecode::ALL {
        for x in 0..=255u8 {
            let q = rule.encode_level(x);
            let e = (rule.decode_level(q) as i32 - x as i32).abs();
            for r in 0..32u8 {
                let er = (rule.decode_level(r) as i32 - x as i32).abs();
                assert!(e < er || (e == er && q <= r), "{rule:?} {x}: {q} vs {r}");
            }
            // The float path agrees with the 8-bit path on 8-bit values.
            let f = rule
                .encode_rgbf([x as f32 / 255.0; 3])
                .expect("finite colour");
            assert_eq!(f, rule.encode_rgb8([x; 3]), "{rule:?} {x}");
        }
    }
}

#[test]
fn bad_colours_have_defined_behaviour() {
    for rule in ColourDecode::ALL {
        let white = rule.encode_rgb8([255; 3]);
        let black = rule.encode_rgb8([0; 3]);
        assert_eq!(
            rule.encode_rgbf([1.5, 7.0, f32::INFINITY])
                .expect("clamped"),
            white
        );
        assert_eq!(
            rule.encode_rgbf([-0.5, -0.0, f32::NEG_INFINITY])
                .expect("clamped"),
            black
        );
        assert!(matches!(
            rule.encode_rgbf([0.5, f32::NAN, 0.5]),
            Err(Error::InvalidColour { .. })
        ));
    }
}

#[test]
fn colour_errors_match_expectations() {
    // Mean CIE76 dE of nearest 5-5-5 + replication over (a sample of) all 8-bit colours is
    // about 1.9 (1.875 over all 2^24 in the report).
    for (rule, lo, hi) in [
        (ColourDecode::Replicate, 1.84, 1.92),
        (ColourDecode::Shift, 1.83, 1.91),
    ] {
        let mut sum = 0.0;
        let mut n = 0;
        let mut max_abs = 0;
        for v in (0u32..1 << 24).step_by(97) {
            let c = [(v >> 16) as u8, (v >> 8) as u8, v as u8];
            let d = rule.decode_rgb8(rule.encode_rgb8(c));
            sum += delta_e76(c, d);
            n += 1;
            for k in 0..3 {
                max_abs = max_abs.max((c[k] as i32 - d[k] as i32).abs());
            }
        }
        let mean = sum / n as f64;
        assert!((lo..=hi).contains(&mean), "{rule:?} mean dE {mean}");
        // Replication keeps every channel within 4; the shift loses 7 at white.
        assert_eq!(
            max_abs,
            if rule == ColourDecode::Replicate {
                4
            } else {
                7
            }
        );
    }
    assert_eq!(delta_e76([10, 20, 30], [10, 20, 30]), 0.0);
    assert!((delta_e76([255, 255, 255], [0, 0, 0]) - 100.0).abs() < 0.01);
}

#[test]
fn word_layout_is_two_565_texels() {
    let normal = 0b10110_101010_011001u32; // header 22, i 42, j 25
    let colour = 3u16 << 10 | 17 << 5 | 30; // R 3, G 17, B 30
    let w = pack(normal, colour);
    let lo = (w & 0xFFFF) as u16;
    let hi = (w >> 16) as u16;
    assert_eq!((lo >> 11, lo >> 5 & 63, lo & 31), (22, 42, 3));
    assert_eq!((hi >> 11, hi >> 5 & 63, hi & 31), (17, 25, 30));
    assert_eq!(w.to_le_bytes()[..2], lo.to_le_bytes());
    assert_eq!(pack(0x1FFFF, 0), 0x07E0_FFE0);
    assert_eq!(pack(0, 0x7FFF), 0xF81F_001F);
}

#[test]
fn scheme_ids() {
    let ids: Vec<&str> = AppearanceScheme::all().map(|s| s.id()).collect();
    assert_eq!(
        ids,
        [
            "cube17-rgb555-rep",
            "cube17-rgb555-shl3",
            "oct17-rgb555-rep",
            "oct17-rgb555-shl3",
            "sf17-rgb555-rep",
            "sf17-rgb555-shl3"
        ]
    );
    for s in AppearanceScheme::all() {
        assert_eq!(AppearanceScheme::from_id(s.id()).expect("known"), s);
    }
    assert!(matches!(
        AppearanceScheme::from_id("cube17"),
        Err(Error::UnknownScheme { .. })
    ));
    assert_eq!(AppearanceScheme::default().id(), "cube17-rgb555-rep");
}

#[test]
fn unused_header_words_are_flagged() {
    let s = AppearanceScheme::default();
    for header in 24u32..32 {
        let w = pack(header << 12 | 77, 0x1234);
        assert!(!s.is_valid_word(w));
        assert!(matches!(s.decode(w), Err(Error::UnusedNormalCode { .. })));
    }
    // 0xFFFF_FFFF has header 31.
    assert!(!s.is_valid_word(u32::MAX));
    let sf = AppearanceScheme::from_id("sf17-rgb555-rep").expect("known");
    assert!(sf.is_valid_word(u32::MAX));
}

#[test]
fn word_roundtrip_through_every_scheme() {
    let n = [0.2f32, -0.7, 0.68];
    for s in AppearanceScheme::all() {
        let w = s.encode_rgb8(n, [200, 3, 128]).expect("valid");
        let (d, c) = s.decode(w).expect("valid word");
        assert!(fbtf_quant::angle_deg([0.2, -0.7, 0.68], d.map(f64::from)) < 0.5);
        for (a, b) in c.iter().zip([200u8, 3, 128]) {
            assert!((*a as i32 - b as i32).abs() <= 4);
        }
    }
    // An encoder of another scheme is refused.
    let s = AppearanceScheme::default();
    assert!(matches!(
        s.encode_rgb8_with(fbtf_quant::NormalEncoder::SfFast, n, [0; 3]),
        Err(Error::EncoderMismatch { .. })
    ));
    assert_eq!(NormalScheme::from_id("oct17"), Some(NormalScheme::Oct17));
}

proptest! {
    #[test]
    fn pack_unpack_roundtrip(normal in 0u32..1 << 17, colour in 0u16..1 << 15) {
        prop_assert_eq!(unpack(pack(normal, colour)), (normal, colour));
    }

    #[test]
    fn unpack_pack_roundtrip(word: u32) {
        let (n, c) = unpack(word);
        prop_assert_eq!(pack(n, c), word);
    }
}

#[test]
fn word_slices_match_the_per_item_ones() {
    let mut r = fbtf_quant::rng::SplitMix64::new(9);
    let normals: Vec<[f32; 3]> = (0..3000)
        .map(|_| r.unit_vector().map(|x| x as f32))
        .collect();
    let colours: Vec<[u8; 3]> = (0..3000)
        .map(|_| {
            let v = r.next_u64();
            [v as u8, (v >> 8) as u8, (v >> 16) as u8]
        })
        .collect();
    for s in AppearanceScheme::all() {
        let mut words = vec![0u32; 3000];
        s.encode_slice(&normals, &colours, &mut words)
            .expect("valid");
        let mut n = vec![[0f32; 3]; 3000];
        let mut c = vec![[0u8; 3]; 3000];
        s.decode_slice(&words, &mut n, &mut c).expect("valid");
        for k in 0..3000 {
            assert_eq!(
                words[k],
                s.encode_rgb8(normals[k], colours[k]).expect("valid")
            );
            assert_eq!((n[k], c[k]), s.decode(words[k]).expect("valid"));
        }
    }
    let s = AppearanceScheme::default();
    let mut n = vec![[0f32; 3]; 2];
    let mut c = vec![[0u8; 3]; 2];
    assert!(s.decode_slice(&[0, u32::MAX], &mut n, &mut c).is_err());
}
