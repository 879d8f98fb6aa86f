//! PLY to PLY with the appearance word: `nx ny nz` and `red green blue` become `uint appearance`.

use std::io::{self, BufReader, Read, Write};

use super::body::{convert_vertices, output_header, write_tail};
use super::header::{FLOATS, ScalarType, VertexLayout, parse_header, ply_err, vertex_element};
use super::{InvalidPolicy, Options, SCHEME_COMMENT, Stats, WORD_PROPERTY};
use crate::Error;
use crate::normal::prepare_normal;
use crate::word::pack;

/// Quantizes a PLY stream: see the [module documentation](super).
pub fn quantize_ply<R: Read, W: Write>(r: R, w: W, opts: &Options) -> Result<Stats, Error> {
    let scheme = opts.scheme;
    let encoder = opts.encoder.unwrap_or(scheme.normal.default_encoder());
    scheme.check_encoder(encoder)?;
    let mut r = BufReader::with_capacity(1 << 16, r);
    let mut w = io::BufWriter::with_capacity(1 << 16, w);
    let h = parse_header(&mut r)?;
    let el = vertex_element(&h)?;
    let lay = VertexLayout::new(el, h.len)?;
    let pos: Vec<(usize, ScalarType)> = ["x", "y", "z"]
        .iter()
        .map(|n| lay.require(n, FLOATS, h.len))
        .collect::<Result<_, _>>()?;
    let nrm: Vec<(usize, ScalarType)> = ["nx", "ny", "nz"]
        .iter()
        .map(|n| lay.require(n, FLOATS, h.len))
        .collect::<Result<_, _>>()?;
    let col: Vec<(usize, ScalarType)> = ["red", "green", "blue"]
        .iter()
        .map(|n| {
            lay.require(
                n,
                &[ScalarType::U8, ScalarType::F32, ScalarType::F64],
                h.len,
            )
        })
        .collect::<Result<_, _>>()?;
    let col_u8 = col[0].1 == ScalarType::U8;
    if col.iter().any(|c| (c.1 == ScalarType::U8) != col_u8) {
        return Err(ply_err(
            h.len,
            None,
            "red, green and blue must all be uchar or all be float",
        ));
    }
    let known = ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"];
    let mut stats = Stats {
        scheme: scheme.id().to_string(),
        dropped_properties: lay
            .props
            .iter()
            .filter(|p| !known.contains(&p.0.as_str()))
            .map(|p| p.0.clone())
            .collect(),
        ..Stats::default()
    };

    let out = output_header(
        &h,
        |c| c.starts_with(&format!("comment {SCHEME_COMMENT}")),
        Some(format!("comment {SCHEME_COMMENT} {}", scheme.id())),
        el.count,
        &pos,
        &format!("property uint {WORD_PROPERTY}\n"),
    );
    w.write_all(out.as_bytes())?;

    let pos_bytes: usize = pos.iter().map(|p| p.1.size()).sum();
    let ostride = pos_bytes + 4;
    let replace = opts.invalid == InvalidPolicy::Replace;
    let plus_z = encoder.encode_prepared([0.0, 0.0, 1.0]);

    // One vertex: returns (replaced normal, replaced colour, clamped channels).
    let convert = |src: &[u8], dst: &mut [u8]| -> Result<(u64, u64, u64), Error> {
        let mut o = 0;
        for p in &pos {
            let s = p.1.size();
            dst[o..o + s].copy_from_slice(&src[p.0..p.0 + s]);
            o += s;
        }
        let n = [
            nrm[0].1.read_f64(&src[nrm[0].0..]) as f32,
            nrm[1].1.read_f64(&src[nrm[1].0..]) as f32,
            nrm[2].1.read_f64(&src[nrm[2].0..]) as f32,
        ];
        let (code, rn) = match prepare_normal(n) {
            Ok(p) => (encoder.encode_prepared(p), 0),
            Err(e) if !replace => return Err(e),
            Err(_) => (plus_z, 1),
        };
        let (colour, rc, cl) = if col_u8 {
            (
                scheme
                    .colour
                    .encode_rgb8([src[col[0].0], src[col[1].0], src[col[2].0]]),
                0,
                0,
            )
        } else {
            let mut c = [
                col[0].1.read_f64(&src[col[0].0..]) as f32,
                col[1].1.read_f64(&src[col[1].0..]) as f32,
                col[2].1.read_f64(&src[col[2].0..]) as f32,
            ];
            let cl = c.iter().filter(|x| **x < 0.0 || **x > 1.0).count() as u64;
            let mut rc = 0;
            if c.iter().any(|x| x.is_nan()) {
                if !replace {
                    return Err(Error::InvalidColour { colour: c });
                }
                c = c.map(|x| if x.is_nan() { 0.0 } else { x });
                rc = 1;
            }
            (scheme.colour.encode_rgbf(c)?, rc, cl)
        };
        dst[o..o + 4].copy_from_slice(&pack(code, colour).to_le_bytes());
        Ok((rn, rc, cl))
    };

    let (rn, rc, cl) = convert_vertices(
        &mut r,
        &mut w,
        &h,
        (el.count, lay.stride, ostride),
        opts.buffer_vertices,
        &mut stats,
        convert,
        |a: (u64, u64, u64), b: (u64, u64, u64)| (a.0 + b.0, a.1 + b.1, a.2 + b.2),
    )?;
    stats.replaced_normals = rn;
    stats.replaced_colours = rc;
    stats.clamped_channels = cl;
    write_tail(&mut r, &mut w, &h, &mut stats)?;
    w.flush()?;
    Ok(stats)
}
