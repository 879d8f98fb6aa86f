//! End-to-end tests of `fbtf view`'s server (no browser): the page and the data endpoints against
//! the reader, byte ranges, hostile requests and files, clients that go away, and a bounded load
//! test on loopback that reports requests/s and the server's peak memory.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::time::{Duration, Instant};

use fbtf_testkit::synthetic::{SyntheticOptions, synthetic};

mod common;
use common::{fbtf, s, text};
#[path = "common/served.rs"]
mod served;
use served::{Served, request};

fn material(dir: &Path, name: &str, opts: &SyntheticOptions) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, synthetic(opts).unwrap()).unwrap();
    p
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

#[test]
fn page_and_data_match_the_reader() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SyntheticOptions {
        level1: true,
        ..Default::default()
    };
    let file = material(dir.path(), "m.fbtf", &opts);
    let srv = Served::start(&file);
    assert!(srv.url.starts_with("http://127.0.0.1:"), "{}", srv.url);

    let page = srv.get("/");
    assert_eq!(page.status, 200);
    assert!(String::from_utf8_lossy(&page.body).contains("<canvas id=\"canvas\""));
    for (p, needle) in [
        ("/app.js", "fbtfView"),
        ("/btf.glsl", "btf_sample"),
        ("/style.css", "#canvas"),
    ] {
        let r = srv.get(p);
        assert_eq!(r.status, 200, "{p}");
        assert!(String::from_utf8_lossy(&r.body).contains(needle), "{p}");
    }

    let r = fbtf::Reader::open(&file).unwrap();
    let m = srv.get("/api/meta?x=1").json();
    assert_eq!(m["file"], "m.fbtf");
    assert_eq!(m["views"].as_array().unwrap().len(), r.meta().views.len());
    let levels: Vec<u64> = m["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["level"].as_u64().unwrap())
        .collect();
    assert_eq!(levels, [0, 1]);
    assert_eq!(m["levels"][1]["flat_width"], 12);
    let mesh = fbtf::directions::DirectionMesh::new(&r.meta().views.directions);
    assert_eq!(
        m["view_mesh"]["triangles"].as_array().unwrap().len(),
        mesh.triangles.len()
    );

    // samples of a view: [L, Hf, Wf, 3] u8 codes, as read_reflectance_region gives them
    for lv in [0u64, 1] {
        let [_, nl, hf, wf, c] = r.reflectance_shape(lv).unwrap();
        let got = srv.get(&format!("/api/level/{lv}/view/3"));
        assert_eq!(got.status, 200);
        assert_eq!(got.header("x-fbtf-samples"), Some("u8"));
        let want = r
            .read_reflectance_region(lv, &[3, 0, 0, 0, 0], &[1, nl, hf, wf, c])
            .unwrap();
        assert_eq!(got.body, want, "level {lv}");
        let vref = srv.get(&format!("/api/level/{lv}/vdim_ref"));
        assert_eq!(f32s(&vref.body), r.read_vdim_ref(lv).unwrap());
        let off = srv.get(&format!("/api/level/{lv}/vdim_offset/5"));
        assert_eq!(f32s(&off.body), r.read_vdim_offset(5, lv).unwrap());
    }

    // PNGs: the flat image (top row = largest y) and the mask
    let png = srv.get("/api/level/0/image/2/4.png");
    assert_eq!(png.status, 200);
    assert_eq!(png.header("content-type"), Some("image/png"));
    let img = image::load_from_memory(&png.body).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (24, 24));
    let raw = r.read_image(2, 4, 0).unwrap();
    let bottom_left = &raw[0..3];
    assert_eq!(&img.get_pixel(0, 23).0[..], bottom_left);
    let mask = srv.get("/api/level/0/mask/2.png");
    assert_eq!(mask.status, 200);
    let abrdf = srv.get("/api/abrdf/3/4.png");
    assert_eq!(
        abrdf.status,
        200,
        "{}",
        String::from_utf8_lossy(&abrdf.body)
    );
    assert!(abrdf.header("x-fbtf-flat-texel").is_some());

    // the file itself, whole and in ranges
    let bytes = std::fs::read(&file).unwrap();
    let whole = srv.get("/api/file");
    assert_eq!((whole.status, whole.body.len()), (200, bytes.len()));
    assert_eq!(whole.body, bytes);
    let part = request(&srv.addr, "GET", "/api/file", &[("Range", "bytes=100-199")]);
    assert_eq!(part.status, 206);
    assert_eq!(part.body, &bytes[100..200]);
    assert_eq!(
        part.header("content-range"),
        Some(format!("bytes 100-199/{}", bytes.len()).as_str())
    );
    let tail = request(&srv.addr, "GET", "/api/file", &[("Range", "bytes=-10")]);
    assert_eq!(tail.body, &bytes[bytes.len() - 10..]);
    let head = request(&srv.addr, "HEAD", "/api/meta", &[]);
    assert_eq!((head.status, head.body.len()), (200, 0));
}

/// Annex FZ.1.7: `/api/meta` says which levels have `factor_visibility`, and
/// `/api/level/L/factor_visibility` serves it as the file stores it, `[L, Hf, Wf]` `u8`; a level
/// without it (factorized without shadows, or stored) is a 404 that says so.
#[test]
fn factor_visibility_is_served_as_the_file_stores_it() {
    let dir = tempfile::tempdir().unwrap();
    // a material with real cast shadows (hollow studs), compressed with and without them
    let o = fbtf(&[
        "synth",
        "bouton",
        "-o",
        s(&dir.path().join("b")),
        "--size",
        "16",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let stored = dir.path().join("b/bouton.fbtf");
    let shadowed = dir.path().join("shadowed.fbtf");
    let plain = dir.path().join("plain.fbtf");
    for (out, shadows) in [(&shadowed, "on"), (&plain, "off")] {
        let o = fbtf(&[
            "compress",
            s(&stored),
            "-o",
            s(out),
            "--components",
            "4",
            "--shadows",
            shadows,
            "--no-check",
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }

    let r = fbtf::Reader::open(&shadowed).unwrap();
    let id = r
        .array(fbtf::layers::FACTOR_VISIBILITY, 0)
        .expect("compress --shadows on wrote no factor_visibility");
    let want = r.read_array(id).unwrap();
    let [_, nl, hf, wf, _] = r.reflectance_shape(0).unwrap();
    assert_eq!(want.len() as u64, nl * hf * wf);
    assert!(
        want.iter().any(|&q| q < 128),
        "the bouton has no shadowed (light, texel) pair"
    );
    let srv = Served::start(&shadowed);
    let m = srv.get("/api/meta").json();
    assert_eq!(m["levels"][0]["factorized"], true, "{}", m["levels"]);
    assert_eq!(m["levels"][0]["factor_visibility"], true, "{}", m["levels"]);
    let got = srv.get("/api/level/0/factor_visibility");
    assert_eq!(got.status, 200, "{}", String::from_utf8_lossy(&got.body));
    assert_eq!(got.header("content-type"), Some("application/octet-stream"));
    assert_eq!(
        got.header("x-fbtf-shape"),
        Some(format!("{nl},{hf},{wf}").as_str())
    );
    assert_eq!(got.body.len(), want.len());
    assert!(
        got.body == want,
        "the served factor_visibility differs from the file's"
    );
    // element [k, b, a] is the share the reader multiplies light k at texel (a, b) by
    let f = r.factors(0).unwrap().unwrap();
    assert_eq!(f.visibility.as_deref(), Some(&got.body[..]));
    let (k, b, a) = (nl as usize / 2, 3usize, 5usize);
    assert_eq!(
        f.share(k, b * wf as usize + a),
        f32::from(got.body[(k * hf as usize + b) * wf as usize + a]) / 255.0
    );
    let head = request(&srv.addr, "HEAD", "/api/level/0/factor_visibility", &[]);
    assert_eq!((head.status, head.body.len()), (200, 0));
    let bad = srv.get("/api/level/1/factor_visibility");
    assert_eq!(bad.status, 404);
    drop(srv);

    // without it: meta says false, the endpoint is a 404 saying why
    for file in [&plain, &stored] {
        let srv = Served::start(file);
        let m = srv.get("/api/meta").json();
        assert_eq!(
            m["levels"][0]["factor_visibility"], false,
            "{}",
            m["levels"]
        );
        let r = srv.get("/api/level/0/factor_visibility");
        assert_eq!(r.status, 404, "{}", file.display());
        let e = r.json()["error"].as_str().unwrap().to_string();
        assert!(e.contains("factor_visibility"), "{e}");
    }
}

#[test]
fn hostile_requests_get_clear_errors_and_the_server_survives() {
    let dir = tempfile::tempdir().unwrap();
    let file = material(dir.path(), "m.fbtf", &SyntheticOptions::default());
    let len = std::fs::metadata(&file).unwrap().len();
    let mut srv = Served::start(&file);
    // method, path, headers, expected status
    type Case<'a> = (&'a str, &'a str, &'a [(&'a str, &'a str)], u16);
    let cases: &[Case] = &[
        ("GET", "/../Cargo.toml", &[], 404),
        ("GET", "/api/../../etc/passwd", &[], 404),
        ("GET", "/%2e%2e/%2e%2e/etc/passwd", &[], 404),
        ("GET", "//etc/passwd", &[], 404),
        ("GET", "/assets/app.js", &[], 404),
        ("GET", "/src/lib.rs", &[], 404),
        ("GET", "/api/level/0/view/999", &[], 404),
        ("GET", "/api/level/7/view/0", &[], 404),
        ("GET", "/api/level/0/view/-1", &[], 400),
        ("GET", "/api/level/0/view/99999999999999999999999", &[], 400),
        ("GET", "/api/level/0/image/0/1000.png", &[], 404),
        ("GET", "/api/level/0/factor_spatial/0/0", &[], 404),
        ("GET", "/api/level/0/factor_visibility", &[], 404),
        ("GET", "/api/level/0/factor_visibility/0", &[], 404),
        ("GET", "/api/abrdf/1000/0.png", &[], 404),
        ("GET", "/api/abrdf/1/2", &[], 404),
        ("GET", "/api/nothing", &[], 404),
        ("POST", "/api/meta", &[], 405),
        ("DELETE", "/", &[], 405),
        ("GET", "/api/file", &[("Range", "bytes=99999999-")], 416),
        ("GET", "/api/file", &[("Range", "bytes=-0")], 416),
        ("GET", "/api/file", &[("Range", "bytes=5-2")], 200),
        ("GET", "/api/file", &[("Range", "bytes=0-1,5-9")], 200),
        ("GET", "/api/file", &[("Range", "lines=1-2")], 200),
    ];
    for (method, path, headers, want) in cases {
        let r = request(&srv.addr, method, path, headers);
        assert_eq!(r.status, *want, "{method} {path} {headers:?}");
        if *want >= 400 {
            let j = r.json();
            assert!(j["error"].as_str().is_some_and(|e| !e.is_empty()), "{path}");
        }
        if *want == 416 {
            assert_eq!(
                r.header("content-range"),
                Some(format!("bytes */{len}").as_str())
            );
        }
    }
    // a request line that is not HTTP
    let mut s = TcpStream::connect(&srv.addr).unwrap();
    s.write_all(b"\x00\x01garbage\r\n\r\n").unwrap();
    let mut sink = Vec::new();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let _ = s.read_to_end(&mut sink);
    // clients that disconnect mid-transfer, 20 times over
    for k in 0..20 {
        let mut s = TcpStream::connect(&srv.addr).unwrap();
        let path = if k % 2 == 0 {
            "/api/file"
        } else {
            "/api/level/0/view/1"
        };
        write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        let mut buf = [0u8; 300];
        let _ = s.read(&mut buf);
        drop(s);
    }
    // 100 idle connections held open while another client is served
    let idle: Vec<TcpStream> = (0..100)
        .map(|_| TcpStream::connect(&srv.addr).unwrap())
        .collect();
    let r = srv.get("/api/meta");
    assert_eq!(r.status, 200);
    drop(idle);
    assert!(srv.alive(), "the server exited");
    assert_eq!(srv.get("/").status, 200);
}

#[test]
fn refused_files_are_shown_as_errors_and_missing_ones_exit_3() {
    let dir = tempfile::tempdir().unwrap();
    let good = material(dir.path(), "m.fbtf", &SyntheticOptions::default());
    let bytes = std::fs::read(&good).unwrap();
    // truncated: the reader refuses it on open; the page is served and the data endpoints say why
    let cut = dir.path().join("cut.fbtf");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let srv = Served::start(&cut);
    assert_eq!(srv.get("/").status, 200);
    let m = srv.get("/api/meta");
    assert_eq!(m.status, 422);
    let e = m.json()["error"].as_str().unwrap().to_string();
    assert!(e.contains("cut.fbtf") && e.contains("FB"), "{e}");
    assert_eq!(srv.get("/api/level/0/view/0").status, 422);
    drop(srv);
    // not a .fbtf at all
    let junk = dir.path().join("junk.fbtf");
    std::fs::write(&junk, b"not a container, just text\n").unwrap();
    let srv = Served::start(&junk);
    assert_eq!(srv.get("/api/meta").status, 422);
    drop(srv);
    // a damaged tile: opens, and the view whose tile is broken is a 422 naming the check
    let mut bad = bytes.clone();
    let r = fbtf::Reader::open(&good).unwrap();
    let _ = r;
    let mid = bytes.len() / 3;
    for b in &mut bad[mid..mid + 64] {
        *b ^= 0x5A;
    }
    let badp = dir.path().join("bad.fbtf");
    std::fs::write(&badp, &bad).unwrap();
    let mut srv = Served::start(&badp);
    let meta = srv.get("/api/meta");
    let mut statuses = Vec::new();
    if meta.status == 200 {
        for v in 0..19 {
            let r = srv.get(&format!("/api/level/0/view/{v}"));
            if r.status != 200 {
                assert_eq!(r.status, 422);
                assert!(r.json()["error"].as_str().unwrap().contains("FB"));
            }
            statuses.push(r.status);
        }
        assert!(statuses.contains(&422), "no view refused: {statuses:?}");
    } else {
        assert_eq!(meta.status, 422);
    }
    assert!(srv.alive());
    drop(srv);
    // a file that does not exist: I/O, exit 3, nothing served
    let o = fbtf(&["view", "--no-open", "/nonexistent/x.fbtf"]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let o = fbtf(&["view", "--no-open", "--bind", "not-an-address", "x.fbtf"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

/// Many concurrent range requests on loopback, bounded in count and time: every answer checked
/// against the file; requests/s and the server's peak memory printed.
#[test]
fn load_test_of_concurrent_range_requests() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SyntheticOptions {
        size: 64,
        flat: 64,
        ..Default::default()
    };
    let file = material(dir.path(), "load.fbtf", &opts);
    let bytes = std::sync::Arc::new(std::fs::read(&file).unwrap());
    let srv = Served::start(&file);
    let (threads, per_thread) = (16usize, 150usize);
    let deadline = Instant::now() + Duration::from_secs(60);
    let t0 = Instant::now();
    let handles: Vec<_> = (0..threads)
        .map(|t| {
            let (addr, bytes) = (srv.addr.clone(), bytes.clone());
            std::thread::spawn(move || {
                let mut state = 0x9E37_79B9u64 ^ t as u64;
                let mut rnd = move || {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    state
                };
                let (mut n, mut moved) = (0usize, 0usize);
                for k in 0..per_thread {
                    if Instant::now() > deadline {
                        break;
                    }
                    if k % 10 == 9 {
                        let r = request(
                            &addr,
                            "GET",
                            &format!("/api/level/0/view/{}", rnd() % 19),
                            &[],
                        );
                        assert_eq!(r.status, 200);
                        moved += r.body.len();
                    } else {
                        let len = bytes.len() as u64;
                        let a = rnd() % len;
                        let b = (a + rnd() % 65536).min(len - 1);
                        let h = format!("bytes={a}-{b}");
                        let r = request(&addr, "GET", "/api/file", &[("Range", &h)]);
                        assert_eq!(r.status, 206);
                        assert_eq!(r.body, &bytes[a as usize..=b as usize]);
                        moved += r.body.len();
                    }
                    n += 1;
                }
                (n, moved)
            })
        })
        .collect();
    let (mut n, mut moved) = (0, 0);
    for h in handles {
        let (a, b) = h.join().unwrap();
        n += a;
        moved += b;
    }
    let secs = t0.elapsed().as_secs_f64();
    assert!(n > 0);
    println!(
        "load test: {n} requests from {threads} concurrent clients in {secs:.2} s: {:.0} requests/s, {:.1} MB/s; server peak memory {} (file {:.1} MB)",
        n as f64 / secs,
        moved as f64 / secs / 1e6,
        srv.peak_kb()
            .map_or("n/a".into(), |k| format!("{:.1} MB", k as f64 / 1024.0)),
        bytes.len() as f64 / 1e6
    );
}
