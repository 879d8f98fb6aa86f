//! The endpoints. Every path is matched against this fixed table (nothing is mapped to the file
//! system); numbers in paths are decimal, checked against the file's shapes before any read.
//!
//! | path | body |
//! |---|---|
//! | `/`, `/app.js`, `/btf.glsl`, `/style.css` | the page, embedded |
//! | `/api/meta` | JSON: the file's metadata, its levels (spec §9.8), direction meshes ([`fbtf::directions`]), factor model (annex FZ); 422 with the reader's error if it refused the file |
//! | `/api/file` | the file's bytes; a single `Range: bytes=…` gets 206 or 416 |
//! | `/api/level/L/vdim_ref` | `vdim_ref` at level `L` (spec §9.3): `[H, W, 2]` `f32` little-endian |
//! | `/api/level/L/vdim_offset/V` | `Δ_V` at level `L`: `[H, W, 2]` `f32` little-endian (`f16` files converted exactly) |
//! | `/api/level/L/view/V` | the reflectance of view `V`, `[L, Hf, Wf, 3]`: `u8` sRGB codes for `u8_srgb` files, else `f16` little-endian (linear); 1 channel repeated, 2 channels padded with 0 |
//! | `/api/factor_angular` | annex FZ `factor_angular`, `[C, N, V, L]` `f16` little-endian |
//! | `/api/level/L/factor_spatial/C/K` | plane `(C, K)` of `factor_spatial` at level `L`: `[Hf, Wf]` `f16` little-endian |
//! | `/api/level/L/factor_visibility` | annex FZ.1.7 `factor_visibility` at level `L`: `[lights, Hf, Wf]` `u8` as stored, header `X-Fbtf-Shape: lights,Hf,Wf` (the share `q / 255` of light `k` reaching flat texel `(a, b)` is element `[k, b, a]`); 404 where the level has none (`/api/meta` says which levels have it) |
//! | `/api/level/L/image/V/I.png` | the flat image of view `V`, light `I` (sRGB, top row = largest `y`, spec §2.3) |
//! | `/api/level/L/mask/V.png` | the mask of view `V` (white = defined; all white without a `mask` array, spec §9.2) |
//! | `/api/abrdf/I/J.png` | the ABRDF images of reference texel `(I, J)`, classic and flat side by side, as `fbtf analyze abrdf` writes them |
//!
//! Errors are JSON `{"error": …, "status": …}`: 400 for a malformed number, 404 for an unknown
//! path or an index outside the file, 405 for a method other than GET/HEAD, 416 for a range beyond
//! the file, 422 when the reader refuses the file or a part of it.

use std::io::{Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fbtf::directions::DirectionMesh;
use fbtf::{DType, FileSource, Reader, layers};
use half::f16;
use image::ImageEncoder;
use serde_json::{Value, json};

use crate::http::{Body, Range, Reply, parse_range};
use crate::{APP_JS, BTF_GLSL, Error, INDEX_HTML, STYLE_CSS};

/// Decoded samples per slab of a streamed view: at most this many bytes are held per response.
const SLAB_BYTES: u64 = 32 << 20;

/// What the server knows of its one file.
pub struct State {
    path: PathBuf,
    name: String,
    len: u64,
    file: Result<Loaded, String>,
}

struct Loaded {
    reader: Arc<Reader<FileSource>>,
    meta: Vec<u8>,
}

impl State {
    /// Opens the file; a file the reader refuses is kept as its error message.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let io = |source| Error::Io {
            path: path.to_path_buf(),
            source,
        };
        let len = std::fs::metadata(path).map_err(io)?.len();
        std::fs::File::open(path).map_err(io)?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let file = match Reader::open(path) {
            Ok(reader) => match meta_json(&reader, &name, len) {
                Ok(meta) => Ok(Loaded {
                    reader: Arc::new(reader),
                    meta,
                }),
                Err(e) => Err(e),
            },
            Err(e) => Err(e.to_string()),
        };
        Ok(State {
            path: path.to_path_buf(),
            name,
            len,
            file,
        })
    }

    /// The reader's error, if it refused the file.
    pub fn open_error(&self) -> Option<&str> {
        self.file.as_ref().err().map(String::as_str)
    }
}

fn mesh_json(m: &DirectionMesh) -> Value {
    json!({
        "points": m.points,
        "triangles": m.triangles,
        "cell_start": m.cell_start,
        "cell_list": m.cell_list,
        "grid": fbtf::directions::GRID,
    })
}

fn meta_json(r: &Reader<FileSource>, name: &str, len: u64) -> Result<Vec<u8>, String> {
    let m = r.meta();
    let mut lv = Vec::new();
    for l in r.reflectance_levels() {
        let s = r.reflectance_shape(l).map_err(|e| e.to_string())?;
        let has = |n: &str| r.array(n, l).is_some();
        lv.push(json!({
            "level": l,
            "width": layers::level_size(m.reference.width, l),
            "height": layers::level_size(m.reference.height, l),
            "flat_width": s[3],
            "flat_height": s[2],
            "factorized": r.is_factorized(l),
            "vdim": has(layers::VDIM_REF) && r.has_vdim_offsets(l),
            "mask": has(layers::MASK),
            // annex FZ.1.7: the decoded samples of this level are multiplied by these shares
            "factor_visibility": has(layers::FACTOR_VISIBILITY),
        }));
    }
    let factors = match r.array(layers::FACTOR_ANGULAR, 0) {
        Some(id) => {
            let info = r.info(id);
            let model =
                fbtf::factor::FactorModel::from_spec(&info.spec).map_err(|e| e.to_string())?;
            json!({
                "n": info.grid.shape()[1],
                "components": model.components,
                "colour": match model.colour { fbtf::factor::FactorColour::YCoCg => "ycocg", _ => "identity" },
                "transfer": match model.transfer { fbtf::factor::FactorTransfer::Srgb => "srgb", _ => "linear" },
            })
        }
        None => Value::Null,
    };
    let dirs = |d: &[fbtf::Direction]| d.iter().map(|d| [d.theta, d.phi]).collect::<Vec<_>>();
    let j = json!({
        "file": name,
        "bytes": len,
        "metadata": m,
        "encoding": match m.samples.encoding.dtype() { DType::U8 => "u8", _ => "f16" },
        "channels": m.samples.channels.len(),
        "views": dirs(&m.views.directions),
        "lights": dirs(&m.lights.directions),
        "view_mesh": mesh_json(&DirectionMesh::new(&m.views.directions)),
        "light_mesh": mesh_json(&DirectionMesh::new(&m.lights.directions)),
        "levels": lv,
        "factors": factors,
    });
    serde_json::to_vec(&j).map_err(|e| e.to_string())
}

/// Answers one GET/HEAD request.
pub fn route(s: &State, path: &str, range: Option<&str>) -> crate::http::Reply {
    match path {
        "/" | "/index.html" => return Reply::ok("text/html; charset=utf-8", INDEX_HTML.into()),
        "/app.js" => return Reply::ok("text/javascript; charset=utf-8", APP_JS.into()),
        "/btf.glsl" => return Reply::ok("text/plain; charset=utf-8", BTF_GLSL.into()),
        "/style.css" => return Reply::ok("text/css; charset=utf-8", STYLE_CSS.into()),
        "/favicon.ico" => return Reply::error(404, "no icon"),
        "/api/file" => return file_range(s, range),
        _ => {}
    }
    let Some(rest) = path.strip_prefix("/api/") else {
        return Reply::error(404, format!("no such page: {path:?}"));
    };
    let f = match &s.file {
        Ok(f) => f,
        Err(e) => return Reply::error(422, format!("{}: {e}", s.name)),
    };
    if rest == "meta" {
        return Reply::ok("application/json", f.meta.clone());
    }
    match data(s, f, rest) {
        Ok(r) => r,
        Err(r) => r,
    }
}

/// A path segment as a number.
fn num(seg: Option<&str>, what: &str) -> Result<u64, Reply> {
    let s = seg.ok_or_else(|| Reply::error(404, format!("missing {what}")))?;
    if s.is_empty() || !s.bytes().all(|c| c.is_ascii_digit()) {
        return Err(Reply::error(
            400,
            format!("{what} {s:?} is not a decimal index"),
        ));
    }
    s.parse()
        .map_err(|_| Reply::error(400, format!("{what} {s:?} is too large")))
}

fn below(x: u64, n: u64, what: &str) -> Result<(), Reply> {
    if x < n {
        Ok(())
    } else {
        Err(Reply::error(404, format!("{what} {x} outside 0..{n}")))
    }
}

fn refused(e: impl std::fmt::Display) -> Reply {
    Reply::error(422, e.to_string())
}

fn data(s: &State, f: &Loaded, rest: &str) -> Result<Reply, Reply> {
    let r = &f.reader;
    let segs: Vec<&str> = rest.split('/').collect();
    match segs.as_slice() {
        ["factor_angular"] => {
            let id = r
                .array(layers::FACTOR_ANGULAR, 0)
                .ok_or_else(|| Reply::error(404, "the file has no factor_angular"))?;
            let b = r.read_array(id).map_err(refused)?;
            Ok(Reply::ok("application/octet-stream", b))
        }
        ["abrdf", i, j] => {
            let i = num(Some(i), "texel column")?;
            let jj = j
                .strip_suffix(".png")
                .ok_or_else(|| Reply::error(404, "ABRDF images are .png"))?;
            let j = num(Some(jj), "texel row")?;
            abrdf(s, i as usize, j as usize)
        }
        ["level", l, what @ ..] => {
            let l = num(Some(l), "level")?;
            if !r.reflectance_levels().contains(&l) {
                return Err(Reply::error(404, format!("no reflectance at level {l}")));
            }
            level(r, l, what)
        }
        _ => Err(Reply::error(404, format!("no such endpoint: /api/{rest}"))),
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn level(r: &Arc<Reader<FileSource>>, l: u64, what: &[&str]) -> Result<Reply, Reply> {
    let m = r.meta();
    let [nv, nl, hf, wf, _c] = r.reflectance_shape(l).map_err(refused)?;
    let bin = "application/octet-stream";
    match what {
        ["vdim_ref"] => {
            if r.array(layers::VDIM_REF, l).is_none() {
                return Err(Reply::error(404, format!("no vdim_ref at level {l}")));
            }
            Ok(Reply::ok(
                bin,
                f32_bytes(&r.read_vdim_ref(l).map_err(refused)?),
            ))
        }
        ["vdim_offset", v] => {
            let v = num(Some(v), "view")?;
            below(v, nv, "view")?;
            if !r.has_vdim_offsets(l) {
                return Err(Reply::error(404, format!("no vdim_offset at level {l}")));
            }
            let o = r.read_vdim_offset(v, l).map_err(refused)?;
            Ok(Reply::ok(bin, f32_bytes(&o)))
        }
        ["view", v] => {
            let v = num(Some(v), "view")?;
            below(v, nv, "view")?;
            view_stream(r, l, v)
        }
        ["factor_spatial", c, k] => {
            let id = r
                .array(layers::FACTOR_SPATIAL, l)
                .ok_or_else(|| Reply::error(404, format!("level {l} is not factorized")))?;
            let sh = r.info(id).grid.shape().to_vec();
            let (c, k) = (num(Some(c), "channel")?, num(Some(k), "component")?);
            below(c, sh[0], "channel")?;
            below(k, sh[1], "component")?;
            let b = r
                .read_region(id, &[c, k, 0, 0], &[1, 1, sh[2], sh[3]])
                .map_err(refused)?;
            Ok(Reply::ok(bin, b))
        }
        ["factor_visibility"] => {
            let id = r.array(layers::FACTOR_VISIBILITY, l).ok_or_else(|| {
                Reply::error(
                    404,
                    format!(
                        "level {l} has no factor_visibility (annex FZ.1.7): every light reaches \
                         every texel"
                    ),
                )
            })?;
            visibility_stream(r, id)
        }
        ["image", v, light] => {
            let v = num(Some(v), "view")?;
            below(v, nv, "view")?;
            let li = light
                .strip_suffix(".png")
                .ok_or_else(|| Reply::error(404, "images are .png"))?;
            let li = num(Some(li), "light")?;
            below(li, nl, "light")?;
            let c = m.samples.channels.len().max(1);
            let n = (hf * wf) as usize;
            let mut lin = vec![0f32; n * c];
            r.read_image_linear_into(v, li, l, &mut lin)
                .map_err(refused)?;
            let mut rgb = Vec::with_capacity(n * 3);
            for k in 0..n {
                for ch in 0..3 {
                    let x = if c == 2 && ch == 2 {
                        0.0
                    } else {
                        lin[k * c + ch.min(c - 1)]
                    };
                    rgb.push(fbtf::colour::linear_f32_to_srgb8(x));
                }
            }
            png(
                wf as usize,
                hf as usize,
                &rgb,
                image::ExtendedColorType::Rgb8,
            )
        }
        ["mask", v] => {
            let vs = v
                .strip_suffix(".png")
                .ok_or_else(|| Reply::error(404, "masks are .png"))?;
            let v = num(Some(vs), "view")?;
            below(v, nv, "view")?;
            let n = (hf * wf) as usize;
            let grey: Vec<u8> = if r.array(layers::MASK, l).is_some() {
                r.read_mask(v, l)
                    .map_err(refused)?
                    .iter()
                    .map(|&d| if d == 1 { 255 } else { 0 })
                    .collect()
            } else {
                vec![255; n]
            };
            png(
                wf as usize,
                hf as usize,
                &grey,
                image::ExtendedColorType::L8,
            )
        }
        _ => Err(Reply::error(
            404,
            format!("no such endpoint under level {l}: {}", what.join("/")),
        )),
    }
}

/// A PNG of texel-order rows (row 0 = bottom), written top row first (spec §2.3).
fn png(w: usize, h: usize, px: &[u8], ty: image::ExtendedColorType) -> Result<Reply, Reply> {
    let stride = px.len() / h.max(1);
    let mut top = Vec::with_capacity(px.len());
    for row in px.chunks_exact(stride.max(1)).rev() {
        top.extend_from_slice(row);
    }
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(Cursor::new(&mut out))
        .write_image(&top, w as u32, h as u32, ty)
        .map_err(|e| Reply::error(500, format!("PNG: {e}")))?;
    Ok(Reply::ok("image/png", out))
}

/// The ABRDF images of reference texel `(i, j)` as `fbtf analyze abrdf` makes them (zoom 4).
fn abrdf(s: &State, i: usize, j: usize) -> Result<Reply, Reply> {
    use fbtf_analyze::abrdf::{classic_abrdf, flat_abrdf, flat_texel_of, side_by_side};
    use fbtf_analyze::source::{Classic, Flat, open_fbtf};
    let e = |e: fbtf_analyze::Error| match e {
        fbtf_analyze::Error::Options(m) => Reply::error(404, m),
        other => Reply::error(422, other.to_string()),
    };
    let flat = Flat::open(&s.path).map_err(e)?;
    let (fa, fb) = flat_texel_of(&flat.reader, i, j).map_err(e)?;
    let classic = Classic::rebuilt(open_fbtf(&s.path).map_err(e)?, &s.path).map_err(e)?;
    let c = classic_abrdf(&classic, &flat.views(), &flat.lights(), i, j).map_err(e)?;
    let f = flat_abrdf(&flat, fa, fb).map_err(e)?;
    let undefined = f.defined.iter().filter(|d| !**d).count();
    let img = side_by_side(&c, &f, 4);
    let mut out = Vec::new();
    img.write_to(&mut Cursor::new(&mut out), image::ImageFormat::Png)
        .map_err(|e| Reply::error(500, format!("PNG: {e}")))?;
    Ok(Reply::ok("image/png", out)
        .header("X-Fbtf-Flat-Texel", format!("{fa},{fb}"))
        .header("X-Fbtf-Undefined-Rows", undefined.to_string())
        .header("X-Fbtf-Abrdf-Size", format!("{}x{}", c.rows, c.cols)))
}

/// The reflectance of one view, streamed in slabs of lights aligned with the array's tiles.
fn view_stream(r: &Arc<Reader<FileSource>>, l: u64, v: u64) -> Result<Reply, Reply> {
    let m = r.meta();
    let [_, nl, hf, wf, c] = r.reflectance_shape(l).map_err(refused)?;
    let dtype = m.samples.encoding.dtype();
    let dsize: u64 = match dtype {
        DType::U8 => 1,
        DType::F16 => 2,
        _ => 4,
    };
    let out_size: u64 = if dtype == DType::U8 { 1 } else { 2 };
    let per_light = hf * wf * c * dsize;
    let chunk_l = r
        .array(layers::REFLECTANCE, l)
        .map(|id| r.info(id).grid.chunk_shape()[1])
        .unwrap_or(nl);
    let slab = slab_lights(chunk_l, per_light, nl);
    let total = nl * hf * wf * 3 * out_size;
    let reader = Arc::clone(r);
    let mut next = 0u64;
    let produce = move || -> Option<Result<Vec<u8>, String>> {
        if next >= nl {
            return None;
        }
        let n = slab.min(nl - next);
        let raw = match reader.read_reflectance_region(l, &[v, next, 0, 0, 0], &[1, n, hf, wf, c]) {
            Ok(b) => b,
            Err(e) => return Some(Err(e.to_string())),
        };
        next += n;
        Some(Ok(convert(&raw, dtype, c as usize)))
    };
    let kind = if out_size == 1 { "u8" } else { "f16" };
    stream_reply(produce, total, vec![("X-Fbtf-Samples", kind.into())])
}

/// Lights per slab of a stream: whole tiles of `chunk` lights along the light axis, as many as
/// fit in [`SLAB_BYTES`] (at least 1, at most the `n` lights), `per_light` bytes each.
fn slab_lights(chunk: u64, per_light: u64, n: u64) -> u64 {
    let chunk = chunk.max(1);
    if chunk.saturating_mul(per_light) <= SLAB_BYTES {
        (SLAB_BYTES / per_light.max(1) / chunk * chunk).clamp(1, n.max(1))
    } else {
        1
    }
}

/// A 200 streaming the slabs `produce` gives (`total` bytes in all). The first slab is read
/// before the status is sent, so that a refusal is a clear 422.
fn stream_reply(
    mut produce: impl FnMut() -> Option<Result<Vec<u8>, String>> + Send + 'static,
    total: u64,
    headers: Vec<(&'static str, String)>,
) -> Result<Reply, Reply> {
    let first = match produce() {
        Some(Ok(b)) => b,
        Some(Err(e)) => return Err(Reply::error(422, e)),
        None => Vec::new(),
    };
    let stream = Slabs {
        buf: first,
        pos: 0,
        next: Box::new(produce),
    };
    Ok(Reply {
        status: 200,
        ctype: "application/octet-stream",
        body: Body::Stream(Box::new(stream), total),
        headers,
    })
}

/// `factor_visibility` `[lights, Hf, Wf]` `u8` as stored, streamed in slabs of lights aligned
/// with the array's tiles (at most [`SLAB_BYTES`] held per response).
fn visibility_stream(r: &Arc<Reader<FileSource>>, id: fbtf::ArrayId) -> Result<Reply, Reply> {
    let info = r.info(id);
    let sh = info.grid.shape().to_vec();
    let [nl, hf, wf] = [sh[0], sh[1], sh[2]];
    let slab = slab_lights(info.grid.chunk_shape()[0], hf * wf, nl);
    let reader = Arc::clone(r);
    let mut next = 0u64;
    let produce = move || -> Option<Result<Vec<u8>, String>> {
        if next >= nl {
            return None;
        }
        let n = slab.min(nl - next);
        let b = reader
            .read_region(id, &[next, 0, 0], &[n, hf, wf])
            .map_err(|e| e.to_string());
        next += n;
        Some(b)
    };
    let shape = format!("{nl},{hf},{wf}");
    stream_reply(produce, nl * hf * wf, vec![("X-Fbtf-Shape", shape)])
}

/// Samples as the page reads them: 3 channels, `u8` codes or `f16` (the renderer's rule:
/// one channel repeated, two padded with 0).
fn convert(raw: &[u8], dtype: DType, c: usize) -> Vec<u8> {
    let c = c.max(1);
    let val = |i: usize| -> f32 {
        match dtype {
            DType::F16 => f16::from_le_bytes([raw[2 * i], raw[2 * i + 1]]).to_f32(),
            _ => f32::from_le_bytes([raw[4 * i], raw[4 * i + 1], raw[4 * i + 2], raw[4 * i + 3]]),
        }
    };
    let dsize = match dtype {
        DType::U8 => 1,
        DType::F16 => 2,
        _ => 4,
    };
    let n = raw.len() / dsize / c;
    let mut out = Vec::with_capacity(n * 3 * if dsize == 1 { 1 } else { 2 });
    for k in 0..n {
        for ch in 0..3 {
            let pad = c == 2 && ch == 2;
            let i = k * c + ch.min(c - 1);
            if dsize == 1 {
                out.push(if pad { 0 } else { raw[i] });
            } else {
                let x = if pad { 0.0 } else { val(i) };
                out.extend(f16::from_f32(x).to_le_bytes());
            }
        }
    }
    out
}

type Produce = Box<dyn FnMut() -> Option<Result<Vec<u8>, String>> + Send>;

/// A body read slab after slab.
struct Slabs {
    buf: Vec<u8>,
    pos: usize,
    next: Produce,
}

impl Read for Slabs {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        while self.pos >= self.buf.len() {
            match (self.next)() {
                None => return Ok(0),
                Some(Ok(b)) => {
                    self.buf = b;
                    self.pos = 0;
                }
                Some(Err(e)) => return Err(std::io::Error::other(e)),
            }
        }
        let n = out.len().min(self.buf.len() - self.pos);
        out[..n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

/// The file's bytes, whole or one range, streamed from disk.
fn file_range(s: &State, range: Option<&str>) -> Reply {
    let len = s.len;
    let (status, start, count) = match parse_range(range, len) {
        Range::Full => (200, 0, len),
        Range::Part(a, b) => (206, a, b - a + 1),
        Range::Unsatisfiable => {
            return Reply::error(
                416,
                format!("range {range:?} is beyond the file's {len} bytes"),
            )
            .header("Content-Range", format!("bytes */{len}"));
        }
    };
    let mut file = match std::fs::File::open(&s.path) {
        Ok(f) => f,
        Err(e) => return Reply::error(500, format!("{}: {e}", s.name)),
    };
    if let Err(e) = file.seek(SeekFrom::Start(start)) {
        return Reply::error(500, format!("{}: {e}", s.name));
    }
    let mut r = Reply {
        status,
        ctype: "application/octet-stream",
        body: Body::Stream(Box::new(file.take(count)), count),
        headers: vec![("Accept-Ranges", "bytes".into())],
    };
    if status == 206 {
        r = r.header(
            "Content-Range",
            format!("bytes {start}-{}/{len}", start + count - 1),
        );
    }
    r
}
