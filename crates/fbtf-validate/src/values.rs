//! Value rules of spec Appendix A, FB6xxx: what decoded layers must contain.

use fbtf::{ArrayId, Checker, DType, Location, ReadAt, Reader, Result, Severity, layers};
use fbtf_quant::AppearanceScheme;

use crate::finding;

/// Bytes one slab read may hold.
const SLAB_BYTES: u64 = 64 << 20;

/// Read an array in slabs along its first axis (whole chunks), calling `f(first row, elements)`.
fn slabs<S: ReadAt>(r: &Reader<S>, id: ArrayId, mut f: impl FnMut(u64, &[u8])) -> Result<()> {
    let info = r.info(id);
    let shape = info.grid.shape().to_vec();
    let chunk0 = info.grid.chunk_shape()[0];
    let row: u64 = shape[1..].iter().product::<u64>() * info.spec.dtype.size() as u64;
    let rows = ((SLAB_BYTES / row.max(1)) / chunk0 * chunk0)
        .max(chunk0)
        .min(shape[0]);
    let mut start = 0;
    while start < shape[0] {
        let n = rows.min(shape[0] - start);
        let mut s = vec![0; shape.len()];
        s[0] = start;
        let mut e = shape.clone();
        e[0] = n;
        let data = r.read_region(id, &s, &e)?;
        f(start, &data);
        start += n;
    }
    Ok(())
}

/// The first bad element of an array and how many there are.
struct Bad {
    first: Option<(Vec<u64>, String)>,
    count: u64,
}

impl Bad {
    fn new() -> Self {
        Bad {
            first: None,
            count: 0,
        }
    }
    fn hit(&mut self, index: impl FnOnce() -> Vec<u64>, what: impl FnOnce() -> String) {
        if self.first.is_none() {
            self.first = Some((index(), what()));
        }
        self.count += 1;
    }
    fn report(
        self,
        chk: &mut Checker,
        code: &'static str,
        label: &str,
        expected: &str,
    ) -> Result<()> {
        if let Some((idx, what)) = self.first {
            let more = if self.count > 1 {
                format!("; {} such elements in all", self.count)
            } else {
                String::new()
            };
            chk.note(finding(
                code,
                Severity::Error,
                Location::array(label),
                format!("element {idx:?} is {what}, expected {expected}{more}"),
            ));
        }
        Ok(())
    }
}

fn unravel(mut k: u64, shape: &[u64]) -> Vec<u64> {
    let mut idx = vec![0; shape.len()];
    for a in (0..shape.len()).rev() {
        idx[a] = k % shape[a];
        k /= shape[a];
    }
    idx
}

/// Scan `vec`-sized groups of float elements (the last axis when `vec` > 1).
fn scan_floats<S: ReadAt>(
    r: &Reader<S>,
    id: ArrayId,
    vec: usize,
    mut bad_if: impl FnMut(&[f32]) -> Option<String>,
) -> Result<Bad> {
    let info = r.info(id);
    let shape = info.grid.shape().to_vec();
    let per_row: u64 = shape[1..].iter().product();
    let dtype = info.spec.dtype;
    let mut bad = Bad::new();
    slabs(r, id, |start, bytes| {
        let v = fbtf::to_f32(dtype, bytes);
        for (g, group) in v.chunks_exact(vec).enumerate() {
            if let Some(what) = bad_if(group) {
                let k = start * per_row + (g * vec) as u64;
                bad.hit(|| unravel(k, &shape), || what);
            }
        }
    })?;
    Ok(bad)
}

fn attr_f64(r: &fbtf::ArrayInfo, key: &str) -> Option<Option<f64>> {
    r.spec.attrs.get(key).map(|v| v.as_f64())
}

/// Check every value rule on the arrays whose tiles decoded (`clean`) and the attribute rules on
/// every array.
pub(crate) fn check<S: ReadAt>(
    r: &Reader<S>,
    clean: &[ArrayId],
    deep: bool,
    chk: &mut Checker,
) -> Result<()> {
    let meta = r.meta();
    // Attribute rules need no decoding.
    for (id, a) in r.arrays() {
        let label = a.spec.label();
        let loc = || Location::array(label.clone());
        match a.spec.name.as_str() {
            layers::VDIM_GRID => {
                if let Some(v) = attr_f64(a, "theta_max_deg")
                    && !v.is_some_and(|t| t > 0.0 && t <= 90.0)
                {
                    chk.note(finding(
                        "FB6004",
                        Severity::Error,
                        loc(),
                        format!(
                            "attrs.theta_max_deg is {}, expected a number in (0, 90]",
                            a.spec.attrs["theta_max_deg"]
                        ),
                    ));
                }
            }
            layers::GEOM_POSITION | layers::GEOM_NORMAL | layers::GEOM_FACE => {
                let s = a.spec.attrs.get("supersampling").and_then(|v| v.as_u64());
                let (fw, fh) = (
                    layers::level_size(meta.flat.width, a.spec.level),
                    layers::level_size(meta.flat.height, a.spec.level),
                );
                let ok = s.is_some_and(|s| {
                    s >= 1 && a.spec.shape[0] == s * fh && a.spec.shape[1] == s * fw
                });
                if !ok {
                    chk.note(finding("FB6007", Severity::Error, loc(), format!(
                        "attrs.supersampling is {} for a {}x{} geometry image over a {fw}x{fh} flat grid, expected s >= 1 with Wg = s*Wf, Hg = s*Hf",
                        a.spec.attrs.get("supersampling").map_or_else(|| "missing".to_string(), |v| v.to_string()),
                        a.spec.shape[1], a.spec.shape[0])));
                }
            }
            layers::APPEARANCE_Q => {
                let scheme = a.spec.attrs.get("scheme").and_then(|v| v.as_str());
                let newer = r.header().minor_version > fbtf::format::MINOR_VERSION;
                if let Some(s) = scheme
                    && newer
                    && AppearanceScheme::from_id(s).is_err()
                {
                    // Annex AQ.1.2: a newer minor version may define the id; the layer is skipped.
                    chk.note(finding(
                        "FB4005",
                        Severity::Info,
                        loc(),
                        format!(
                            "attrs.scheme {s:?} is not defined by this version; the layer is not decoded"
                        ),
                    ));
                } else if scheme.is_none_or(|s| AppearanceScheme::from_id(s).is_err()) {
                    let ids: Vec<&str> = AppearanceScheme::all().map(|s| s.id()).collect();
                    chk.note(finding(
                        "FB6011",
                        Severity::Error,
                        loc(),
                        format!(
                            "attrs.scheme is {:?}, expected one of {}",
                            a.spec.attrs.get("scheme"),
                            ids.join(", ")
                        ),
                    ));
                }
            }
            layers::FACTOR_ANGULAR => {
                // Annex FZ.1.5.
                if let Err(e) = fbtf::factor::FactorModel::from_spec(&a.spec) {
                    let message = match &e {
                        fbtf::Error::Format { message, .. } => message.clone(),
                        e => e.to_string(),
                    };
                    chk.note(finding("FB6014", Severity::Error, loc(), message));
                }
            }
            layers::VDIM_CAST | layers::VDIM_CAST_MESH => {
                // Annex VC.1.1, VC.1.2: the attributes, the mesh "meso_uv" needs, the elements.
                if let Some(message) = cast_problem(r, id, clean)? {
                    chk.note(finding("FB6016", Severity::Error, loc(), message));
                }
            }
            _ => {}
        }
    }
    // Mesh consistency (FB6009) needs counts only.
    let n_of = |name: &str| r.array(name, 0).map(|id| r.info(id).spec.shape[0]);
    if let (Some(nv), Some(nu)) = (n_of(layers::MESO_VERTICES), n_of(layers::MESO_UV))
        && nv != nu
    {
        chk.note(finding(
            "FB6009",
            Severity::Error,
            Location::array("meso_uv@0"),
            format!("{nu} UVs for {nv} vertices, expected one per vertex"),
        ));
    }

    for &id in clean {
        let a = r.info(id);
        let label = a.spec.label();
        match a.spec.name.as_str() {
            layers::VDIM_REF => scan_floats(r, id, 1, |v| {
                (!(0.0..1.0).contains(&v[0])).then(|| format!("{}", v[0]))
            })?
            .report(chk, "FB6001", &label, "a finite value in [0, 1)")?,
            layers::VDIM_OFFSET => scan_floats(r, id, 1, |v| {
                (!(-4.0..=4.0).contains(&v[0])).then(|| format!("{}", v[0]))
            })?
            .report(chk, "FB6002", &label, "a finite value in [-4, 4]")?,
            layers::VDIM_GRID => scan_floats(r, id, 3, |v| {
                let n = (v[1] * v[1] + v[2] * v[2]).sqrt();
                (!(v[0] >= 0.0 && v[0].is_finite() && (n - 1.0).abs() <= 1e-3))
                    .then(|| format!("(d {}, |δ| {n})", v[0]))
            })?
            .report(chk, "FB6003", &label, "d >= 0 and a unit δ")?,
            layers::GEOM_NORMAL => scan_floats(r, id, 3, |v| {
                let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                (!(n == 0.0 || (n - 1.0).abs() <= 1e-3)).then(|| format!("a normal of length {n}"))
            })?
            .report(chk, "FB6006", &label, "a unit normal or zero")?,
            layers::MESO_HEIGHT => scan_floats(r, id, 1, |v| {
                (!(v[0] >= 0.0 && v[0].is_finite())).then(|| format!("{}", v[0]))
            })?
            .report(chk, "FB6008", &label, "a finite height >= 0")?,
            layers::MESO_VERTICES | layers::MESO_UV => scan_floats(r, id, 1, |v| {
                (!v[0].is_finite()).then(|| format!("{}", v[0]))
            })?
            .report(chk, "FB6009", &label, "a finite coordinate")?,
            layers::MESO_TRIANGLES => {
                let n = n_of(layers::MESO_VERTICES).unwrap_or(0);
                let shape = a.grid.shape().to_vec();
                let mut bad = Bad::new();
                slabs(r, id, |start, bytes| {
                    for (k, c) in bytes.chunks_exact(4).enumerate() {
                        let i = u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64;
                        if i >= n {
                            let g = start * 3 + k as u64;
                            bad.hit(|| unravel(g, &shape), || format!("vertex index {i}"));
                        }
                    }
                })?;
                bad.report(
                    chk,
                    "FB6009",
                    &label,
                    &format!("an index below the {n} vertices"),
                )?;
            }
            layers::APPEARANCE_Q => {
                let Some(scheme) = a
                    .spec
                    .attrs
                    .get("scheme")
                    .and_then(|v| v.as_str())
                    .and_then(|s| AppearanceScheme::from_id(s).ok())
                else {
                    continue;
                };
                let shape = a.grid.shape().to_vec();
                let per_row = shape[1];
                let mut bad = Bad::new();
                slabs(r, id, |start, bytes| {
                    for (k, c) in bytes.chunks_exact(4).enumerate() {
                        let w = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                        if !scheme.is_valid_word(w) {
                            let g = start * per_row + k as u64;
                            bad.hit(|| unravel(g, &shape), || format!("word 0x{w:08x}"));
                        }
                    }
                })?;
                bad.report(
                    chk,
                    "FB6012",
                    &label,
                    &format!("a word whose normal code {} uses", scheme.id()),
                )?;
            }
            layers::GEOM_FACE => {
                // Spec §9.6, §9.10: a triangle of meso_triangles (present even if skipped), or none.
                let t = meta
                    .arrays
                    .iter()
                    .find(|d| d.name == layers::MESO_TRIANGLES && d.level == 0)
                    .and_then(|d| d.shape.first().copied())
                    .unwrap_or(0);
                let shape = a.grid.shape().to_vec();
                let per_row = shape[1];
                let mut bad = Bad::new();
                slabs(r, id, |start, bytes| {
                    for (k, c) in bytes.chunks_exact(4).enumerate() {
                        let f = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                        if f != u32::MAX && u64::from(f) >= t {
                            let g = start * per_row + k as u64;
                            bad.hit(|| unravel(g, &shape), || format!("triangle {f}"));
                        }
                    }
                })?;
                let expected = if t == 0 {
                    "0xFFFFFFFF (the file has no meso_triangles)".to_string()
                } else {
                    format!("0xFFFFFFFF or a triangle index below {t}")
                };
                bad.report(chk, "FB6013", &label, &expected)?;
            }
            layers::REFLECTANCE if deep && matches!(a.spec.dtype, DType::F16 | DType::F32) => {
                scan_floats(r, id, 1, |v| {
                    (!v[0].is_finite()).then(|| format!("{}", v[0]))
                })?
                .report(chk, "FB6010", &label, "a finite sample")?
            }
            // Annex FZ.1.6.
            layers::FACTOR_ANGULAR | layers::FACTOR_SPATIAL => scan_floats(r, id, 1, |v| {
                (!v[0].is_finite()).then(|| format!("{}", v[0]))
            })?
            .report(chk, "FB6015", &label, "a finite factor value")?,
            _ => {}
        }
    }
    // VDIM targets against masks (FB6005), per level.
    let mut levels: Vec<u64> = r.arrays().map(|(_, a)| a.spec.level).collect();
    levels.sort();
    levels.dedup();
    for lv in levels {
        let (Some(m), Some(rf), Some(of)) = (
            r.array(layers::MASK, lv),
            r.array(layers::VDIM_REF, lv),
            r.array(layers::VDIM_OFFSET, lv)
                .or(r.array(layers::VDIM_CAST, lv))
                .or(r.array(layers::VDIM_CAST_MESH, lv)),
        ) else {
            continue;
        };
        if ![m, rf, of].iter().all(|id| clean.contains(id)) {
            continue;
        }
        // cast offsets (annex VC): only where the cast is well defined (else FB6016, FB4013 or
        // FB6009 said why)
        let cast = r.info(of).spec.name != layers::VDIM_OFFSET;
        let surface: &[&str] = match r.info(of).spec.name.as_str() {
            layers::VDIM_CAST => &[layers::MESO_HEIGHT],
            layers::VDIM_CAST_MESH => &[
                layers::MESO_VERTICES,
                layers::MESO_UV,
                layers::MESO_TRIANGLES,
            ],
            _ => &[],
        };
        if surface
            .iter()
            .any(|n| r.array(n, 0).is_none_or(|h| !clean.contains(&h)))
        {
            continue;
        }
        if cast && cast_problem(r, of, clean)?.is_some() {
            continue;
        }
        let ms = r.info(m).grid.shape().to_vec();
        let (hf, wf) = (ms[1], ms[2]);
        let reference = r.read_vdim_ref(lv)?;
        let texels = reference.len() / 2;
        for v in 0..ms[0] {
            let mask = r.read_mask(v, lv)?;
            let off = match r.read_vdim_offset(v, lv) {
                Ok(o) => o,
                // a cast over this reader's limits (FB9001 is the reader's, not a rule of the
                // file): no FB6005 check for the level
                Err(e @ fbtf::Error::LimitExceeded { .. }) if cast => {
                    chk.note(finding(
                        "FB9001",
                        Severity::Error,
                        Location::array(r.info(of).spec.label()),
                        e.to_string(),
                    ));
                    break;
                }
                // a surface the cast cannot use (a mesh with non-finite values or indices out of
                // range): FB6009 reports it
                Err(_) if cast => break,
                Err(e) => return Err(e),
            };
            let mut hidden = 0usize;
            for t in 0..texels {
                let (u, w) = (
                    reference[2 * t] + off[2 * t],
                    reference[2 * t + 1] + off[2 * t + 1],
                );
                if !(u.is_finite() && w.is_finite()) {
                    continue;
                }
                // The four flat texels a bilinear lookup at the target blends (periodic, §2.5):
                // hidden only if none of them is defined.
                let x = (u - u.floor()) * wf as f32 - 0.5;
                let y = (w - w.floor()) * hf as f32 - 0.5;
                let (x0, y0) = (x.floor() as i64, y.floor() as i64);
                let defined = [(0, 0), (1, 0), (0, 1), (1, 1)].iter().any(|(dx, dy)| {
                    let a = (x0 + dx).rem_euclid(wf as i64) as u64;
                    let b = (y0 + dy).rem_euclid(hf as i64) as u64;
                    mask[(b * wf + a) as usize] != 0
                });
                if !defined {
                    hidden += 1;
                }
            }
            if hidden * 100 > texels {
                chk.note(finding("FB6005", Severity::Warning, Location::array(format!("mask@{lv}")), format!(
                    "view {v}: {hidden} of {texels} reference texels ({:.1}%) look up flat texels the mask marks undefined (all four bilinear neighbours), expected at most 1%",
                    100.0 * hidden as f64 / texels as f64)));
            }
        }
    }
    Ok(())
}

/// What is wrong with `vdim_cast` array `id` (annex VC.1.1, VC.1.2), if anything
/// ([`Reader::check_vdim_cast`]; its elements only if its tiles decoded).
fn cast_problem<S: ReadAt>(
    r: &Reader<S>,
    id: ArrayId,
    clean: &[ArrayId],
) -> Result<Option<String>> {
    match r.check_vdim_cast(r.info(id).spec.level, clean.contains(&id)) {
        Ok(_) => Ok(None),
        Err(fbtf::Error::Format { message, .. }) => Ok(Some(message)),
        Err(e) => Err(e),
    }
}
