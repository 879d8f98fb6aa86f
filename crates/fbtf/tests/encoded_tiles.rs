//! Tiles compressed ahead of time by a `TileEncoder` and appended with `Writer::write_encoded`
//! make the same file as `Writer::write_tile`, and are checked the same way.

use fbtf::inspect::Inspect;
use fbtf::*;

fn meta() -> Metadata {
    let dirs = DirectionSet::from_list(vec![Direction::new(0.0, 0.0), Direction::new(30.0, 0.0)]);
    let size = Resolution {
        width: 6,
        height: 4,
    };
    Metadata::new(
        "encoded",
        size,
        size,
        dirs.clone(),
        dirs,
        Samples::rgb(SampleEncoding::U8Srgb),
        Provenance::this_tool("test", vec![]),
    )
}

const SHAPE: [u64; 5] = [2, 2, 4, 6, 3];
const CHUNKS: [u64; 5] = [1, 1, 4, 4, 3];

/// Raw bytes of each tile in linear order (one all-zero tile, stored empty).
fn tiles(g: &Grid) -> Vec<(Vec<u64>, Vec<u8>)> {
    (0..g.tile_count())
        .map(|lin| {
            let t = g.coords(lin);
            let n = g.tile_elements(&t) as usize;
            let raw = if lin == 3 {
                vec![0; n]
            } else {
                (0..n)
                    .map(|k| ((k * 7 + lin as usize * 13) % 251) as u8)
                    .collect()
            };
            (t, raw)
        })
        .collect()
}

fn file(encoded: bool) -> Vec<u8> {
    let mut w = Writer::in_memory(meta(), WriterOptions::default().with_batch_tiles(2)).unwrap();
    let id = w
        .add_array(ArraySpec::new("reflectance", 0, DType::U8, &SHAPE, &CHUNKS))
        .unwrap();
    let all = tiles(w.grid(id));
    if encoded {
        let enc = w.tile_encoder(id).unwrap();
        let made: Vec<EncodedTile> = all
            .iter()
            .map(|(t, raw)| enc.encode(t, raw).unwrap())
            .collect();
        for t in made {
            w.write_encoded(id, t).unwrap();
        }
    } else {
        for (t, raw) in &all {
            w.write_tile(id, t, raw).unwrap();
        }
    }
    w.finish().unwrap()
}

#[test]
fn encoded_tiles_make_the_file_write_tile_makes() {
    let (a, b) = (file(false), file(true));
    assert_eq!(a, b);
    let r = Reader::from_source(b, ReadOptions::default()).unwrap();
    let id = r.array("reflectance", 0).unwrap();
    assert_eq!(
        r.tile_entries(id)[3].stored_length,
        0,
        "the all-zero tile is stored empty"
    );
}

#[test]
fn encoded_tiles_are_checked_like_raw_ones() {
    let mut w = Writer::in_memory(meta(), WriterOptions::default()).unwrap();
    let id = w
        .add_array(ArraySpec::new("reflectance", 0, DType::U8, &SHAPE, &CHUNKS))
        .unwrap();
    let other = w
        .add_array(ArraySpec::new("x_extra", 0, DType::U8, &SHAPE, &CHUNKS))
        .unwrap();
    let enc = w.tile_encoder(id).unwrap();
    let short = enc.encode(&[0, 0, 0, 0, 0], &[1, 2, 3]).unwrap_err();
    assert!(short.to_string().contains("its extent needs 48"), "{short}");
    let outside = enc.encode(&[2, 0, 0, 0, 0], &[0; 48]).unwrap_err();
    assert!(
        outside.to_string().contains("outside the grid"),
        "{outside}"
    );
    let t = enc.encode(&[0, 0, 0, 0, 0], &[5; 48]).unwrap();
    let wrong = w.write_encoded(other, t).unwrap_err();
    assert!(wrong.to_string().contains("another array"), "{wrong}");
    w.write_encoded(id, enc.encode(&[0, 0, 0, 0, 0], &[5; 48]).unwrap())
        .unwrap();
    let twice = w
        .write_encoded(id, enc.encode(&[0, 0, 0, 0, 0], &[6; 48]).unwrap())
        .unwrap_err();
    assert!(twice.to_string().contains("written twice"), "{twice}");
}
