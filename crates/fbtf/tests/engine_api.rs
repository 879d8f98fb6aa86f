//! The engine-facing API: reads into a caller's buffer, typed reads, layer readers that mirror the
//! writers, and the inspection methods kept apart from `Reader`.

use fbtf::inspect::Inspect;
use fbtf::layers::{Heightfield, Mesh};
use fbtf::*;
use half::f16;

fn meta(encoding: SampleEncoding) -> Metadata {
    Metadata::new(
        "api",
        Resolution {
            width: 4,
            height: 2,
        },
        Resolution {
            width: 4,
            height: 2,
        },
        DirectionSet::from_list(vec![Direction::new(0.0, 0.0), Direction::new(30.0, 90.0)]),
        DirectionSet::from_list(vec![
            Direction::new(0.0, 0.0),
            Direction::new(45.0, 0.0),
            Direction::new(45.0, 180.0),
        ]),
        Samples::rgb(encoding),
        Provenance::this_tool("engine api test", vec![]),
    )
}

/// 2 views × 3 lights × 2 × 4 × 3 samples, value = its linear index (mod 251 for u8).
fn file(encoding: SampleEncoding) -> (Vec<u8>, Vec<f32>) {
    let mut w = Writer::in_memory(meta(encoding), WriterOptions::default()).unwrap();
    let shape = [2, 3, 2, 4, 3];
    let id = w
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            encoding.dtype(),
            &shape,
            &[1, 2, 2, 2, 3],
        ))
        .unwrap();
    let n = 2 * 3 * 2 * 4 * 3;
    let values: Vec<f32> = (0..n).map(|k| (k % 251) as f32).collect();
    let bytes: Vec<u8> = match encoding {
        SampleEncoding::U8Srgb => values.iter().map(|&v| v as u8).collect(),
        SampleEncoding::F16Linear => values
            .iter()
            .flat_map(|&v| f16::from_f32(v).to_le_bytes())
            .collect(),
        SampleEncoding::F32Linear => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
    };
    w.write_array(id, &bytes).unwrap();
    w.write_mesh(&Mesh {
        positions: vec![[0.0, 0.0, 0.1], [1.0, 0.0, 0.2], [0.0, 1.0, 0.3]],
        uv: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
        triangles: vec![[0, 1, 2]],
    })
    .unwrap();
    w.write_height(
        0,
        &Heightfield {
            width: 3,
            height: 2,
            values: vec![0.0, 0.1, 0.2, 0.3, 0.4, 0.5],
        },
    )
    .unwrap();
    (w.finish().unwrap(), values)
}

#[test]
fn reads_into_a_callers_buffer_equal_the_allocating_reads() {
    for enc in [
        SampleEncoding::U8Srgb,
        SampleEncoding::F16Linear,
        SampleEncoding::F32Linear,
    ] {
        let (bytes, _) = file(enc);
        let r = Reader::from_bytes(bytes).unwrap();
        let size = enc.dtype().size();
        let mut img = vec![0u8; 2 * 4 * 3 * size];
        r.read_image_into(1, 2, 0, &mut img).unwrap();
        assert_eq!(img, r.read_image(1, 2, 0).unwrap());
        let mut ab = vec![0u8; 2 * 3 * 3 * size];
        r.read_abrdf_into(3, 1, 0, &mut ab).unwrap();
        assert_eq!(ab, r.read_abrdf(3, 1, 0).unwrap());
        // a buffer of the wrong size is refused by name, not truncated or resized
        let mut short = vec![0u8; img.len() - 1];
        let e = r.read_image_into(1, 2, 0, &mut short).unwrap_err();
        assert!(e.to_string().contains("bytes"), "{e}");
        assert!(r.read_image_into(2, 0, 0, &mut img).is_err(), "view 2 of 2");
    }
}

#[test]
fn typed_reads_give_the_stored_values() {
    let (bytes, values) = file(SampleEncoding::F32Linear);
    let r = Reader::from_bytes(bytes).unwrap();
    let id = r.array("reflectance", 0).unwrap();
    let mut all = vec![0f32; values.len()];
    r.read_region_as(id, &[0; 5], &[2, 3, 2, 4, 3], &mut all)
        .unwrap();
    assert_eq!(all, values);
    // the wrong element type is refused, naming both
    let mut wrong = vec![0u16; values.len()];
    let e = r
        .read_region_as(id, &[0; 5], &[2, 3, 2, 4, 3], &mut wrong)
        .unwrap_err();
    assert!(
        e.to_string().contains("f32") && e.to_string().contains("u16"),
        "{e}"
    );

    let (bytes, values) = file(SampleEncoding::F16Linear);
    let r = Reader::from_bytes(bytes).unwrap();
    let id = r.array("reflectance", 0).unwrap();
    let mut h = vec![f16::ZERO; values.len()];
    r.read_region_as(id, &[0; 5], &[2, 3, 2, 4, 3], &mut h)
        .unwrap();
    assert!(h.iter().zip(&values).all(|(a, b)| a.to_f32() == *b));
    let mut f = vec![0f32; values.len()];
    r.read_region_f32_into(id, &[0; 5], &[2, 3, 2, 4, 3], &mut f)
        .unwrap();
    assert_eq!(f, values);
}

#[test]
fn linear_reads_decode_srgb_through_the_one_transfer() {
    let (bytes, values) = file(SampleEncoding::U8Srgb);
    let r = Reader::from_bytes(bytes).unwrap();
    let mut img = vec![0f32; 2 * 4 * 3];
    r.read_image_linear_into(0, 1, 0, &mut img).unwrap();
    assert_eq!(img, r.read_image_linear(0, 1, 0).unwrap());
    let first = values[2 * 4 * 3] as u8;
    assert_eq!(img[0], colour::srgb8_table()[usize::from(first)]);
    let mut ab = vec![0f32; 2 * 3 * 3];
    r.read_abrdf_linear_into(0, 0, 0, &mut ab).unwrap();
    let raw = r.read_abrdf(0, 0, 0).unwrap();
    let want: Vec<f32> = raw
        .iter()
        .map(|&b| colour::srgb8_table()[usize::from(b)])
        .collect();
    assert_eq!(ab, want);
}

#[test]
fn layer_readers_mirror_the_writers() {
    let (bytes, _) = file(SampleEncoding::U8Srgb);
    let r = Reader::from_bytes(bytes).unwrap();
    let mesh = r.read_mesh().unwrap().expect("a mesh was written");
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
    assert_eq!(mesh.positions[2], [0.0, 1.0, 0.3]);
    assert_eq!(mesh.uv[1], [1.0, 0.0]);
    let h = r.read_height(0).unwrap().expect("a height map was written");
    assert_eq!((h.width, h.height), (3, 2));
    assert_eq!(h.values, vec![0.0, 0.1, 0.2, 0.3, 0.4, 0.5]);
    assert!(r.read_height(1).unwrap().is_none());
    assert!(r.read_vdim_grid(0).unwrap().is_none());
    // known optional layers are written optional whatever the spec said (§9 table)
    let id = r.array("meso_height", 0).unwrap();
    assert!(!r.info(id).spec.critical);
}

#[test]
fn a_mesh_with_mismatched_counts_is_refused_by_the_writer() {
    let mut w = Writer::in_memory(meta(SampleEncoding::U8Srgb), WriterOptions::default()).unwrap();
    let e = w
        .write_mesh(&Mesh {
            positions: vec![[0.0; 3]; 3],
            uv: vec![[0.0; 2]; 2],
            triangles: vec![],
        })
        .unwrap_err();
    assert!(e.to_string().contains("2 flat coordinates for 3"), "{e}");
    let e = w
        .write_height(
            0,
            &Heightfield {
                width: 2,
                height: 2,
                values: vec![0.0; 3],
            },
        )
        .unwrap_err();
    assert!(e.to_string().contains("3 heights"), "{e}");
}

#[test]
fn inspection_lives_in_its_own_trait() {
    let (bytes, _) = file(SampleEncoding::U8Srgb);
    let r = Reader::from_bytes(bytes).unwrap();
    let id = r.array("reflectance", 0).unwrap();
    // 2 views / 1, 3 lights / 2, 2 rows / 2, 4 columns / 2 = 2·2·1·2 tiles
    assert_eq!(r.tile_entries(id).len(), 8);
    assert!(r.tile_errors(id).unwrap().is_empty());
    assert!(r.padding_errors().unwrap().is_empty());
    let stored = r.read_stored_tile(id, 0).unwrap();
    assert_eq!(stored.len() as u64, r.tile_entries(id)[0].stored_length);
    assert!(r.sections().iter().any(|s| &s.kind == b"META"));
}

/// A writer with the level-0 reflectance of `meta`, ready for `extra`.
fn writer_with_reflectance() -> Writer<std::io::Cursor<Vec<u8>>> {
    let mut w = Writer::in_memory(meta(SampleEncoding::U8Srgb), WriterOptions::default()).unwrap();
    let id = w
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::U8,
            &[2, 3, 2, 4, 3],
            &[1, 3, 2, 4, 3],
        ))
        .unwrap();
    w.write_array(id, &[7u8; 144]).unwrap();
    w
}

#[test]
fn the_writer_refuses_what_readers_refuse_across_arrays() {
    // Spec §9.10 (FB4013): vdim_offset needs vdim_ref.
    let mut w = writer_with_reflectance();
    let id = w
        .add_array(ArraySpec::new(
            "vdim_offset",
            0,
            DType::F32,
            &[2, 2, 4, 2],
            &[1, 2, 4, 2],
        ))
        .unwrap();
    w.write_array(id, &[0u8; 128]).unwrap();
    let e = w.finish().unwrap_err();
    assert!(matches!(e, Error::Usage(_)), "{e:?}");
    assert!(e.to_string().contains("requires vdim_ref@0"), "{e}");

    // Spec §9.8 (FB4011): a level without its level 0.
    let mut w = writer_with_reflectance();
    let id = w
        .add_array(ArraySpec::new(
            "mask",
            1,
            DType::Bit,
            &[2, 1, 2],
            &[1, 1, 2],
        ))
        .unwrap();
    w.write_array(id, &[1u8; 4]).unwrap();
    let e = w.finish().unwrap_err();
    assert!(
        e.to_string().contains("level 1 exists without level 0"),
        "{e}"
    );

    // The same layers with what they depend on are written and read back.
    let mut w = writer_with_reflectance();
    for (name, shape, chunks) in [
        ("vdim_ref", vec![2u64, 4, 2], vec![2u64, 4, 2]),
        ("vdim_offset", vec![2, 2, 4, 2], vec![1, 2, 4, 2]),
    ] {
        let id = w
            .add_array(ArraySpec::new(name, 0, DType::F32, &shape, &chunks))
            .unwrap();
        let n: u64 = shape.iter().product();
        w.write_array(id, &vec![0u8; n as usize * 4]).unwrap();
    }
    let bytes = w.finish().unwrap();
    Reader::from_bytes(bytes).unwrap();
}
