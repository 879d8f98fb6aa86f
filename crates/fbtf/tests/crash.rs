//! The writer is atomic (spec §12.2): a writer dropped or killed midway leaves no file under the
//! final name and the previous file intact.

use std::path::Path;
use std::process::Command;

use fbtf::*;

fn meta(name: &str) -> Metadata {
    let d = DirectionSet::from_list(vec![Direction::new(0.0, 0.0), Direction::new(30.0, 0.0)]);
    Metadata::new(
        name,
        Resolution {
            width: 64,
            height: 64,
        },
        Resolution {
            width: 64,
            height: 64,
        },
        d.clone(),
        d,
        Samples::rgb(SampleEncoding::U8Srgb),
        Provenance::this_tool("crash test", vec![]),
    )
}

fn write_complete(path: &Path, name: &str) {
    let mut w = Writer::create(path, meta(name)).unwrap();
    let id = w
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::U8,
            &[2, 2, 64, 64, 3],
            &[1, 1, 16, 16, 3],
        ))
        .unwrap();
    w.write_array(id, &vec![9u8; 2 * 2 * 64 * 64 * 3]).unwrap();
    w.finish().unwrap();
}

/// Start a new version of the file and write half its tiles.
fn write_half(path: &Path) -> Writer {
    let mut w = Writer::create_with(
        path,
        meta("new"),
        WriterOptions::default().with_batch_tiles(2),
    )
    .unwrap();
    let id = w
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::U8,
            &[2, 2, 64, 64, 3],
            &[1, 1, 16, 16, 3],
        ))
        .unwrap();
    for lin in 0..32 {
        let t = w.grid(id).coords(lin);
        w.write_tile(id, &t, &vec![lin as u8 + 1; 16 * 16 * 3])
            .unwrap();
    }
    w
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

#[test]
fn dropped_writer_leaves_previous_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.fbtf");
    write_complete(&path, "old");
    let before = std::fs::read(&path).unwrap();
    let w = write_half(&path);
    assert_eq!(
        names(dir.path()).len(),
        2,
        "a temporary file beside the target while writing"
    );
    drop(w);
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(
        names(dir.path()),
        vec!["m.fbtf".to_string()],
        "temporary file removed"
    );
    assert_eq!(Reader::open(&path).unwrap().meta().material.name, "old");

    // A dropped first write leaves nothing at all.
    let fresh = dir.path().join("fresh.fbtf");
    drop(write_half(&fresh));
    assert!(!fresh.exists());
}

#[test]
fn killed_writer_leaves_previous_file() {
    if let Ok(target) = std::env::var("FBTF_CRASH_CHILD") {
        // In the child: write half, then die without unwinding (no destructor runs).
        let w = write_half(Path::new(&target));
        std::mem::forget(w);
        std::process::abort();
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.fbtf");
    write_complete(&path, "old");
    let before = std::fs::read(&path).unwrap();
    let status = Command::new(std::env::current_exe().unwrap())
        .args([
            "killed_writer_leaves_previous_file",
            "--exact",
            "--nocapture",
        ])
        .env("FBTF_CRASH_CHILD", &path)
        .status()
        .unwrap();
    assert!(!status.success(), "the child must have crashed");
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "previous file intact after a crash"
    );
    let r = Reader::open(&path).unwrap();
    assert_eq!(r.meta().material.name, "old");
    r.verify_data().unwrap();
    // The crash left a temporary file, never a partial file under the final name.
    let left = names(dir.path());
    assert_eq!(left.len(), 2, "{left:?}");
    assert!(
        left.iter().any(|n| n.starts_with(".m.fbtf.tmp-")),
        "{left:?}"
    );

    // And a completed write replaces the file.
    write_complete(&path, "newer");
    assert_eq!(Reader::open(&path).unwrap().meta().material.name, "newer");
}
