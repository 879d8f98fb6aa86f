"""`angles_to_image` against btf-extractor's (PyPI `btf-extractor`, UBO2003 zips) on the same
JPEG zip: the same pixels within the levels by which two JPEG decoders may differ (btf-extractor
decodes with libjpeg-turbo through simplejpeg, fbtf with the `image` crate's decoder).

btf-extractor pins NumPy 1.26, so it lives in its own virtual environment (made by
scripts/test-python; its interpreter is $BTF_EXTRACTOR_PYTHON or target/py-btfx/bin/python) and
this test runs it in a subprocess."""

from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

import fbtf
from conftest import REPO, missing, parse_name, run

DUMP = r"""
import sys, numpy as np
from btf_extractor import Ubo2003
btf = Ubo2003(sys.argv[1])
keys = sorted(btf.angles_set)
out = {}
for k in keys:
    out["%d_%d_%d_%d" % k] = btf.angles_to_image(*k)
np.savez(sys.argv[2], **out)
"""


def btfx_python() -> Path:
    p = Path(os.environ.get("BTF_EXTRACTOR_PYTHON", REPO / "target" / "py-btfx" / "bin" / "python"))
    if not p.is_file():
        missing(f"btf-extractor's interpreter is not at {p} (scripts/test-python installs it)")
    probe = subprocess.run([str(p), "-c", "import btf_extractor"], capture_output=True, text=True)
    if probe.returncode != 0:
        missing(f"btf-extractor cannot be imported by {p}: {probe.stderr.strip()}")
    return p


@pytest.fixture(scope="module")
def jpeg_zip(tmp_path_factory, dirs_file) -> Path:
    """A UBO2003-style zip: `tl015 pl060 tv030 pv090.jpg` at its root, made by `fbtf synth`."""
    d = tmp_path_factory.mktemp("jpg")
    run("synth", "tricot", "-o", d / "m", "--size", "16", "--directions", dirs_file, "--format", "jpg",
        "--vdim-grid", "none")
    z = d / "UBO_TRICOT16.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_STORED) as out:
        for p in sorted((d / "m" / "classic").rglob("*.jpg")):
            out.write(p, p.name)
    return z


def test_angles_to_image_equals_btf_extractor(jpeg_zip, tmp_path):
    py = btfx_python()
    npz = tmp_path / "btfx.npz"
    p = subprocess.run([str(py), "-c", DUMP, str(jpeg_zip), str(npz)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    theirs = np.load(npz)
    ours = fbtf.open_classic(jpeg_zip)
    assert len(theirs.files) == ours.view_count * ours.light_count
    hist = np.zeros(256, np.int64)
    for key in theirs.files:
        tl, pl, tv, pv = (int(x) for x in key.split("_"))
        a = ours.angles_to_image(tl, pl, tv, pv, bgr=True)
        b = theirs[key]
        assert a.shape == b.shape and a.dtype == b.dtype == np.uint8
        hist += np.bincount(np.abs(a.astype(int) - b.astype(int)).ravel(), minlength=256)
    n = int(hist.sum())
    within2 = hist[:3].sum() / n
    print(f"btf-extractor vs fbtf over {len(theirs.files)} JPEGs: levels apart -> values "
          f"{ {k: int(hist[k]) for k in np.nonzero(hist)[0]} } of {n}")
    # Two JPEG decoders round the IDCT and the chroma upsampling differently (libjpeg-turbo vs
    # the `image` crate's decoder): measured here, 98 % of the values equal, 1.8 % one or two
    # levels apart, 1 value in 62208 three levels apart.
    assert within2 >= 0.999, f"only {within2:.4%} of the values within 2 levels"
    assert np.nonzero(hist)[0].max() <= 3
    assert hist[0] / n >= 0.95
    # the file names parse the same way in both
    names = zipfile.ZipFile(jpeg_zip).namelist()
    assert {tuple(int(x) for x in parse_name(n)) for n in names} == {tuple(int(x) for x in k.split("_")) for k in theirs.files}
