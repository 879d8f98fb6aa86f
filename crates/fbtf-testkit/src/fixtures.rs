//! Generators of the committed fixtures: a small valid file and one invalid file per error class,
//! each breaking exactly one rule (every other rule, checksums included, still holds).
//!
//! They are committed as part of the conformance suite (`fixtures/conformance/FBnnnn-NAME.fbtf`,
//! see [`crate::conformance`]); `cargo run -p fbtf-testkit --example make_fixtures --
//! fixtures/conformance` writes them and a test compares the committed bytes with the generator.

use serde_json::{Value, json};

use fbtf::format::*;
use fbtf::{
    ArraySpec, DType, Direction, DirectionSet, Metadata, Provenance, Resolution, SampleEncoding,
    Samples, Writer, WriterOptions,
};

/// A fixture: file name, the code the reader must report (`None` for valid files), and bytes.
pub struct Fixture {
    /// File name.
    pub name: &'static str,
    /// Expected code of spec Appendix A.
    pub code: Option<&'static str>,
    /// What the file breaks.
    pub what: &'static str,
    /// The bytes.
    pub bytes: Vec<u8>,
}

/// The small valid base file: 2 views × 2 lights × 4×4 RGB u8 reflectance (zstd, one tile per image)
/// and a raw bit mask.
pub fn valid_small() -> Vec<u8> {
    let provenance = Provenance {
        tool: "fbtf".into(),
        tool_version: "fixtures".into(),
        command: "make_fixtures".into(),
        sources: vec![],
        created: None,
        source_frame: None,
        extra: Default::default(),
    };
    let meta = Metadata::new(
        "fixture",
        Resolution {
            width: 4,
            height: 4,
        },
        Resolution {
            width: 4,
            height: 4,
        },
        DirectionSet::from_list(vec![Direction::new(0.0, 0.0), Direction::new(45.0, 90.0)]),
        DirectionSet::from_list(vec![Direction::new(0.0, 0.0), Direction::new(30.0, 180.0)]),
        Samples::rgb(SampleEncoding::U8Srgb),
        provenance,
    );
    let opts = WriterOptions::default()
        .with_batch_tiles(4)
        .with_empty_zero_tiles(true)
        .with_allow_missing_tiles(false);
    let build = || -> fbtf::Result<Vec<u8>> {
        let mut w = Writer::in_memory(meta, opts)?;
        let r = w.add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::U8,
            &[2, 2, 4, 4, 3],
            &[1, 1, 4, 4, 3],
        ))?;
        let data: Vec<u8> = (0..2 * 2 * 48).map(|k| (k * 7 % 251) as u8 + 1).collect();
        w.write_array(r, &data)?;
        let m = w.add_array(
            ArraySpec::new("mask", 0, DType::Bit, &[2, 4, 4], &[1, 4, 3]).with_codecs(vec![]),
        )?;
        let mask: Vec<u8> = (0..32).map(|k| u8::from(k % 5 != 0)).collect();
        w.write_array(m, &mask)?;
        w.finish()
    };
    build().expect("the fixed valid content builds")
}

/// A parsed file that can be edited and reassembled with consistent checksums.
#[derive(Clone)]
pub struct Model {
    /// Header fields that are not recomputed.
    pub minor: u16,
    /// Sections in index order: (type, flags, offset, bytes, checksum override).
    pub sections: Vec<Section>,
}

/// One section of a [`Model`].
#[derive(Clone)]
pub struct Section {
    /// Type.
    pub kind: [u8; 4],
    /// Flags.
    pub flags: u32,
    /// Offset in the original file (DATA sections keep it).
    pub offset: u64,
    /// Bytes.
    pub bytes: Vec<u8>,
}

impl Model {
    /// Parse a valid file.
    pub fn parse(file: &[u8]) -> Model {
        let u = |o: usize| u64::from_le_bytes(file[o..o + 8].try_into().expect("8 bytes"));
        let count = u32::from_le_bytes(file[16..20].try_into().expect("4 bytes")) as usize;
        let idx = u(24) as usize;
        let sections = (0..count)
            .map(|k| {
                let e = SectionEntry::from_bytes(&file[idx + 32 * k..idx + 32 * k + 32]);
                Section {
                    kind: e.kind,
                    flags: e.flags,
                    offset: e.offset,
                    bytes: file[e.offset as usize..(e.offset + e.length) as usize].to_vec(),
                }
            })
            .collect();
        Model {
            minor: u16::from_le_bytes([file[12], file[13]]),
            sections,
        }
    }

    /// Index of the first section of a type; panics (the test fails) if there is none.
    pub fn find(&self, kind: &[u8; 4]) -> usize {
        self.try_find(kind).unwrap_or_else(|| {
            panic!(
                "the model has no section of type {:?}",
                String::from_utf8_lossy(kind)
            )
        })
    }

    /// Index of the first section of a type, if any.
    pub fn try_find(&self, kind: &[u8; 4]) -> Option<usize> {
        self.sections.iter().position(|s| &s.kind == kind)
    }

    /// The metadata as JSON.
    pub fn meta(&self) -> Value {
        serde_json::from_slice(&self.sections[self.find(b"META")].bytes)
            .expect("the model's metadata is JSON")
    }

    /// Replace the metadata.
    pub fn set_meta(&mut self, v: &Value) {
        let k = self.find(b"META");
        self.sections[k].bytes = serde_json::to_vec(v).expect("a JSON value serializes");
    }

    /// Tile entry `t` of TIDX number `n` (in index order).
    pub fn tile(&self, n: usize, t: usize) -> TileEntry {
        let s = self.tidx(n);
        TileEntry::from_bytes(&self.sections[s].bytes[32 * t..32 * t + 32])
    }

    /// Replace tile entry `t` of TIDX number `n`.
    pub fn set_tile(&mut self, n: usize, t: usize, e: TileEntry) {
        let s = self.tidx(n);
        self.sections[s].bytes[32 * t..32 * t + 32].copy_from_slice(&e.to_bytes());
    }

    fn tidx(&self, n: usize) -> usize {
        self.sections
            .iter()
            .enumerate()
            .filter(|(_, s)| &s.kind == b"TIDX")
            .nth(n)
            .map_or(0, |(k, _)| k)
    }

    /// Add an optional array of one empty tile with a new TIDX section (an extension a reader
    /// skips and keeps).
    pub fn add_optional_array(&mut self, name: &str, dtype: &str) {
        self.sections.push(Section {
            kind: *b"TIDX",
            flags: FLAG_CRITICAL,
            offset: 0,
            bytes: TileEntry::EMPTY.to_bytes().to_vec(),
        });
        let tk = self.sections.len() - 1;
        let mut v = self.meta();
        if let Some(a) = v["arrays"].as_array_mut() {
            a.push(
                json!({"name": name, "level": 0, "critical": false, "dtype": dtype,
                "shape": [1], "chunk_shape": [1], "codecs": [], "tile_index": tk}),
            );
        }
        self.set_meta(&v);
    }

    /// Reassemble: header, DATA at its original offset, the other sections 8-aligned in index
    /// order, the index, with every checksum recomputed. `tweak` edits entries before hashing.
    pub fn assemble_with(&self, tweak: impl Fn(&mut Vec<SectionEntry>)) -> Vec<u8> {
        let mut out = vec![0u8; 64];
        let mut entries = Vec::new();
        let mut order: Vec<usize> = (0..self.sections.len()).collect();
        order.sort_by_key(|&k| (&self.sections[k].kind != b"DATA", k));
        let mut placed = vec![None; self.sections.len()];
        for k in order {
            let s = &self.sections[k];
            let at = if &s.kind == b"DATA" {
                s.offset as usize
            } else {
                align_up(out.len() as u64, 8).expect("a small file") as usize
            };
            if out.len() < at {
                out.resize(at, 0);
            }
            out.extend_from_slice(&s.bytes);
            placed[k] = Some(at as u64);
        }
        for (k, s) in self.sections.iter().enumerate() {
            let tile_checked = s.flags & FLAG_TILE_CHECKED != 0;
            entries.push(SectionEntry {
                kind: s.kind,
                flags: s.flags,
                offset: if s.bytes.is_empty() {
                    0
                } else {
                    placed[k].expect("every section was placed")
                },
                length: s.bytes.len() as u64,
                checksum: if tile_checked { 0 } else { checksum(&s.bytes) },
            });
        }
        tweak(&mut entries);
        let at = align_up(out.len() as u64, 8).expect("a small file") as usize;
        out.resize(at, 0);
        let index: Vec<u8> = entries.iter().flat_map(|e| e.to_bytes()).collect();
        out.extend_from_slice(&index);
        let h = Header {
            minor_version: self.minor,
            section_count: entries.len() as u32,
            section_index_offset: at as u64,
            file_length: out.len() as u64,
            section_index_checksum: checksum(&index),
        };
        out[..64].copy_from_slice(&h.to_bytes());
        out
    }

    /// Reassemble without tweaks.
    pub fn assemble(&self) -> Vec<u8> {
        self.assemble_with(|_| {})
    }
}

/// Rewrite the header of a file with one field changed, checksum recomputed.
fn with_header(file: &[u8], at: usize, bytes: &[u8]) -> Vec<u8> {
    let mut f = file.to_vec();
    f[at..at + bytes.len()].copy_from_slice(bytes);
    let c = checksum(&f[..56]);
    f[56..64].copy_from_slice(&c.to_le_bytes());
    f
}

fn meta_edit(base: &Model, edit: impl Fn(&mut Value)) -> Vec<u8> {
    let mut m = base.clone();
    let mut v = m.meta();
    edit(&mut v);
    m.set_meta(&v);
    m.assemble()
}

/// Replace the bytes of tile `t` of the reflectance array (TIDX 0) and fix its entry. The new
/// bytes must fit in the tile's 256-byte slot.
pub fn with_tile_bytes(base: &Model, t: usize, stored: &[u8], raw_length: u64) -> Vec<u8> {
    let mut m = base.clone();
    let d = m.find(b"DATA");
    let e = m.tile(0, t);
    let start = (e.offset - m.sections[d].offset) as usize;
    let data = &mut m.sections[d].bytes;
    let slot_end = (align_up((start + e.stored_length as usize) as u64, TILE_ALIGN)
        .expect("a small file") as usize)
        .min(data.len())
        .max(start + stored.len());
    if data.len() < slot_end {
        data.resize(slot_end, 0);
    }
    data[start..slot_end].fill(0);
    data[start..start + stored.len()].copy_from_slice(stored);
    m.set_tile(
        0,
        t,
        TileEntry {
            offset: e.offset,
            stored_length: stored.len() as u64,
            raw_length,
            checksum: checksum(stored),
        },
    );
    m.assemble()
}

/// Every fixture: valid files first, then one invalid file per error class.
pub fn all() -> Vec<Fixture> {
    let valid = valid_small();
    let base = Model::parse(&valid);
    let mut out = Vec::new();
    let mut add = |name, code, what, bytes| {
        out.push(Fixture {
            name,
            code,
            what,
            bytes,
        })
    };

    add("valid-small.fbtf", None, "a valid file", valid.clone());
    add(
        "valid-test-vector.fbtf",
        None,
        "the spec's Appendix C test vector",
        crate::test_vector::build(),
    );
    // An unknown optional section and array with a newer minor version: readable, reported.
    {
        let mut m = base.clone();
        m.minor = 7;
        m.sections.push(Section {
            kind: *b"XTRA",
            flags: 0,
            offset: 0,
            bytes: b"hello".to_vec(),
        });
        m.add_optional_array("future_layer", "q4");
        let mut v = m.meta();
        v["future_key"] = json!({"x": 1});
        m.set_meta(&v);
        add(
            "valid-newer-minor.fbtf",
            None,
            "minor 7 with an unknown optional section, array and key",
            m.assemble(),
        );
    }

    add(
        "truncated-header.fbtf",
        Some("FB1003"),
        "file shorter than the header",
        valid[..40].to_vec(),
    );
    add(
        "truncated.fbtf",
        Some("FB1004"),
        "file cut in half",
        valid[..valid.len() / 2].to_vec(),
    );
    let mut png = valid.clone();
    png[..8].copy_from_slice(&[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a]);
    add(
        "bad-identifier.fbtf",
        Some("FB1001"),
        "a PNG signature",
        png,
    );
    add(
        "future-major.fbtf",
        Some("FB1002"),
        "major version 2",
        with_header(&valid, 6, b"2"),
    );
    let mut hc = valid.clone();
    hc[12] ^= 1;
    add(
        "header-checksum.fbtf",
        Some("FB1005"),
        "minor_version changed, checksum not",
        hc,
    );
    add(
        "reserved-nonzero.fbtf",
        Some("FB1006"),
        "header_flags = 1",
        with_header(&valid, 14, &[1, 0]),
    );
    let mut appended = valid.clone();
    appended.extend_from_slice(b"tail");
    add(
        "appended.fbtf",
        Some("FB1004"),
        "bytes appended after the index",
        appended,
    );
    {
        let idx = u64::from_le_bytes(valid[24..32].try_into().expect("8 bytes"));
        add(
            "index-past-end.fbtf",
            Some("FB2001"),
            "section index offset past the end",
            with_header(&valid, 24, &(idx + 4096).to_le_bytes()),
        );
        let mut f = valid.clone();
        f[idx as usize + 20] ^= 0x40;
        add(
            "index-checksum.fbtf",
            Some("FB2002"),
            "a section length changed, index checksum not",
            f,
        );
    }
    add(
        "section-past-end.fbtf",
        Some("FB2003"),
        "META length runs past the end of the file",
        base.assemble_with(|e| {
            if let Some(m) = e.iter_mut().find(|s| &s.kind == b"META") {
                m.length += 1 << 20;
            }
        }),
    );
    add(
        "sections-overlap.fbtf",
        Some("FB2004"),
        "META starts inside a TIDX section",
        base.assemble_with(|e| {
            let t = e
                .iter()
                .find(|s| &s.kind == b"TIDX")
                .map_or(0, |s| s.offset);
            if let Some(m) = e.iter_mut().find(|s| &s.kind == b"META") {
                m.offset = t + 8;
            }
        }),
    );
    add(
        "section-misaligned.fbtf",
        Some("FB2005"),
        "DATA offset not a multiple of 256",
        base.assemble_with(|e| {
            if let Some(d) = e.iter_mut().find(|s| &s.kind == b"DATA") {
                d.offset += 8;
                d.length -= 8;
            }
        }),
    );
    {
        let mut m = base.clone();
        m.sections.push(Section {
            kind: *b"XCRT",
            flags: FLAG_CRITICAL,
            offset: 0,
            bytes: b"must understand".to_vec(),
        });
        add(
            "unknown-critical-section.fbtf",
            Some("FB2006"),
            "a critical section of unknown type",
            m.assemble(),
        );
    }
    {
        let mut m = base.clone();
        let k = m.find(b"META");
        let original = checksum(&m.sections[k].bytes);
        m.sections[k].bytes[2] ^= 0x20;
        add(
            "section-checksum.fbtf",
            Some("FB2008"),
            "a META byte changed, its checksum not",
            m.assemble_with(|e| e[k].checksum = original),
        );
    }
    {
        let mut f = valid.clone();
        f[100] = 0x55;
        add(
            "gap-nonzero.fbtf",
            Some("FB2009"),
            "a padding byte after the header is 0x55",
            f,
        );
    }
    {
        let mut m = base.clone();
        let k = m.find(b"META");
        m.sections[k].kind = *b"NOTE";
        m.sections[k].flags = 0;
        add(
            "no-meta.fbtf",
            Some("FB2013"),
            "the META section renamed",
            m.assemble(),
        );
    }
    {
        let mut m = base.clone();
        let k = m.find(b"META");
        m.sections[k].bytes = b"{\"fbtf_meta\": 1, ".to_vec();
        add(
            "meta-not-json.fbtf",
            Some("FB3001"),
            "metadata cut mid-object",
            m.assemble(),
        );
    }
    add(
        "meta-schema-2.fbtf",
        Some("FB3003"),
        "fbtf_meta = 2",
        meta_edit(&base, |v| v["fbtf_meta"] = json!(2)),
    );
    add(
        "meta-missing-flat.fbtf",
        Some("FB3004"),
        "no flat resolution",
        meta_edit(&base, |v| {
            v.as_object_mut().map(|o| o.remove("flat"));
        }),
    );
    add(
        "bad-direction.fbtf",
        Some("FB3005"),
        "a view at θ = 95°",
        meta_edit(&base, |v| v["views"]["directions"][1] = json!([95.0, 90.0])),
    );
    add(
        "duplicate-direction.fbtf",
        Some("FB3006"),
        "two identical lights",
        meta_edit(&base, |v| v["lights"]["directions"][1] = json!([0.0, 0.0])),
    );
    add(
        "preset-mismatch.fbtf",
        Some("FB3007"),
        "preset ubo2003-81 with a 2-direction list",
        meta_edit(&base, |v| v["views"]["preset"] = json!("ubo2003-81")),
    );
    add(
        "shape-overflow.fbtf",
        Some("FB4002"),
        "a shape whose element count overflows u64",
        meta_edit(&base, |v| {
            v["arrays"][0]["shape"] = json!(vec![1u64 << 24; 8]);
            v["arrays"][0]["chunk_shape"] = json!(vec![1; 8]);
        }),
    );
    add(
        "duplicate-array.fbtf",
        Some("FB4003"),
        "two arrays named reflectance@0",
        meta_edit(&base, |v| v["arrays"][1]["name"] = json!("reflectance")),
    );
    add(
        "unknown-critical-array.fbtf",
        Some("FB4004"),
        "a critical array of unknown name",
        meta_edit(&base, |v| v["arrays"][1]["name"] = json!("brdf_lobes")),
    );
    add(
        "unknown-codec.fbtf",
        Some("FB4006"),
        "codec lz5 on the critical reflectance",
        meta_edit(&base, |v| v["arrays"][0]["codecs"] = json!([{"id": "lz5"}])),
    );
    add(
        "bad-pipeline.fbtf",
        Some("FB4007"),
        "shuffle on u8 elements",
        meta_edit(&base, |v| {
            v["arrays"][0]["codecs"] = json!([{"id": "shuffle"}, {"id": "zstd"}])
        }),
    );
    add(
        "tile-index-ref.fbtf",
        Some("FB4008"),
        "both arrays use the same TIDX",
        meta_edit(&base, |v| {
            v["arrays"][1]["tile_index"] = v["arrays"][0]["tile_index"].clone()
        }),
    );
    add(
        "layer-shape.fbtf",
        Some("FB4010"),
        "reflectance with 3 lights where the metadata lists 2",
        meta_edit(&base, |v| v["arrays"][0]["shape"] = json!([2, 3, 4, 4, 3])),
    );
    add(
        "no-reflectance.fbtf",
        Some("FB4012"),
        "reflectance renamed to an optional unknown array",
        meta_edit(&base, |v| {
            v["arrays"][0]["name"] = json!("old_reflectance");
            v["arrays"][0]["critical"] = json!(false);
        }),
    );
    {
        let mut m = base.clone();
        let e = m.tile(0, 1);
        m.set_tile(
            0,
            1,
            TileEntry {
                offset: e.offset + (1 << 20),
                ..e
            },
        );
        add(
            "tile-past-end.fbtf",
            Some("FB5001"),
            "a tile offset past the DATA section",
            m.assemble(),
        );
        let mut m = base.clone();
        m.set_tile(
            0,
            1,
            TileEntry {
                offset: e.offset + 8,
                ..e
            },
        );
        add(
            "tile-misaligned.fbtf",
            Some("FB5002"),
            "a tile offset not a multiple of 256",
            m.assemble(),
        );
        let mut m = base.clone();
        let e0 = m.tile(0, 0);
        m.set_tile(
            0,
            1,
            TileEntry {
                offset: e0.offset,
                ..e
            },
        );
        add(
            "tiles-overlap.fbtf",
            Some("FB5003"),
            "two tiles at the same offset",
            m.assemble(),
        );
        let mut m = base.clone();
        m.set_tile(
            0,
            1,
            TileEntry {
                raw_length: 47,
                ..e
            },
        );
        add(
            "raw-length.fbtf",
            Some("FB5004"),
            "raw_length 47 for a 4x4x3 tile",
            m.assemble(),
        );
        let mut m = base.clone();
        m.set_tile(
            0,
            1,
            TileEntry {
                checksum: 5,
                ..TileEntry::EMPTY
            },
        );
        add(
            "empty-tile.fbtf",
            Some("FB5006"),
            "an empty tile with a checksum",
            m.assemble(),
        );
        let mut m = base.clone();
        m.set_tile(
            0,
            1,
            TileEntry {
                checksum: e.checksum ^ 1,
                ..e
            },
        );
        add(
            "tile-checksum.fbtf",
            Some("FB5007"),
            "a tile checksum off by one bit",
            m.assemble(),
        );
        // Found by the `split` fuzz target: with several bad tiles, parallel decoding once
        // reported whichever failed first in time. The lowest tile's error must win, every run.
        let e3 = m.tile(0, 3);
        m.set_tile(
            0,
            3,
            TileEntry {
                checksum: e3.checksum ^ 2,
                ..e3
            },
        );
        add(
            "two-tile-checksums.fbtf",
            Some("FB5007"),
            "two tiles with bad checksums: the first is reported",
            m.assemble(),
        );
        let mut m = base.clone();
        let e = m.tile(1, 0);
        m.set_tile(
            1,
            0,
            TileEntry {
                stored_length: e.stored_length + 1,
                ..e
            },
        );
        add(
            "stored-length.fbtf",
            Some("FB5005"),
            "a raw mask tile stored longer than its raw length",
            m.assemble(),
        );
    }
    add(
        "zstd-garbage.fbtf",
        Some("FB5008"),
        "a tile that is not a zstd frame",
        with_tile_bytes(&base, 2, b"not a zstd frame at all", 48),
    );
    {
        let bomb =
            zstd::bulk::compress(&vec![0x41u8; 100_000], 19).expect("zstd compresses in memory");
        add(
            "zstd-bomb.fbtf",
            Some("FB5009"),
            "a 48-byte tile whose frame expands to 100000 bytes",
            with_tile_bytes(&base, 2, &bomb, 48),
        );
    }
    {
        let mut m = base.clone();
        let d = m.find(b"DATA");
        let e = m.tile(0, 0);
        let p = (e.offset - m.sections[d].offset + e.stored_length) as usize + 3;
        m.sections[d].bytes[p] = 0xEE;
        add(
            "data-padding.fbtf",
            Some("FB5010"),
            "a non-zero byte between two tiles",
            m.assemble(),
        );
    }
    {
        // Mask tiles are 1x4x3 = 12 bits: set bit 15 of the last byte.
        let mut m = base.clone();
        let d = m.find(b"DATA");
        let e = m.tile(1, 0);
        let p = (e.offset - m.sections[d].offset) as usize + 1;
        m.sections[d].bytes[p] |= 0x80;
        let stored = m.sections[d].bytes[p - 1..p + 1].to_vec();
        m.set_tile(
            1,
            0,
            TileEntry {
                checksum: checksum(&stored),
                ..e
            },
        );
        add(
            "bit-padding.fbtf",
            Some("FB5011"),
            "an unused bit set in a mask tile",
            m.assemble(),
        );
    }
    out
}
