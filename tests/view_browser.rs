//! `fbtf view` in a real browser: Debian's `chromium`, headless (SwiftShader's WebGL2), driven
//! through its DevTools protocol. The page's canvas is compared with `fbtf render --cpu` of the
//! same view, light and shape; the shader (`btf.glsl`) is evaluated at sample points and compared
//! with `fbtf_gpu::cpu::btf_sample`; a click picks a texel whose ABRDF image must equal
//! `fbtf analyze abrdf`'s; a 256² material reports its time to first picture; a factorized file
//! with `factor_visibility` (annex FZ.1.7) is compared with this file's own CPU reference of the
//! shadowed decoding (FZ.2.2a), and must differ from the decoding without it. Without chromium
//! the tests say so and pass, except with `CI=true`, where a missing browser fails them.
//! Pictures are left in `target/tmp/view/` to be looked at.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fbtf_testkit::synthetic::{SyntheticOptions, synthetic};
use serde_json::{Value, json};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

mod common;
use common::{fbtf, s, text};
#[path = "common/served.rs"]
mod served;
use served::Served;

/// Where the pictures of these tests are left.
fn out_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("view");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Headless chromium with one page, driven over the DevTools protocol.
struct Chrome {
    child: Child,
    ws: WebSocket<MaybeTlsStream<TcpStream>>,
    session: String,
    next: u64,
    _profile: tempfile::TempDir,
}

impl Drop for Chrome {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn chromium_path() -> Option<PathBuf> {
    for name in ["chromium", "chromium-browser"] {
        for dir in std::env::var("PATH").unwrap_or_default().split(':') {
            let p = Path::new(dir).join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

impl Chrome {
    /// The browser, or `None` (with a note) when there is none outside CI.
    fn launch() -> Option<Chrome> {
        let Some(bin) = chromium_path() else {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("chromium is not installed (scripts/test-all installs it)");
            }
            eprintln!("SKIPPED: chromium is not installed (apt-get install -y chromium)");
            return None;
        };
        let profile = tempfile::tempdir().unwrap();
        let mut child = Command::new(bin)
            .args([
                "--headless=new",
                "--no-sandbox",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--remote-debugging-port=0",
                "--remote-allow-origins=*",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                "--window-size=1400,1000",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start chromium");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut tx = Some(tx);
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(p) = line.find("ws://")
                    && let Some(t) = tx.take()
                {
                    let _ = t.send(line[p..].trim().to_string());
                }
            }
        });
        let url = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("chromium printed no DevTools address");
        let (mut ws, _) = tungstenite::connect(url.as_str()).expect("DevTools websocket");
        if let MaybeTlsStream::Plain(t) = ws.get_mut() {
            t.set_read_timeout(Some(Duration::from_secs(180))).unwrap();
        }
        let mut c = Chrome {
            child,
            ws,
            session: String::new(),
            next: 0,
            _profile: profile,
        };
        let targets = c.call_browser("Target.getTargets", json!({}));
        let page = targets["targetInfos"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["type"] == "page")
            .map(|t| t["targetId"].as_str().unwrap().to_string())
            .unwrap_or_else(|| {
                c.call_browser("Target.createTarget", json!({"url": "about:blank"}))["targetId"]
                    .as_str()
                    .unwrap()
                    .to_string()
            });
        let att = c.call_browser(
            "Target.attachToTarget",
            json!({"targetId": page, "flatten": true}),
        );
        c.session = att["sessionId"].as_str().unwrap().to_string();
        c.call("Page.enable", json!({}));
        Some(c)
    }

    fn send(&mut self, method: &str, params: Value, session: bool) -> Value {
        self.next += 1;
        let id = self.next;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if session {
            msg["sessionId"] = json!(self.session);
        }
        self.ws
            .send(Message::Text(msg.to_string().into()))
            .expect("send to chromium");
        loop {
            let m = self.ws.read().expect("read from chromium");
            let Ok(t) = m.to_text() else { continue };
            let v: Value = match serde_json::from_str(t) {
                Ok(v) => v,
                Err(_) => continue,
            };
            if v["id"] == json!(id) {
                if let Some(e) = v.get("error") {
                    panic!("{method}: {e}");
                }
                return v["result"].clone();
            }
        }
    }

    fn call_browser(&mut self, method: &str, params: Value) -> Value {
        self.send(method, params, false)
    }

    fn call(&mut self, method: &str, params: Value) -> Value {
        self.send(method, params, true)
    }

    /// Evaluates an expression in the page (promises awaited) and returns its value.
    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "awaitPromise": true, "returnByValue": true}),
        );
        if let Some(e) = r.get("exceptionDetails") {
            panic!("{expr}: {e}");
        }
        r["result"]["value"].clone()
    }

    /// Loads the viewer at `url` and waits for it to finish loading; returns `fbtfView.ready`'s
    /// value. Every request must have been answered at its first asking (the page asks again
    /// after 30 s without an answer); the time to first picture is printed.
    fn open(&mut self, url: &str) -> Value {
        let ready = self.load(url);
        let log = self.eval("fbtfView.app.status.join('\\n')");
        let log = log.as_str().unwrap_or_default();
        assert!(
            !log.contains("asking again"),
            "{url}: a request went unanswered for 30 s; the page's log: {log}"
        );
        if let Some(ms) = ready["firstPicture"].as_f64() {
            // reported, not asserted: timings are measured, never tested
            println!("time to first picture: {ms:.0} ms ({url})");
        }
        ready
    }

    fn load(&mut self, url: &str) -> Value {
        self.call("Page.navigate", json!({"url": url}));
        let t0 = Instant::now();
        let probe = format!(
            "location.href === {} && typeof fbtfView === 'object'",
            json!(url)
        );
        while self.try_eval(&probe) != json!(true) {
            assert!(t0.elapsed() < Duration::from_secs(60), "{url} did not load");
            std::thread::sleep(Duration::from_millis(100));
        }
        while self.try_eval("fbtfView.app.done") != json!(true) {
            if t0.elapsed() > Duration::from_secs(180) {
                let log = self.try_eval("fbtfView.app.status.join('\\n')");
                panic!("{url} did not finish loading in 180 s; its log: {log}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        self.eval("fbtfView.ready")
    }

    /// Like [`Chrome::eval`], `null` on an exception (a document being replaced).
    fn try_eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true}),
        );
        if r.get("exceptionDetails").is_some() {
            return Value::Null;
        }
        r["result"]["value"].clone()
    }

    /// The canvas: `(width, height, RGBA8 top row first)`.
    fn canvas(&mut self) -> (u32, u32, Vec<u8>) {
        let v = self.eval("fbtfView.pixels()");
        let px = data_encoding::BASE64
            .decode(v["rgba"].as_str().unwrap().as_bytes())
            .unwrap();
        (
            v["width"].as_u64().unwrap() as u32,
            v["height"].as_u64().unwrap() as u32,
            px,
        )
    }

    /// A screenshot of the whole page, saved for a person to look at.
    fn screenshot(&mut self, path: &Path) {
        let v = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let png = data_encoding::BASE64
            .decode(v["data"].as_str().unwrap().as_bytes())
            .unwrap();
        std::fs::write(path, png).unwrap();
    }

    fn click(&mut self, x: f64, y: f64) {
        for ty in ["mousePressed", "mouseReleased"] {
            self.call(
                "Input.dispatchMouseEvent",
                json!({"type": ty, "x": x, "y": y, "button": "left", "clickCount": 1}),
            );
        }
    }
}

fn material(dir: &Path, name: &str, opts: &SyntheticOptions) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, synthetic(opts).unwrap()).unwrap();
    p
}

/// `fbtf render --cpu` of a view state as RGB bytes.
fn cpu_render(file: &Path, out: &Path, shape: &str, view: &str, light: &str, size: u32) -> Vec<u8> {
    let o = fbtf(&[
        "render",
        s(file),
        "-o",
        s(out),
        "--cpu",
        "--shape",
        shape,
        "--view",
        view,
        "--light",
        light,
        "--size",
        &format!("{size}x{size}"),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    image::open(out).unwrap().to_rgb8().into_raw()
}

/// Mean and largest absolute difference per 8-bit channel, and the share of channels that differ
/// by more than 2 codes.
fn compare(page_rgba: &[u8], cpu_rgb: &[u8]) -> (f64, u8, f64) {
    assert_eq!(page_rgba.len() / 4, cpu_rgb.len() / 3);
    let (mut sum, mut max, mut over) = (0u64, 0u8, 0usize);
    for (p, c) in page_rgba.chunks_exact(4).zip(cpu_rgb.chunks_exact(3)) {
        for k in 0..3 {
            let d = p[k].abs_diff(c[k]);
            sum += u64::from(d);
            max = max.max(d);
            over += usize::from(d > 2);
        }
    }
    let n = cpu_rgb.len() as f64;
    (sum as f64 / n, max, over as f64 / n)
}

fn save_rgba(path: &Path, w: u32, h: u32, rgba: &[u8]) {
    image::RgbaImage::from_raw(w, h, rgba.to_vec())
        .unwrap()
        .save(path)
        .unwrap();
}

/// The canvas for several view states against `fbtf render --cpu`, the shader at sample points
/// against the CPU reference, and the level-by-level refinement (level 1 drawn first).
#[test]
fn canvas_matches_the_cpu_render_and_the_shader_matches_the_cpu_reference() {
    let Some(mut chrome) = Chrome::launch() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let opts = SyntheticOptions {
        size: 32,
        flat: 32,
        level1: true,
        ..Default::default()
    };
    let file = material(dir.path(), "bumps.fbtf", &opts);
    let srv = Served::start(&file);
    let out = out_dir();
    let size = 192;
    let cases = [
        ("plane", "0,0", "30,120"),
        ("plane", "45,30", "30,200"),
        ("sphere", "30,0", "30,120"),
        ("sphere", "60,250", "50,40"),
    ];
    println!("| shape | view | light | mean |Δ| (8-bit) | max |Δ| | share > 2 codes |");
    for (k, (shape, view, light)) in cases.iter().enumerate() {
        let url = format!(
            "{}?view={view}&light={light}&shape={shape}&size={size}",
            srv.url
        );
        let ready = chrome.open(&url);
        assert!(ready["error"].is_null(), "{url}: {ready}");
        assert_eq!(ready["level"], 0, "{ready}");
        let (w, h, px) = chrome.canvas();
        assert_eq!((w, h), (size, size));
        let cpu = cpu_render(
            &file,
            &out.join(format!("cpu-{k}.png")),
            shape,
            view,
            light,
            size,
        );
        save_rgba(&out.join(format!("page-{k}.png")), w, h, &px);
        let (mean, max, share) = compare(&px, &cpu);
        println!(
            "| {shape} | {view} | {light} | {mean:.3} | {max} | {:.4} |",
            share
        );
        // Measured 0.00–0.02 (f32 rounding of the GPU's arithmetic against the CPU's, a code
        // here and there at a rounding edge); a wrong index, axis or weight costs tens of codes.
        assert!(mean < 0.25, "{shape} {view} {light}: mean |Δ| {mean}");
        assert!(
            share < 0.01,
            "{shape} {view} {light}: {share} of channels off by > 2"
        );
    }
    chrome.screenshot(&out.join("page-sphere.png"));
    // the refinement: level 1 drew first, then level 0
    let log = chrome.eval("fbtfView.app.status.join('\\n')");
    let log = log.as_str().unwrap();
    let (p1, p0) = (log.find("level 1 ("), log.find("level 0 ("));
    assert!(p1.is_some() && p0.is_some() && p1 < p0, "{log}");
    assert!(log.contains("first picture after"), "{log}");

    // btf.glsl at sample points against fbtf_gpu::cpu::btf_sample (level 0, all views)
    let r = fbtf::Reader::open(&file).unwrap();
    let m = fbtf_gpu::Material::load(&r, &fbtf_gpu::LoadOptions::default()).unwrap();
    let mut st = 12345u64;
    let mut rnd = move || {
        st = st
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (st >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut pts = Vec::new();
    for _ in 0..64 {
        let dir = |t: f64, p: f64| fbtf::Direction::new(t, p).to_vector().map(|x| x as f32);
        let (vt, vp, lt, lp) = (rnd() * 75.0, rnd() * 360.0, rnd() * 75.0, rnd() * 360.0);
        pts.push((
            (rnd() * 4.0 - 1.0) as f32,
            (rnd() * 4.0 - 1.0) as f32,
            dir(vt, vp),
            dir(lt, lp),
        ));
    }
    let js: Vec<Value> = pts
        .iter()
        .map(|(x, y, vd, ld)| json!({"x": x, "y": y, "vd": vd, "ld": ld}))
        .collect();
    let got = chrome.eval(&format!("fbtfView.probe({})", Value::Array(js)));
    let (mut worst, mut total) = (0f32, 0f32);
    for (k, (x, y, vd, ld)) in pts.iter().enumerate() {
        let want = fbtf_gpu::cpu::btf_sample(&m, *x, *y, *vd, *ld);
        for c in 0..3 {
            let g = got[k][c].as_f64().unwrap() as f32;
            assert!(g.is_finite(), "point {k}: {g}");
            worst = worst.max((g - want[c]).abs());
            total += want[c];
        }
    }
    assert!(total > 1.0, "the points sample almost nothing: {total}");
    println!("btf.glsl vs cpu::btf_sample at 64 points: largest |Δ| {worst:.2e} (linear)");
    assert!(worst < 1e-3, "largest difference {worst}");
}

/// A click on the plane picks the texel under it; its ABRDF image appears and equals the one
/// `fbtf analyze abrdf` writes. The URL then carries the texel.
#[test]
fn clicking_a_texel_shows_its_abrdf() {
    let Some(mut chrome) = Chrome::launch() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let file = material(dir.path(), "bumps.fbtf", &SyntheticOptions::default());
    let srv = Served::start(&file);
    let size = 160u32;
    let ready = chrome.open(&format!(
        "{}?view=0,0&light=30,60&shape=plane&size={size}",
        srv.url
    ));
    assert!(ready["error"].is_null(), "{ready}");
    let rect = chrome.eval(
        "(() => { const r = document.getElementById('canvas').getBoundingClientRect(); return [r.left, r.top, r.width]; })()",
    );
    let (left, top, width) = (
        rect[0].as_f64().unwrap(),
        rect[1].as_f64().unwrap(),
        rect[2].as_f64().unwrap(),
    );
    assert_eq!(width, f64::from(size));
    assert!(
        left.fract() == 0.0 && top.fract() == 0.0,
        "canvas at ({left}, {top})"
    );
    // canvas pixel (50, 30), centre (50.5, 30.5): plane x = 50.5 / 160 * 2,
    // y = (160 - 30.5) / 160 * 2 (2 tiles)
    let (px, py) = (50.5, 30.5);
    chrome.click(left + 50.0, top + 30.0);
    let t0 = Instant::now();
    while chrome.try_eval("document.getElementById('abrdf').dataset.texel || null") == Value::Null {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no ABRDF image appeared"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let w = 16.0;
    let (x, y) = (px / 160.0 * 2.0, (160.0 - py) / 160.0 * 2.0);
    let (i, j) = (((x * w) as usize) % 16, ((y * w) as usize) % 16);
    let texel = chrome.eval("document.getElementById('abrdf').dataset.texel");
    assert_eq!(texel, json!(format!("{i},{j}")));
    let href = chrome.eval("location.search");
    assert!(
        href.as_str().unwrap().contains(&format!("texel={i},{j}")),
        "{href}"
    );
    let shown = chrome.eval(
        "(() => { const img = document.getElementById('abrdf'); const c = document.createElement('canvas');
          c.width = img.naturalWidth; c.height = img.naturalHeight; const g = c.getContext('2d');
          g.drawImage(img, 0, 0); const d = g.getImageData(0, 0, c.width, c.height).data;
          let s = ''; for (let k = 0; k < d.length; k += 0x8000) s += String.fromCharCode.apply(null, d.subarray(k, k + 0x8000));
          return [c.width, c.height, btoa(s)]; })()",
    );
    let rgba = data_encoding::BASE64
        .decode(shown[2].as_str().unwrap().as_bytes())
        .unwrap();
    let want_png = out_dir().join("abrdf-cli.png");
    let o = fbtf(&[
        "analyze",
        "abrdf",
        s(&file),
        "--texel",
        &format!("{i},{j}"),
        "-o",
        s(&want_png),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let want = image::open(&want_png).unwrap().to_rgba8();
    assert_eq!(
        (shown[0].as_u64().unwrap(), shown[1].as_u64().unwrap()),
        (u64::from(want.width()), u64::from(want.height()))
    );
    assert!(
        want.width() > 2 * 19 * 4,
        "the side-by-side image is {}",
        want.width()
    );
    assert_eq!(
        rgba,
        want.into_raw(),
        "the page's ABRDF image differs from analyze abrdf's"
    );
    let info = chrome.eval("document.getElementById('abrdf-info').textContent");
    assert!(info.as_str().unwrap().contains("flat texel"), "{info}");
    chrome.screenshot(&out_dir().join("page-abrdf.png"));

    // a drag turns the view (φ by half a degree per pixel), a shift-drag the light; the URL follows
    let drag = |chrome: &mut Chrome, modifiers: u32| {
        let (x0, y0) = (left + 80.0, top + 80.0);
        for (ty, x) in [
            ("mousePressed", x0),
            ("mouseMoved", x0 + 20.0),
            ("mouseMoved", x0 + 40.0),
            ("mouseReleased", x0 + 40.0),
        ] {
            chrome.call(
                "Input.dispatchMouseEvent",
                json!({"type": ty, "x": x, "y": y0, "button": "left", "buttons": 1,
                       "clickCount": 1, "modifiers": modifiers}),
            );
        }
    };
    drag(&mut chrome, 0);
    let view = chrome.eval("fbtfView.state.view");
    assert_eq!(view[1].as_f64().map(|p| p.round()), Some(340.0), "{view}");
    drag(&mut chrome, 8);
    let light = chrome.eval("fbtfView.state.light");
    assert_eq!(light[1].as_f64().map(|p| p.round()), Some(40.0), "{light}");
    let search = chrome.eval("location.search");
    let search = search.as_str().unwrap();
    assert!(
        search.contains("view=0,340") && search.contains("light=30,40"),
        "{search}"
    );
}

/// A 256² material, compressed (annex FZ) and stored with a coarse level: the time from
/// navigation to the first picture is measured and printed; the compressed one is refined
/// component by component and its final canvas equals `fbtf render --cpu`'s. A refused file
/// shows the reader's error on the page.
#[test]
fn a_256_material_streams_and_a_refused_file_shows_its_error() {
    let Some(mut chrome) = Chrome::launch() else {
        return;
    };
    // kept in target/tmp/view/ to be looked at (and served again by hand)
    let dir = out_dir();
    let opts = SyntheticOptions {
        size: 256,
        flat: 256,
        level1: true,
        ..Default::default()
    };
    let stored = material(&dir, "b256.fbtf", &opts);
    let small = dir.join("b256-c8.fbtf");
    let o = fbtf(&["compress", s(&stored), "-o", s(&small), "--components", "8"]);
    assert!(o.status.success(), "{}", text(&o));
    let mut rows = Vec::new();
    for (name, file) in [
        ("factorized, 8 components", &small),
        ("stored, levels 1 then 0", &stored),
    ] {
        let srv = Served::start(file);
        let url = format!("{}?view=30,20&light=40,150&shape=sphere&size=256", srv.url);
        let ready = chrome.open(&url);
        assert!(ready["error"].is_null(), "{name}: {ready}");
        let first = ready["firstPicture"].as_f64().unwrap();
        let total = chrome.eval("performance.now()").as_f64().unwrap();
        let log = chrome.eval("fbtfView.app.status.join('\\n')");
        rows.push(format!(
            "| {name} | {} kB | {first:.0} ms | {total:.0} ms |",
            std::fs::metadata(file).unwrap().len() / 1000
        ));
        println!("{name}: {}", log.as_str().unwrap().replace('\n', "; "));
        if file == &small {
            // every component of every channel arrived (the codec gives chroma fewer)
            let comps = chrome.eval("fbtfView.app.loaded.components");
            let want = chrome.eval("fbtfView.app.meta.factors.components");
            assert_eq!(comps, want, "{log}");
            assert_eq!(comps[0], 8, "{log}");
            let (w, h, px) = chrome.canvas();
            let cpu = cpu_render(
                file,
                &out_dir().join("cpu-256.png"),
                "sphere",
                "30,20",
                "40,150",
                256,
            );
            save_rgba(&out_dir().join("page-256-factorized.png"), w, h, &px);
            let (mean, max, _) = compare(&px, &cpu);
            println!("factorized 256², sphere: mean |Δ| {mean:.3}, max {max}");
            assert!(mean < 0.25, "mean |Δ| {mean}");
        } else {
            let l = log.as_str().unwrap();
            assert!(l.find("level 1 (") < l.find("level 0 ("), "{l}");
        }
    }
    println!("| file (256², 19 x 19 directions) | size | first picture | all loaded |");
    for r in rows {
        println!("{r}");
    }
    // a refused file: the page says why
    let bytes = std::fs::read(&small).unwrap();
    let cut = dir.join("cut.fbtf");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let srv = Served::start(&cut);
    let ready = chrome.open(&srv.url);
    let e = ready["error"].as_str().unwrap_or_default().to_string();
    assert!(e.contains("cut.fbtf") && e.contains("FB"), "{ready}");
    let shown = chrome.eval("document.getElementById('error').textContent");
    assert_eq!(shown.as_str(), Some(e.as_str()));
    chrome.screenshot(&out_dir().join("page-refused.png"));
}

/// render.rs `pixel` on the plane (2 tiles) with `sample` as the BTF lookup, RGB8 top row first.
fn plane_render(
    sample: impl Fn(f32, f32, [f32; 3], [f32; 3]) -> [f32; 3],
    size: u32,
    view: (f64, f64),
    light: (f64, f64),
) -> Vec<u8> {
    let dir = |d: (f64, f64)| fbtf::Direction::new(d.0, d.1).to_vector().map(|x| x as f32);
    let (cam, ld) = (dir(view), dir(light));
    let (w, tiles) = (size as f32, 2.0f32);
    let mut out = Vec::with_capacity((size * size * 3) as usize);
    for gy in 0..size {
        for gx in 0..size {
            let (px, py) = (gx as f32 + 0.5, gy as f32 + 0.5);
            let (x, y) = (px / w * tiles, (w - py) / w * tiles);
            let col = if ld[2] > 0.0 {
                sample(x, y, cam, ld)
            } else {
                [0.0; 3]
            };
            out.extend(col.map(fbtf::colour::linear_f32_to_srgb8));
        }
    }
    out
}

/// A factorized file with `factor_visibility` (annex FZ.1.7, the cast shadows of the bouton's
/// studs): the page loads the shares and multiplies each light's decoded stored channels by
/// them before the transfer (FZ.2.2a). Its canvas and the shader at sample points equal the CPU
/// reference of that decoding (`fbtf_gpu::cpu::btf_sample`, itself checked against the reader in
/// crates/fbtf-gpu/tests/kernels.rs), and differ clearly from the same decoding without the
/// shares.
#[test]
fn factor_visibility_shadows_the_factorized_render() {
    let Some(mut chrome) = Chrome::launch() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let o = fbtf(&[
        "synth",
        "bouton",
        "-o",
        s(&dir.path().join("b")),
        "--size",
        "16",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let file = out_dir().join("bouton16-shadows.fbtf");
    let o = fbtf(&[
        "compress",
        s(&dir.path().join("b/bouton.fbtf")),
        "-o",
        s(&file),
        "--components",
        "8",
        "--shadows",
        "on",
        "--no-check",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let r = fbtf::Reader::open(&file).unwrap();
    let f = r.factors(0).unwrap().expect("level 0 is factorized");
    let q = f
        .visibility
        .as_ref()
        .expect("no factor_visibility at level 0");
    let dark = q.iter().filter(|&&q| q < 128).count();
    assert!(
        dark > q.len() / 50,
        "only {dark} of {} shares < 128",
        q.len()
    );
    let m = fbtf_gpu::Material::load(&r, &fbtf_gpu::LoadOptions::default()).unwrap();
    assert_eq!(m.view_indices, (0..f.views).collect::<Vec<_>>());
    // the same material decoded without the shares: what a viewer unaware of the layer draws
    let mut m_off = m.clone();
    m_off.factors.visibility_offset = None;
    let with = |x, y, vd, ld| fbtf_gpu::cpu::btf_sample(&m, x, y, vd, ld);
    let without = |x, y, vd, ld| fbtf_gpu::cpu::btf_sample(&m_off, x, y, vd, ld);

    let srv = Served::start(&file);
    let out = out_dir();
    let size = 128u32;
    println!(
        "| view | light | page vs reference: mean |Δ|, max, share > 2 | reference without the shares: mean |Δ| |"
    );
    for (k, (view, light)) in [((0.0, 0.0), (60.0, 45.0)), ((30.0, 200.0), (70.0, 300.0))]
        .into_iter()
        .enumerate()
    {
        let url = format!(
            "{}?view={},{}&light={},{}&shape=plane&size={size}",
            srv.url, view.0, view.1, light.0, light.1
        );
        let ready = chrome.open(&url);
        assert!(ready["error"].is_null(), "{url}: {ready}");
        let log = chrome.eval("fbtfView.app.status.join('\\n')");
        assert!(
            chrome.eval("!!fbtfView.app.loaded.fvis") == json!(true),
            "the page did not load factor_visibility: {log}"
        );
        let comps = chrome.eval("fbtfView.app.loaded.components");
        assert_eq!(
            comps,
            chrome.eval("fbtfView.app.meta.factors.components"),
            "{log}"
        );
        let (w, h, px) = chrome.canvas();
        assert_eq!((w, h), (size, size));
        save_rgba(&out.join(format!("page-shadows-{k}.png")), w, h, &px);
        let want = plane_render(with, size, view, light);
        let unshadowed = plane_render(without, size, view, light);
        for (name, rgb) in [("reference", &want), ("unshadowed", &unshadowed)] {
            image::RgbImage::from_raw(size, size, rgb.clone())
                .unwrap()
                .save(out.join(format!("{name}-shadows-{k}.png")))
                .unwrap();
        }
        let (mean, max, share) = compare(&px, &want);
        let (mean_off, _, share_off) = compare(&px, &unshadowed);
        println!(
            "| {view:?} | {light:?} | {mean:.3}, {max}, {share:.4} | {mean_off:.2} ({share_off:.3} of channels > 2) |"
        );
        assert!(mean < 0.25, "{view:?} {light:?}: mean |Δ| {mean}");
        assert!(
            share < 0.01,
            "{view:?} {light:?}: {share} of channels off by > 2"
        );
        // ignoring the shares is a different picture: the test would see it
        assert!(
            mean_off > 2.0 && share_off > 0.1,
            "{view:?} {light:?}: the shares change the render by only {mean_off} codes on average"
        );
    }

    // btf.glsl at sample points against the reference, with and without the shares
    let mut st = 777u64;
    let mut rnd = move || {
        st = st
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (st >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut pts = Vec::new();
    for _ in 0..64 {
        let dir = |t: f64, p: f64| fbtf::Direction::new(t, p).to_vector().map(|x| x as f32);
        let (vt, vp, lt, lp) = (
            rnd() * 75.0,
            rnd() * 360.0,
            40.0 + rnd() * 35.0,
            rnd() * 360.0,
        );
        pts.push((
            (rnd() * 4.0 - 1.0) as f32,
            (rnd() * 4.0 - 1.0) as f32,
            dir(vt, vp),
            dir(lt, lp),
        ));
    }
    let js: Vec<Value> = pts
        .iter()
        .map(|(x, y, vd, ld)| json!({"x": x, "y": y, "vd": vd, "ld": ld}))
        .collect();
    let got = chrome.eval(&format!("fbtfView.probe({})", Value::Array(js)));
    let (mut worst, mut worst_off, mut total) = (0f32, 0f32, 0f32);
    for (k, (x, y, vd, ld)) in pts.iter().enumerate() {
        let want = with(*x, *y, *vd, *ld);
        let off = without(*x, *y, *vd, *ld);
        for c in 0..3 {
            let g = got[k][c].as_f64().unwrap() as f32;
            assert!(g.is_finite(), "point {k}: {g}");
            worst = worst.max((g - want[c]).abs());
            worst_off = worst_off.max((g - off[c]).abs());
            total += want[c];
        }
    }
    assert!(total > 1.0, "the points sample almost nothing: {total}");
    println!(
        "btf.glsl vs the reference at 64 points: largest |Δ| {worst:.2e} (linear); without the shares {worst_off:.2e}"
    );
    assert!(worst < 1e-3, "largest difference {worst}");
    assert!(
        worst_off > 0.02,
        "the shares change the samples by only {worst_off}"
    );
}
