//! The quantized PLY back to `float nx ny nz` and `uchar red green blue`.

use std::io::{self, BufReader, Read, Write};

use super::body::{convert_vertices, output_header, write_tail};
use super::header::{FLOATS, ScalarType, VertexLayout, parse_header, ply_err, vertex_element};
use super::{DecodeOptions, InvalidPolicy, SCHEME_COMMENT, Stats, WORD_PROPERTY};
use crate::Error;
use crate::word::AppearanceScheme;

/// Decodes a quantized PLY stream back to float normals and `uchar` colours: see the
/// [module documentation](super).
pub fn decode_ply<R: Read, W: Write>(r: R, w: W, opts: &DecodeOptions) -> Result<Stats, Error> {
    let mut r = BufReader::with_capacity(1 << 16, r);
    let mut w = io::BufWriter::with_capacity(1 << 16, w);
    let h = parse_header(&mut r)?;
    let prefix = format!("comment {SCHEME_COMMENT} ");
    let named = h
        .comments
        .iter()
        .find_map(|c| c.strip_prefix(&prefix).map(|s| s.trim().to_string()));
    let scheme = match (opts.scheme, named) {
        (Some(s), _) => s,
        (None, Some(id)) => AppearanceScheme::from_id(&id)?,
        (None, None) => {
            return Err(ply_err(
                h.len,
                None,
                format!("no \"comment {SCHEME_COMMENT} ID\" line and no scheme given"),
            ));
        }
    };
    let el = vertex_element(&h)?;
    let lay = VertexLayout::new(el, h.len)?;
    let pos: Vec<(usize, ScalarType)> = ["x", "y", "z"]
        .iter()
        .map(|n| lay.require(n, FLOATS, h.len))
        .collect::<Result<_, _>>()?;
    let (wo, _) = lay.require(WORD_PROPERTY, &[ScalarType::U32], h.len)?;
    let known = ["x", "y", "z", WORD_PROPERTY];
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
        |c| c.starts_with(&prefix),
        None,
        el.count,
        &pos,
        "property float nx\nproperty float ny\nproperty float nz\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n",
    );
    w.write_all(out.as_bytes())?;

    let pos_bytes: usize = pos.iter().map(|p| p.1.size()).sum();
    let ostride = pos_bytes + 15;
    let replace = opts.invalid == InvalidPolicy::Replace;
    let convert = |src: &[u8], dst: &mut [u8]| -> Result<u64, Error> {
        let mut o = 0;
        for p in &pos {
            let s = p.1.size();
            dst[o..o + s].copy_from_slice(&src[p.0..p.0 + s]);
            o += s;
        }
        let word = u32::from_le_bytes([src[wo], src[wo + 1], src[wo + 2], src[wo + 3]]);
        let (n, c, bad) = match scheme.decode(word) {
            Ok((n, c)) => (n, c, 0),
            Err(e) if !replace => return Err(e),
            Err(_) => {
                let (_, c) = crate::word::unpack(word);
                ([0.0; 3], scheme.colour.decode_rgb8(c), 1)
            }
        };
        for (k, v) in n.iter().enumerate() {
            dst[o + 4 * k..o + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
        }
        dst[o + 12..o + 15].copy_from_slice(&c);
        Ok(bad)
    };
    stats.replaced_normals = convert_vertices(
        &mut r,
        &mut w,
        &h,
        (el.count, lay.stride, ostride),
        opts.buffer_vertices,
        &mut stats,
        convert,
        |a: u64, b: u64| a + b,
    )?;
    write_tail(&mut r, &mut w, &h, &mut stats)?;
    w.flush()?;
    Ok(stats)
}
