//! A zip with thousands of entries in per-view folders with counters
//! (`tv030_pv030/00008 tl000 pl000 tv030 pv030.jpg`) imports and converts exactly like the same
//! files unzipped.

use std::io::Write;
use std::path::Path;

use fbtf_classic::image_io::{self, Format, Image};
use fbtf_classic::{Catalog, ImportOptions, scan};
use fbtf_convert::{ConvertOptions, Meso, convert};

/// The 81 directions of the UBO2003 set: θ 0°, 15°, …, 75° with 1, 6, 12, 18, 20, 24 azimuths.
fn ubo2003() -> Vec<(u32, u32)> {
    let mut d = Vec::new();
    for (theta, n) in [(0, 1), (15, 6), (30, 12), (45, 18), (60, 20), (75, 24)] {
        for k in 0..n {
            d.push((theta, 360 * k / n));
        }
    }
    d
}

/// A 4×4 image that differs by view, light and texel.
fn image(v: usize, l: usize) -> Image {
    let mut rgb = Vec::with_capacity(48);
    for t in 0..16 {
        rgb.push(0.05 + 0.9 * (v as f32 / 80.0));
        rgb.push(0.05 + 0.9 * (l as f32 / 80.0));
        rgb.push(0.05 + 0.9 * (t as f32 / 15.0));
    }
    Image {
        width: 4,
        height: 4,
        rgb,
    }
}

fn reflectance(file: &Path) -> Vec<u8> {
    let r = fbtf::Reader::open(file).unwrap();
    r.read_array(r.array("reflectance", 0).unwrap()).unwrap()
}

fn summary(c: &Catalog) -> (Vec<String>, usize, usize, usize, usize, Format) {
    let mut names = c.names.clone();
    names.sort();
    (
        names,
        c.view_count(),
        c.light_count(),
        c.width,
        c.height,
        c.format,
    )
}

#[test]
fn zip_of_6561_per_view_entries_imports_like_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("btf");
    let zip_path = dir.path().join("btf.zip");
    let dirs = ubo2003();
    assert_eq!(dirs.len(), 81);
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&zip_path).unwrap());
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (v, &(tv, pv)) in dirs.iter().enumerate() {
        let sub = format!("tv{tv:03}_pv{pv:03}");
        std::fs::create_dir_all(folder.join(&sub)).unwrap();
        for (l, &(tl, pl)) in dirs.iter().enumerate() {
            let name = format!(
                "{sub}/{:05} tl{tl:03} pl{pl:03} tv{tv:03} pv{pv:03}.jpg",
                v * dirs.len() + l
            );
            let bytes = image_io::encode(Format::Jpeg, &image(v, l)).unwrap();
            std::fs::write(folder.join(&name), &bytes).unwrap();
            zip.start_file(name.as_str(), opts).unwrap();
            zip.write_all(&bytes).unwrap();
        }
    }
    zip.finish().unwrap();

    let from_folder = scan(&folder, &ImportOptions::default()).unwrap();
    let from_zip = scan(&zip_path, &ImportOptions::default()).unwrap();
    assert_eq!(from_zip.names.len(), 6561);
    assert_eq!(summary(&from_folder), summary(&from_zip));
    assert_eq!((from_zip.view_count(), from_zip.light_count()), (81, 81));
    assert_eq!(
        (from_zip.width, from_zip.height, from_zip.format),
        (4, 4, Format::Jpeg)
    );
    for (a, b) in from_folder.views.iter().zip(&from_zip.views) {
        assert_eq!((a.theta, a.phi), (b.theta, b.phi));
    }
    for (a, b) in from_folder.lights.iter().zip(&from_zip.lights) {
        assert_eq!((a.theta, a.phi), (b.theta, b.phi));
    }
    // the images land at the same (view, light) in both, and where their names say
    for v in [0, 7, 40, 80] {
        let (a, b) = (
            from_folder.read_view(v).unwrap(),
            from_zip.read_view(v).unwrap(),
        );
        assert_eq!(a, b, "view {v}");
        let l = 33;
        let want = image_io::decode(&image_io::encode(Format::Jpeg, &image(v, l)).unwrap())
            .unwrap()
            .1;
        assert_eq!(a[l], want, "view {v} light {l}");
    }

    let (out_folder, out_zip) = (dir.path().join("folder.fbtf"), dir.path().join("zip.fbtf"));
    let meso = Meso::flat(4, 4);
    let opts = ConvertOptions::default();
    let s1 = convert(&from_folder, &meso, &out_folder, &opts, &|_, _, _| {}).unwrap();
    let s2 = convert(&from_zip, &meso, &out_zip, &opts, &|_, _, _| {}).unwrap();
    assert_eq!((s1.views, s1.lights), (s2.views, s2.lights));
    assert_eq!(reflectance(&out_folder), reflectance(&out_zip));
}
