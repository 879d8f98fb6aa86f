//! A container error keeps its `fbtf::Error` (code and location) in the source chain, so a
//! caller can find it by walking `source()`.

use std::error::Error as _;

use fbtf_convert::{Error, ExportOptions, Relief, Select, export};

/// The first `fbtf::Error` in `e`'s chain of sources, `e` included.
fn find_fbtf<'a>(e: &'a (dyn std::error::Error + 'static)) -> Option<&'a fbtf::Error> {
    let mut cur = Some(e);
    while let Some(x) = cur {
        if let Some(f) = x.downcast_ref::<fbtf::Error>() {
            return Some(f);
        }
        cur = x.source();
    }
    None
}

#[test]
fn export_of_a_broken_file_keeps_the_container_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("broken.fbtf");
    std::fs::write(&file, b"this is not a Flat-BTF file at all").unwrap();
    let err = export(&file, &dir.path().join("out"), &ExportOptions::default()).unwrap_err();
    assert!(
        matches!(&err, Error::Open { path, .. } if *path == file),
        "{err:?}"
    );
    assert!(err.to_string().contains("broken.fbtf"), "{err}");
    let inner = find_fbtf(&err).expect("fbtf::Error in the chain");
    assert_eq!(err.source().unwrap().to_string(), inner.to_string());
    // boxed as the CLI boxes it, the chain is the same
    let boxed: Box<dyn std::error::Error + Send + Sync> = Box::new(err);
    assert!(find_fbtf(boxed.as_ref()).is_some());
}

#[test]
fn bad_requests_and_relief_files_are_typed() {
    assert!(matches!(Select::parse("x,1"), Err(Error::Request(_))));
    assert_eq!(Select::parse(" 3 ").unwrap(), Select::Index(3));
    assert_eq!(Select::parse("30, 90").unwrap(), Select::Angles(30.0, 90.0));

    let dir = tempfile::tempdir().unwrap();
    let png = fbtf_classic::image_io::encode(
        fbtf_classic::Format::Png,
        &fbtf_classic::Image {
            width: 2,
            height: 2,
            rgb: vec![0.5; 12],
        },
    )
    .unwrap();
    std::fs::write(dir.path().join("tl000 pl000 tv000 pv000.png"), &png).unwrap();
    let cat = fbtf_classic::scan(dir.path(), &Default::default()).unwrap();

    let obj = dir.path().join("tile.obj");
    std::fs::write(&obj, "v 0 0 0\nf 1 1 1\n").unwrap();
    let err = Relief::Mesh(obj.clone()).build(&cat).unwrap_err();
    assert!(
        matches!(&err, Error::MesoFile { path, .. } if *path == obj),
        "{err:?}"
    );
    assert!(err.to_string().contains("OBJ line 2"), "{err}");

    let height = dir.path().join("h.png");
    std::fs::write(&height, &png).unwrap();
    let need_scale = Relief::HeightMap {
        path: height.clone(),
        scale: None,
    };
    assert!(matches!(
        need_scale.build(&cat),
        Err(Error::Mesostructure(_))
    ));
    let ok = Relief::HeightMap {
        path: height,
        scale: Some(0.1),
    }
    .build(&cat)
    .unwrap();
    assert_eq!(ok.note, "height map h.png, scale 0.1");
    let missing = dir.path().join("none.png");
    let err = Relief::HeightMap {
        path: missing.clone(),
        scale: Some(0.1),
    }
    .build(&cat)
    .unwrap_err();
    assert!(
        matches!(&err, Error::Io { path, .. } if *path == missing),
        "{err:?}"
    );
    assert_eq!(Relief::Flat.build(&cat).unwrap().note, "flat (none given)");
}
