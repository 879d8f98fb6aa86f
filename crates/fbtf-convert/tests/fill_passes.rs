//! The view filler's two passes (the first keeps every view in a temporary file) against the
//! single push-pull pass: the same masks and defined samples, filled samples the same in every
//! view, and coarser levels reduced from the level-0 samples as stored.

use std::path::Path;

use fbtf::colour::{linear_f32_to_srgb8, srgb8_table};
use fbtf_classic::image_io::{self, Format, Image};
use fbtf_classic::{ImportOptions, scan};
use fbtf_convert::{ConvertOptions, Fill, Meso, convert};
use fbtf_meso::Heightfield;

const N: usize = 16;

/// 13 views and lights: θ 0°, 30°, 60°, 75° with 1, 4, 4, 4 azimuths.
fn directions() -> Vec<(u32, u32)> {
    let mut d = vec![(0, 0)];
    for theta in [30, 60, 75] {
        for k in 0..4 {
            d.push((theta, 90 * k + 15 * (theta / 30)));
        }
    }
    d
}

/// An image that differs by view, light and texel.
fn image(v: usize, l: usize) -> Image {
    let mut rgb = Vec::with_capacity(N * N * 3);
    for j in 0..N {
        for i in 0..N {
            let stripe = if (i / 3 + j / 5) % 2 == 0 { 0.7 } else { 0.2 };
            rgb.push(stripe);
            rgb.push(0.1 + 0.05 * l as f32);
            rgb.push(0.1 + 0.05 * v as f32);
        }
    }
    Image {
        width: N,
        height: N,
        rgb,
    }
}

/// `(shape, bytes)` of array `name` at `level`.
fn array(file: &Path, name: &str, level: u64) -> (Vec<u64>, Vec<u8>) {
    let r = fbtf::Reader::open(file).unwrap();
    let id = r.array(name, level).unwrap();
    (r.info(id).grid.shape().to_vec(), r.read_array(id).unwrap())
}

#[test]
fn both_fills_keep_the_defined_samples_and_levels_come_from_level_0_as_stored() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("btf");
    std::fs::create_dir_all(&folder).unwrap();
    let dirs = directions();
    for (v, &(tv, pv)) in dirs.iter().enumerate() {
        for (l, &(tl, pl)) in dirs.iter().enumerate() {
            let name = format!("tl{tl:03}_pl{pl:03}_tv{tv:03}_pv{pv:03}.png");
            let bytes = image_io::encode(Format::Png, &image(v, l)).unwrap();
            std::fs::write(folder.join(name), bytes).unwrap();
        }
    }
    let catalog = scan(&folder, &ImportOptions::default()).unwrap();
    assert_eq!((catalog.view_count(), catalog.light_count()), (13, 13));
    // a tall bump: grazing views leave samples on its far side undefined
    let meso = Meso::Height(Heightfield::from_fn(N, N, |x, y| {
        let r2 = (x - 0.5).powi(2) + (y - 0.5).powi(2);
        0.25 * (-r2 / 0.02).exp()
    }));
    let views_file = dir.path().join("views.fbtf");
    let push_file = dir.path().join("push.fbtf");
    for (fill, out) in [(Fill::Views, &views_file), (Fill::PushPull, &push_file)] {
        let opts = ConvertOptions {
            fill,
            levels: 2,
            ..ConvertOptions::default()
        };
        convert(&catalog, &meso, out, &opts, &|_, _, _| {}).unwrap();
    }
    // no file other than the two outputs is left beside them
    let mut left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, ["btf", "push.fbtf", "views.fbtf"]);

    let (shape, mask) = array(&views_file, "mask", 0);
    assert_eq!(mask, array(&push_file, "mask", 0).1, "the same masks");
    let (nv, nl) = (shape[0] as usize, catalog.light_count());
    let texels = N * N;
    let undefined = mask.iter().filter(|&&m| m == 0).count();
    assert!(
        undefined > 0 && undefined < mask.len() / 4,
        "{undefined} of {} samples undefined",
        mask.len()
    );
    let (rshape, a) = array(&views_file, "reflectance", 0);
    let (_, b) = array(&push_file, "reflectance", 0);
    assert_eq!(rshape, [nv as u64, nl as u64, N as u64, N as u64, 3]);
    let at = |v: usize, l: usize, t: usize| ((v * nl + l) * texels + t) * 3;
    let mut filled = 0;
    for t in 0..texels {
        for l in 0..nl {
            let mut fill: Option<&[u8]> = None;
            for v in 0..nv {
                let k = at(v, l, t);
                if mask[v * texels + t] != 0 {
                    assert_eq!(a[k..k + 3], b[k..k + 3], "defined sample v{v} l{l} t{t}");
                } else {
                    // the view filler's samples are the same in every view that leaves them
                    // undefined
                    filled += 1;
                    match fill {
                        None => fill = Some(&a[k..k + 3]),
                        Some(f) => assert_eq!(&a[k..k + 3], f, "filled sample v{v} l{l} t{t}"),
                    }
                }
            }
        }
    }
    assert_eq!(filled, undefined * nl);

    // level 1: the 2×2 means of the level-0 samples as stored, encoded again
    let table = srgb8_table();
    for file in [&views_file, &push_file] {
        let (_, l0) = array(file, "reflectance", 0);
        let (s1, l1) = array(file, "reflectance", 1);
        assert_eq!(s1, [nv as u64, nl as u64, 8, 8, 3]);
        for v in 0..nv {
            for l in 0..nl {
                for j in 0..8 {
                    for i in 0..8 {
                        for c in 0..3 {
                            let mut sum = 0f32;
                            for (y, x) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                                let t = (2 * j + y) * N + 2 * i + x;
                                sum += table[l0[at(v, l, t) + c] as usize];
                            }
                            let got = l1[(((v * nl + l) * 8 + j) * 8 + i) * 3 + c];
                            assert_eq!(
                                got,
                                linear_f32_to_srgb8(sum / 4.0),
                                "{}: level 1, v{v} l{l} ({i}, {j}) c{c}",
                                file.display()
                            );
                        }
                    }
                }
            }
        }
    }
}
