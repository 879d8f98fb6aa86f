"""btf-extractor's whole-image decode of a Bonn UBO2014 `.btf` beside fbtf's, on the same file,
with the values compared.

    python crates/fbtf-py/bench/bench_btf.py FILE.btf [--view 75 --light 75] [--repeat 10]
        [--btfx target/py-btfx/bin/python]

Make the synthetic Bonn-sized DFMF (151 x 151 directions, 400² texels, 32 half-float components
per channel, colour model 11) with
`cargo run --release -p fbtf-classic --example ubo_synthetic -- FILE.btf [SIDE [COMPONENTS]]`.

btf-extractor (`btf_extractor.Ubo2014`, the C++ header btf.hh behind a Cython loop over the
texels; it pins NumPy 1.26, so it runs in its own interpreter in a subprocess) reads the whole
file into memory at open and decodes an image texel by texel; fbtf (`fbtf.open_classic(FILE)`)
reads the headers at open and an image as one matrix product per file row. Times are medians of
`--repeat` calls after one warm-up call (the file cache warm). The comparison takes btf-extractor's
image of the same (view, light) and reports which row order it uses, how many values it clamps
to [0, 1] (btf.hh clamps the YUV → RGB result) and the largest difference elsewhere.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import fbtf

REPO = Path(__file__).resolve().parents[3]

BTFX = r"""
import sys, time, json, statistics
import numpy as np
from btf_extractor import Ubo2014
path, v, l, n, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
t = time.perf_counter(); btf = Ubo2014(path); t_open = time.perf_counter() - t
angles = {idx: a for a, idx in btf.angles_vs_index_dict.items()}
img = btf._angleindex_to_image_unsafe(l, v)
ts = []
for _ in range(n):
    t = time.perf_counter(); img = btf._angleindex_to_image_unsafe(l, v); ts.append(time.perf_counter() - t)
np.save(out, img)
print(json.dumps({"open": t_open, "image": statistics.median(ts), "angles": angles[(l, v)],
                  "shape": list(img.shape)}))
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


def btfx_image(py: str, path: Path, v: int, l: int, n: int) -> tuple[dict, np.ndarray]:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "img.npy"
        p = subprocess.run([py, "-c", BTFX, str(path), str(v), str(l), str(n), str(out)],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"btf-extractor failed: {p.stderr.strip()}")
        return json.loads(p.stdout), np.load(out)


def compare(ours: np.ndarray, theirs_bgr: np.ndarray) -> dict:
    """`ours`: fbtf's image in texel order (row j = 0 at the bottom), linear RGB. `theirs_bgr`:
    btf-extractor's, BGR. Finds the row order that matches and the differences where btf.hh did
    not clamp."""
    theirs = theirs_bgr[..., ::-1].astype(np.float64)
    ours = ours.astype(np.float64)
    inside = np.all((ours > 0.0) & (ours < 1.0), axis=-1)
    res = {"clamped_fraction": float(1.0 - inside.mean())}
    for name, o in (("btf-extractor row y = fbtf row j = y (file row H-1-y)", ours),
                    ("btf-extractor row y = file row y", ours[::-1])):
        m = inside if o is ours else inside[::-1]
        d = np.abs(o - theirs)[m]
        res[name] = float(d.max()) if d.size else float("nan")
        clip = np.clip(o, 0.0, 1.0)
        res[name + ", every value clamped to [0, 1]"] = float(np.abs(clip - theirs).max())
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("btf", type=Path)
    ap.add_argument("--view", type=int, default=75, help="file view index")
    ap.add_argument("--light", type=int, default=75, help="file light index")
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--btfx", default=os.environ.get("BTF_EXTRACTOR_PYTHON", str(REPO / "target" / "py-btfx" / "bin" / "python")))
    a = ap.parse_args()
    n = a.repeat

    t = time.perf_counter()
    c = fbtf.open_classic(a.btf)
    t_open = time.perf_counter() - t
    btfx = None
    if Path(a.btfx).is_file():
        try:
            btfx, theirs = btfx_image(a.btfx, a.btf, a.view, a.light, n)
        except RuntimeError as e:
            print(e, file=sys.stderr)
    else:
        print(f"btf-extractor: no interpreter at {a.btfx}", file=sys.stderr)
    if btfx:
        tl, pl, tv, pv = btfx["angles"]
        v, l = c.view_index(tv, pv), c.light_index(tl, pl)
    else:
        v, l = a.view, a.light
    t_image = median_time(lambda: c.image(v, l), n)
    ours = c.image(v, l)

    size = a.btf.stat().st_size
    print(f"\n{a.btf.name}: {size / 1e6:.1f} MB, {c.view_count} x {c.light_count} directions, "
          f"{ours.shape[1]}x{ours.shape[0]} texels, {os.cpu_count()} CPUs, median of {n}\n")
    print(f"{'':34} {'fbtf':>11} {'btf-extr.':>11}")
    print(f"{'open':34} {fmt(t_open)} {fmt(btfx['open']) if btfx else '        n/a'}")
    print(f"{'one whole image (float32)':34} {fmt(t_image)} {fmt(btfx['image']) if btfx else '        n/a'}")
    if btfx:
        print()
        for k, val in compare(ours, theirs).items():
            print(f"  {k}: {val:.3g}")


if __name__ == "__main__":
    main()
