//! The conformance suite of `fixtures/conformance/`: one minimal file per code of spec Appendix A,
//! plus valid files, each with golden validator outputs.
//!
//! `cargo run -p fbtf-testkit --example make_fixtures -- fixtures/conformance` writes them.

use crate::fixtures::{Model, Section, valid_small};
use fbtf::format::TileEntry;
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
        "minor version 3, nothing else new",
        info_model(&|m| m.minor = 3),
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
        with_arrays(|w| {
            let id = w.add_array(
                ArraySpec::new(layers::GEOM_FACE, 1, DType::U32, &[2, 2], &[2, 2])
                    .with_attr("supersampling", 1),
            )?;
            w.write_array(id, &[0u8; 16])
        }),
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
