//! End-to-end tests of `fbtf convert` and `fbtf export`: import layouts and error reports, the
//! convert → export round trip on flat and bumpy relief, zips, HDR with ATRIUM's header,
//! manifests, masks and push-pull, validation of the output.
//!
//! Inputs are written at test time: small classic BTFs rendered from a known flat-space texture
//! through the true VDIM of a known heightfield, so the parallax is known.

use std::path::Path;

use fbtf_classic::image_io::{self, Format, Image};
use fbtf_meso::{
    Direction as MDir, DirectionVec, Heightfield, HeightfieldTracer, Sine, VdimOptions, vdim_map,
};

mod common;
use common::{fbtf, s, text};

const VIEWS: [(f64, f64); 5] = [
    (0.0, 0.0),
    (30.0, 0.0),
    (30.0, 120.0),
    (60.0, 90.0),
    (60.0, 270.0),
];
const LIGHTS: [(f64, f64); 4] = [(0.0, 0.0), (45.0, 0.0), (45.0, 180.0), (45.0, 270.0)];

/// A smooth periodic flat-space texture for light `l`, linear RGB in (0.05, 0.8).
fn texture(u: f64, v: f64, l: usize) -> [f32; 3] {
    let t = std::f64::consts::TAU;
    let base = 0.4 + 0.25 * (t * u).sin() * (t * v).cos();
    let k = 1.0 - 0.2 * l as f64;
    [
        (base * k) as f32,
        ((0.35 + 0.2 * (t * (u + v)).cos()) * k) as f32,
        ((0.3 + 0.15 * (t * 2.0 * v).sin()) * k) as f32,
    ]
}

fn bumpy(n: usize) -> Heightfield {
    Heightfield::sines(
        n,
        n,
        0.03,
        &[
            Sine {
                kx: 1,
                ky: 1,
                amplitude: 0.015,
                phase: 0.3,
            },
            Sine {
                kx: 2,
                ky: 0,
                amplitude: 0.01,
                phase: 1.0,
            },
        ],
    )
}

/// Classic images `(view, light, image)` of the texture seen through the heightfield's VDIM.
fn render(n: usize, hf: &Heightfield) -> Vec<(usize, usize, Image)> {
    let tracer = HeightfieldTracer::new(hf.clone());
    let opts = VdimOptions::new(n, n);
    let mut out = Vec::new();
    for (v, &(t, p)) in VIEWS.iter().enumerate() {
        let map = vdim_map(&tracer, MDir::new(t, p), &opts).0;
        for l in 0..LIGHTS.len() {
            let rgb = map.iter().flat_map(|q| texture(q.x, q.y, l)).collect();
            out.push((
                v,
                l,
                Image {
                    width: n,
                    height: n,
                    rgb,
                },
            ));
        }
    }
    out
}

/// Lambertian images of a grey albedo on the heightfield (for the photometric estimate).
fn render_lambert(n: usize, hf: &Heightfield) -> Vec<(usize, usize, Image)> {
    let tracer = HeightfieldTracer::new(hf.clone());
    let opts = VdimOptions::new(n, n);
    let mut out = Vec::new();
    for (v, &(t, p)) in VIEWS.iter().enumerate() {
        let map = vdim_map(&tracer, MDir::new(t, p), &opts).0;
        for (l, &(lt, lp)) in LIGHTS.iter().enumerate() {
            let ld = MDir::new(lt, lp).to_dvec3();
            let rgb = map
                .iter()
                .flat_map(|q| {
                    let c = (0.7 * hf.normal_at(q.x, q.y).dot(ld).max(0.0)) as f32;
                    [c, c, c]
                })
                .collect();
            out.push((
                v,
                l,
                Image {
                    width: n,
                    height: n,
                    rgb,
                },
            ));
        }
    }
    out
}

/// Writes images with names from `name(view, light)`.
fn write_btf(
    dir: &Path,
    imgs: &[(usize, usize, Image)],
    fmt: Format,
    mut name: impl FnMut((f64, f64), (f64, f64)) -> String,
) {
    for (v, l, img) in imgs {
        let p = dir.join(name(VIEWS[*v], LIGHTS[*l]));
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, image_io::encode(fmt, img).unwrap()).unwrap();
    }
}

fn utia(v: (f64, f64), l: (f64, f64)) -> String {
    format!(
        "tv{:03}_pv{:03}/tl{:03}_pl{:03}_tv{:03}_pv{:03}.png",
        v.0 as u32, v.1 as u32, l.0 as u32, l.1 as u32, v.0 as u32, v.1 as u32
    )
}

fn ubo(v: (f64, f64), l: (f64, f64)) -> String {
    format!("{}.png", fbtf_classic::ubo_name(l.into(), v.into()))
}

fn decode(path: &Path) -> Image {
    image_io::decode(&std::fs::read(path).unwrap()).unwrap().1
}

/// Mean and max absolute difference in 8-bit sRGB codes.
fn diff8(a: &Image, b: &Image) -> (f64, f64) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut sum = 0.0;
    let mut max = 0f64;
    for (x, y) in a.rgb.iter().zip(&b.rgb) {
        let d = (f64::from(fbtf::colour::linear_f32_to_srgb8(*x))
            - f64::from(fbtf::colour::linear_f32_to_srgb8(*y)))
        .abs();
        sum += d;
        max = max.max(d);
    }
    (sum / a.rgb.len() as f64, max)
}

fn validate(file: &Path) {
    let o = fbtf(&["validate", s(file)]);
    assert!(o.status.success(), "validate: {}", text(&o));
}

fn reflectance(file: &Path) -> Vec<u8> {
    let r = fbtf::Reader::open(file).unwrap();
    r.read_array(r.array("reflectance", 0).unwrap()).unwrap()
}

#[test]
fn flat_relief_round_trips_exactly_and_zip_equals_folder() {
    let n = 16;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let imgs = render(n, &Heightfield::flat(n, n, 0.0));
    write_btf(&src, &imgs, Format::Png, utia);
    std::fs::write(src.join("README.txt"), "not an image").unwrap();
    let out = dir.path().join("flat.fbtf");
    let o = fbtf(&["convert", s(&src), "-o", s(&out), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let per_view = summary["convert"]["per_view"].as_array().unwrap();
    assert_eq!(per_view.len(), VIEWS.len());
    for v in per_view {
        assert_eq!(
            v["masked_fraction"], 0.0,
            "flat relief: every sample defined: {v}"
        );
    }
    assert!(summary["convert"]["times"]["scatter_s"].is_number());
    validate(&out);
    let r = fbtf::Reader::open(&out).unwrap();
    assert_eq!(
        r.meta().views.len(),
        VIEWS.len(),
        "views come from the names"
    );
    assert_eq!(r.meta().lights.len(), LIGHTS.len());
    for v in 0..VIEWS.len() as u64 {
        assert!(r.read_mask(v, 0).unwrap().iter().all(|&b| b == 1));
    }

    // Export: the same images, exactly.
    let back = dir.path().join("back");
    let o = fbtf(&["export", s(&out), "-o", s(&back)]);
    assert!(o.status.success(), "{}", text(&o));
    for (v, l, img) in &imgs {
        let got = decode(&back.join(ubo(VIEWS[*v], LIGHTS[*l])));
        assert_eq!(diff8(img, &got).1, 0.0, "view {v} light {l}");
    }

    // The exported zip (UBO2003 names) converts to the same Flat-BTF as the folder.
    let zip = dir.path().join("again.zip");
    let o = fbtf(&["export", s(&out), "-o", s(&zip)]);
    assert!(o.status.success(), "{}", text(&o));
    let out2 = dir.path().join("from-zip.fbtf");
    let o = fbtf(&["convert", s(&zip), "-o", s(&out2)]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(reflectance(&out), reflectance(&out2));

    // --flat dumps the slices and one all-white mask per view, named by its angles.
    let flat = dir.path().join("flatdump");
    let o = fbtf(&[
        "export",
        s(&out),
        "-o",
        s(&flat),
        "--flat",
        "--view",
        "30,120",
        "--light",
        "0",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let m = image::open(flat.join("masks/tv030 pv120.png"))
        .unwrap()
        .into_luma8();
    assert!(m.pixels().all(|p| p.0[0] == 255));
    assert!(flat.join("tl000 pl000 tv030 pv120.png").exists());
    assert_eq!(
        std::fs::read_dir(&flat).unwrap().count(),
        2,
        "one slice and masks/"
    );
}

#[test]
fn bumpy_relief_round_trips_approximately_and_recovers_the_texture() {
    let n = 32;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let hf = bumpy(n);
    let imgs = render(n, &hf);
    // UBO2003 per-view folders with counters.
    let mut k = 0;
    write_btf(&src, &imgs, Format::Png, |v, l| {
        k += 1;
        format!(
            "MANYFILES/tv{:03}_pv{:03}/{:05} {}",
            v.0 as u32,
            v.1 as u32,
            k,
            ubo(v, l)
        )
    });
    // The height map as 16-bit PNG, top row first, its maximum at the true maximum height.
    let (lo, hi) = hf.min_max();
    assert!(lo >= 0.0);
    let top: Vec<u16> = (0..n)
        .rev()
        .flat_map(|j| (0..n).map(move |i| (j, i)))
        .map(|(j, i)| (hf.heights()[j * n + i] / hi * 65535.0).round() as u16)
        .collect();
    let hpath = dir.path().join("height.png");
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(n as u32, n as u32, top)
        .unwrap()
        .save(&hpath)
        .unwrap();
    let out = dir.path().join("bumpy.fbtf");
    let scale = format!("{hi}");
    let o = fbtf(&[
        "convert",
        s(&src),
        "-o",
        s(&out),
        "--height",
        s(&hpath),
        "--height-scale",
        &scale,
        "--levels",
        "2",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    validate(&out);
    let r = fbtf::Reader::open(&out).unwrap();
    assert!(r.array("reflectance", 2).is_some() && r.array("mask", 2).is_some());
    // Flat samples where defined are the texture at the flat texel centres. The scatter blurs by
    // less than a texel; measured max 2 codes at 32×32, asserted ≤ 4.
    let mut worst = 0f64;
    for v in 0..VIEWS.len() {
        let mask = r.read_mask(v as u64, 0).unwrap();
        for l in 0..LIGHTS.len() {
            let img = r.read_image(v as u64, l as u64, 0).unwrap();
            for b in 0..n {
                for a in 0..n {
                    if mask[b * n + a] == 0 {
                        continue;
                    }
                    let t = texture((a as f64 + 0.5) / n as f64, (b as f64 + 0.5) / n as f64, l);
                    for c in 0..3 {
                        let d = (f64::from(img[(b * n + a) * 3 + c])
                            - f64::from(fbtf::colour::linear_f32_to_srgb8(t[c])))
                        .abs();
                        worst = worst.max(d);
                    }
                }
            }
        }
    }
    eprintln!("bumpy: flat samples vs texture, max {worst} codes");
    assert!(
        worst <= 4.0,
        "flat samples differ from the texture by {worst} codes"
    );
    // Parallax was removed: the grazing views have non-zero offsets.
    let off = r.read_vdim_offset(3, 0).unwrap();
    assert!(off.iter().any(|d| d.abs() > 0.5 / n as f32));

    let back = dir.path().join("back");
    let o = fbtf(&["export", s(&out), "-o", s(&back)]);
    assert!(o.status.success(), "{}", text(&o));
    let (mut mean_all, mut max_all) = (0.0, 0f64);
    for (v, l, img) in &imgs {
        let got = decode(&back.join(ubo(VIEWS[*v], LIGHTS[*l])));
        let (mean, max) = diff8(img, &got);
        mean_all += mean / imgs.len() as f64;
        max_all = max_all.max(max);
    }
    // Measured: mean 0.22, max 2 codes (bilinear lookup of a slightly blurred texture);
    // asserted mean < 0.5, max ≤ 4.
    eprintln!("bumpy: round trip mean {mean_all:.3}, max {max_all} codes");
    assert!(
        mean_all < 0.5 && max_all <= 4.0,
        "round trip error mean {mean_all}, max {max_all}"
    );
}

#[test]
fn import_problems_are_reported_together_by_file_name() {
    let n = 8;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let imgs = render(n, &Heightfield::flat(n, n, 0.0));
    write_btf(&src, &imgs, Format::Png, ubo);
    // Missing pair, duplicate (other layout, same angles), mixed size, unreadable, non-image.
    std::fs::remove_file(src.join(ubo(VIEWS[1], LIGHTS[2]))).unwrap();
    let dup = src.join("tv060_pv090/tl045_pl000_tv060_pv090.png");
    std::fs::create_dir_all(dup.parent().unwrap()).unwrap();
    std::fs::copy(src.join(ubo(VIEWS[3], LIGHTS[1])), &dup).unwrap();
    let small = Image {
        width: 4,
        height: 4,
        rgb: vec![0.5; 48],
    };
    std::fs::write(
        src.join(ubo(VIEWS[2], LIGHTS[0])),
        image_io::encode(Format::Png, &small).unwrap(),
    )
    .unwrap();
    std::fs::write(
        src.join(ubo(VIEWS[4], LIGHTS[0])),
        b"\x89PNG\r\n\x1a\ngarbage",
    )
    .unwrap();
    std::fs::write(src.join("tl000 pl000 tv000 pv000.txt"), b"hello").unwrap();
    std::fs::write(
        src.join("preview.png"),
        image_io::encode(Format::Png, &small).unwrap(),
    )
    .unwrap();
    let out = dir.path().join("x.fbtf");
    let o = fbtf(&["convert", s(&src), "-o", s(&out)]);
    assert!(!o.status.success());
    let t = text(&o);
    for needle in [
        "tl045 pl180 tv030 pv000.png: missing",
        "tv060_pv090/tl045_pl000_tv060_pv090.png: duplicate of tl045 pl000 tv060 pv090.png",
        "tl000 pl000 tv030 pv120.png: image is 4×4, the others are 8×8",
        "tl000 pl000 tv060 pv270.png: unreadable",
        "tl000 pl000 tv000 pv000.txt: named by angles but not an image",
        "preview.png: image whose name does not give the four angles",
    ] {
        assert!(t.contains(needle), "{needle:?} not in:\n{t}");
    }
    assert!(!out.exists(), "nothing written");
}

#[test]
fn allow_missing_fills_from_the_nearest_light_and_records_it() {
    let n = 8;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let imgs = render(n, &Heightfield::flat(n, n, 0.0));
    write_btf(&src, &imgs, Format::Png, ubo);
    std::fs::remove_file(src.join(ubo(VIEWS[1], LIGHTS[2]))).unwrap();
    let out = dir.path().join("x.fbtf");
    let o = fbtf(&["convert", s(&src), "-o", s(&out), "--allow-missing"]);
    assert!(o.status.success(), "{}", text(&o));
    let r = fbtf::Reader::open(&out).unwrap();
    let filled = &r.meta().provenance.extra["convert"]["filled_from_nearest_light"];
    assert_eq!(filled.as_array().unwrap().len(), 1, "{filled}");
    assert_eq!(filled[0]["light"], serde_json::json!([45.0, 180.0]));
    assert_eq!(
        r.read_image(1, 2, 0).unwrap(),
        r.read_image(1, filled_light(filled), 0).unwrap()
    );
}

fn filled_light(f: &serde_json::Value) -> u64 {
    let from = f[0]["from_light"].as_array().unwrap();
    let d = (from[0].as_f64().unwrap(), from[1].as_f64().unwrap());
    LIGHTS.iter().position(|l| *l == d).unwrap() as u64
}

#[test]
fn hdr_with_atrium_header_through_a_manifest() {
    let n = 12;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("hdr");
    std::fs::create_dir_all(&src).unwrap();
    let imgs = render(n, &Heightfield::flat(n, n, 0.0));
    let mut csv = String::from("path,theta_l,phi_l,theta_v,phi_v\n");
    for (k, (v, l, img)) in imgs.iter().enumerate() {
        // ATRIUM writes "+X W -Y H" and stores the bottom row first.
        let std_hdr = image_io::encode(Format::Hdr, img).unwrap();
        let text_end = std_hdr.windows(2).position(|w| w == b"\n-").unwrap() + 1;
        let data = text_end
            + std_hdr[text_end..]
                .iter()
                .position(|&b| b == b'\n')
                .unwrap()
            + 1;
        let mut atrium = std_hdr[..text_end].to_vec();
        atrium.extend_from_slice(format!("+X {n} -Y {n}\n").as_bytes());
        // Rows bottom first: re-encode the flipped image and take its pixel data.
        let flipped = Image {
            width: n,
            height: n,
            rgb: image_io::flip_rows(&img.rgb, n * 3, n),
        };
        let fl = image_io::encode(Format::Hdr, &flipped).unwrap();
        atrium.extend_from_slice(&fl[data..]);
        let name = format!("img{k:03}.hdr");
        std::fs::write(src.join(&name), atrium).unwrap();
        let (vt, vp) = VIEWS[*v];
        let (lt, lp) = LIGHTS[*l];
        csv.push_str(&format!("{name},{lt},{lp},{vt},{vp}\n"));
    }
    let manifest = src.join("images.csv");
    std::fs::write(&manifest, csv).unwrap();
    let out = dir.path().join("hdr.fbtf");
    let o = fbtf(&["convert", s(&manifest), "-o", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    validate(&out);
    let r = fbtf::Reader::open(&out).unwrap();
    assert_eq!(
        r.meta().samples.encoding,
        fbtf::SampleEncoding::F16Linear,
        "HDR sources default to f16"
    );
    let back = dir.path().join("back");
    let o = fbtf(&["export", s(&out), "-o", s(&back)]);
    assert!(o.status.success(), "{}", text(&o));
    for (v, l, img) in &imgs {
        let name = format!(
            "{}.hdr",
            fbtf_classic::ubo_name(LIGHTS[*l].into(), VIEWS[*v].into())
        );
        let got = decode(&back.join(name));
        for (pa, pb) in img.rgb.chunks(3).zip(got.rgb.chunks(3)) {
            // RGBE keeps 8 bits relative to the pixel's largest channel, twice (import and
            // export), plus f16 in between.
            let m = pa.iter().copied().fold(0f32, f32::max);
            for (a, b) in pa.iter().zip(pb) {
                assert!((a - b).abs() <= m / 64.0 + 1e-4, "{a} vs {b}");
            }
        }
    }
}

#[test]
fn estimated_heights_and_help() {
    let n = 32;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let hf = Heightfield::sines(
        n,
        n,
        0.03,
        &[Sine {
            kx: 1,
            ky: 1,
            amplitude: 0.02,
            phase: 0.3,
        }],
    );
    write_btf(&src, &render_lambert(n, &hf), Format::Png, ubo);
    let truth = hf.heights();
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let corr = |a: &[f64], b: &[f64]| {
        let (ma, mb) = (mean(a), mean(b));
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    };
    for method in ["ao", "photometric"] {
        let out = dir.path().join(format!("{method}.fbtf"));
        let o = fbtf(&[
            "convert",
            s(&src),
            "-o",
            s(&out),
            "--estimate-height",
            method,
            "--height-scale",
            "0.04",
        ]);
        assert!(o.status.success(), "{method}: {}", text(&o));
        let r = fbtf::Reader::open(&out).unwrap();
        let h = fbtf::to_f32(
            fbtf::DType::F32,
            &r.read_array(r.array("meso_height", 0).unwrap()).unwrap(),
        );
        let max = h.iter().copied().fold(0f32, f32::max);
        assert!(
            (max - 0.04).abs() < 1e-6,
            "{method}: highest point at the given scale, got {max}"
        );
        validate(&out);
        if method == "photometric" {
            // Matte relief lit from four directions: the integrated normals give the shape back.
            let h: Vec<f64> = h.iter().map(|&x| f64::from(x)).collect();
            let c = corr(&h, truth);
            assert!(
                c > 0.95,
                "photometric estimate correlates {c} with the true heights"
            );
        }
    }
    let o = fbtf(&["convert", "--help"]);
    assert!(text(&o).contains("Examples:") && text(&o).contains("--estimate-height"));
    let o = fbtf(&["export", "--help"]);
    assert!(text(&o).contains("--flat"));
}

#[test]
fn push_pull_fills_masked_samples_in_range() {
    // A tall narrow ridge hides flat texels from grazing views; they are masked and filled.
    let n = 32;
    let hf = Heightfield::from_fn(
        n,
        n,
        |x, _| if (0.45..0.55).contains(&x) { 0.15 } else { 0.0 },
    );
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    write_btf(&src, &render(n, &hf), Format::Png, ubo);
    let hmap = dir.path().join("h.png");
    let top: Vec<u8> = hf
        .heights()
        .iter()
        .map(|h| if *h > 0.0 { 255 } else { 0 })
        .collect();
    image::GrayImage::from_raw(n as u32, n as u32, top)
        .unwrap()
        .save(&hmap)
        .unwrap();
    // converts with the ridge's height map and `extra`; the masked fraction per view
    let convert = |out: &Path, extra: &[&str]| -> Vec<f64> {
        let mut args = vec![
            "convert",
            s(&src),
            "-o",
            s(out),
            "--height",
            s(&hmap),
            "--height-scale",
            "0.15",
            "--json",
        ];
        args.extend_from_slice(extra);
        let o = fbtf(&args);
        assert!(o.status.success(), "{}", text(&o));
        let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        summary["convert"]["per_view"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["masked_fraction"].as_f64().unwrap())
            .collect()
    };
    let out = dir.path().join("ridge.fbtf");
    let masked = convert(&out, &[]);
    assert_eq!(masked[0], 0.0, "zenith sees everything");
    assert!(
        masked[1] > 0.02,
        "θ = 30° towards +x hides texels behind the ridge: {masked:?}"
    );
    let r = fbtf::Reader::open(&out).unwrap();
    let mask = r.read_mask(1, 0).unwrap();
    let img = r.read_image(1, 0, 0).unwrap();
    for (t, &m) in mask.iter().enumerate() {
        if m == 0 {
            // Filled from neighbours: inside the texture's range, not left at 0.
            for c in 0..3 {
                assert!(
                    img[t * 3 + c] > 20,
                    "texel {t} channel {c}: {}",
                    img[t * 3 + c]
                );
            }
        }
    }
    validate(&out);
    // A heightfield's defaults, recorded; a pixel count given on the command line wins, and
    // masks the texels of the ridge's walls that the views see edge-on.
    let rs = &r.meta().provenance.extra["convert"]["resampling"];
    assert_eq!(
        (&rs["folds"], &rs["refine"], &rs["min_pixels"]),
        (&false.into(), &1.into(), &0.0.into()),
        "{rs}"
    );
    let strict = dir.path().join("strict.fbtf");
    let masked_strict: f64 = convert(&strict, &["--min-pixels", "0.9", "--refine", "0"])
        .iter()
        .sum();
    assert!(
        masked_strict > masked.iter().sum::<f64>(),
        "{masked_strict} vs {masked:?}"
    );
    let r = fbtf::Reader::open(&strict).unwrap();
    let rs = &r.meta().provenance.extra["convert"]["resampling"];
    assert_eq!(
        (&rs["refine"], &rs["min_pixels"]),
        (&0.into(), &0.9.into()),
        "{rs}"
    );
    for bad in ["-1", "17", "many"] {
        let arg = format!("--min-pixels={bad}");
        let o = fbtf(&["convert", s(&src), "-o", s(&strict), &arg]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", text(&o));
        assert!(text(&o).contains("--min-pixels"), "{bad}: {}", text(&o));
    }
}

#[test]
fn reference_plane_at_the_top_removes_the_parallax_of_a_raised_plane() {
    // A flat relief at height 0.05 photographed with the images registered to its own surface:
    // no parallax in the images. With --reference-plane 0.05 the VDIM has none either and the
    // round trip is exact; with the default plane (the base) every view is shifted.
    let n = 16;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let imgs = render(n, &Heightfield::flat(n, n, 0.0));
    write_btf(&src, &imgs, Format::Png, ubo);
    let height = dir.path().join("h.png");
    image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(
        n as u32,
        n as u32,
        image::Luma([65535u16]),
    )
    .save(&height)
    .unwrap();
    for (plane, exact) in [("0.05", true), ("0", false)] {
        let out = dir.path().join(format!("p{plane}.fbtf"));
        let o = fbtf(&[
            "convert",
            s(&src),
            "-o",
            s(&out),
            "--height",
            s(&height),
            "--height-scale",
            "0.05",
            "--reference-plane",
            plane,
        ]);
        assert!(o.status.success(), "{}", text(&o));
        validate(&out);
        let r = fbtf::Reader::open(&out).unwrap();
        let grazing = r.read_vdim_offset(VIEWS.len() as u64 - 1, 0).unwrap();
        let max = grazing.iter().fold(0f32, |m, d| m.max(d.abs()));
        if exact {
            assert!(max < 1e-6, "plane at the surface: offsets {max}");
            assert_eq!(
                r.meta()
                    .mesostructure
                    .as_ref()
                    .and_then(|m| m.reference_plane),
                Some(0.05)
            );
            let back = dir.path().join("back");
            let o = fbtf(&["export", s(&out), "-o", s(&back)]);
            assert!(o.status.success(), "{}", text(&o));
            for (v, l, img) in &imgs {
                let got = decode(&back.join(ubo(VIEWS[*v], LIGHTS[*l])));
                assert_eq!(diff8(img, &got).1, 0.0, "view {v} light {l}");
            }
        } else {
            assert!(
                max > 0.01,
                "plane at the base: offsets {max} should show the 0.05 height"
            );
        }
    }
}

/// CIE L*a*b* (D65 white) of a linear sRGB colour.
fn lab(rgb: &[f32]) -> [f64; 3] {
    let [r, g, b] = [0, 1, 2].map(|k| f64::from(rgb[k]).clamp(0.0, 1.0));
    let x = 0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b;
    let y = 0.212_672_9 * r + 0.715_152_2 * g + 0.072_175_0 * b;
    let z = 0.019_333_9 * r + 0.119_192_0 * g + 0.950_304_1 * b;
    let f = |t: f64| {
        if t > (6.0f64 / 29.0).powi(3) {
            t.cbrt()
        } else {
            t / (3.0 * (6.0f64 / 29.0).powi(2)) + 4.0 / 29.0
        }
    };
    let (fx, fy, fz) = (f(x / 0.950_47), f(y), f(z / 1.088_83));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// Mean and max CIE76 ΔE between the images of two folders with the same names (every file of
/// `a`), and the mean per view elevation θv.
fn delta_e(a: &Path, b: &Path) -> (f64, f64, Vec<(u32, f64)>) {
    let (mut sum, mut max, mut n) = (0.0, 0f64, 0usize);
    let mut per_theta = std::collections::BTreeMap::<u32, (f64, usize)>::new();
    for entry in std::fs::read_dir(a).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        let (x, y) = (decode(&a.join(&name)), decode(&b.join(&name)));
        assert_eq!((x.width, x.height), (y.width, y.height), "{name}");
        let theta: u32 = name.split(" tv").nth(1).unwrap()[..3].parse().unwrap();
        let t = per_theta.entry(theta).or_default();
        for (p, q) in x.rgb.chunks(3).zip(y.rgb.chunks(3)) {
            let (p, q) = (lab(p), lab(q));
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            sum += d;
            max = max.max(d);
            n += 1;
            t.0 += d;
            t.1 += 1;
        }
    }
    assert!(n > 0);
    let per = per_theta
        .into_iter()
        .map(|(k, (s, c))| (k, s / c as f64))
        .collect();
    (sum / n as f64, max, per)
}

#[test]
fn synth_classic_with_its_exr_height_map_converts_close_to_the_ground_truth() {
    // `fbtf synth` writes the classic images, the ground-truth Flat-BTF and its height map as a
    // one-channel (Y) float EXR in tile widths, so no --height-scale is needed.
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t");
    let o = fbtf(&["synth", "tricot", "-o", s(&t), "--size", "32"]);
    assert!(o.status.success(), "{}", text(&o));
    let conv = dir.path().join("converted.fbtf");
    let o = fbtf(&[
        "convert",
        s(&t.join("classic")),
        "--height",
        s(&t.join("height.exr")),
        "-o",
        s(&conv),
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    validate(&conv);
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let masked: f64 = summary["convert"]["per_view"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["masked_fraction"].as_f64().unwrap())
        .sum();
    // The 16-bit PNG with its scale gives nearly the same relief.
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(t.join("height.json")).unwrap()).unwrap();
    let scale = json["png_scale"].as_f64().unwrap().to_string();
    let conv_png = dir.path().join("converted-png.fbtf");
    let o = fbtf(&[
        "convert",
        s(&t.join("classic")),
        "--height",
        s(&t.join("height.png")),
        "--height-scale",
        &scale,
        "-o",
        s(&conv_png),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (a, b) = (
        fbtf::Reader::open(&conv).unwrap(),
        fbtf::Reader::open(&conv_png).unwrap(),
    );
    let grazing = a
        .meta()
        .views
        .directions
        .iter()
        .position(|d| d.theta == 75.0)
        .unwrap() as u64;
    let (oa, ob) = (
        a.read_vdim_offset(grazing, 0).unwrap(),
        b.read_vdim_offset(grazing, 0).unwrap(),
    );
    let worst = oa
        .iter()
        .zip(&ob)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 0.05,
        "EXR and PNG VDIM offsets differ by {worst} texels"
    );

    // The flat spaces differ (synth parameterizes by mean values, convert by identity), so the
    // comparison is on the classic images: rebuilt from the converted file vs synth's renders,
    // and, as the floor of what eq. 5.1 can give, rebuilt from the ground truth vs the renders.
    let back = dir.path().join("back");
    let o = fbtf(&["export", s(&conv), "-o", s(&back), "--format", "png"]);
    assert!(o.status.success(), "{}", text(&o));
    let truth_back = dir.path().join("truth-back");
    let o = fbtf(&[
        "export",
        s(&t.join("tricot.fbtf")),
        "-o",
        s(&truth_back),
        "--format",
        "png",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let (mean, max, per) = delta_e(&t.join("classic"), &back);
    let (tmean, tmax, tper) = delta_e(&t.join("classic"), &truth_back);
    eprintln!(
        "masked fraction sum {masked:.4}; converted: mean ΔE {mean:.3}, max {max:.2}, per θv {per:.3?}; \
         ground truth: mean {tmean:.3}, max {tmax:.2}, per θv {tper:.3?}"
    );
    // Measured (32×32 tricot, 81×81, 8-bit PNG): converted mean ΔE 4.94, max 55.0, per θv
    // 0.00 (0°), 5.36, 5.61, 5.28, 4.98, 4.41 (75°); rebuilt ground truth mean 5.17, max 70.4,
    // 3.08 at 0°. Thresholds:
    // * zenith view: the VDIM is the identity there, so only 8-bit rounding remains (< 0.5);
    // * mean < 7: within the thesis's 2.9–10.2 reconstruction errors, about 40% above the
    //   measurement, and no more than 1.25× what the ground-truth file itself reconstructs to
    //   (measured 0.95×), so a conversion that loses the relief fails it;
    // * every θv's mean < 8 (measured ≤ 5.6);
    // * max < 75: single texels at shadow and occlusion edges dominate it on a 32-texel tile;
    //   the ground truth's own rebuild reaches 70, so a tighter bound would ask more of the
    //   conversion than eq. 5.1 gives the true file.
    assert!(per[0].0 == 0 && per[0].1 < 0.5, "zenith view: {per:?}");
    assert!(mean < 7.0, "mean ΔE {mean}");
    assert!(
        mean < 1.25 * tmean,
        "mean ΔE {mean} vs ground truth's {tmean}"
    );
    assert!(per.iter().all(|&(_, m)| m < 8.0), "per θv: {per:?}");
    assert!(max < 75.0, "max ΔE {max}");
}

/// CIE76 ΔE between two u8-sRGB Flat-BTFs of the same shape over the samples both define
/// (masks).
struct FlatDiff {
    mean: f64,
    max: f64,
    median: f64,
    /// Mean per view elevation θv (whole degrees).
    per_theta: Vec<(u32, f64)>,
    /// Fraction of all samples compared.
    compared: f64,
}

fn flat_delta_e(a: &Path, b: &Path) -> FlatDiff {
    let (ra, rb) = (
        fbtf::Reader::open(a).unwrap(),
        fbtf::Reader::open(b).unwrap(),
    );
    let (ma, mb) = (ra.meta(), rb.meta());
    assert_eq!(ma.views, mb.views);
    assert_eq!(ma.lights, mb.lights);
    assert_eq!(ma.flat, mb.flat);
    let t = *fbtf::colour::srgb8_table();
    let to_lab = |px: &[u8]| lab(&[0, 1, 2].map(|k| t[usize::from(px[k])]));
    let (mut all, mut total) = (Vec::new(), 0usize);
    let mut per_theta = std::collections::BTreeMap::<u32, (f64, usize)>::new();
    for (v, dir) in ma.views.directions.iter().enumerate() {
        let v = v as u64;
        let both: Vec<bool> = ra
            .read_mask(v, 0)
            .unwrap()
            .iter()
            .zip(rb.read_mask(v, 0).unwrap())
            .map(|(&x, y)| x == 1 && y == 1)
            .collect();
        let th = per_theta.entry(dir.theta.round() as u32).or_default();
        for l in 0..ma.lights.len() as u64 {
            let (x, y) = (
                ra.read_image(v, l, 0).unwrap(),
                rb.read_image(v, l, 0).unwrap(),
            );
            for ((p, q), &ok) in x.chunks(3).zip(y.chunks(3)).zip(&both) {
                total += 1;
                if !ok {
                    continue;
                }
                let (p, q) = (to_lab(p), to_lab(q));
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                all.push(d);
                th.0 += d;
                th.1 += 1;
            }
        }
    }
    assert!(!all.is_empty());
    let n = all.len();
    let mean = all.iter().sum::<f64>() / n as f64;
    let max = all.iter().copied().fold(0.0, f64::max);
    all.sort_by(f64::total_cmp);
    FlatDiff {
        mean,
        max,
        median: all[n / 2],
        per_theta: per_theta
            .into_iter()
            .map(|(k, (s, c))| (k, s / c.max(1) as f64))
            .collect(),
        compared: n as f64 / total as f64,
    }
}

/// Synthesizes `material` at `size`, converts its classic images through the tile mesh synth
/// wrote (the ground truth's own flat coordinates) and compares the two Flat-BTFs.
fn synth_convert_flat(dir: &Path, material: &str, size: usize) -> FlatDiff {
    let t = dir.join(format!("{material}-{size}"));
    let o = fbtf(&["synth", material, "-o", s(&t), "--size", &size.to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    let conv = dir.join(format!("{material}-{size}-converted.fbtf"));
    let o = fbtf(&[
        "convert",
        s(&t.join("classic")),
        "--mesh",
        s(&t.join(format!("{material}.obj"))),
        "-o",
        s(&conv),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    validate(&conv);
    // the converted file carries the mesh and its flat coordinates
    let r = fbtf::Reader::open(&conv).unwrap();
    for layer in ["meso_vertices", "meso_uv", "meso_triangles"] {
        assert!(r.array(layer, 0).is_some(), "{material}: no {layer}");
    }
    // only isba's mesh folds over itself, which chooses its resampling defaults (docs/masks.md)
    let rs = &r.meta().provenance.extra["convert"]["resampling"];
    let folds = material == "isba";
    assert_eq!(rs["folds"], folds, "{material}: {rs}");
    assert_eq!(rs["refine"], if folds { 0 } else { 1 }, "{material}: {rs}");
    assert_eq!(
        rs["min_pixels"],
        if folds { 0.4 } else { 0.0 },
        "{material}: {rs}"
    );
    let d = flat_delta_e(&t.join(format!("{material}.fbtf")), &conv);
    eprintln!(
        "{material} {size}x{size}: flat space, {:.1}% of samples defined in both: mean ΔE {:.3}, \
         median {:.3}, max {:.2}, per θv {:.3?}",
        100.0 * d.compared,
        d.mean,
        d.median,
        d.max,
        d.per_theta
    );
    d
}

#[test]
fn synth_converted_through_its_own_mesh_matches_the_ground_truth_in_flat_space() {
    // `fbtf synth` writes the tile mesh with the ground truth's flat coordinates; converting the
    // classic images with `--mesh` then works in the same flat space, so the converted Flat-BTF
    // can be compared sample by sample with the ground truth where both define the sample.
    let dir = tempfile::tempdir().unwrap();
    let mut report = Vec::new();
    // Measured (64×64, 81×81, 8-bit PNG; samples defined in both): mean ΔE76 bouton 8.66,
    // isba 3.39, tricot 2.70, eponge 4.46; medians 0.7–1.3; max 68–100 (a hard shadow edge
    // one texel off is black against lit). The error is resampling: the classic images see
    // steep faces with few pixels that the flat space stretches, and it halves when the
    // resolution doubles (bouton 12.8 at 32², 8.66 at 64², 4.82 at 128²; eponge 4.46 → 2.44
    // from 64² to 128², measured with `fbtf export --flat`). Thresholds:
    // * mean below 1.25× the measurement and never above the thesis's worst reconstruction
    //   error (10.2), so a conversion that misplaces samples fails;
    // * median < 2: most samples agree; the mean comes from edges;
    // * bouton's mean at 64² at most 0.8× its mean at 32² (measured 0.68): the error shrinks
    //   with resolution, as resampling error does and a systematic one would not.
    for (m, bound) in [
        ("bouton", 10.2),
        ("isba", 4.3),
        ("tricot", 3.4),
        ("eponge", 5.6),
    ] {
        report.push((m, bound, synth_convert_flat(dir.path(), m, 64)));
    }
    let small = synth_convert_flat(dir.path(), "bouton", 32);
    for (m, bound, d) in &report {
        assert!(
            d.compared > 0.6,
            "{m}: only {} of samples compared",
            d.compared
        );
        assert!(d.mean < *bound, "{m}: mean ΔE {} (bound {bound})", d.mean);
        assert!(d.median < 2.0, "{m}: median ΔE {}", d.median);
    }
    assert!(
        report[0].2.mean <= 0.8 * small.mean,
        "bouton: mean ΔE {} at 64² vs {} at 32²",
        report[0].2.mean,
        small.mean
    );
}

/// A UTIA-style float EXR: half-float channels X, Y, Z (CIE 1931, D65 white at Y = 1), top row
/// first, from a linear sRGB image in texel order.
fn xyz_exr(img: &Image) -> Vec<u8> {
    use exr::prelude::*;
    let (w, h) = (img.width, img.height);
    let xyz = |x: usize, row: usize| {
        let k = ((h - 1 - row) * w + x) * 3;
        let [r, g, b] = [img.rgb[k], img.rgb[k + 1], img.rgb[k + 2]];
        (
            f16::from_f32(0.412_456_4 * r + 0.357_576_1 * g + 0.180_437_5 * b),
            f16::from_f32(0.212_672_9 * r + 0.715_152_2 * g + 0.072_175 * b),
            f16::from_f32(0.019_333_9 * r + 0.119_192 * g + 0.950_304_1 * b),
        )
    };
    let channels = SpecificChannels::build()
        .with_channel("X")
        .with_channel("Y")
        .with_channel("Z")
        .with_pixel_fn(|p: Vec2<usize>| xyz(p.x(), p.y()));
    let mut out = std::io::Cursor::new(Vec::new());
    exr::prelude::Image::from_channels((w, h), channels)
        .write()
        .to_buffered(&mut out)
        .unwrap();
    out.into_inner()
}

#[test]
fn utia_float_exr_images_in_xyz_convert_to_linear_rgb() {
    // The UTIA database's float images are half-float EXRs with X, Y, Z channels; the converter
    // turns them into linear sRGB (f16 output by default for float sources).
    let n = 8;
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("utia-exr");
    let imgs = render(n, &Heightfield::flat(n, n, 0.0));
    for (v, l, img) in &imgs {
        let p = src.join(utia(VIEWS[*v], LIGHTS[*l]).replace(".png", ".exr"));
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, xyz_exr(img)).unwrap();
    }
    let out = dir.path().join("utia.fbtf");
    let o = fbtf(&["convert", s(&src), "-o", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    validate(&out);
    let r = fbtf::Reader::open(&out).unwrap();
    assert_eq!(r.meta().samples.encoding, fbtf::SampleEncoding::F16Linear);
    let mut worst = 0f32;
    for (v, l, img) in &imgs {
        let got = r.read_image(*v as u64, *l as u64, 0).unwrap();
        for (k, want) in img.rgb.iter().enumerate() {
            let g = half::f16::from_le_bytes([got[2 * k], got[2 * k + 1]]).to_f32();
            worst = worst.max((g - want).abs());
        }
    }
    // half-float XYZ, then the matrix back and half-float RGB: a few ulps of f16 at ≤ 0.8
    assert!(worst < 2e-3, "XYZ → RGB differs by {worst}");
}
