//! Errors name the file and keep their cause as the error's source.

use std::error::Error as _;

use fbtf_classic::image_io::{self, Format, Image};
use fbtf_classic::{Error, ImageError, ImportOptions, scan, ubo_name};

fn png(v: f32) -> Vec<u8> {
    let img = Image {
        width: 2,
        height: 2,
        rgb: vec![v; 12],
    };
    image_io::encode(Format::Png, &img).unwrap()
}

#[test]
fn an_image_that_breaks_after_the_scan_is_named_with_its_decoding_error() {
    let dir = tempfile::tempdir().unwrap();
    let zenith = fbtf::Direction::new(0.0, 0.0);
    let oblique = fbtf::Direction::new(23.5, 7.5);
    for l in [zenith, oblique] {
        let name = format!("{}.png", ubo_name(l, zenith));
        std::fs::write(dir.path().join(name), png(0.25)).unwrap();
    }
    let cat = scan(dir.path(), &ImportOptions::default()).unwrap();
    assert_eq!(cat.lights, vec![zenith, oblique]);
    assert_eq!(cat.read_view(0).unwrap().len(), 2);

    let broken = "tl023.5 pl007.5 tv000 pv000.png";
    let mut bytes = png(0.25);
    bytes.truncate(bytes.len() / 2);
    std::fs::write(dir.path().join(broken), bytes).unwrap();
    let err = cat.read_view(0).unwrap_err();
    assert!(
        matches!(&err, Error::Image { file, .. } if file == broken),
        "{err:?}"
    );
    assert!(err.to_string().starts_with(broken), "{err}");
    let source = err.source().expect("the decoding error is the source");
    assert!(source.downcast_ref::<ImageError>().is_some(), "{source:?}");

    std::fs::remove_file(dir.path().join(broken)).unwrap();
    let err = cat.read_view(0).unwrap_err();
    assert!(
        matches!(&err, Error::Read { file, .. } if file == broken),
        "{err:?}"
    );
}

#[test]
fn scan_problems_and_unreadable_files_are_typed() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tl000 pl000 tv000 pv000.png"), b"not a png").unwrap();
    let err: Error = scan(dir.path(), &ImportOptions::default())
        .unwrap_err()
        .into();
    let Error::Import(import) = &err else {
        panic!("{err:?}")
    };
    assert_eq!(import.problems.len(), 1);
    assert!(import.problems[0].message.contains("unreadable"), "{err}");

    let missing = dir.path().join("missing.png");
    let err = fbtf_classic::read_image(&missing).unwrap_err();
    assert!(
        matches!(&err, Error::Io { path, .. } if *path == missing),
        "{err:?}"
    );
    assert!(
        err.source()
            .unwrap()
            .downcast_ref::<std::io::Error>()
            .is_some()
    );
    let got = fbtf_classic::read_image(&dir.path().join("tl000 pl000 tv000 pv000.png"));
    assert!(matches!(got, Err(Error::Image { .. })), "{got:?}");
}
