//! UBO2014 `.btf` files built byte by byte from the layouts of btflib's writers
//! (`write_meta_data.m`, `write_bidir_sampling.m`, `write_common_header.m`, `write_ubo_dfmf.m`,
//! `write_ubo_fmf.m`, `write_ubo_bdi.m`; PVF from `read_ubo_pvf.m`), read back and compared with
//! a direct computation of the values they encode.

use std::path::{Path, PathBuf};

use fbtf_classic::ubo::{ColorModel, Signature, UboBtf, UboError, lab_to_srgb};

// ----- a byte builder following btflib's writers -----

#[derive(Default, Clone)]
struct B(Vec<u8>);

impl B {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn raw(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
    fn scalars(&mut self, size: u8, vals: &[f32]) -> &mut Self {
        for &v in vals {
            match size {
                2 => {
                    self.0
                        .extend_from_slice(&half::f16::from_f32(v).to_bits().to_le_bytes());
                }
                4 => {
                    self.f32(v);
                }
                8 => self.0.extend_from_slice(&f64::from(v).to_le_bytes()),
                _ => unreachable!(),
            }
        }
        self
    }
}

/// `write_meta_data.m` (any version, as older writers produced them).
fn meta(version: u32, cosine: bool, xml: &str, names: &[&str]) -> Vec<u8> {
    let mut body = B::default();
    body.u32(version);
    for s in ["setup", "sensor", "lamp"] {
        let mut f = [0u8; 80];
        f[..s.len()].copy_from_slice(s.as_bytes());
        body.raw(&f);
    }
    body.f32(10.5).f32(1.0).f32(2.0).f32(3.0);
    if version > 1 {
        body.u32(u32::from(cosine));
    }
    if version > 2 {
        body.u32(xml.len() as u32).raw(xml.as_bytes());
    }
    if version > 3 {
        body.u32(names.len() as u32);
        for n in names {
            body.u32(n.len() as u32).raw(n.as_bytes());
        }
    }
    let mut out = B::default();
    out.u32(body.0.len() as u32 + 4).raw(&body.0);
    out.0
}

/// `write_bidir_sampling.m`, extended to a light set per view.
fn sampling(views: &[[f32; 2]], lights: &[Vec<[f32; 2]>]) -> Vec<u8> {
    let mut b = B::default();
    b.u32(views.len() as u32);
    for (v, ls) in views.iter().zip(lights) {
        b.f32(v[0]).f32(v[1]).u32(ls.len() as u32);
        for l in ls {
            b.f32(l[0]).f32(l[1]);
        }
    }
    b.0
}

fn rad(d: f32) -> f32 {
    d.to_radians()
}

struct Geometry {
    views: Vec<[f32; 2]>,
    lights: Vec<Vec<[f32; 2]>>,
    w: usize,
    h: usize,
}

impl Geometry {
    fn uniform(nv: usize, nl: usize, w: usize, h: usize) -> Self {
        let views = (0..nv)
            .map(|v| [rad(15.0 * v as f32), rad(90.0 * v as f32)])
            .collect();
        let l: Vec<[f32; 2]> = (0..nl)
            .map(|l| [rad(11.0 + 12.5 * l as f32), rad(7.5 + 60.0 * l as f32)])
            .collect();
        Geometry {
            views,
            lights: vec![l; nv],
            w,
            h,
        }
    }
    fn pairs(&self) -> usize {
        self.lights.iter().map(Vec::len).sum()
    }
    fn texels(&self) -> usize {
        self.w * self.h
    }
}

/// `write_common_header.m`: signature, meta, sampling, size, rotations if the signature ends in R.
fn common(sig: &str, m: &[u8], g: &Geometry, rotations: &[[f32; 9]]) -> B {
    let mut b = B::default();
    b.raw(sig.as_bytes())
        .raw(m)
        .raw(&sampling(&g.views, &g.lights));
    b.u32(g.w as u32).u32(g.h as u32);
    if sig.ends_with('R') {
        b.u32(rotations.len() as u32);
        for r in rotations {
            for &x in r {
                b.f32(x);
            }
        }
    }
    b
}

fn rgb_meta() -> Vec<u8> {
    meta(4, false, "<xml/>", &["R", "G", "B"])
}

/// Deterministic small values exactly representable in half precision (multiples of 1/16).
fn val(seed: usize) -> f32 {
    ((seed * 7919 + 13) % 33) as f32 / 16.0 - 1.0
}

struct Dfmf {
    k: usize,
    /// per channel: U (pairs × k), SxV (texels × k)
    u: Vec<Vec<f32>>,
    sxv: Vec<Vec<f32>>,
}

impl Dfmf {
    fn random(g: &Geometry, k: usize, nc: usize) -> Self {
        let u = (0..nc)
            .map(|c| (0..g.pairs() * k).map(|i| val(i + 1000 * c)).collect())
            .collect();
        let sxv = (0..nc)
            .map(|c| {
                (0..g.texels() * k)
                    .map(|i| val(i * 3 + 500 * c + 1))
                    .collect()
            })
            .collect();
        Dfmf { k, u, sxv }
    }
    /// Stored value of channel c at pair a, file texel s.
    fn value(&self, c: usize, a: usize, s: usize) -> f32 {
        (0..self.k)
            .map(|i| self.u[c][a * self.k + i] * self.sxv[c][s * self.k + i])
            .sum()
    }
}

/// `write_ubo_dfmf.m` (any scalar size; `transposed` stacks images column-wise instead).
#[allow(clippy::too_many_arguments)]
fn dfmf_bytes(
    g: &Geometry,
    m: &[u8],
    d: &Dfmf,
    model: i32,
    size: u8,
    transposed: bool,
    rotations: &[[f32; 9]],
    mean: [f32; 3],
    matrix: [f32; 9],
) -> Vec<u8> {
    let mut b = common("!DFMF08FCR", m, g, rotations);
    b.u32(d.k as u32).i32(model);
    for x in mean {
        b.f32(x);
    }
    for x in matrix {
        b.f32(x);
    }
    for c in 0..d.u.len() {
        let (rows, cols) = if transposed {
            (g.texels(), g.pairs())
        } else {
            (g.pairs(), g.texels())
        };
        b.u8(size).u32(d.k as u32).u32(rows as u32).u32(cols as u32);
        b.scalars(size, &vec![1.0; d.k]);
        if transposed {
            b.scalars(size, &d.sxv[c]).scalars(size, &d.u[c]);
        } else {
            b.scalars(size, &d.u[c]).scalars(size, &d.sxv[c]);
        }
    }
    b.0
}

const EYE: [f32; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

/// Checks image, view and ABRDF access against `expect(a, s, c)` (global pair, file texel).
fn check_all(
    btf: &UboBtf,
    g: &Geometry,
    nc: usize,
    tol: f32,
    expect: &dyn Fn(usize, usize, usize) -> f32,
) {
    let (w, h) = (g.w, g.h);
    let mut a0 = 0;
    for v in 0..g.views.len() {
        let nl = g.lights[v].len();
        let view = btf.read_view(v).unwrap();
        assert_eq!(view.len(), nl * w * h * nc);
        for l in 0..nl {
            let img = btf.read_image(v, l).unwrap();
            assert_eq!(&img[..], &view[l * w * h * nc..(l + 1) * w * h * nc]);
            for j in 0..h {
                for i in 0..w {
                    let s = (h - 1 - j) * w + i;
                    for c in 0..nc {
                        let got = img[(j * w + i) * nc + c];
                        let want = expect(a0 + l, s, c);
                        assert!(
                            close(got, want, tol),
                            "view {v} light {l} texel ({i},{j}) channel {c}: {got} vs {want}"
                        );
                    }
                }
            }
        }
        a0 += nl;
    }
    // the factor cache off: every image read from the file again, the same values
    let cached: Vec<Vec<f32>> = (0..g.views.len())
        .map(|v| btf.read_view(v).unwrap())
        .collect();
    assert_eq!(btf.factor_cache_bytes() > 0, btf.info.format != "BDI");
    btf.set_factor_cache(false);
    assert_eq!(btf.factor_cache_bytes(), 0);
    for (v, want) in cached.iter().enumerate() {
        assert_eq!(
            &btf.read_view(v).unwrap(),
            want,
            "view {v}, factor cache off"
        );
        assert_eq!(btf.factor_cache_bytes(), 0);
    }
    btf.set_factor_cache(true);
    for j in 0..h {
        for i in 0..w {
            let ab = btf.read_abrdf(i, j).unwrap();
            assert_eq!(ab.len(), g.pairs() * nc);
            let s = (h - 1 - j) * w + i;
            for a in 0..g.pairs() {
                for c in 0..nc {
                    assert!(close(ab[a * nc + c], expect(a, s, c), tol));
                }
            }
        }
    }
}

#[test]
fn dfmf_rank2_each_scalar_size_and_orientation() {
    let dir = tempfile::tempdir().unwrap();
    // 6 lights: a view (6 images) takes the blocked product, an image the row loop
    let g = Geometry::uniform(2, 6, 4, 2);
    let d = Dfmf::random(&g, 2, 3);
    for size in [2u8, 4, 8] {
        for transposed in [false, true] {
            let bytes = dfmf_bytes(&g, &rgb_meta(), &d, 0, size, transposed, &[], [0.0; 3], EYE);
            let p = write(dir.path(), "a.btf", &bytes);
            let btf = UboBtf::open(&p).unwrap();
            assert_eq!(btf.info.signature, Signature::Dfmf08Fcr);
            assert_eq!(btf.info.components, vec![2, 2, 2]);
            assert_eq!(btf.info.scalar_sizes, vec![u64::from(size); 3]);
            assert_eq!(btf.info.angular_rows, Some(!transposed));
            assert_eq!(btf.info.meta.xml, "<xml/>");
            assert_eq!(btf.info.meta.measurement_setup, "setup");
            assert_eq!(btf.info.meta.ppmm, 10.5);
            assert_eq!(btf.info.trailing_bytes, 0);
            check_all(&btf, &g, 3, 1e-6, &|a, s, c| d.value(c, a, s));
        }
    }
}

#[test]
fn directions_keep_their_decimals() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Geometry::uniform(1, 3, 2, 2);
    g.views[0] = [rad(23.5), rad(-90.0)];
    g.lights[0] = vec![[rad(37.5), rad(7.5)], [rad(11.0), rad(352.5)], [0.0, 0.0]];
    let d = Dfmf::random(&g, 1, 3);
    let p = write(
        dir.path(),
        "d.btf",
        &dfmf_bytes(&g, &rgb_meta(), &d, 0, 2, false, &[], [0.0; 3], EYE),
    );
    let btf = UboBtf::open(&p).unwrap();
    assert_eq!(
        (btf.info.views[0].theta, btf.info.views[0].phi),
        (23.5, 270.0)
    );
    let l: Vec<(f64, f64)> = btf.info.lights[0]
        .iter()
        .map(|d| (d.theta, d.phi))
        .collect();
    assert_eq!(l, vec![(37.5, 7.5), (11.0, 352.5), (0.0, 0.0)]);
    assert_eq!(
        fbtf_classic::ubo_name(btf.info.lights[0][0], btf.info.views[0]),
        "tl037.5 pl007.5 tv023.5 pv270"
    );
}

/// One stored triple per (pair, texel) for the colour-model tests: a rank-1 factorization with
/// U = 1, so the stored channel values are SxV.
fn model_file(
    dir: &Path,
    model: i32,
    stored: [f32; 3],
    mean: [f32; 3],
    matrix: [f32; 9],
) -> UboBtf {
    let g = Geometry::uniform(1, 1, 1, 1);
    let d = Dfmf {
        k: 1,
        u: vec![vec![1.0]; 3],
        sxv: stored.iter().map(|&x| vec![x]).collect(),
    };
    let p = write(
        dir,
        &format!("m{model}.btf"),
        &dfmf_bytes(&g, &rgb_meta(), &d, model, 4, false, &[], mean, matrix),
    );
    UboBtf::open(&p).unwrap()
}

fn decoded(b: &UboBtf) -> [f32; 3] {
    let v = b.read_image(0, 0).unwrap();
    [v[0], v[1], v[2]]
}

fn yuv(y: f32, u: f32, v: f32) -> [f32; 3] {
    [
        y + 1.13983 * v,
        y - 0.39465 * u - 0.5806 * v,
        y + 2.03211 * u,
    ]
}

fn assert_near(a: [f32; 3], b: [f32; 3], tol: f32) {
    for c in 0..3 {
        assert!(close(a[c], b[c], tol), "{a:?} vs {b:?}");
    }
}

#[test]
fn each_colour_model_against_its_formula() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    let s = [0.5f32, 0.25, -0.125];
    let eps = 1e-5f32;
    assert_near(decoded(&model_file(p, 0, s, [0.0; 3], EYE)), s, 1e-6);
    assert_near(
        decoded(&model_file(p, 1, s, [0.0; 3], EYE)),
        yuv(0.5, 0.25, -0.125),
        1e-6,
    );
    // PCA: row vector times matrix, plus the mean
    let m = [1.0, 2.0, 0.0, 0.0, 1.0, 3.0, 0.5, 0.0, 1.0];
    let mean = [0.1, 0.2, 0.3];
    let want = [
        0.5 * 1.0 + 0.25 * 0.0 + -0.125 * 0.5 + 0.1,
        0.5 * 2.0 + 0.25 * 1.0 + 0.0 + 0.2,
        0.0 + 0.25 * 3.0 + -0.125 * 1.0 + 0.3,
    ];
    assert_near(decoded(&model_file(p, 3, s, mean, m)), want, 1e-6);
    // YCoCg
    assert_near(
        decoded(&model_file(p, 4, s, [0.0; 3], EYE)),
        [0.5 + 0.25 + 0.125, 0.5 - 0.125, 0.5 - 0.25 + 0.125],
        1e-6,
    );
    // spectral models: the stored channels
    assert_near(decoded(&model_file(p, 5, s, [0.0; 3], EYE)), s, 1e-6);
    assert_near(decoded(&model_file(p, 6, s, [0.0; 3], EYE)), s, 1e-6);
    // 9: log Y
    let y = 0.5f32.exp() - eps;
    assert_near(
        decoded(&model_file(p, 9, s, [0.0; 3], EYE)),
        yuv(y, 0.25, -0.125),
        1e-5,
    );
    // 10: signed log chroma
    let u = (0.25f32 + eps.ln()).exp();
    let v = -(0.125f32 + eps.ln()).exp();
    assert_near(
        decoded(&model_file(p, 10, s, [0.0; 3], EYE)),
        yuv(y, u, v),
        1e-5,
    );
    // 11: btflib's U·(Y + ε), not btf.hh's U·Y + ε
    assert_near(
        decoded(&model_file(p, 11, s, [0.0; 3], EYE)),
        yuv(y, 0.25 * (y + eps), -0.125 * (y + eps)),
        1e-5,
    );
    // where the two differ: U = 1000, Y = 1 − ε (btf.hh would give U·Y + ε = 1000 − 999ε)
    let got = decoded(&model_file(p, 11, [0.0, 1000.0, 0.0], [0.0; 3], EYE));
    let y0 = 1.0 - eps;
    assert_near(got, yuv(y0, 1000.0, 0.0), 1e-6);
    assert!(!close(got[2], yuv(y0, 1000.0 * y0 + eps, 0.0)[2], 1e-6));
    // 12: log RGB
    assert_near(
        decoded(&model_file(p, 12, s, [0.0; 3], EYE)),
        [
            0.5f32.exp() - eps,
            0.25f32.exp() - eps,
            (-0.125f32).exp() - eps,
        ],
        1e-6,
    );
    // 2: Lab (D65) back to sRGB-encoded values: white, mid grey, and a chromatic value
    assert_near(
        decoded(&model_file(p, 2, [100.0, 0.0, 0.0], [0.0; 3], EYE)),
        [1.0; 3],
        1e-4,
    );
    let grey = decoded(&model_file(p, 2, [50.0, 0.0, 0.0], [0.0; 3], EYE));
    let y50 = ((50.0f64 + 16.0) / 116.0).powi(3);
    let g50 = fbtf::colour::linear_to_srgb(y50) as f32;
    assert_near(grey, [g50; 3], 1e-4);
    // sRGB red is Lab (53.2408, 80.0925, 67.2032) under D65
    assert_near(
        lab_to_srgb([53.2408, 80.0925, 67.2032]),
        [1.0, 0.0, 0.0],
        2e-3,
    );
}

#[test]
fn undefined_colour_models_and_channel_counts_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let g = Geometry::uniform(1, 1, 1, 1);
    let d = Dfmf::random(&g, 1, 3);
    for model in [7, 8, 13, -1] {
        let p = write(
            dir.path(),
            "u.btf",
            &dfmf_bytes(&g, &rgb_meta(), &d, model, 2, false, &[], [0.0; 3], EYE),
        );
        let e = UboBtf::open(&p).unwrap_err().to_string();
        assert!(
            e.contains("color_model") && e.contains(&model.to_string()),
            "{e}"
        );
    }
    // YUV needs three channels
    let d4 = Dfmf::random(&g, 1, 4);
    let m4 = meta(4, false, "", &["a", "b", "c", "d"]);
    let p = write(
        dir.path(),
        "u4.btf",
        &dfmf_bytes(&g, &m4, &d4, 1, 2, false, &[], [0.0; 3], EYE),
    );
    let e = UboBtf::open(&p).unwrap_err().to_string();
    assert!(e.contains("YUV needs 3 channels"), "{e}");
    // ... while a spectral model reads any count as stored channels
    let p = write(
        dir.path(),
        "s4.btf",
        &dfmf_bytes(&g, &m4, &d4, 5, 2, false, &[], [0.0; 3], EYE),
    );
    let b = UboBtf::open(&p).unwrap();
    assert_eq!(b.info.channels, 4);
    assert_eq!(b.info.color_model, ColorModel::Spectral);
    assert_eq!(b.info.meta.channel_names, vec!["a", "b", "c", "d"]);
    check_all(&b, &g, 4, 1e-6, &|a, s, c| d4.value(c, a, s));
}

#[test]
fn meta_versions_and_the_cosine_flag() {
    let dir = tempfile::tempdir().unwrap();
    let g = Geometry::uniform(2, 2, 2, 1);
    let d = Dfmf::random(&g, 2, 3);
    for version in 1..=4u32 {
        for cosine in [false, true] {
            let m = meta(version, cosine, "<m/>", &["R", "G", "B"]);
            let p = write(
                dir.path(),
                "v.btf",
                &dfmf_bytes(&g, &m, &d, 0, 4, false, &[], [0.0; 3], EYE),
            );
            let b = UboBtf::open(&p).unwrap();
            assert_eq!(b.info.meta.version, version);
            let has_cos = cosine && version > 1;
            assert_eq!(b.info.meta.cosine_flag, has_cos);
            assert_eq!(b.info.meta.xml, if version > 2 { "<m/>" } else { "" });
            let lights = g.lights[0].clone();
            check_all(&b, &g, 3, 1e-5, &|a, s, c| {
                let v = d.value(c, a, s);
                if has_cos {
                    v / f64::from(lights[a % 2][0]).cos() as f32
                } else {
                    v
                }
            });
        }
    }
    // a struct_size that disagrees with the version's fields
    let mut m = meta(4, false, "", &["R", "G", "B"]);
    m[0] += 1;
    let p = write(
        dir.path(),
        "bad.btf",
        &dfmf_bytes(&g, &m, &d, 0, 4, false, &[], [0.0; 3], EYE),
    );
    let e = UboBtf::open(&p).unwrap_err().to_string();
    assert!(e.contains("meta struct_size at byte 10"), "{e}");
}

#[test]
fn rotations_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let g = Geometry::uniform(1, 2, 2, 2);
    let d = Dfmf::random(&g, 1, 3);
    let rot = [[0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0], EYE];
    let p = write(
        dir.path(),
        "r.btf",
        &dfmf_bytes(&g, &rgb_meta(), &d, 0, 2, false, &rot, [0.0; 3], EYE),
    );
    let b = UboBtf::open(&p).unwrap();
    assert_eq!(b.info.rotations, rot.to_vec());
    check_all(&b, &g, 3, 1e-6, &|a, s, c| d.value(c, a, s));
}

#[test]
fn dfmf_with_a_light_set_per_view() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Geometry::uniform(3, 3, 2, 3);
    g.lights[1] = vec![[rad(30.0), rad(45.0)]];
    g.lights[2] = (0..5)
        .map(|l| [rad(5.0 * l as f32), rad(30.0 * l as f32)])
        .collect();
    let d = Dfmf::random(&g, 2, 3);
    let p = write(
        dir.path(),
        "p.btf",
        &dfmf_bytes(&g, &rgb_meta(), &d, 0, 2, false, &[], [0.0; 3], EYE),
    );
    let b = UboBtf::open(&p).unwrap();
    assert!(!b.info.uniform_lights());
    assert_eq!(b.info.pairs(), 9);
    check_all(&b, &g, 3, 1e-6, &|a, s, c| d.value(c, a, s));
}

/// `write_ubo_fmf.m` (`!FMF12FCER`, header version 2) or the older signatures.
#[allow(clippy::too_many_arguments)]
fn fmf_bytes(
    sig: &str,
    g: &Geometry,
    k: usize,
    u: &[f32],
    sxv: &[f32],
    rows: usize,
    cols: usize,
    drr: u32,
    height: Option<(usize, usize, &[f32])>,
) -> Vec<u8> {
    let mut b = common(sig, &rgb_meta(), g, &[]);
    if sig == "!FMF12FCER" {
        b.u8(2).u32(drr);
        match height {
            Some((w, h, v)) => {
                b.u32(w as u32).u32(h as u32).scalars(2, v);
            }
            None => {
                b.u32(0).u32(0);
            }
        }
    }
    b.u32(k as u32)
        .u8(2)
        .u32(k as u32)
        .u32(rows as u32)
        .u32(cols as u32);
    b.scalars(2, &vec![1.0; k]).scalars(2, u).scalars(2, sxv);
    b.0
}

#[test]
fn fmf_both_orientations_with_drr_and_height_map() {
    let dir = tempfile::tempdir().unwrap();
    let g = Geometry::uniform(2, 6, 3, 2);
    let (k, nc) = (2, 3);
    let hm: Vec<f32> = (0..6).map(|i| i as f32 * 0.25).collect();
    for angular in [true, false] {
        for drr in [0u32, 1] {
            // angular: U is (pairs·channels) × k with row (pair·nC + c); SxV texels × k
            let (rows, cols) = if angular {
                (g.pairs() * nc, g.texels())
            } else {
                (g.texels() * nc, g.pairs())
            };
            let u: Vec<f32> = (0..rows * k).map(|i| val(i) / 4.0).collect();
            let sxv: Vec<f32> = (0..cols * k).map(|i| val(i + 77) / 4.0).collect();
            let p = write(
                dir.path(),
                "f.btf",
                &fmf_bytes(
                    "!FMF12FCER",
                    &g,
                    k,
                    &u,
                    &sxv,
                    rows,
                    cols,
                    drr,
                    Some((3, 2, &hm)),
                ),
            );
            let b = UboBtf::open(&p).unwrap();
            assert_eq!(b.info.angular_rows, Some(angular));
            assert_eq!(b.info.dynamic_range_reduction, drr);
            let h = b.info.height_map.as_ref().unwrap();
            assert_eq!((h.width, h.height), (3, 2));
            // texel order: the file's second row first
            assert_eq!(h.values, vec![0.75, 1.0, 1.25, 0.0, 0.25, 0.5]);
            check_all(&b, &g, nc, 1e-5, &|a, s, c| {
                let (ur, sr) = if angular {
                    (a * nc + c, s)
                } else {
                    (s * nc + c, a)
                };
                let x: f32 = (0..k).map(|i| u[ur * k + i] * sxv[sr * k + i]).sum();
                if drr == 1 { x.exp() - 1e-5 } else { x }
            });
        }
    }
    // the older signatures: no extra header, rotations only with R
    for sig in ["!FMF06FCR", "!FMF06FC"] {
        let (rows, cols) = (g.pairs() * nc, g.texels());
        let u: Vec<f32> = (0..rows * k).map(|i| val(i) / 4.0).collect();
        let sxv: Vec<f32> = (0..cols * k).map(|i| val(i + 5) / 4.0).collect();
        let p = write(
            dir.path(),
            "f6.btf",
            &fmf_bytes(sig, &g, k, &u, &sxv, rows, cols, 0, None),
        );
        let b = UboBtf::open(&p).unwrap();
        assert_eq!(b.info.signature.text(), sig);
        check_all(&b, &g, nc, 1e-6, &|a, s, c| {
            (0..k)
                .map(|i| u[(a * nc + c) * k + i] * sxv[s * k + i])
                .sum()
        });
    }
}

#[test]
fn pvf_both_orientations_and_legacy() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Geometry::uniform(2, 6, 2, 2);
    g.lights[1].pop(); // 6 and 5 lights
    let (k, nc) = (2usize, 3usize);
    for angular in [true, false] {
        for legacy in [false, true] {
            let mut b = if legacy {
                let mut b = B::default();
                b.raw(b"!PVF06FC").i32(301_074).u32(k as u32);
                b.u32(g.w as u32).u32(g.h as u32).u32(2);
                b.raw(&sampling(&g.views, &g.lights));
                b
            } else {
                let mut b = common("!PVF06FCR", &rgb_meta(), &g, &[]);
                b.u32(k as u32).u32(2);
                b
            };
            let mut slots = Vec::new();
            for v in 0..2 {
                let nl = g.lights[v].len();
                let (weights, dim) = if angular {
                    (g.texels(), nc * nl)
                } else {
                    (nl, nc * g.texels())
                };
                let mean: Vec<f32> = (0..dim).map(|i| val(i + 9 * v) / 8.0).collect();
                let cs: Vec<f32> = (0..dim * k).map(|i| val(i + 3 * v) / 4.0).collect();
                let ws: Vec<f32> = (0..weights * k).map(|i| val(i * 5 + v) / 4.0).collect();
                b.u8(2).u32(k as u32).u32(weights as u32).u32(dim as u32);
                b.scalars(2, &vec![1.0; k])
                    .scalars(2, &mean)
                    .scalars(2, &cs)
                    .scalars(2, &ws);
                slots.push((mean, cs, ws));
            }
            let sig = if legacy { "l.btf" } else { "p.btf" };
            let p = write(dir.path(), sig, &b.0);
            let btf = UboBtf::open(&p).unwrap();
            assert_eq!(btf.info.legacy_pvf, legacy);
            assert_eq!(btf.info.angular_rows, Some(angular));
            let nl0 = g.lights[0].len();
            check_all(&btf, &g, nc, 1e-5, &|a, s, c| {
                let (v, l) = if a < nl0 { (0, a) } else { (1, a - nl0) };
                let (mean, cs, ws) = &slots[v];
                if angular {
                    let r = l * nc + c;
                    (0..k).map(|i| cs[r * k + i] * ws[s * k + i]).sum::<f32>() + mean[r]
                } else {
                    let r = s * nc + c;
                    (0..k).map(|i| cs[r * k + i] * ws[l * k + i]).sum::<f32>() + mean[r]
                }
            });
        }
    }
}

/// `write_ubo_bdi.m`: the mask byte of texel (x, y) at x·H + y, the stored ABRDFs in file texel
/// order `y·W + x`, each `[view][light][channel]` halves, chunks of `W·scan_lines` ABRDFs.
fn bdi_bytes(
    g: &Geometry,
    scan: u32,
    compression: u8,
    present: &dyn Fn(usize, usize) -> bool,
    value: &dyn Fn(usize, usize, usize) -> f32,
) -> Vec<u8> {
    let nc = 3;
    let mut b = B::default();
    b.raw(b"!BDIF06R2!")
        .raw(&rgb_meta())
        .raw(&sampling(&g.views, &g.lights));
    b.u32(g.w as u32).u32(g.h as u32).u32(scan).u8(compression);
    for x in 0..g.w {
        for y in 0..g.h {
            b.u8(u8::from(present(x, y)));
        }
    }
    b.u32(0);
    let mut stored = Vec::new();
    for y in 0..g.h {
        for x in 0..g.w {
            if compression == 0 || present(x, y) {
                stored.push(y * g.w + x);
            }
        }
    }
    for chunk in stored.chunks(g.w * scan as usize) {
        let mut vals = Vec::new();
        for &s in chunk {
            for a in 0..g.pairs() {
                for c in 0..nc {
                    vals.push(value(a, s, c));
                }
            }
        }
        b.u32((vals.len() * 2) as u32).scalars(2, &vals);
    }
    b.0
}

#[test]
fn sparse_bdi_with_odd_light_counts_per_view() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Geometry::uniform(2, 3, 3, 5);
    g.lights[1] = (0..5)
        .map(|l| [rad(10.0 * l as f32), rad(72.0 * l as f32)])
        .collect();
    let value = |a: usize, s: usize, c: usize| val(a * 31 + s * 7 + c);
    let present = |x: usize, y: usize| !(x + 2 * y).is_multiple_of(3);
    for scan in [1u32, 2, 7] {
        let p = write(
            dir.path(),
            "b.btf",
            &bdi_bytes(&g, scan, 2, &present, &value),
        );
        let b = UboBtf::open(&p).unwrap();
        let stored = (0..3)
            .flat_map(|x| (0..5).map(move |y| (x, y)))
            .filter(|&(x, y)| present(x, y))
            .count();
        assert_eq!(b.info.bdi_stored, Some(stored));
        check_all(&b, &g, 3, 1e-6, &|a, s, c| {
            let (x, y) = (s % g.w, s / g.w);
            if present(x, y) { value(a, s, c) } else { 0.0 }
        });
    }
    // dense (compression 0): every texel stored
    let p = write(
        dir.path(),
        "d.btf",
        &bdi_bytes(&g, 2, 0, &|_, _| false, &value),
    );
    let b = UboBtf::open(&p).unwrap();
    assert_eq!(b.info.bdi_stored, Some(15));
    check_all(&b, &g, 3, 1e-6, &value);
    // bzip2 chunks are refused by name
    let mut bytes = bdi_bytes(&g, 2, 2, &present, &value);
    let comp_at = 10 + rgb_meta().len() + sampling(&g.views, &g.lights).len() + 12;
    bytes[comp_at] = 1;
    let p = write(dir.path(), "z.btf", &bytes);
    let e = UboBtf::open(&p).unwrap_err().to_string();
    assert!(e.contains("compression") && e.contains("BZIP"), "{e}");
}

fn small_files() -> Vec<(&'static str, Vec<u8>)> {
    let g = Geometry::uniform(2, 2, 2, 2);
    let d = Dfmf::random(&g, 2, 3);
    let (rows, cols) = (g.pairs() * 3, g.texels());
    let u: Vec<f32> = (0..rows * 2).map(val).collect();
    let s: Vec<f32> = (0..cols * 2).map(val).collect();
    vec![
        (
            "dfmf",
            dfmf_bytes(&g, &rgb_meta(), &d, 11, 2, false, &[EYE], [0.0; 3], EYE),
        ),
        (
            "fmf",
            fmf_bytes(
                "!FMF12FCER",
                &g,
                2,
                &u,
                &s,
                rows,
                cols,
                1,
                Some((2, 1, &[0.5, 1.0])),
            ),
        ),
        (
            "bdi",
            bdi_bytes(&g, 1, 2, &|x, y| x != y, &|a, s, c| val(a + s + c)),
        ),
    ]
}

#[test]
fn every_truncation_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in small_files() {
        let p = write(dir.path(), "t.btf", &bytes);
        UboBtf::open(&p).unwrap();
        for n in 0..bytes.len() {
            let p = write(dir.path(), "t.btf", &bytes[..n]);
            match UboBtf::open(&p) {
                Err(UboError::Truncated {
                    field, offset, len, ..
                }) => {
                    assert!(!field.is_empty());
                    assert_eq!(len, n as u64, "{name} at {n}");
                    assert!(offset <= n as u64);
                }
                Err(UboError::Invalid { field, .. }) if n < 10 => assert_eq!(field, "signature"),
                other => panic!("{name} truncated to {n} bytes: {other:?}"),
            }
        }
    }
}

#[test]
fn inflated_counts_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let g = Geometry::uniform(2, 2, 2, 2);
    let d = Dfmf::random(&g, 2, 3);
    let base = dfmf_bytes(&g, &rgb_meta(), &d, 0, 2, false, &[], [0.0; 3], EYE);
    let m = rgb_meta().len();
    let nv_at = 10 + m;
    // field offset, value, expected words in the message
    let xml_at = 10 + 4 + 4 + 240 + 16 + 4;
    let wh_at = nv_at + sampling(&g.views, &g.lights).len();
    let cases: Vec<(usize, u32, &str)> = vec![
        (nv_at, u32::MAX, "num_views"),
        (nv_at, 1 << 20, "view directions"),
        (nv_at + 12, u32::MAX, "view 0 num_lights"),
        (xml_at, u32::MAX, "meta xml"),
        (wh_at, u32::MAX, "width"),
        (wh_at + 4, 1 << 23, "num_rows"),
        (wh_at + 8, u32::MAX, "num_rotations"),
        (wh_at + 12, u32::MAX, "num_components"),
    ];
    for (at, v, words) in cases {
        let mut b = base.clone();
        b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        let p = write(dir.path(), "i.btf", &b);
        let e = UboBtf::open(&p).unwrap_err().to_string();
        assert!(e.contains(words), "{words}: {e}");
    }
    // a channel matrix whose shape fits neither orientation
    let mut b = base.clone();
    let ch0 = wh_at + 8 + 4 + 4 + 4 + 12 + 36;
    b[ch0 + 5..ch0 + 9].copy_from_slice(&(1u32 << 30).to_le_bytes());
    let p = write(dir.path(), "rows.btf", &b);
    let e = UboBtf::open(&p).unwrap_err().to_string();
    assert!(
        e.contains(&format!("channel 0 num_rows, num_cols at byte {}", ch0 + 5)),
        "{e}"
    );
}

// ----- the writers, against the same layouts -----

use fbtf_classic::ubo::{ColorTransform, UboMeta};
use fbtf_classic::ubo_write::{self, DfmfChannel, UboHeader};

fn header(g: &Geometry) -> UboHeader {
    UboHeader {
        meta: UboMeta {
            version: 4,
            measurement_setup: "setup".into(),
            image_sensor: "sensor".into(),
            light_source: "lamp".into(),
            ppmm: 10.5,
            rgb_scale_factor: [1.0, 2.0, 3.0],
            xml: "<xml/>".into(),
            ..UboMeta::default()
        },
        view_radians: g.views.clone(),
        light_radians: g.lights.clone(),
        width: g.w,
        height: g.h,
        rotations: Vec::new(),
    }
}

#[test]
fn dfmf_writer_is_btflibs_layout_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Geometry::uniform(2, 3, 4, 2);
    g.lights[1].pop();
    let d = Dfmf::random(&g, 2, 3);
    let rot = [[0.5; 9]];
    let mut h = header(&g);
    h.rotations = rot.to_vec();
    let ch: Vec<DfmfChannel> = (0..3)
        .map(|c| DfmfChannel {
            k: 2,
            s: vec![1.0; 2],
            u: d.u[c].clone(),
            sxv: d.sxv[c].clone(),
        })
        .collect();
    let mean = [0.25, 0.5, 0.75];
    let p = dir.path().join("w.btf");
    ubo_write::write_dfmf(
        &p,
        &h,
        ColorModel::YlogUdivYVdivY,
        &ColorTransform { mean, matrix: EYE },
        &ch,
    )
    .unwrap();
    let want = dfmf_bytes(&g, &rgb_meta(), &d, 11, 2, false, &rot, mean, EYE);
    assert_eq!(std::fs::read(&p).unwrap(), want);
    // and it reads back: no temporary file left beside it
    let b = UboBtf::open(&p).unwrap();
    assert_eq!(b.info.color_model, ColorModel::YlogUdivYVdivY);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    // a shape that does not fit is refused and leaves nothing
    let q = dir.path().join("bad.btf");
    let mut short = ch.clone();
    short[1].u.pop();
    assert!(
        ubo_write::write_dfmf(
            &q,
            &h,
            ColorModel::Rgb,
            &ColorTransform { mean, matrix: EYE },
            &short
        )
        .is_err()
    );
    assert!(!q.exists());
}

/// View `v`'s images `[l][j][i][c]` in texel order from `value(a, s, c)` (file texel `s`).
fn view_images(g: &Geometry, v: usize, value: &dyn Fn(usize, usize, usize) -> f32) -> Vec<f32> {
    let a0: usize = g.lights[..v].iter().map(Vec::len).sum();
    let mut out = Vec::new();
    for l in 0..g.lights[v].len() {
        for j in 0..g.h {
            for i in 0..g.w {
                let s = (g.h - 1 - j) * g.w + i;
                for c in 0..3 {
                    out.push(value(a0 + l, s, c));
                }
            }
        }
    }
    out
}

#[test]
fn bdi_writer_is_btflibs_layout_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Geometry::uniform(2, 3, 3, 9);
    g.lights[0].truncate(1);
    let value = |a: usize, s: usize, c: usize| val(a * 13 + s * 5 + c);
    let p = dir.path().join("w.btf");
    let mut asked = Vec::new();
    ubo_write::write_bdi(&p, &header(&g), &mut |v| {
        asked.push(v);
        Ok(view_images(&g, v, &value))
    })
    .unwrap();
    assert_eq!(asked, vec![0, 1]);
    let want = bdi_bytes(&g, 4, 2, &|_, _| true, &value);
    assert_eq!(std::fs::read(&p).unwrap(), want);
    let b = UboBtf::open(&p).unwrap();
    check_all(&b, &g, 3, 1e-6, &value);
}

#[test]
fn factorize_then_dfmf_round_trips_a_low_rank_btf() {
    let dir = tempfile::tempdir().unwrap();
    let g = Geometry::uniform(3, 4, 5, 4);
    // an exactly rank-2 BTF per channel
    let value = |a: usize, s: usize, c: usize| {
        let (x, y) = ((s % 5) as f32, (s / 5) as f32);
        (1.0 + 0.1 * a as f32) * (0.5 + 0.05 * x) + (0.2 * c as f32 + 0.01 * a as f32) * (0.1 * y)
    };
    let h = header(&g);
    let ch = ubo_write::factorize(&h, 2, &mut |v| Ok(view_images(&g, v, &value))).unwrap();
    let p = dir.path().join("f.btf");
    ubo_write::write_dfmf(
        &p,
        &h,
        ColorModel::Rgb,
        &ColorTransform {
            mean: [0.0; 3],
            matrix: EYE,
        },
        &ch,
    )
    .unwrap();
    let b = UboBtf::open(&p).unwrap();
    assert_eq!(b.info.components, vec![2, 2, 2]);
    // half-float factors: about 3 significant digits
    check_all(&b, &g, 3, 4e-3, &value);
}

#[test]
fn a_btf_is_a_classic_source() {
    use fbtf_classic::ubo_source::{BtfImport, scan_btf};
    let dir = tempfile::tempdir().unwrap();
    // views out of θ order in the file: the catalogue sorts them
    let mut g = Geometry::uniform(3, 4, 4, 2);
    g.views = vec![[rad(30.0), rad(90.0)], [0.0, 0.0], [rad(15.0), rad(0.0)]];
    let d = Dfmf::random(&g, 2, 3);
    let p = write(
        dir.path(),
        "cat.btf",
        &dfmf_bytes(&g, &rgb_meta(), &d, 0, 2, false, &[], [0.0; 3], EYE),
    );
    let cat = fbtf_classic::scan(&p, &Default::default()).unwrap();
    assert_eq!((cat.view_count(), cat.light_count()), (3, 4));
    assert_eq!(cat.format, fbtf_classic::Format::Exr);
    let thetas: Vec<f64> = cat.views.iter().map(|d| d.theta).collect();
    assert_eq!(thetas, vec![0.0, 15.0, 30.0]);
    let b = UboBtf::open(&p).unwrap();
    for (cv, fv) in [(0, 1), (1, 2), (2, 0)] {
        let imgs = cat.read_view(cv).unwrap();
        let want = b.read_view(fv).unwrap();
        // lights sorted θ then φ: the test's lights already are
        for (l, img) in imgs.iter().enumerate() {
            assert_eq!((img.width, img.height), (4, 2));
            assert_eq!(img.rgb, want[l * 24..(l + 1) * 24]);
            // one image alone: the same values as the view's
            assert_eq!(cat.read_image(cv, l).unwrap().rgb, img.rgb);
        }
    }
    // per-view light sets: refused naming the views, unless resampled
    let mut g2 = Geometry::uniform(2, 4, 2, 2);
    g2.lights[1] = g2.lights[1][..3].to_vec();
    let d2 = Dfmf::random(&g2, 1, 3);
    let p2 = write(
        dir.path(),
        "own.btf",
        &dfmf_bytes(&g2, &rgb_meta(), &d2, 0, 2, false, &[], [0.0; 3], EYE),
    );
    let e = fbtf_classic::scan(&p2, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("tv015 pv090") && e.contains("own light set") && e.contains("--resample-lights"),
        "{e}"
    );
    let cat = scan_btf(
        &p2,
        &BtfImport {
            resample_lights: true,
        },
    )
    .unwrap();
    assert_eq!(cat.light_count(), 4);
    assert_eq!(cat.ubo().unwrap().resampled_views(), vec![1]);
    let view = cat.read_view(1).unwrap();
    for (l, img) in view.iter().enumerate() {
        assert_eq!(cat.read_image(1, l).unwrap().rgb, img.rgb, "light {l}");
    }
    // spectral models are refused by name
    let p3 = write(
        dir.path(),
        "spec.btf",
        &dfmf_bytes(&g, &rgb_meta(), &d, 5, 2, false, &[], [0.0; 3], EYE),
    );
    let e = fbtf_classic::scan(&p3, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("SPECTRAL") && e.contains("code 5"), "{e}");
}

/// `--resample-lights`: each view's lights blended onto the largest set. Exact for values
/// linear in the projected light direction; the error on a Phong-like lobe is measured.
#[test]
fn resampled_light_sets_and_their_error() {
    use fbtf_classic::ubo_source::{BtfImport, scan_btf};
    let dir = tempfile::tempdir().unwrap();
    // the UBO dome's first four rings as the full set; the second view lacks every other light
    let rings = [
        (0.0f32, 1usize, 0.0f32),
        (11.0, 6, 15.0),
        (23.5, 12, 0.0),
        (30.0, 12, 15.0),
        (37.5, 12, 0.0),
        (45.0, 18, 0.0),
    ];
    let full: Vec<[f32; 2]> = rings
        .iter()
        .flat_map(|&(t, n, o)| (0..n).map(move |k| [rad(t), rad(o + 360.0 * k as f32 / n as f32)]))
        .collect();
    let sparse: Vec<[f32; 2]> = full
        .iter()
        .enumerate()
        .filter(|(i, a)| i % 2 == 0 || a[0] > rad(44.0))
        .map(|(_, a)| *a)
        .collect();
    let g = Geometry {
        views: vec![[0.0, 0.0], [rad(30.0), 0.0]],
        lights: vec![full.clone(), sparse.clone()],
        w: 1,
        h: 1,
    };
    let disc = |a: [f32; 2]| (a[0].sin() * a[1].cos(), a[0].sin() * a[1].sin());
    for (name, f) in [
        (
            "linear",
            Box::new(|a: [f32; 2]| {
                let (x, y) = disc(a);
                0.5 + 0.3 * x - 0.2 * y
            }) as Box<dyn Fn([f32; 2]) -> f32>,
        ),
        (
            "lobe",
            Box::new(|a: [f32; 2]| {
                let (x, y) = disc(a);
                (-((x - 0.2).powi(2) + y * y) / 0.08).exp()
            }),
        ),
    ] {
        let all: Vec<[f32; 2]> = g.lights.concat();
        let sxv = vec![vec![1.0f32]; 3];
        let u: Vec<Vec<f32>> = (0..3)
            .map(|_| all.iter().map(|&a| f(a)).collect())
            .collect();
        let d = Dfmf { k: 1, u, sxv };
        let p = write(
            dir.path(),
            "rs.btf",
            &dfmf_bytes(&g, &rgb_meta(), &d, 0, 4, false, &[], [0.0; 3], EYE),
        );
        let cat = scan_btf(
            &p,
            &BtfImport {
                resample_lights: true,
            },
        )
        .unwrap();
        let imgs = cat.read_view(1).unwrap();
        let mut sq = 0.0f64;
        let mut worst = 0.0f64;
        for (l, img) in imgs.iter().enumerate() {
            let dirn = cat.lights[l];
            let a = [
                (dirn.theta as f32).to_radians(),
                (dirn.phi as f32).to_radians(),
            ];
            let e = f64::from((img.rgb[0] - f(a)).abs());
            sq += e * e;
            worst = worst.max(e);
        }
        let rms = (sq / imgs.len() as f64).sqrt();
        eprintln!(
            "resample-lights {name}: rms {rms:.2e}, worst {worst:.2e} over {} lights",
            imgs.len()
        );
        if name == "linear" {
            assert!(worst < 1e-5, "{worst}");
        } else {
            // measured: rms 5.9e-2, worst 0.37 of a peak of 1 (a lobe of width 0.2 in the disc)
            assert!(rms < 0.08 && worst < 0.5, "{rms} {worst}");
        }
    }
}
