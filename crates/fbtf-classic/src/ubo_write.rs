//! Writing UBO2014 `.btf` files in the layouts of btflib's writers (docs/ubo2014.md):
//! DFMF (`write_ubo_dfmf.m`: meta block version 4, half-float factors, `U` angular), FMF
//! (`write_ubo_fmf.m`: `!FMF12FCER` with its height map) and BDI
//! (`write_ubo_bdi.m`: sparse-uncompressed chunks of 4 scan lines, half floats, a full mask).
//! Files are written to a temporary file beside the target and renamed into place.
//!
//! [`factorize`] computes the DFMF factors of a BTF given view by view (a randomized SVD per
//! channel: two passes over the views, memory `O((pairs + texels)·k)`), so any source fbtf reads
//! can be written as DFMF.

use std::fs::File;
use std::io::Write;
use std::path::Path;

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use crate::ubo::{ColorModel, ColorTransform, Signature, UboInfo, UboMeta};

/// Why a `.btf` file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The file system refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// The target.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The data does not fit the header or the format.
    #[error("{0}")]
    Shape(String),
    /// The source of the views failed.
    #[error("{0}")]
    Source(String),
}

/// What every variant's header holds: the meta block, the sampling, the size, the rotations.
#[derive(Clone, Debug)]
pub struct UboHeader {
    /// The meta block (written as version 4; `channel_names` gives the channel count).
    pub meta: UboMeta,
    /// View angles (θ, φ) in radians, as stored.
    pub view_radians: Vec<[f32; 2]>,
    /// Each view's light angles in radians.
    pub light_radians: Vec<Vec<[f32; 2]>>,
    /// Texels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Rotations (3×3 each, as stored).
    pub rotations: Vec<[f32; 9]>,
}

fn radians(d: fbtf::Direction) -> [f32; 2] {
    [d.theta.to_radians() as f32, d.phi.to_radians() as f32]
}

impl UboHeader {
    /// A header for directions in degrees (one light set for every view), RGB channels.
    pub fn new(
        views: &[fbtf::Direction],
        lights: &[fbtf::Direction],
        width: usize,
        height: usize,
    ) -> Self {
        let l: Vec<[f32; 2]> = lights.iter().map(|&d| radians(d)).collect();
        UboHeader {
            meta: UboMeta {
                version: 4,
                ..UboMeta::default()
            },
            view_radians: views.iter().map(|&d| radians(d)).collect(),
            light_radians: vec![l; views.len()],
            width,
            height,
            rotations: Vec::new(),
        }
    }

    /// The header of a file that was read (angles kept as stored).
    pub fn from_info(info: &UboInfo) -> Self {
        UboHeader {
            meta: info.meta.clone(),
            view_radians: info.view_radians.clone(),
            light_radians: info.light_radians.clone(),
            width: info.width,
            height: info.height,
            rotations: info.rotations.clone(),
        }
    }

    /// (view, light) pairs.
    pub fn pairs(&self) -> usize {
        self.light_radians.iter().map(Vec::len).sum()
    }

    fn channels(&self) -> usize {
        self.meta.channel_names.len()
    }

    fn check(&self) -> Result<(), WriteError> {
        if self.view_radians.len() != self.light_radians.len() || self.view_radians.is_empty() {
            return Err(WriteError::Shape(format!(
                "{} views but {} light sets",
                self.view_radians.len(),
                self.light_radians.len()
            )));
        }
        if self.width == 0 || self.height == 0 || self.channels() == 0 {
            return Err(WriteError::Shape("empty images or no channels".into()));
        }
        for (name, s) in [
            ("measurement_setup", &self.meta.measurement_setup),
            ("image_sensor", &self.meta.image_sensor),
            ("light_source", &self.meta.light_source),
        ] {
            if s.len() > 80 {
                return Err(WriteError::Shape(format!(
                    "meta {name} is longer than 80 bytes"
                )));
            }
        }
        Ok(())
    }
}

fn put_u32(b: &mut Vec<u8>, v: usize) {
    b.extend_from_slice(&(v as u32).to_le_bytes());
}

fn put_f32(b: &mut Vec<u8>, v: f32) {
    b.extend_from_slice(&v.to_le_bytes());
}

fn put_f16(b: &mut Vec<u8>, v: f32) {
    b.extend_from_slice(&half::f16::from_f32(v).to_bits().to_le_bytes());
}

/// `write_meta_data.m`: version 4.
fn meta_bytes(m: &UboMeta) -> Vec<u8> {
    let mut body = Vec::new();
    put_u32(&mut body, 4);
    for s in [&m.measurement_setup, &m.image_sensor, &m.light_source] {
        let mut f = [0u8; 80];
        f[..s.len()].copy_from_slice(s.as_bytes());
        body.extend_from_slice(&f);
    }
    put_f32(&mut body, m.ppmm);
    for x in m.rgb_scale_factor {
        put_f32(&mut body, x);
    }
    put_u32(&mut body, usize::from(m.cosine_flag));
    put_u32(&mut body, m.xml.len());
    body.extend_from_slice(m.xml.as_bytes());
    put_u32(&mut body, m.channel_names.len());
    for n in &m.channel_names {
        put_u32(&mut body, n.len());
        body.extend_from_slice(n.as_bytes());
    }
    let mut out = Vec::with_capacity(body.len() + 4);
    put_u32(&mut out, body.len() + 4);
    out.extend_from_slice(&body);
    out
}

/// `write_bidir_sampling.m` (each view's own light set).
fn sampling_bytes(h: &UboHeader) -> Vec<u8> {
    let mut b = Vec::new();
    put_u32(&mut b, h.view_radians.len());
    for (v, ls) in h.view_radians.iter().zip(&h.light_radians) {
        put_f32(&mut b, v[0]);
        put_f32(&mut b, v[1]);
        put_u32(&mut b, ls.len());
        for l in ls {
            put_f32(&mut b, l[0]);
            put_f32(&mut b, l[1]);
        }
    }
    b
}

fn rotation_bytes(h: &UboHeader, b: &mut Vec<u8>) {
    put_u32(b, h.rotations.len());
    for r in &h.rotations {
        for &x in r {
            put_f32(b, x);
        }
    }
}

/// The common header as `write_common_header.m` writes it: the signature, the meta block
/// (version 4), the sampling, the size, and the rotations if the signature ends in `R`.
pub fn header_bytes(signature: Signature, h: &UboHeader) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(signature.text().as_bytes());
    b.extend_from_slice(&meta_bytes(&h.meta));
    b.extend_from_slice(&sampling_bytes(h));
    put_u32(&mut b, h.width);
    put_u32(&mut b, h.height);
    if signature.text().ends_with('R') {
        rotation_bytes(h, &mut b);
    }
    b
}

/// Half-float little-endian bytes of `values` (the scalars btflib's writers store).
pub fn f16_bytes(values: &[f32]) -> Vec<u8> {
    let mut b = Vec::with_capacity(values.len() * 2);
    for &x in values {
        put_f16(&mut b, x);
    }
    b
}

/// Writes an FMF file as `write_ubo_fmf.m` does: `!FMF12FCER`, header version 2, the
/// dynamic-range-reduction method, the height map (`width`, `height`, then half floats, file row
/// 0 first; `None` writes `0, 0`), `k`, `scalar_size = 2`, `k`, rows, cols, `S`, `U`, `SxV`.
/// `u` is `(pairs·channels) × k` (row `a·nC + c`) and `sxv` `texels × k`.
#[allow(clippy::too_many_arguments)]
pub fn write_fmf(
    path: &Path,
    header: &UboHeader,
    drr: u32,
    height_map: Option<(usize, usize, &[f32])>,
    k: usize,
    s: &[f32],
    u: &[f32],
    sxv: &[f32],
) -> Result<(), WriteError> {
    header.check()?;
    let rows = header.pairs() * header.channels();
    let cols = header.width * header.height;
    if k == 0 || s.len() != k || u.len() != rows * k || sxv.len() != cols * k {
        return Err(WriteError::Shape(format!(
            "FMF factors of {} and {} values for k = {k} do not fit {rows} × {cols}",
            u.len(),
            sxv.len()
        )));
    }
    let mut b = header_bytes(Signature::Fmf12Fcer, header);
    b.push(2);
    put_u32(&mut b, drr as usize);
    match height_map {
        Some((w, h, v)) if w * h == v.len() => {
            put_u32(&mut b, w);
            put_u32(&mut b, h);
            b.extend(f16_bytes(v));
        }
        Some((w, h, v)) => {
            return Err(WriteError::Shape(format!(
                "height map of {} values is not {w}×{h}",
                v.len()
            )));
        }
        None => {
            put_u32(&mut b, 0);
            put_u32(&mut b, 0);
        }
    }
    put_u32(&mut b, k);
    b.push(2);
    put_u32(&mut b, k);
    put_u32(&mut b, rows);
    put_u32(&mut b, cols);
    b.extend(f16_bytes(s));
    b.extend(f16_bytes(u));
    b.extend(f16_bytes(sxv));
    let out = Atomic::new(path)?;
    write_at(out.file(), &b, 0).map_err(|e| io(path, e))?;
    out.commit()
}

/// A temporary file beside `path`, renamed onto it by [`Atomic::commit`].
struct Atomic<'a> {
    path: &'a Path,
    tmp: tempfile::NamedTempFile,
}

impl<'a> Atomic<'a> {
    fn new(path: &'a Path) -> Result<Self, WriteError> {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let tmp = tempfile::Builder::new()
            .prefix(".fbtf-btf-")
            .tempfile_in(dir)
            .map_err(|e| io(path, e))?;
        Ok(Atomic { path, tmp })
    }

    fn file(&self) -> &File {
        self.tmp.as_file()
    }

    fn commit(self) -> Result<(), WriteError> {
        self.tmp
            .as_file()
            .sync_all()
            .map_err(|e| io(self.path, e))?;
        self.tmp
            .persist(self.path)
            .map_err(|e| io(self.path, e.error))?;
        Ok(())
    }
}

fn io(path: &Path, source: std::io::Error) -> WriteError {
    WriteError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write_at(file: &File, buf: &[u8], offset: u64) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        std::os::unix::fs::FileExt::write_all_at(file, buf, offset)
    }
    #[cfg(windows)]
    {
        let mut done = 0usize;
        while done < buf.len() {
            done += std::os::windows::fs::FileExt::seek_write(
                file,
                &buf[done..],
                offset + done as u64,
            )?;
        }
        Ok(())
    }
}

/// One DFMF channel: `U` (`pairs × k`, pair `a` = view after view), `S·V` (`texels × k`, texel
/// `s = y·W + x` in file order: row `y = 0` is the image's top row) and the singular values.
#[derive(Clone, Debug, PartialEq)]
pub struct DfmfChannel {
    /// Components.
    pub k: usize,
    /// Singular values (stored; decoders ignore them).
    pub s: Vec<f32>,
    /// Left factor, row-major.
    pub u: Vec<f32>,
    /// Right factor times the singular values, row-major.
    pub sxv: Vec<f32>,
}

/// Writes a DFMF file as `write_ubo_dfmf.m` does: signature `!DFMF08FCR`, the common header,
/// the largest component count, the colour model, mean and matrix, then per channel
/// `scalar_size = 2`, `k`, `rows = pairs`, `cols = texels`, `S`, `U`, `SxV` in half floats.
pub fn write_dfmf(
    path: &Path,
    header: &UboHeader,
    model: ColorModel,
    transform: &ColorTransform,
    channels: &[DfmfChannel],
) -> Result<(), WriteError> {
    header.check()?;
    let (pairs, texels) = (header.pairs(), header.width * header.height);
    if channels.len() != header.channels() {
        return Err(WriteError::Shape(format!(
            "{} channels of factors, the header names {}",
            channels.len(),
            header.channels()
        )));
    }
    for (c, ch) in channels.iter().enumerate() {
        if ch.k == 0
            || ch.s.len() != ch.k
            || ch.u.len() != pairs * ch.k
            || ch.sxv.len() != texels * ch.k
        {
            return Err(WriteError::Shape(format!(
                "channel {c}: factors of {} and {} values for k = {} do not fit {pairs} pairs × {texels} texels",
                ch.u.len(),
                ch.sxv.len(),
                ch.k
            )));
        }
    }
    let out = Atomic::new(path)?;
    let mut w = std::io::BufWriter::new(out.file());
    let mut b = header_bytes(Signature::Dfmf08Fcr, header);
    put_u32(&mut b, channels.iter().map(|c| c.k).max().unwrap_or(0));
    b.extend_from_slice(&model.code().to_le_bytes());
    for x in transform.mean {
        put_f32(&mut b, x);
    }
    for x in transform.matrix {
        put_f32(&mut b, x);
    }
    let werr = |e| io(path, e);
    w.write_all(&b).map_err(werr)?;
    for ch in channels {
        b.clear();
        b.push(2);
        put_u32(&mut b, ch.k);
        put_u32(&mut b, pairs);
        put_u32(&mut b, texels);
        for &x in ch.s.iter().chain(&ch.u).chain(&ch.sxv) {
            put_f16(&mut b, x);
        }
        w.write_all(&b).map_err(werr)?;
    }
    w.flush().map_err(werr)?;
    drop(w);
    out.commit()
}

/// Writes a BDI file as `write_ubo_bdi.m` does: signature `!BDIF06R2!`, meta block, sampling,
/// size, `scan_lines_per_chunk = 4`, compression 2 (sparse, uncompressed) with every mask byte 1,
/// the rotations, then the chunks of half-float ABRDFs (`[view][light][channel]`).
/// `read_view(v)` gives view `v`'s images `[l][j][i][c]` in texel order (row `j = 0` at the
/// bottom); views are asked for once each, in order.
pub fn write_bdi(
    path: &Path,
    header: &UboHeader,
    read_view: &mut dyn FnMut(usize) -> Result<Vec<f32>, String>,
) -> Result<(), WriteError> {
    header.check()?;
    const SCAN: usize = 4;
    let (w, h, nc) = (header.width, header.height, header.channels());
    let pairs = header.pairs();
    let abrdf_bytes = (pairs * nc * 2) as u64;
    let mut b = Vec::new();
    b.extend_from_slice(Signature::Bdif06R2.text().as_bytes());
    b.extend_from_slice(&meta_bytes(&header.meta));
    b.extend_from_slice(&sampling_bytes(header));
    put_u32(&mut b, w);
    put_u32(&mut b, h);
    put_u32(&mut b, SCAN);
    b.push(2);
    b.resize(b.len() + w * h, 1);
    rotation_bytes(header, &mut b);
    let chunk_begin = b.len() as u64;
    let per_chunk = (w * SCAN) as u64;
    let texels = (w * h) as u64;
    let chunks = texels.div_ceil(per_chunk);
    let chunk_stride = 4 + per_chunk * abrdf_bytes;
    let out = Atomic::new(path)?;
    let f = out.file();
    let werr = |e| io(path, e);
    write_at(f, &b, 0).map_err(werr)?;
    for c in 0..chunks {
        let n = per_chunk.min(texels - c * per_chunk);
        let size = u32::try_from(n * abrdf_bytes).map_err(|_| {
            WriteError::Shape(format!(
                "a chunk of {} bytes is over 4 GiB",
                n * abrdf_bytes
            ))
        })?;
        write_at(f, &size.to_le_bytes(), chunk_begin + c * chunk_stride).map_err(werr)?;
    }
    let total = chunk_begin
        + (chunks - 1) * chunk_stride
        + 4
        + (texels - (chunks - 1) * per_chunk) * abrdf_bytes;
    f.set_len(total).map_err(werr)?;
    let mut first = 0u64;
    let mut run = Vec::new();
    for v in 0..header.view_radians.len() {
        let nl = header.light_radians[v].len();
        let vals = read_view(v).map_err(WriteError::Source)?;
        if vals.len() != nl * w * h * nc {
            return Err(WriteError::Shape(format!(
                "view {v}: {} values for {nl} images of {w}×{h}×{nc}",
                vals.len()
            )));
        }
        for y in 0..h {
            let j = h - 1 - y;
            for x in 0..w {
                let s = (y * w + x) as u64;
                run.clear();
                for l in 0..nl {
                    let o = ((l * h + j) * w + x) * nc;
                    for &x in &vals[o..o + nc] {
                        put_f16(&mut run, x);
                    }
                }
                let (chunk, within) = (s / per_chunk, s % per_chunk);
                let off = chunk_begin
                    + chunk * chunk_stride
                    + 4
                    + within * abrdf_bytes
                    + first * nc as u64 * 2;
                write_at(f, &run, off).map_err(werr)?;
            }
        }
        first += nl as u64;
    }
    out.commit()
}

/// Rank-`k` factors of each channel of a BTF given view by view (`read_view(v)`: `[l][j][i][c]`,
/// texel order), as DFMF stores them (`U` angular, `S·V` spatial in file texel order): a
/// randomized SVD with `k + 8` probe vectors, two passes over the views.
pub fn factorize(
    header: &UboHeader,
    k: usize,
    read_view: &mut dyn FnMut(usize) -> Result<Vec<f32>, String>,
) -> Result<Vec<DfmfChannel>, WriteError> {
    header.check()?;
    let (w, h, nc) = (header.width, header.height, header.channels());
    let texels = w * h;
    let pairs = header.pairs();
    let k = k.clamp(1, pairs.min(texels));
    let p = (k + 8).min(pairs.min(texels));
    // Ω: texels × p, a fixed pseudo-random sign pattern
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let omega: Vec<f32> = (0..texels * p)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            if state & 1 == 0 { 1.0 } else { -1.0 }
        })
        .collect();
    // the rows of one view per channel, file texel order
    let planes = |vals: &[f32], nl: usize| -> Vec<Vec<f32>> {
        let mut out = vec![vec![0.0f32; nl * texels]; nc];
        for l in 0..nl {
            for j in 0..h {
                let y = h - 1 - j;
                for x in 0..w {
                    let src = ((l * h + j) * w + x) * nc;
                    for (c, o) in out.iter_mut().enumerate() {
                        o[l * texels + y * w + x] = vals[src + c];
                    }
                }
            }
        }
        out
    };
    let view = |read_view: &mut dyn FnMut(usize) -> Result<Vec<f32>, String>, v: usize| {
        let nl = header.light_radians[v].len();
        let vals = read_view(v).map_err(WriteError::Source)?;
        if vals.len() != nl * texels * nc {
            return Err(WriteError::Shape(format!(
                "view {v}: {} values for {nl} images of {w}×{h}×{nc}",
                vals.len()
            )));
        }
        Ok((nl, planes(&vals, nl)))
    };
    // pass 1: Y = X Ω
    let mut y = vec![vec![0.0f32; pairs * p]; nc];
    let mut a0 = 0;
    for v in 0..header.view_radians.len() {
        let (nl, x) = view(read_view, v)?;
        for c in 0..nc {
            let lhs = MatRef::from_row_major_slice(&x[c], nl, texels);
            let rhs = MatRef::from_row_major_slice(&omega, texels, p);
            let dst = MatMut::from_row_major_slice_mut(&mut y[c][a0 * p..(a0 + nl) * p], nl, p);
            matmul(dst, Accum::Replace, lhs, rhs, 1.0f32, Par::rayon(0));
        }
        a0 += nl;
    }
    let q: Vec<Vec<f32>> = y.iter().map(|y| orthonormal(y, pairs, p)).collect();
    // pass 2: B = Qᵀ X (p × texels)
    let mut bm = vec![vec![0.0f32; p * texels]; nc];
    let mut a0 = 0;
    for v in 0..header.view_radians.len() {
        let (nl, x) = view(read_view, v)?;
        for c in 0..nc {
            let qv = MatRef::from_row_major_slice(&q[c][a0 * p..(a0 + nl) * p], nl, p);
            let xv = MatRef::from_row_major_slice(&x[c], nl, texels);
            let dst = MatMut::from_row_major_slice_mut(&mut bm[c], p, texels);
            matmul(dst, Accum::Add, qv.transpose(), xv, 1.0f32, Par::rayon(0));
        }
        a0 += nl;
    }
    // B Bᵀ = W Λ Wᵀ: U = Q W_k, S·V = Bᵀ W_k, S = √λ
    Ok((0..nc)
        .map(|c| {
            let b = &bm[c];
            let mut g = vec![0.0f64; p * p];
            for i in 0..p {
                for j in i..p {
                    let s: f64 = b[i * texels..(i + 1) * texels]
                        .iter()
                        .zip(&b[j * texels..(j + 1) * texels])
                        .map(|(x, y)| f64::from(*x) * f64::from(*y))
                        .sum();
                    g[i * p + j] = s;
                    g[j * p + i] = s;
                }
            }
            let (lambda, wv) = jacobi_eigen(g, p);
            let mut idx: Vec<usize> = (0..p).collect();
            idx.sort_by(|&a, &b| lambda[b].total_cmp(&lambda[a]));
            let idx = &idx[..k];
            let mut u = vec![0.0f32; pairs * k];
            for a in 0..pairs {
                for (t, &e) in idx.iter().enumerate() {
                    u[a * k + t] = (0..p)
                        .map(|i| f64::from(q[c][a * p + i]) * wv[i * p + e])
                        .sum::<f64>() as f32;
                }
            }
            let mut sxv = vec![0.0f32; texels * k];
            for s in 0..texels {
                for (t, &e) in idx.iter().enumerate() {
                    sxv[s * k + t] = (0..p)
                        .map(|i| f64::from(b[i * texels + s]) * wv[i * p + e])
                        .sum::<f64>() as f32;
                }
            }
            DfmfChannel {
                k,
                s: idx
                    .iter()
                    .map(|&e| lambda[e].max(0.0).sqrt() as f32)
                    .collect(),
                u,
                sxv,
            }
        })
        .collect())
}

/// Orthonormal columns spanning `y` (`rows × p`, row-major): modified Gram–Schmidt, twice.
fn orthonormal(y: &[f32], rows: usize, p: usize) -> Vec<f32> {
    let mut cols: Vec<Vec<f64>> = (0..p)
        .map(|j| (0..rows).map(|r| f64::from(y[r * p + j])).collect())
        .collect();
    for _ in 0..2 {
        for j in 0..p {
            for i in 0..j {
                let d: f64 = cols[i].iter().zip(&cols[j]).map(|(a, b)| a * b).sum();
                let ci = cols[i].clone();
                for (x, q) in cols[j].iter_mut().zip(&ci) {
                    *x -= d * q;
                }
            }
            let n = cols[j].iter().map(|x| x * x).sum::<f64>().sqrt();
            let inv = if n > 1e-30 { 1.0 / n } else { 0.0 };
            cols[j].iter_mut().for_each(|x| *x *= inv);
        }
    }
    let mut out = vec![0.0f32; rows * p];
    for (j, c) in cols.iter().enumerate() {
        for (r, &x) in c.iter().enumerate() {
            out[r * p + j] = x as f32;
        }
    }
    out
}

/// Eigenvalues and eigenvectors (columns of the row-major `n × n` result) of a symmetric
/// matrix, by cyclic Jacobi rotations.
fn jacobi_eigen(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0.0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _ in 0..64 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j] * a[i * n + j])
            .sum();
        let scale: f64 = (0..n).map(|i| a[i * n + i] * a[i * n + i]).sum();
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for pi in 0..n {
            for qi in pi + 1..n {
                let apq = a[pi * n + qi];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[qi * n + qi] - a[pi * n + pi]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a[k * n + pi];
                    let akq = a[k * n + qi];
                    a[k * n + pi] = c * akp - s * akq;
                    a[k * n + qi] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[pi * n + k];
                    let aqk = a[qi * n + k];
                    a[pi * n + k] = c * apk - s * aqk;
                    a[qi * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v[k * n + pi];
                    let vkq = v[k * n + qi];
                    v[k * n + pi] = c * vkp - s * vkq;
                    v[k * n + qi] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}
