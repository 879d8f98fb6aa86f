"""Hostile files raise `fbtf.FbtfError`, never crash the interpreter: every conformance fixture,
truncations and flipped bytes of a valid one; `validate` gives the golden findings."""

from __future__ import annotations

import json

import numpy as np
import pytest

import fbtf
from conftest import FIXTURES


def fixtures():
    out = sorted(FIXTURES.glob("*.fbtf"))
    assert out, f"no conformance fixtures in {FIXTURES}"
    return out


def read_everything(f: fbtf.File) -> None:
    """Every read the package offers, on every view, light and texel corner."""
    for level in f.levels:
        V, L, Hf, Wf, C = f.reflectance_shape(level)
        for v in range(V):
            f.mask(v, level)
            for l in range(L):
                f.flat_image(v, l, level, output="stored")
                if f.has_vdim(level):
                    f.image(v, l, level)
        f.flat_abrdf(0, 0, level)
        f.flat_abrdf(Wf - 1, Hf - 1, level)
        if f.has_vdim(level):
            f.abrdf(0, 0, level)
    for a in f.arrays:
        f.region(a["name"], level=a["level"])
    f.verify()


@pytest.mark.parametrize("path", fixtures(), ids=lambda p: p.stem)
def test_conformance_fixture_opens_or_raises_its_code(path):
    golden = json.loads(path.with_suffix(".json").read_text())["files"][0]
    errors = [x["code"] for x in golden["findings"] if x["severity"] == "error"]
    try:
        f = fbtf.open(path)
        read_everything(f)
    except fbtf.FbtfError as e:
        assert errors, f"{path.name} is valid but raised {e}"
        assert e.code in errors, f"{path.name}: raised {e.code} ({e}), golden {errors}"
    else:
        # what the reader does not check on reads are the layers' values (FB6xxx)
        assert all(c.startswith("FB6") for c in errors), f"{path.name} read without error, golden {errors}"
    # the validator: the golden findings (codes, severities, locations, messages)
    rep = fbtf.validate(path, deep=True)
    assert rep["valid"] == golden["valid"]
    key = lambda x: (x["code"], x["severity"], x["location"], x["message"])  # noqa: E731
    assert [key(x) for x in rep["findings"]] == [key(x) for x in golden["findings"]]


@pytest.mark.parametrize("name", ["valid-small", "valid-factorized", "valid-vdim-grid"])
def test_truncations_and_flipped_bytes_raise(tmp_path, name):
    path = FIXTURES / f"{name}.fbtf"
    base = path.read_bytes()
    read_everything(fbtf.open(path))
    rng = np.random.default_rng(11)
    cuts = sorted(set([0, 1, 11, 12, 63, 64, 65, len(base) - 1] + [int(x) for x in rng.integers(0, len(base), 40)]))
    for n in cuts:
        p = tmp_path / f"cut{n}.fbtf"
        p.write_bytes(base[:n])
        with pytest.raises(fbtf.FbtfError) as e:
            read_everything(fbtf.open(p))
        assert e.value.code is not None, f"truncated at {n}: {e.value}"
    raised, flips = 0, 300
    for k in range(flips):
        b = bytearray(base)
        b[int(rng.integers(0, len(b)))] ^= 1 << int(rng.integers(0, 8))
        p = tmp_path / "flip.fbtf"
        p.write_bytes(bytes(b))
        try:
            read_everything(fbtf.open(p))
        except fbtf.FbtfError as e:
            assert str(e), "an error says what was found"
            raised += 1
    # checksums cover the header, the index, every section and tile: a flip is caught unless it
    # lands where a reader does not look (zero padding, checked by `validate --deep` only)
    print(f"{name}: {raised} of {flips} flipped bytes raised")
    assert raised >= 0.9 * flips
