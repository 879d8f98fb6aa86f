"""Benchmark of the Python package: one ABRDF and one image of a 256² material on the 81 × 81
Bonn directions, from a `.fbtf` and from the same images as a UBO2003 JPEG zip, beside
btf-extractor on that zip; and the cost of the Python call against the same read made from Rust
(`fbtf._native.bench_rust_calls`, measured in the same run).

    python crates/fbtf-py/bench/bench.py [--size 256] [--btfx target/py-btfx/bin/python]

The data is made once under target/py-bench/ by `fbtf synth tricot --format jpg` (the fbtf
command: $FBTF_BIN or target/debug/fbtf). Times are medians of repeated calls after one warm-up
call (the operating system's file cache is warm); btf-extractor's ABRDF is the loop its API
implies (every image decoded, one pixel kept), timed once.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import fbtf
from fbtf._native import bench_rust_calls

REPO = Path(__file__).resolve().parents[3]

BTFX = r"""
import sys, time, json, statistics
from btf_extractor import Ubo2003
t = time.perf_counter(); btf = Ubo2003(sys.argv[1]); t_open = time.perf_counter() - t
keys = sorted(btf.angles_set)
k = keys[len(keys) // 2]
btf.angles_to_image(*k)
ts = []
for _ in range(int(sys.argv[2])):
    t = time.perf_counter(); btf.angles_to_image(*k); ts.append(time.perf_counter() - t)
i, j = int(sys.argv[3]), int(sys.argv[4])
t = time.perf_counter()
abrdf = [btf.angles_to_image(*key)[-1 - j, i] for key in keys]
t_abrdf = time.perf_counter() - t
print(json.dumps({"open": t_open, "image": statistics.median(ts), "abrdf": t_abrdf, "images": len(keys)}))
"""


def median_time(fn, n: int) -> float:
    fn()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def fmt(s: float) -> str:
    if s < 1e-3:
        return f"{s * 1e6:8.1f} µs"
    if s < 1:
        return f"{s * 1e3:8.2f} ms"
    return f"{s:8.2f} s "


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--work", default=str(REPO / "target" / "py-bench"))
    ap.add_argument("--btfx", default=os.environ.get("BTF_EXTRACTOR_PYTHON", str(REPO / "target" / "py-btfx" / "bin" / "python")))
    ap.add_argument("--repeat", type=int, default=20)
    a = ap.parse_args()
    fbtf_bin = os.environ.get("FBTF_BIN", str(REPO / "target" / "debug" / "fbtf"))
    work = Path(a.work) / f"tricot{a.size}"
    material = work / "tricot.fbtf"
    if not material.exists():
        print(f"synthesizing a {a.size}² material on 81 x 81 directions into {work} ...", file=sys.stderr)
        subprocess.run([fbtf_bin, "synth", "tricot", "-o", str(work), "--size", str(a.size), "--format", "jpg",
                        "--vdim-grid", "none"], check=True)
    zpath = work / f"UBO_TRICOT{a.size}.zip"
    if not zpath.exists():
        with zipfile.ZipFile(zpath, "w", zipfile.ZIP_STORED) as z:
            for p in sorted((work / "classic").rglob("*.jpg")):
                z.write(p, p.name)
    n = a.repeat
    i, j = a.size // 3, a.size // 5
    f = fbtf.open(material)
    v, l = f.view_count // 2, f.light_count // 3
    rows = []

    def both(label: str, what: str, pa: int, pb: int, call) -> None:
        py = median_time(call, n)
        rust = bench_rust_calls(f, what, pa, pb, n)
        rows.append((label, py, rust))

    both("fbtf  flat ABRDF  [81, 81, 3]", "flat_abrdf", i, j, lambda: f.flat_abrdf(i, j))
    both("fbtf  ABRDF through the VDIM", "abrdf", i, j, lambda: f.abrdf(i, j))
    both("fbtf  flat image  [256, 256, 3]", "flat_image", v, l, lambda: f.flat_image(v, l))
    both("fbtf  image through the VDIM", "image", v, l, lambda: f.image(v, l))
    call = median_time(lambda: f.view_count, 1000)

    c = fbtf.open_classic(zpath)
    tl, pl = c.lights[l]
    tv, pv = c.views[v]
    classic_image = median_time(lambda: c.angles_to_image(tl, pl, tv, pv, bgr=True), n)
    t = time.perf_counter()
    c.abrdf(i, j)
    classic_abrdf = time.perf_counter() - t

    btfx = None
    if Path(a.btfx).is_file():
        p = subprocess.run([a.btfx, "-c", BTFX, str(zpath), str(n), str(i), str(j)], capture_output=True, text=True)
        if p.returncode == 0:
            btfx = json.loads(p.stdout)
        else:
            print(f"btf-extractor failed: {p.stderr.strip()}", file=sys.stderr)
    else:
        print(f"btf-extractor: no interpreter at {a.btfx}", file=sys.stderr)

    print(f"\n{a.size}² tricot, {f.view_count} x {f.light_count} directions, {os.cpu_count()} CPUs, median of {n}\n")
    print(f"{'read':34} {'Python':>11} {'Rust':>11} {'overhead':>11}")
    for label, py, rust in rows:
        print(f"{label:34} {fmt(py)} {fmt(rust)} {fmt(max(py - rust, 0.0))}")
    print(f"{'fbtf  a property (File.view_count)':34} {fmt(call)}")
    print()
    print(f"{'UBO2003 JPEG zip (' + str(f.view_count * f.light_count) + ' images)':34} {'fbtf':>11} {'btf-extr.':>11}")
    print(f"{'one image (angles_to_image, BGR)':34} {fmt(classic_image)} {fmt(btfx['image']) if btfx else '        n/a'}")
    print(f"{'one ABRDF (every image decoded)':34} {fmt(classic_abrdf)} {fmt(btfx['abrdf']) if btfx else '        n/a'}")
    if btfx:
        print(f"{'open the zip':34} {'':11} {fmt(btfx['open'])}")


if __name__ == "__main__":
    main()
