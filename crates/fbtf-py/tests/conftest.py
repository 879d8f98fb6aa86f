"""Shared fixtures: the `fbtf` command (built by scripts/test-python), a small synthesized material
with its classic images, its export, and a compressed copy. Everything is generated at test time
under pytest's temporary folder."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]
FIXTURES = REPO / "fixtures" / "conformance"
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")

# 9 views and lights: the zenith and two rings, enough for the 3 x 3 blending of the renderer.
DIRECTIONS = [(0, 0)] + [(30, p) for p in (0, 90, 180, 270)] + [(60, p) for p in (45, 135, 225, 315)]

NAME = re.compile(r"tl(\d+(?:\.\d+)?) pl(\d+(?:\.\d+)?) tv(\d+(?:\.\d+)?) pv(\d+(?:\.\d+)?)\.")


def missing(what: str) -> None:
    """Skip a test that lacks a tool, or fail it under CI=true (CI must have every tool)."""
    if IN_CI:
        pytest.fail(f"{what} (CI=true: a missing tool is a failure)")
    pytest.skip(what)


def fbtf_bin() -> Path:
    p = Path(os.environ.get("FBTF_BIN", REPO / "target" / "debug" / "fbtf"))
    if not p.is_file():
        missing(f"the fbtf command is not built at {p} (cargo build -p fbtf-cli, or set FBTF_BIN)")
    return p


def run(*args: object) -> subprocess.CompletedProcess:
    """Run the `fbtf` command; fail with its stderr if it fails."""
    cmd = [str(fbtf_bin())] + [str(a) for a in args]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stderr}")
    return p


def parse_name(name: str):
    """(tl, pl, tv, pv) of a UBO2003 file name."""
    m = NAME.search(name)
    assert m, name
    return tuple(float(x) for x in m.groups())


def read_png(path: Path) -> np.ndarray:
    """An image file as uint8 [H, W, 3], row 0 at the top (as stored)."""
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


@pytest.fixture(scope="session")
def dirs_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("dirs") / "dirs.txt"
    p.write_text("".join(f"{t} {ph}\n" for t, ph in DIRECTIONS))
    return p


@pytest.fixture(scope="session")
def synth(tmp_path_factory, dirs_file) -> Path:
    """`fbtf synth tricot --size 16` on the 9 directions: DIR/tricot.fbtf and DIR/classic/."""
    d = tmp_path_factory.mktemp("synth") / "tricot"
    run("synth", "tricot", "-o", d, "--size", "16", "--directions", dirs_file)
    return d


@pytest.fixture(scope="session")
def material(synth) -> Path:
    return synth / "tricot.fbtf"


@pytest.fixture(scope="session")
def compressed(material, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("compressed") / "tricot-c4.fbtf"
    run("compress", material, "-o", out, "--components", "4")
    return out


def export(path: Path, out: Path, *extra: str) -> dict:
    """`fbtf export` into `out`: {(tl, pl, tv, pv): file path}."""
    run("export", path, "-o", out, *extra)
    return {parse_name(p.name): p for p in out.glob("*.png")}
