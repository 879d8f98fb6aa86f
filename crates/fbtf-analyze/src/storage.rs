//! The on-disk size of a whole material, classic BTF vs Flat-BTF, stored through the same `.fbtf`
//! codecs and chunk grid — the compression gain of removing parallax, beyond the thesis's single
//! ABRDF images (Table 7.2).
//!
//! The classic BTF (its images, or the images rebuilt through the VDIM) is written as the
//! `reflectance` array of a `.fbtf` with the Flat-BTF's sample encoding, chunk shape and codecs,
//! into a temporary file that is measured and removed. The Flat-BTF side counts the stored bytes of its
//! `reflectance`, `vdim_ref`, `vdim_offset` and `mask` arrays.

use fbtf::inspect::Inspect;
use fbtf::{ArraySpec, Metadata, Reader, Writer, layers};
use rayon::prelude::*;

use crate::Error;
use crate::source::{Classic, Flat, match_dirs};

/// Stored sizes in bytes.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Storage {
    /// The classic BTF's `reflectance`, stored like the Flat-BTF's.
    pub classic_reflectance: u64,
    /// The whole classic file (header, metadata, index included).
    pub classic_file: u64,
    /// The Flat-BTF's `reflectance`.
    pub flat_reflectance: u64,
    /// `vdim_ref` + `vdim_offset`.
    pub flat_vdim: u64,
    /// `mask`.
    pub flat_masks: u64,
    /// Reflectance + VDIM + masks.
    pub flat_total: u64,
    /// The whole `.fbtf` file as it is (with whatever else it holds).
    pub flat_file: u64,
    /// Raw size of one reflectance array (uncompressed).
    pub raw_reflectance: u64,
    /// `flat_total / classic_reflectance`.
    pub ratio: f64,
    /// Chunk shape and codecs used for both.
    pub chunks: Vec<u64>,
    /// Codec names.
    pub codecs: Vec<String>,
}

fn stored<S: fbtf::ReadAt>(r: &Reader<S>, name: &str) -> u64 {
    match r.array(name, 0) {
        Some(id) => r.tile_entries(id).iter().map(|t| t.stored_length).sum(),
        None => 0,
    }
}

/// Measures both sides. `progress(done, total)` per view.
pub fn storage(
    classic: &Classic,
    flat: &Flat,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Storage, Error> {
    let r = &flat.reader;
    let e = |err: fbtf::Error| Error::in_file(&flat.path, err);
    let id = r
        .array(layers::REFLECTANCE, 0)
        .ok_or_else(|| Error::input(format!("{}: no reflectance", flat.path.display())))?;
    let spec = r.info(id).spec.clone();
    let (views, lights) = (flat.views(), flat.lights());
    let vmap = match_dirs(&views, &classic.views(), "view")?;
    let lmap = match_dirs(&lights, &classic.lights(), "light")?;
    let (w, h) = classic.size();
    let rref = r.meta().reference;
    if (w as u64, h as u64) != (rref.width, rref.height) {
        return Err(Error::input(format!(
            "the classic images are {w}x{h}, the reference grid of {} is {}x{}",
            flat.path.display(),
            rref.width,
            rref.height
        )));
    }
    let (nv, nl) = (views.len(), lights.len());
    let shape = [nv as u64, nl as u64, h as u64, w as u64, 3];
    let cs = spec.chunk_shape.clone();
    let encoding = r.meta().samples.encoding;
    let esize = spec.dtype.size();
    // the classic file: the flat file's metadata with the reference grid as its flat grid
    let mut meta: Metadata = r.meta().clone();
    meta.flat = meta.reference;
    meta.mesostructure = None;
    let tmp = tempfile::tempdir().map_err(|source| Error::Io {
        what: "temporary folder".into(),
        source,
    })?;
    let tmp_file = tmp.path().join("classic.fbtf");
    let mut wr = Writer::create(&tmp_file, meta).map_err(e)?;
    let cid = wr
        .add_array(
            ArraySpec::new(layers::REFLECTANCE, 0, spec.dtype, &shape, &cs)
                .with_codecs(spec.codecs.clone()),
        )
        .map_err(e)?;
    let cv = cs[0] as usize;
    let view_bytes = nl * h * w * 3 * esize;
    if cv.saturating_mul(view_bytes) > 4 << 30 {
        return Err(Error::input(format!(
            "{}: chunks of {cv} views need {} MiB per group; too much to re-store the classic side",
            flat.path.display(),
            (cv * view_bytes) >> 20
        )));
    }
    let counts = wr.grid(cid).counts().to_vec();
    for g in 0..counts[0] as usize {
        let v0 = g * cv;
        let v1 = (v0 + cv).min(nv);
        progress(v0, nv);
        // [views of the group][L][H][W][3] encoded samples
        let mut buf = Vec::with_capacity((v1 - v0) * view_bytes);
        for &cvw in &vmap[v0..v1] {
            let imgs = classic.read_view(cvw)?;
            for &l in &lmap {
                buf.extend(encoding.encode_linear(&imgs[l]));
            }
        }
        let tiles: Vec<(Vec<u64>, Vec<u8>)> = tile_coords(&counts, g as u64)
            .into_par_iter()
            .map(|t| {
                let bytes = extract(&buf, [v1 - v0, nl, h, w, 3], esize, &cs, &t, v0);
                (t, bytes)
            })
            .collect();
        for (t, bytes) in tiles {
            wr.write_tile(cid, &t, &bytes).map_err(e)?;
        }
    }
    progress(nv, nv);
    wr.finish().map_err(e)?;
    let te = |err: fbtf::Error| Error::context("the re-stored classic BTF", err);
    let written = Reader::open(&tmp_file).map_err(te)?;
    let classic_reflectance = stored(&written, layers::REFLECTANCE);
    let classic_file = std::fs::metadata(&tmp_file)
        .map_err(|source| Error::Io {
            what: "the re-stored classic BTF".into(),
            source,
        })?
        .len();
    drop(written);
    drop(tmp);
    let flat_reflectance = stored(r, layers::REFLECTANCE);
    let flat_vdim = stored(r, layers::VDIM_REF) + stored(r, layers::VDIM_OFFSET);
    let flat_masks = stored(r, layers::MASK);
    let flat_total = flat_reflectance + flat_vdim + flat_masks;
    let flat_file = std::fs::metadata(&flat.path)
        .map_err(|err| Error::io(&flat.path, err))?
        .len();
    Ok(Storage {
        classic_reflectance,
        classic_file,
        flat_reflectance,
        flat_vdim,
        flat_masks,
        flat_total,
        flat_file,
        raw_reflectance: shape.iter().product::<u64>() * esize as u64,
        ratio: flat_total as f64 / classic_reflectance.max(1) as f64,
        chunks: cs,
        codecs: spec.codecs.iter().map(|c| format!("{c:?}")).collect(),
    })
}

/// The tile coordinates of view group `g` (all tiles whose first coordinate is `g`).
fn tile_coords(counts: &[u64], g: u64) -> Vec<Vec<u64>> {
    let mut out = Vec::new();
    for a in 0..counts[1] {
        for b in 0..counts[2] {
            for c in 0..counts[3] {
                for d in 0..counts[4] {
                    out.push(vec![g, a, b, c, d]);
                }
            }
        }
    }
    out
}

/// Copies tile `t` (clipped to the shape) out of a `[gv][L][H][W][C]` buffer holding the views
/// `v0..v0+gv`, in C order.
fn extract(
    buf: &[u8],
    dims: [usize; 5],
    esize: usize,
    cs: &[u64],
    t: &[u64],
    v0: usize,
) -> Vec<u8> {
    let full = [v0 + dims[0], dims[1], dims[2], dims[3], dims[4]];
    let lo: [usize; 5] = std::array::from_fn(|k| t[k] as usize * cs[k] as usize);
    let hi: [usize; 5] = std::array::from_fn(|k| (lo[k] + cs[k] as usize).min(full[k]));
    let mut out = Vec::new();
    for v in lo[0]..hi[0] {
        for l in lo[1]..hi[1] {
            for y in lo[2]..hi[2] {
                for x in lo[3]..hi[3] {
                    let base = ((((v - v0) * dims[1] + l) * dims[2] + y) * dims[3] + x) * dims[4];
                    out.extend_from_slice(&buf[(base + lo[4]) * esize..(base + hi[4]) * esize]);
                }
            }
        }
    }
    out
}
