//! The conformance suite of `fixtures/conformance/`: one minimal file per code of spec Appendix A,
//! plus valid files, each with golden validator outputs.
//!
//! `cargo run -p fbtf-testkit --example make_fixtures -- fixtures/conformance` writes them.

use crate::fixtures::{Model, Section, valid_small, with_tile_bytes};
use fbtf::format::{FLAG_CRITICAL, FLAG_TILE_CHECKED, TILE_ALIGN, TileEntry, checksum};
use fbtf::{
    ArraySpec, DType, Direction, DirectionSet, Metadata, Provenance, Resolution, SampleEncoding,
    Samples, Writer, WriterOptions, layers,
};
use serde_json::json;

/// One conformance file.
pub struct Case {
    /// File name: `FBnnnn-slug.fbtf` for a rule, `valid-slug.fbtf` for a valid file.
    pub name: String,
    /// The code the file exists for (`None`: valid).
    pub code: Option<&'static str>,
    /// What it does.
    pub what: String,
    /// Bytes.
    pub bytes: Vec<u8>,
    /// Too large to commit (generated at test time only).
    pub generated_only: bool,
}

fn meta(n: u64, v: usize) -> Metadata {
    let views: Vec<Direction> = (0..v)
        .map(|k| Direction::new(20.0 * k as f64, 0.0))
        .collect();
    Metadata::new(
        "conformance",
        Resolution {
            width: n,
            height: n,
        },
        Resolution {
            width: n,
            height: n,
        },
        DirectionSet::from_list(views),
        DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]),
        Samples::rgb(SampleEncoding::U8Srgb),
        Provenance {
            tool: "fbtf".into(),
            tool_version: "conformance".into(),
            command: "make_conformance".into(),
            ..Default::default()
        },
    )
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A 4×4, 2-view file with reflectance and whatever `extra` adds.
fn with_arrays(
    extra: impl FnOnce(&mut Writer<std::io::Cursor<Vec<u8>>>) -> fbtf::Result<()>,
) -> Vec<u8> {
    let build = || -> fbtf::Result<Vec<u8>> {
        let opts = WriterOptions::default().with_batch_tiles(4);
        let mut w = Writer::in_memory(meta(4, 2), opts)?;
        let r = w.add_array(ArraySpec::new(
            layers::REFLECTANCE,
            0,
            DType::U8,
            &[2, 1, 4, 4, 3],
            &[1, 1, 4, 4, 3],
        ))?;
        w.write_array(r, &(0..96).map(|k| k as u8 + 1).collect::<Vec<u8>>())?;
        extra(&mut w)?;
        w.finish()
    };
    build().expect("the fixed valid content builds")
}

/// A file the writer refuses because of a rule across arrays (spec §9.8, §9.10): written with
/// arrays under placeholder names at level 0, then each `(placeholder, name, level)` renamed and
/// moved, with its layer's criticality.
fn relabelled(f: Vec<u8>, moves: &[(&str, &str, u64)]) -> Vec<u8> {
    let mut m = Model::parse(&f);
    let mut v = m.meta();
    for a in v["arrays"].as_array_mut().into_iter().flatten() {
        for &(from, to, level) in moves {
            if a["name"] == from {
                a["name"] = json!(to);
                a["level"] = json!(level);
                a["critical"] = json!(layers::known_critical(to).unwrap_or(false));
            }
        }
    }
    m.set_meta(&v);
    m.assemble()
}

/// `vdim_ref` of a 4×4 file at the texel centres.
fn vdim_ref(w: &mut Writer<std::io::Cursor<Vec<u8>>>) -> fbtf::Result<()> {
    let mut r = Vec::new();
    for j in 0..4 {
        for i in 0..4 {
            r.push((i as f32 + 0.5) / 4.0);
            r.push((j as f32 + 0.5) / 4.0);
        }
    }
    let id = w.add_array(ArraySpec::new(
        layers::VDIM_REF,
        0,
        DType::F32,
        &[4, 4, 2],
        &[4, 4, 2],
    ))?;
    w.write_array(id, &f32s(&r))
}

/// VDIM arrays for a 4×4, 2-view file: reference at texel centres, offsets `off` (per view).
fn vdim(
    w: &mut Writer<std::io::Cursor<Vec<u8>>>,
    off: [f32; 2],
    bad_ref: Option<f32>,
) -> fbtf::Result<()> {
    let mut r = Vec::new();
    for j in 0..4 {
        for i in 0..4 {
            r.push((i as f32 + 0.5) / 4.0);
            r.push((j as f32 + 0.5) / 4.0);
        }
    }
    if let Some(b) = bad_ref {
        r[5] = b;
    }
    let id = w.add_array(ArraySpec::new(
        layers::VDIM_REF,
        0,
        DType::F32,
        &[4, 4, 2],
        &[4, 4, 2],
    ))?;
    w.write_array(id, &f32s(&r))?;
    let mut o = vec![0f32; 32];
    for _ in 0..16 {
        o.push(off[0]);
        o.push(off[1]);
    }
    let id = w.add_array(ArraySpec::new(
        layers::VDIM_OFFSET,
        0,
        DType::F32,
        &[2, 4, 4, 2],
        &[1, 4, 4, 2],
    ))?;
    w.write_array(id, &f32s(&o))
}

/// Every case, valid ones first.
pub fn all() -> Vec<Case> {
    let mut out = Vec::new();
    let mut add = |name: String, code: Option<&'static str>, what: &str, bytes: Vec<u8>| {
        out.push(Case {
            name,
            code,
            what: what.to_string(),
            bytes,
            generated_only: false,
        })
    };
    // The reader's error classes, renamed by code.
    for f in crate::fixtures::all() {
        let name = match f.code {
            Some(c) => format!("{c}-{}", f.name),
            None => f.name.to_string(),
        };
        add(name, f.code, f.what, f.bytes);
    }
    let base = Model::parse(&valid_small());
    let info_model = |edit: &dyn Fn(&mut Model)| {
        let mut m = base.clone();
        edit(&mut m);
        m.assemble()
    };
    add(
        "FB1007-newer-minor.fbtf".into(),
        Some("FB1007"),
        "minor version 7, nothing else new",
        info_model(&|m| m.minor = 7),
    );
    add(
        "FB2007-unknown-optional-section.fbtf".into(),
        Some("FB2007"),
        "an optional section of unknown type",
        info_model(&|m| {
            m.sections.push(Section {
                kind: *b"NOTE",
                flags: 0,
                offset: 0,
                bytes: b"a note".to_vec(),
            })
        }),
    );
    add(
        "FB2010-empty-section-offset.fbtf".into(),
        Some("FB2010"),
        "a zero-length section with offset 8",
        {
            let mut m = base.clone();
            m.sections.push(Section {
                kind: *b"NOTE",
                flags: 0,
                offset: 0,
                bytes: vec![],
            });
            let k = m.sections.len() - 1;
            m.assemble_with(|e| e[k].offset = 8)
        },
    );
    {
        let mut f = valid_small();
        f[16..20].copy_from_slice(&0u32.to_le_bytes());
        let c = fbtf::format::checksum(&f[..56]);
        f[56..64].copy_from_slice(&c.to_le_bytes());
        add(
            "FB2011-no-sections.fbtf".into(),
            Some("FB2011"),
            "section_count = 0",
            f,
        );
    }
    add(
        "FB2012-unknown-flag.fbtf".into(),
        Some("FB2012"),
        "flag bit 5 set on META",
        base.assemble_with(|e| {
            if let Some(m) = e.iter_mut().find(|s| &s.kind == b"META") {
                m.flags |= 32
            }
        }),
    );
    add(
        "FB2014-lowercase-type.fbtf".into(),
        Some("FB2014"),
        "an optional section typed 'note'",
        info_model(&|m| {
            m.sections.push(Section {
                kind: *b"note",
                flags: 0,
                offset: 0,
                bytes: b"x".to_vec(),
            })
        }),
    );
    let meta_edit = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut m = base.clone();
        let mut v = m.meta();
        edit(&mut v);
        m.set_meta(&v);
        m.assemble()
    };
    add(
        "FB3008-unknown-key.fbtf".into(),
        Some("FB3008"),
        "an unknown top-level metadata key",
        meta_edit(&|v| v["vendor_notes"] = json!("kept")),
    );
    add(
        "FB4001-chunk-larger-than-shape.fbtf".into(),
        Some("FB4001"),
        "a chunk of 5 on an axis of 4",
        meta_edit(&|v| v["arrays"][0]["chunk_shape"] = json!([1, 1, 5, 4, 3])),
    );
    add(
        "FB4005-unknown-optional-array.fbtf".into(),
        Some("FB4005"),
        "an optional array of unknown name",
        {
            let mut m = base.clone();
            m.add_optional_array("brdf_fit", "f32");
            m.assemble()
        },
    );
    add(
        "FB4009-tile-index-length.fbtf".into(),
        Some("FB4009"),
        "a TIDX with one entry too many",
        info_model(&|m| {
            let k = m.find(b"TIDX");
            m.sections[k]
                .bytes
                .extend_from_slice(&TileEntry::EMPTY.to_bytes());
        }),
    );
    add(
        "FB4011-level-without-base.fbtf".into(),
        Some("FB4011"),
        "geom_face at level 1 without level 0",
        relabelled(
            with_arrays(|w| {
                let id = w.add_array(
                    ArraySpec::new("x_geom_face", 0, DType::U32, &[2, 2], &[2, 2])
                        .with_attr("supersampling", 1),
                )?;
                w.write_array(id, &[0xFFu8; 16])
            }),
            &[("x_geom_face", layers::GEOM_FACE, 1)],
        ),
    );
    {
        let mut m = base.clone();
        for _ in 0..4096 {
            m.sections.push(Section {
                kind: *b"NOTE",
                flags: 0,
                offset: 0,
                bytes: vec![],
            });
        }
        add(
            "FB9001-too-many-sections.fbtf".into(),
            Some("FB9001"),
            "4,100 sections, over the default limit of 4,096",
            m.assemble(),
        );
    }
    // Value rules (FB6xxx).
    add(
        "FB6001-vdim-ref-outside.fbtf".into(),
        Some("FB6001"),
        "a vdim_ref value of 1.25",
        with_arrays(|w| vdim(w, [0.0, 0.0], Some(1.25))),
    );
    add(
        "FB6002-vdim-offset-nan.fbtf".into(),
        Some("FB6002"),
        "NaN offsets in view 1",
        with_arrays(|w| vdim(w, [f32::NAN, 0.0], None)),
    );
    let grid = |d: f32, dx: f32, attrs: Option<serde_json::Value>| {
        with_arrays(move |w| {
            vdim_ref(w)?; // spec §9.10: vdim_grid requires vdim_ref
            let mut spec = ArraySpec::new(
                layers::VDIM_GRID,
                0,
                DType::F32,
                &[2, 2, 4, 4, 3],
                &[1, 2, 4, 4, 3],
            );
            if let Some(a) = attrs {
                spec = spec.with_attr("theta_max_deg", a);
            }
            let id = w.add_array(spec)?;
            let mut v = Vec::new();
            for _ in 0..64 {
                v.extend_from_slice(&[d, dx, 0.0]);
            }
            w.write_array(id, &f32s(&v))
        })
    };
    add(
        "valid-vdim-grid.fbtf".into(),
        None,
        "a vdim_grid of unit directions",
        grid(0.01, 1.0, Some(json!(80))),
    );
    add(
        "FB6003-vdim-grid-direction.fbtf".into(),
        Some("FB6003"),
        "δ of length 0.5",
        grid(0.01, 0.5, None),
    );
    add(
        "FB6004-theta-max.fbtf".into(),
        Some("FB6004"),
        "theta_max_deg = 120",
        grid(0.01, 1.0, Some(json!(120))),
    );
    add(
        "FB6005-vdim-into-hidden.fbtf".into(),
        Some("FB6005"),
        "view 1 looks only at texels its mask hides",
        with_arrays(|w| {
            vdim(w, [0.0, 0.0], None)?;
            let id = w.add_array(ArraySpec::new(
                layers::MASK,
                0,
                DType::Bit,
                &[2, 4, 4],
                &[1, 4, 4],
            ))?;
            let mut m = vec![1u8; 16];
            m.extend(vec![0u8; 16]);
            w.write_array(id, &m)
        }),
    );
    let geom = |normal: [f32; 3], s: Option<u64>| {
        with_arrays(move |w| {
            let mut spec =
                ArraySpec::new(layers::GEOM_NORMAL, 0, DType::F32, &[8, 8, 3], &[8, 8, 3]);
            if let Some(s) = s {
                spec = spec.with_attr("supersampling", s);
            }
            let id = w.add_array(spec)?;
            w.write_array(id, &f32s(&normal.repeat(64)))
        })
    };
    add(
        "valid-geometry-image.fbtf".into(),
        None,
        "unit normals at 2x supersampling",
        geom([0.0, 0.6, 0.8], Some(2)),
    );
    add(
        "FB6006-normal-length.fbtf".into(),
        Some("FB6006"),
        "normals of length 2",
        geom([0.0, 0.0, 2.0], Some(2)),
    );
    add(
        "FB6007-supersampling.fbtf".into(),
        Some("FB6007"),
        "an 8x8 geometry image declared at 3x over 4x4",
        geom([0.0, 0.0, 1.0], Some(3)),
    );
    add(
        "FB6008-negative-height.fbtf".into(),
        Some("FB6008"),
        "a height of -0.01",
        with_arrays(|w| {
            let id = w.add_array(ArraySpec::new(
                layers::MESO_HEIGHT,
                0,
                DType::F32,
                &[4, 4],
                &[4, 4],
            ))?;
            let mut h = vec![0.02f32; 16];
            h[7] = -0.01;
            w.write_array(id, &f32s(&h))
        }),
    );
    add(
        "FB6009-triangle-index.fbtf".into(),
        Some("FB6009"),
        "a triangle naming vertex 3 of 3",
        with_arrays(|w| {
            let v = w.add_array(ArraySpec::new(
                layers::MESO_VERTICES,
                0,
                DType::F32,
                &[3, 3],
                &[3, 3],
            ))?;
            w.write_array(v, &f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]))?;
            let u = w.add_array(ArraySpec::new(
                layers::MESO_UV,
                0,
                DType::F32,
                &[3, 2],
                &[3, 2],
            ))?;
            w.write_array(u, &f32s(&[0.0, 0.0, 0.9, 0.0, 0.0, 0.9]))?;
            let t = w.add_array(ArraySpec::new(
                layers::MESO_TRIANGLES,
                0,
                DType::U32,
                &[1, 3],
                &[1, 3],
            ))?;
            w.write_array(t, &[0, 0, 0, 0, 1, 0, 0, 0, 3, 0, 0, 0])
        }),
    );
    add(
        "FB6010-nan-sample.fbtf".into(),
        Some("FB6010"),
        "an f32 reflectance sample that is +inf",
        {
            let build = || -> fbtf::Result<Vec<u8>> {
                let mut m = meta(2, 1);
                m.samples = Samples::rgb(SampleEncoding::F32Linear);
                let mut w = Writer::in_memory(m, WriterOptions::default())?;
                let r = w.add_array(ArraySpec::new(
                    layers::REFLECTANCE,
                    0,
                    DType::F32,
                    &[1, 1, 2, 2, 3],
                    &[1, 1, 2, 2, 3],
                ))?;
                let mut v = vec![0.5f32; 12];
                v[4] = f32::INFINITY;
                w.write_array(r, &f32s(&v))?;
                w.finish()
            };
            build().expect("the fixed valid content builds")
        },
    );
    let appearance = |scheme: Option<&str>, word: u32| {
        let scheme = scheme.map(str::to_string);
        with_arrays(move |w| {
            let mut spec = ArraySpec::new(layers::APPEARANCE_Q, 0, DType::U32, &[4, 4], &[4, 4]);
            if let Some(s) = scheme {
                spec = spec.with_attr("scheme", s);
            }
            let id = w.add_array(spec)?;
            let mut words = [0x0000_4210u32; 16];
            words[9] = word;
            w.write_array(
                id,
                &words
                    .iter()
                    .flat_map(|x| x.to_le_bytes())
                    .collect::<Vec<u8>>(),
            )
        })
    };
    add(
        "valid-appearance-q.fbtf".into(),
        None,
        "cube17 words",
        appearance(Some("cube17-rgb555-rep"), 0x0000_4210),
    );
    add(
        "FB6011-scheme-unknown.fbtf".into(),
        Some("FB6011"),
        "scheme cube16-rgb565",
        appearance(Some("cube16-rgb565"), 0x4210),
    );
    add(
        "FB6012-unused-header.fbtf".into(),
        Some("FB6012"),
        "a cube17 word with header value 24",
        appearance(Some("cube17-rgb555-rep"), 0x0000_C000),
    );
    out.extend(spec_1_0_1());
    out.extend(spec_1_1_0());
    out.extend(spec_1_2_0());
    out.extend(spec_1_3_0());
    out.extend(spec_1_4_0());
    // Over the format's metadata cap: 16 MiB, so generated at test time only.
    let mut big = base.clone();
    let k = big.find(b"META");
    big.sections[k].bytes = vec![b' '; (16 << 20) + 1];
    out.push(Case {
        name: "FB3002-metadata-over-cap.fbtf".into(),
        code: Some("FB3002"),
        what: "16 MiB + 1 byte of metadata".into(),
        bytes: big.assemble(),
        generated_only: true,
    });
    out
}

/// An `n`×`n`, 2-view file with reflectance at level 0 and whatever `extra` adds.
fn with_arrays_n(
    n: u64,
    extra: impl FnOnce(&mut Writer<std::io::Cursor<Vec<u8>>>) -> fbtf::Result<()>,
) -> Vec<u8> {
    let build = || -> fbtf::Result<Vec<u8>> {
        let mut w = Writer::in_memory(meta(n, 2), WriterOptions::default())?;
        let r = w.add_array(ArraySpec::new(
            layers::REFLECTANCE,
            0,
            DType::U8,
            &[2, 1, n, n, 3],
            &[1, 1, n, n, 3],
        ))?;
        let count = (2 * n * n * 3) as usize;
        w.write_array(
            r,
            &(0..count).map(|k| (k % 250) as u8 + 1).collect::<Vec<u8>>(),
        )?;
        extra(&mut w)?;
        w.finish()
    };
    build().expect("the fixed valid content builds")
}

/// The same file with another minor version (checksums recomputed).
fn with_minor(file: &[u8], minor: u16) -> Vec<u8> {
    let mut m = Model::parse(file);
    m.minor = minor;
    m.assemble()
}

/// A zstd frame of one raw block: frame header descriptor `fhd`, then `fields` (window
/// descriptor, dictionary id, content size, RFC 8878 §3.1.1.1), then `payload` (at most 2^21 bytes).
fn raw_frame(fhd: u8, fields: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut f = vec![0x28, 0xB5, 0x2F, 0xFD, fhd];
    f.extend_from_slice(fields);
    f.extend_from_slice(&(((payload.len() as u32) << 3) | 1).to_le_bytes()[..3]);
    f.extend_from_slice(payload);
    f
}

/// A known optional layer (`meso_height`, one empty tile) with the given codecs.
fn meso_height_with_codecs(base: &Model, codecs: serde_json::Value) -> Model {
    let mut m = base.clone();
    m.add_optional_array(layers::MESO_HEIGHT, "f32");
    let mut v = m.meta();
    let last = v["arrays"].as_array().map_or(0, |a| a.len()) - 1;
    v["arrays"][last]["shape"] = json!([4, 4]);
    v["arrays"][last]["chunk_shape"] = json!([4, 4]);
    v["arrays"][last]["codecs"] = codecs;
    m.set_meta(&v);
    m
}

/// The files that pin the clarifications of spec revision 1.0.1 (its revision history lists
/// them by item).
fn spec_1_0_1() -> Vec<Case> {
    let mut out = Vec::new();
    let mut add = |name: &str, code: Option<&'static str>, what: &str, bytes: Vec<u8>| {
        out.push(Case {
            name: format!("{name}.fbtf"),
            code,
            what: what.to_string(),
            bytes,
            generated_only: false,
        })
    };
    let small = valid_small();
    let base = Model::parse(&small);
    let meta_edit = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut m = base.clone();
        let mut v = m.meta();
        edit(&mut v);
        m.set_meta(&v);
        m.assemble()
    };
    // The META text edited as text (for what serde_json would not write).
    let meta_text = |from: &str, to: &str| {
        let mut m = base.clone();
        let k = m.find(b"META");
        let text = String::from_utf8(m.sections[k].bytes.clone()).expect("UTF-8 metadata");
        assert!(text.contains(from), "{from} not in the metadata");
        m.sections[k].bytes = text.replacen(from, to, 1).into_bytes();
        m.assemble()
    };

    // 1. Unknown codec on an optional array (spec §8.4).
    add(
        "FB4006-unknown-codec-optional",
        Some("FB4006"),
        "codec lz5 on the optional meso_height of a version 1.0 file",
        meso_height_with_codecs(&base, json!([{"id": "lz5"}])).assemble(),
    );
    add(
        "FB4005-unknown-codec-newer",
        Some("FB4005"),
        "codec lz5 on the optional meso_height of a version 1.7 file: skipped",
        {
            let mut m = meso_height_with_codecs(&base, json!([{"id": "lz5"}]));
            m.minor = 7;
            m.assemble()
        },
    );
    // 2. What is checked on a skipped array (spec §8.1).
    add(
        "FB4001-skipped-array-chunk",
        Some("FB4001"),
        "an unknown optional array (dtype q4) with a chunk of 2 on an axis of 1",
        {
            let mut m = base.clone();
            m.add_optional_array("future_layer", "q4");
            let mut v = m.meta();
            v["arrays"][2]["chunk_shape"] = json!([2]);
            m.set_meta(&v);
            m.assemble()
        },
    );
    // 3. Geometry images at levels (spec §9.6): flat 5x5, s = 2.
    let geom_levels = |level1: u64| {
        with_arrays_n(5, move |w| {
            for (level, g) in [(0, 10), (1, level1)] {
                let id = w.add_array(
                    ArraySpec::new(
                        layers::GEOM_NORMAL,
                        level,
                        DType::F32,
                        &[g, g, 3],
                        &[g, g, 3],
                    )
                    .with_attr("supersampling", 2),
                )?;
                w.write_array(id, &f32s(&[0.0, 0.6, 0.8].repeat((g * g) as usize)))?;
            }
            Ok(())
        })
    };
    add(
        "valid-geometry-image-levels",
        None,
        "flat 5x5, geom_normal at 2x: 10x10 at level 0, 4x4 (2 x 2) at level 1",
        geom_levels(4),
    );
    add(
        "FB6007-geometry-image-level-halved",
        Some("FB6007"),
        "flat 5x5, geom_normal at 2x: level 1 at 5x5 (half of level 0), not 4x4",
        geom_levels(5),
    );
    // 4. Spatial layers and level 0 (spec §9.8).
    add(
        "FB4011-meso-height-level-1",
        Some("FB4011"),
        "meso_height at levels 0 and 1: the mesostructure has no levels",
        {
            // The writer refuses the layout: written under another name, renamed.
            let f = with_arrays(|w| {
                for (name, n) in [(layers::MESO_HEIGHT, 4), ("meso_height_1", 2)] {
                    let mut spec = ArraySpec::new(name, 0, DType::F32, &[n, n], &[n, n]);
                    spec.critical = false;
                    let id = w.add_array(spec)?;
                    w.write_array(id, &f32s(&vec![0.01; (n * n) as usize]))?;
                }
                Ok(())
            });
            let mut m = Model::parse(&f);
            let mut v = m.meta();
            for a in v["arrays"].as_array_mut().into_iter().flatten() {
                if a["name"] == "meso_height_1" {
                    a["name"] = json!(layers::MESO_HEIGHT);
                    a["level"] = json!(1);
                }
            }
            m.set_meta(&v);
            m.assemble()
        },
    );
    add(
        "FB4011-mask-without-level-0",
        Some("FB4011"),
        "reflectance at levels 0 and 1, mask at level 1 only",
        relabelled(
            with_arrays(|w| {
                let r = w.add_array(ArraySpec::new(
                    layers::REFLECTANCE,
                    1,
                    DType::U8,
                    &[2, 1, 2, 2, 3],
                    &[1, 1, 2, 2, 3],
                ))?;
                w.write_array(r, &[9u8; 24])?;
                let m = w.add_array(
                    ArraySpec::new("x_mask", 0, DType::Bit, &[2, 2, 2], &[1, 2, 2])
                        .with_codecs(vec![]),
                )?;
                w.write_array(m, &[1u8; 8])
            }),
            &[("x_mask", layers::MASK, 1)],
        ),
    );
    // 5. Duplicate names (spec §6.1).
    add(
        "FB3009-duplicate-key",
        Some("FB3009"),
        "material.name written twice",
        meta_text(r#""name":"fixture""#, r#""name":"fixture","name":"other""#),
    );
    // 6. Integers by token (spec §7.1).
    add(
        "FB3004-fbtf-meta-1.0",
        Some("FB3004"),
        "fbtf_meta written 1.0",
        meta_text(r#""fbtf_meta":1,"#, r#""fbtf_meta":1.0,"#),
    );
    add(
        "FB4001-shape-4.0",
        Some("FB4001"),
        "a mask shape entry written 4.0 (its TIDX is then referenced by no array)",
        meta_edit(&|v| v["arrays"][1]["shape"][1] = json!(4.0)),
    );
    // 7. Zstandard frames (spec §8.4), on tile 0 of reflectance (48 raw bytes).
    let raw0 = {
        let r = fbtf::Reader::from_bytes(small.clone()).expect("the valid file opens");
        let id = r.array(layers::REFLECTANCE, 0).expect("reflectance");
        r.read_tile(id, &[0, 0, 0, 0, 0]).expect("tile 0 decodes")
    };
    add(
        "FB5008-zstd-window",
        Some("FB5008"),
        "a frame that declares a 2^28-byte window for 48 raw bytes",
        with_tile_bytes(&base, 0, &raw_frame(0x00, &[18 << 3], &raw0), 48),
    );
    add(
        "FB5008-zstd-trailing-bytes",
        Some("FB5008"),
        "a frame followed by four zero bytes",
        with_tile_bytes(
            &base,
            0,
            &[raw_frame(0x20, &[48], &raw0), vec![0; 4]].concat(),
            48,
        ),
    );
    add(
        "FB5008-zstd-two-frames",
        Some("FB5008"),
        "two frames of 24 bytes each",
        with_tile_bytes(
            &base,
            0,
            &[
                raw_frame(0x20, &[24], &raw0[..24]),
                raw_frame(0x20, &[24], &raw0[24..]),
            ]
            .concat(),
            48,
        ),
    );
    add(
        "FB5008-zstd-dictionary",
        Some("FB5008"),
        "a frame that names dictionary 7 (its raw block needs none)",
        with_tile_bytes(&base, 0, &raw_frame(0x21, &[7, 48], &raw0), 48),
    );
    // 8. TILE_CHECKED on an unknown type (spec §5.3).
    add(
        "FB2012-tile-checked-unknown",
        Some("FB2012"),
        "an optional section NOTE flagged TILE_CHECKED",
        {
            let mut m = base.clone();
            m.sections.push(Section {
                kind: *b"NOTE",
                flags: FLAG_TILE_CHECKED,
                offset: 0,
                bytes: b"tiles?".to_vec(),
            });
            m.assemble()
        },
    );
    // 9. Empty tiles (spec §8.5).
    add(
        "FB5006-empty-tile-raw-length",
        Some("FB5006"),
        "an empty reflectance tile whose raw_length is its extent's 48",
        {
            let mut m = base.clone();
            m.set_tile(
                0,
                3,
                TileEntry {
                    raw_length: 48,
                    ..TileEntry::EMPTY
                },
            );
            m.assemble()
        },
    );
    // 10. Required descriptor keys (spec §8.1).
    add(
        "FB4001-descriptor-without-codecs",
        Some("FB4001"),
        "the mask descriptor without codecs (its TIDX is then referenced by no array)",
        meta_edit(&|v| {
            if let Some(o) = v["arrays"][1].as_object_mut() {
                o.remove("codecs");
            }
        }),
    );
    // 11. Keys and ranges of §7.2.
    add(
        "FB3004-material-name-empty",
        Some("FB3004"),
        "material.name is the empty string",
        meta_edit(&|v| v["material"]["name"] = json!("")),
    );
    add(
        "FB3004-units",
        Some("FB3004"),
        "mesostructure.units is mm",
        meta_edit(&|v| v["mesostructure"] = json!({"units": "mm", "max_height": 0.1})),
    );
    add(
        "FB3004-flat-array",
        Some("FB3004"),
        "flat written [4, 4]",
        meta_edit(&|v| v["flat"] = json!([4, 4])),
    );
    // 12. Layer dependencies (spec §9.10).
    add(
        "FB4013-vdim-offset-without-ref",
        Some("FB4013"),
        "vdim_offset without vdim_ref",
        relabelled(
            with_arrays(|w| {
                let id = w.add_array(ArraySpec::new(
                    "x_vdim_offset",
                    0,
                    DType::F32,
                    &[2, 4, 4, 2],
                    &[1, 4, 4, 2],
                ))?;
                w.write_array(id, &f32s(&[0.0; 64]))
            }),
            &[("x_vdim_offset", layers::VDIM_OFFSET, 0)],
        ),
    );
    add(
        "FB6013-geom-face-index",
        Some("FB6013"),
        "a geom_face value 5 in a file without a mesh",
        with_arrays(|w| {
            let id = w.add_array(
                ArraySpec::new(layers::GEOM_FACE, 0, DType::U32, &[4, 4], &[4, 4])
                    .with_attr("supersampling", 1),
            )?;
            let mut faces = [u32::MAX; 16];
            faces[6] = 5;
            w.write_array(
                id,
                &faces
                    .iter()
                    .flat_map(|f| f.to_le_bytes())
                    .collect::<Vec<u8>>(),
            )
        }),
    );
    // 13. The order of checks (spec §13): five faults, reported in that order.
    add(
        "FB1006-several-faults",
        Some("FB1006"),
        "five faults (a reserved field, a gap byte, an empty name, a preset, a tile checksum), reported in the order of spec §13",
        {
            let mut m = base.clone();
            let mut v = m.meta();
            v["material"]["name"] = json!("");
            v["lights"]["preset"] = json!("ubo2003-81");
            m.set_meta(&v);
            let mut f = m.assemble();
            let data = Model::parse(&f).tile(0, 1).offset as usize;
            f[data] ^= 1;
            f[100] = 0x55;
            f[20] = 1;
            let c = checksum(&f[..56]);
            f[56..64].copy_from_slice(&c.to_le_bytes());
            f
        },
    );
    // 14. Empty sections (spec §5.5).
    let empty_sections = |note_checksum: Option<u64>| {
        let mut m = base.clone();
        m.sections.push(Section {
            kind: *b"DATA",
            flags: FLAG_CRITICAL | FLAG_TILE_CHECKED,
            offset: 0,
            bytes: vec![],
        });
        m.sections.push(Section {
            kind: *b"NOTE",
            flags: 0,
            offset: 0,
            bytes: vec![],
        });
        let k = m.sections.len() - 1;
        m.assemble_with(move |e| {
            if let Some(c) = note_checksum {
                e[k].checksum = c;
            }
        })
    };
    add(
        "valid-empty-sections",
        None,
        "an empty DATA section and an empty optional section (checksum of the empty string)",
        empty_sections(None),
    );
    add(
        "FB2008-empty-section-checksum",
        Some("FB2008"),
        "an empty optional section whose checksum is 0",
        empty_sections(Some(0)),
    );
    // 15. Lists that do not grow, and those that do (spec §10.5).
    add(
        "FB3004-encoding-newer-minor",
        Some("FB3004"),
        "samples.encoding u10_packed in a version 1.7 file",
        {
            let mut m = Model::parse(&meta_edit(&|v| {
                v["samples"]["encoding"] = json!("u10_packed")
            }));
            m.minor = 7;
            m.assemble()
        },
    );
    add(
        "FB4005-appearance-scheme-newer",
        Some("FB4005"),
        "appearance_q with scheme hex18-rgb555-rep in a version 1.7 file: skipped",
        with_minor(
            &with_arrays(|w| {
                let id = w.add_array(
                    ArraySpec::new(layers::APPEARANCE_Q, 0, DType::U32, &[4, 4], &[4, 4])
                        .with_attr("scheme", "hex18-rgb555-rep"),
                )?;
                w.write_array(id, &[0x10u8, 0x42, 0, 0].repeat(16))
            }),
            7,
        ),
    );
    // 16. Codec parameters (spec §8.4).
    add(
        "FB3008-codec-parameter",
        Some("FB3008"),
        "a zstd codec with an unknown parameter window_log",
        meta_edit(&|v| v["arrays"][0]["codecs"][0]["window_log"] = json!(20)),
    );
    // Item 6 of issue #12: checksums of what a reader skips (spec §5.2, §11.4).
    add(
        "FB2008-unknown-section-bit-flip",
        Some("FB2008"),
        "valid-newer-minor with one bit flipped in its unknown section (hello to heLlo)",
        {
            let mut f = crate::fixtures::all()
                .into_iter()
                .find(|f| f.name == "valid-newer-minor.fbtf")
                .expect("the newer-minor fixture")
                .bytes;
            let at = f
                .windows(5)
                .position(|w| w == b"hello")
                .expect("the XTRA section")
                + 2;
            f[at] ^= 0x20;
            f
        },
    );
    add(
        "FB5007-skipped-array-tile",
        Some("FB5007"),
        "an unknown optional array whose one tile has a bit flipped",
        {
            let mut m = base.clone();
            m.add_optional_array("brdf_fit", "f32");
            let d = m.find(b"DATA");
            let start = m.sections[d]
                .bytes
                .len()
                .next_multiple_of(TILE_ALIGN as usize);
            let tile = f32s(&[0.25, 0.5, 0.75, 1.0]);
            m.sections[d].bytes.resize(start, 0);
            m.sections[d].bytes.extend_from_slice(&tile);
            let mut v = m.meta();
            v["arrays"][2]["shape"] = json!([4]);
            v["arrays"][2]["chunk_shape"] = json!([4]);
            m.set_meta(&v);
            let entry = TileEntry {
                offset: m.sections[d].offset + start as u64,
                stored_length: tile.len() as u64,
                raw_length: tile.len() as u64,
                checksum: checksum(&tile),
            };
            m.set_tile(2, 0, entry);
            let last = m.sections[d].bytes.len() - 1;
            m.sections[d].bytes[last] ^= 0x01;
            m.assemble()
        },
    );
    out
}

fn f16s(v: &[f32]) -> Vec<u8> {
    v.iter()
        .flat_map(|&x| half::f16::from_f32(x).to_le_bytes())
        .collect()
}

/// The factor layers of a 4×4, 2-view, 1-light RGB file with `n` components (annex FZ):
/// angular `[3, n, 2, 1]`, spatial `[3, n, 4, 4]` with values in `[0, 1]`, `spatial_nan` put
/// into the first spatial value; `angular` / `spatial` are the names to write them under.
fn factor_layers(
    w: &mut Writer<std::io::Cursor<Vec<u8>>>,
    (angular, spatial): (&str, &str),
    n: u64,
    spatial_nan: bool,
) -> fbtf::Result<()> {
    let mut a = ArraySpec::new(angular, 0, DType::F16, &[3, n, 2, 1], &[1, n, 2, 1])
        .with_attr("components", json!([n, 1, 1]))
        .with_attr("colour", "ycocg")
        .with_attr("transfer", "srgb");
    let mut sp = ArraySpec::new(spatial, 0, DType::F16, &[3, n, 4, 4], &[1, n, 4, 4]);
    if !layers::known_critical(angular).unwrap_or(false) {
        a.critical = false;
    }
    if !layers::known_critical(spatial).unwrap_or(false) {
        sp.critical = false;
    }
    // Components beyond a channel's count are 0 (annex FZ.1.5).
    let av: Vec<f32> = (0..3 * n * 2)
        .map(|k| {
            let (c, comp) = (k / (n * 2), (k / 2) % n);
            if c > 0 && comp > 0 {
                0.0
            } else {
                [0.5, 0.25, 0.125][c as usize] / (1 + comp) as f32
            }
        })
        .collect();
    let mut sv: Vec<f32> = (0..3 * n * 16).map(|k| (k % 16) as f32 / 16.0).collect();
    if spatial_nan {
        sv[0] = f32::NAN;
    }
    let id = w.add_array(a)?;
    w.write_array(id, &f16s(&av))?;
    let id = w.add_array(sp)?;
    w.write_array(id, &f16s(&sv))
}

/// A 4×4, 2-view file whose reflectance is factorized (no `reflectance` array), with `extra`.
fn factorized(
    names: (&str, &str),
    spatial_nan: bool,
    extra: impl FnOnce(&mut Writer<std::io::Cursor<Vec<u8>>>) -> fbtf::Result<()>,
) -> Vec<u8> {
    let build = || -> fbtf::Result<Vec<u8>> {
        let mut m = meta(4, 2);
        m.lights = DirectionSet::from_list(vec![Direction::new(0.0, 0.0)]);
        let mut w = Writer::in_memory(m, WriterOptions::default())?;
        factor_layers(&mut w, names, 2, spatial_nan)?;
        let mk = w.add_array(
            ArraySpec::new(layers::MASK, 0, DType::Bit, &[2, 4, 4], &[1, 4, 4]).with_codecs(vec![]),
        )?;
        let mut mask = vec![1u8; 32];
        mask[20] = 0;
        w.write_array(mk, &mask)?;
        extra(&mut w)?;
        w.finish()
    };
    build().expect("the fixed factorized content builds")
}

/// The files of spec revision 1.1.0: the factorized reflectance of annex FZ.
fn spec_1_1_0() -> Vec<Case> {
    let mut out = Vec::new();
    let mut add = |name: &str, code: Option<&'static str>, what: &str, bytes: Vec<u8>| {
        out.push(Case {
            name: format!("{name}.fbtf"),
            code,
            what: what.to_string(),
            bytes,
            generated_only: false,
        })
    };
    let names = (layers::FACTOR_ANGULAR, layers::FACTOR_SPATIAL);
    let valid = factorized(names, false, |_| Ok(()));
    add(
        "valid-factorized",
        None,
        "version 1.1: factor_angular [3, 2, 2, 1] and factor_spatial [3, 2, 4, 4] (YCoCg, sRGB transfer, components [2, 1, 1]) and a mask, no reflectance array",
        valid.clone(),
    );
    add(
        "FB4014-factorized-minor-0",
        Some("FB4014"),
        "valid-factorized declaring minor version 0",
        with_minor(&valid, 0),
    );
    add(
        "FB6014-factor-components",
        Some("FB6014"),
        "factor_angular attrs.components [3, 1, 1] with 2 components",
        {
            let mut m = Model::parse(&valid);
            let mut v = m.meta();
            v["arrays"][0]["attrs"]["components"] = json!([3, 1, 1]);
            m.set_meta(&v);
            m.assemble()
        },
    );
    add(
        "FB6015-factor-nan",
        Some("FB6015"),
        "a NaN in factor_spatial",
        factorized(names, true, |_| Ok(())),
    );
    add(
        "FB4013-factor-spatial-alone",
        Some("FB4013"),
        "factor_spatial without factor_angular (the angular factor under an unknown optional name), beside a reflectance array",
        with_minor(
            &relabelled(
                with_arrays(|w| factor_layers(w, ("x_fa", "x_fs"), 2, false)),
                &[("x_fs", layers::FACTOR_SPATIAL, 0)],
            ),
            1,
        ),
    );
    // The writer refuses both layouts below: written under placeholder names beside a
    // reflectance array, then relabelled.
    let beside_reflectance = |n_spatial: u64| {
        let f = with_arrays(|w| {
            factor_layers(w, ("x_fa", "x_fs_unused"), 2, false)?;
            let mut sp = ArraySpec::new(
                "x_fs",
                0,
                DType::F16,
                &[3, n_spatial, 4, 4],
                &[1, n_spatial, 4, 4],
            );
            sp.critical = false;
            let id = w.add_array(sp)?;
            w.write_array(id, &f16s(&vec![0.5; (3 * n_spatial * 16) as usize]))
        });
        let mut f = relabelled(
            f,
            &[
                ("x_fa", layers::FACTOR_ANGULAR, 0),
                ("x_fs", layers::FACTOR_SPATIAL, 0),
            ],
        );
        with_minor_in_place(&mut f, 1);
        f
    };
    add(
        "FB4015-reflectance-and-factors",
        Some("FB4015"),
        "reflectance and factor_spatial at level 0",
        beside_reflectance(2),
    );
    add(
        "FB4010-factor-components-axis",
        Some("FB4010"),
        "factor_spatial with 3 components, factor_angular with 2",
        beside_reflectance(3),
    );
    out
}

/// A 4×4, 2-view file whose offsets are cast (spec §9.12, annex VC): `vdim_ref`, a 4×4
/// `meso_height` (a ridge along x) unless `height` is false, and `vdim_cast` with 1 ray, 16 grid
/// steps and the identity flat map under the name `cast_name` (a placeholder the writer takes
/// as an optional extension, for the files it refuses), beside stored offsets if `offsets`.
fn cast_file(height: bool, offsets: bool, cast_name: &str) -> Vec<u8> {
    with_arrays(|w| {
        if offsets {
            vdim(w, [0.01, 0.0], None)?;
        } else {
            vdim_ref(w)?;
        }
        if height {
            let values = (0..16)
                .map(|k| if k % 4 == 1 { 0.05 } else { 0.0 })
                .collect();
            w.write_height(
                0,
                &layers::Heightfield {
                    width: 4,
                    height: 4,
                    values,
                },
            )?;
        }
        let attrs = fbtf::vdim_cast::CastAttrs {
            rays: 1,
            grid_steps: 16,
            meso_uv: false,
        };
        let mut spec = attrs.spec(0, 2).with_codecs(vec![]);
        spec.name = cast_name.into();
        if cast_name != layers::VDIM_CAST {
            spec.critical = false;
        }
        let id = w.add_array(spec)?;
        w.write_array(id, &[1, 1])
    })
}

/// The files of spec revision 1.2.0: the cast offsets of annex VC.
fn spec_1_2_0() -> Vec<Case> {
    let mut out = Vec::new();
    let mut add = |name: &str, code: Option<&'static str>, what: &str, bytes: Vec<u8>| {
        out.push(Case {
            name: format!("{name}.fbtf"),
            code,
            what: what.to_string(),
            bytes,
            generated_only: false,
        })
    };
    let valid = cast_file(true, false, layers::VDIM_CAST);
    add(
        "valid-vdim-cast",
        None,
        "version 1.2: vdim_ref, meso_height 4x4 and vdim_cast [2] (1 ray, 16 grid steps, identity flat map) instead of vdim_offset",
        valid.clone(),
    );
    add(
        "FB4014-vdim-cast-minor-1",
        Some("FB4014"),
        "valid-vdim-cast declaring minor version 1",
        with_minor(&valid, 1),
    );
    let relabel = |f: Vec<u8>| {
        let mut f = relabelled(f, &[("x_cast", layers::VDIM_CAST, 0)]);
        with_minor_in_place(&mut f, 2);
        f
    };
    add(
        "FB4016-vdim-cast-and-offset",
        Some("FB4016"),
        "vdim_cast and vdim_offset at level 0",
        relabel(cast_file(true, true, "x_cast")),
    );
    add(
        "FB4013-vdim-cast-without-height",
        Some("FB4013"),
        "vdim_cast without meso_height",
        relabel(cast_file(false, false, "x_cast")),
    );
    add(
        "FB6016-vdim-cast-rays",
        Some("FB6016"),
        "vdim_cast attrs.rays 0",
        {
            let mut m = Model::parse(&valid);
            let mut v = m.meta();
            let arrays = v["arrays"].as_array_mut().expect("arrays");
            let a = arrays
                .iter_mut()
                .find(|a| a["name"] == layers::VDIM_CAST)
                .expect("the vdim_cast descriptor");
            a["attrs"]["rays"] = json!(0);
            m.set_meta(&v);
            m.assemble()
        },
    );
    add(
        "FB6016-vdim-cast-grazing-view",
        Some("FB6016"),
        "valid-vdim-cast with its second view at θ = 90°",
        {
            let mut m = Model::parse(&valid);
            let mut v = m.meta();
            v["views"]["directions"][1] = json!([90.0, 0.0]);
            m.set_meta(&v);
            m.assemble()
        },
    );
    out
}

/// A 4×4, 2-view file whose offsets are cast from the tile mesh (annex VC, step 1b): `vdim_ref`,
/// a 2 × 2-cell mesh of one period (a ridge at `x = ½`, flat coordinates `(x, y)`) unless `mesh`
/// is false, and `vdim_cast_mesh` with 1 ray, 16 grid steps and `"meso_uv"` under the name
/// `cast_name` (a placeholder for the files the writer refuses); with `height_cast`, a
/// heightfield and a `vdim_cast` under the placeholder `x_cast` as well.
fn cast_mesh_file(mesh: bool, height_cast: bool, cast_name: &str) -> Vec<u8> {
    with_arrays(|w| {
        vdim_ref(w)?;
        if mesh {
            let mut positions = Vec::new();
            let mut uv = Vec::new();
            for b in 0..3 {
                for a in 0..3 {
                    let (x, y) = (a as f32 / 2.0, b as f32 / 2.0);
                    positions.push([x, y, if a == 1 { 0.05 } else { 0.0 }]);
                    uv.push([x, y]);
                }
            }
            let v = |a: u32, b: u32| b * 3 + a;
            let mut triangles = Vec::new();
            for b in 0..2 {
                for a in 0..2 {
                    triangles.push([v(a, b), v(a + 1, b), v(a + 1, b + 1)]);
                    triangles.push([v(a, b), v(a + 1, b + 1), v(a, b + 1)]);
                }
            }
            w.write_mesh(&layers::Mesh {
                positions,
                uv,
                triangles,
            })?;
        }
        let attrs = fbtf::vdim_cast::CastAttrs {
            rays: 1,
            grid_steps: 16,
            meso_uv: true,
        };
        if height_cast {
            w.write_height(
                0,
                &layers::Heightfield {
                    width: 2,
                    height: 2,
                    values: vec![0.0, 0.05, 0.0, 0.05],
                },
            )?;
            let identity = fbtf::vdim_cast::CastAttrs {
                meso_uv: false,
                ..attrs
            };
            let mut spec = identity.spec(0, 2).with_codecs(vec![]);
            spec.name = "x_cast".into();
            spec.critical = false;
            let id = w.add_array(spec)?;
            w.write_array(id, &[1, 1])?;
        }
        let mut spec = attrs.spec(0, 2).with_codecs(vec![]);
        spec.name = cast_name.into();
        if cast_name != layers::VDIM_CAST_MESH {
            spec.critical = false;
        }
        let id = w.add_array(spec)?;
        w.write_array(id, &[1, 1])
    })
}

/// The files of spec revision 1.3.0: the offsets cast from the tile mesh (annex VC 1.1.0).
fn spec_1_3_0() -> Vec<Case> {
    let mut out = Vec::new();
    let mut add = |name: &str, code: Option<&'static str>, what: &str, bytes: Vec<u8>| {
        out.push(Case {
            name: format!("{name}.fbtf"),
            code,
            what: what.to_string(),
            bytes,
            generated_only: false,
        })
    };
    let valid = cast_mesh_file(true, false, layers::VDIM_CAST_MESH);
    add(
        "valid-vdim-cast-mesh",
        None,
        "version 1.3: vdim_ref, a 2x2-cell tile mesh (9 vertices, 8 triangles) and vdim_cast_mesh [2] (1 ray, 16 grid steps, meso_uv flat map) instead of vdim_offset",
        valid.clone(),
    );
    add(
        "FB4014-vdim-cast-mesh-minor-2",
        Some("FB4014"),
        "valid-vdim-cast-mesh declaring minor version 2",
        with_minor(&valid, 2),
    );
    let relabel = |f: Vec<u8>| {
        let mut f = relabelled(
            f,
            &[
                ("x_castm", layers::VDIM_CAST_MESH, 0),
                ("x_cast", layers::VDIM_CAST, 0),
            ],
        );
        with_minor_in_place(&mut f, 3);
        f
    };
    add(
        "FB4016-vdim-cast-mesh-and-cast",
        Some("FB4016"),
        "vdim_cast_mesh and vdim_cast (with meso_height) at level 0",
        relabel(cast_mesh_file(true, true, "x_castm")),
    );
    add(
        "FB4013-vdim-cast-mesh-without-mesh",
        Some("FB4013"),
        "vdim_cast_mesh without the mesh layers",
        relabel(cast_mesh_file(false, false, "x_castm")),
    );
    out
}

/// The `factor_visibility` codes of the conformance files: the 16 texels of the one light, a
/// shadow over the left half (0), a soft edge (128) and lit texels (255).
fn visibility_codes() -> Vec<u8> {
    (0..16u8)
        .map(|t| match t % 4 {
            0 | 1 => 0,
            2 => 128,
            _ => 255,
        })
        .collect()
}

/// The files of spec revision 1.4.0: `factor_visibility` (annex FZ.1.7).
fn spec_1_4_0() -> Vec<Case> {
    let mut out = Vec::new();
    let mut add = |name: &str, code: Option<&'static str>, what: &str, bytes: Vec<u8>| {
        out.push(Case {
            name: format!("{name}.fbtf"),
            code,
            what: what.to_string(),
            bytes,
            generated_only: false,
        })
    };
    let names = (layers::FACTOR_ANGULAR, layers::FACTOR_SPATIAL);
    let visibility = |name: &'static str, shape: [u64; 3]| {
        move |w: &mut Writer<std::io::Cursor<Vec<u8>>>| -> fbtf::Result<()> {
            let mut spec = ArraySpec::new(name, 0, DType::U8, &shape, &shape);
            spec.critical = layers::known_critical(name).unwrap_or(false);
            let id = w.add_array(spec)?;
            let n = (shape[0] * shape[1] * shape[2]) as usize;
            let mut codes = visibility_codes();
            codes.resize(n, 255);
            w.write_array(id, &codes)
        }
    };
    let valid = factorized(
        names,
        false,
        visibility(layers::FACTOR_VISIBILITY, [1, 4, 4]),
    );
    add(
        "valid-factor-visibility",
        None,
        "version 1.4: valid-factorized (1 light) with factor_visibility [1, 4, 4]: columns 0 and 1 in shadow (0), column 2 half lit (128), column 3 lit (255)",
        valid.clone(),
    );
    add(
        "FB4014-factor-visibility-minor-3",
        Some("FB4014"),
        "valid-factor-visibility declaring minor version 3",
        with_minor(&valid, 3),
    );
    add(
        "FB4010-factor-visibility-shape",
        Some("FB4010"),
        "factor_visibility [2, 4, 4] in a file of 1 light",
        {
            let f = factorized(names, false, visibility("x_vis", [2, 4, 4]));
            let mut f = relabelled(f, &[("x_vis", layers::FACTOR_VISIBILITY, 0)]);
            with_minor_in_place(&mut f, 4);
            f
        },
    );
    add(
        "FB4013-factor-visibility-alone",
        Some("FB4013"),
        "factor_visibility beside a reflectance array, without factor_spatial",
        {
            let f = with_arrays(|w| {
                let mut spec = ArraySpec::new("x_vis", 0, DType::U8, &[1, 4, 4], &[1, 4, 4]);
                spec.critical = false;
                let id = w.add_array(spec)?;
                w.write_array(id, &visibility_codes())
            });
            let mut f = relabelled(f, &[("x_vis", layers::FACTOR_VISIBILITY, 0)]);
            with_minor_in_place(&mut f, 4);
            f
        },
    );
    out
}

fn with_minor_in_place(f: &mut Vec<u8>, minor: u16) {
    *f = with_minor(f, minor);
}
