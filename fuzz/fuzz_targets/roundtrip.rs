//! Structure-aware write → read round trip from arbitrary shapes, grids, codecs and data.
#![no_main]

use arbitrary::Arbitrary;
use fbtf::*;
use libfuzzer_sys::fuzz_target;

#[derive(Arbitrary, Debug)]
struct Input {
    v: u8,
    l: u8,
    h: u8,
    w: u8,
    c: u8,
    encoding: u8,
    chunks: [u8; 5],
    codec: u8,
    level: i8,
    seed: u64,
    name: String,
    extra_key: Option<(String, u32)>,
}

fuzz_target!(|inp: Input| {
    let dim = |x: u8, m: u8| (x % m) as u64 + 1;
    let (v, l, h, w, c) = (dim(inp.v, 4), dim(inp.l, 4), dim(inp.h, 9), dim(inp.w, 9), dim(inp.c, 4));
    let encoding = [SampleEncoding::U8Srgb, SampleEncoding::F16Linear, SampleEncoding::F32Linear][inp.encoding as usize % 3];
    let dirs = |n: u64| DirectionSet::from_list((0..n).map(|k| Direction::new(10.0 * k as f64, 5.0 * k as f64)).collect());
    let mut meta = Metadata::new(
        if inp.name.is_empty() { "x".to_string() } else { inp.name.clone() },
        Resolution { width: w, height: h },
        Resolution { width: w, height: h },
        dirs(v),
        dirs(l),
        Samples { channels: (0..c).map(|k| format!("c{k}")).collect(), ..Samples::rgb(encoding) },
        Provenance::this_tool("fuzz", vec![]),
    );
    if let Some((k, val)) = &inp.extra_key {
        if !k.is_empty() && !["fbtf_meta", "material", "provenance", "reference", "flat", "views", "lights", "samples", "mesostructure", "arrays"].contains(&k.as_str()) {
            meta.extra.insert(k.clone(), (*val).into());
        }
    }
    let shape = [v, l, h, w, c];
    let chunks: Vec<u64> = (0..5).map(|k| (inp.chunks[k] as u64 % shape[k]) + 1).collect();
    let dt = encoding.dtype();
    let codecs = match inp.codec % 4 {
        0 => vec![],
        1 => vec![Codec::Zstd { level: inp.level as i32 % 10 }],
        2 if dt.size() > 1 => vec![Codec::Shuffle],
        3 if dt.size() > 1 => vec![Codec::Shuffle, Codec::Zstd { level: 1 }],
        _ => vec![Codec::Zstd { level: 1 }],
    };
    let n = (v * l * h * w * c) as usize * dt.size();
    let mut x = inp.seed | 1;
    let data: Vec<u8> = (0..n).map(|_| { x ^= x << 13; x ^= x >> 7; x ^= x << 17; x as u8 }).collect();
    let mut wr = Writer::in_memory(meta.clone(), WriterOptions::default()).expect("writer");
    let id = wr.add_array(ArraySpec::new("reflectance", 0, dt, &shape, &chunks).with_codecs(codecs)).expect("array");
    wr.write_array(id, &data).expect("write");
    let bytes = wr.finish().expect("finish");
    let r = Reader::from_bytes(bytes).expect("the writer's output must open");
    r.verify_data().expect("and verify");
    let id = r.array("reflectance", 0).expect("reflectance");
    assert_eq!(r.read_array(id).expect("read"), data);
    assert_eq!(r.meta().material.name, meta.material.name);
    assert_eq!(r.meta().extra, meta.extra);
});
