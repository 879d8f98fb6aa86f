"""Classic inputs (`fbtf.open_classic`): a folder, a zip and a manifest of Bonn-style images give
the same images and ABRDFs, equal to the files' own pixels; problems are reported by file name;
`fbtf.convert` wraps `fbtf convert`."""

from __future__ import annotations

import csv
import zipfile

import numpy as np
import pytest

import fbtf
from conftest import DIRECTIONS, FIXTURES, parse_name, read_png


def sources(synth, tmp_path):
    folder = synth / "classic"
    files = sorted(folder.rglob("*.png"))
    zpath = tmp_path / "classic.zip"
    with zipfile.ZipFile(zpath, "w", zipfile.ZIP_STORED) as z:
        for p in files:
            z.write(p, p.relative_to(folder).as_posix())
    manifest = tmp_path / "manifest.csv"
    with manifest.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["path", "theta_l", "phi_l", "theta_v", "phi_v"])
        for p in files:
            tl, pl, tv, pv = parse_name(p.name)
            w.writerow([str(p), tl, pl, tv, pv])
    return folder, zpath, manifest, files


def test_folder_zip_and_manifest_read_the_same(synth, tmp_path):
    folder, zpath, manifest, files = sources(synth, tmp_path)
    sets = [fbtf.open_classic(s) for s in (folder, zpath, manifest)]
    ref = sets[0]
    assert ref.view_count == ref.light_count == len(DIRECTIONS)
    assert ref.reference_size == (16, 16)
    assert ref.format == "png"
    np.testing.assert_allclose(ref.views, np.array(DIRECTIONS, float))
    np.testing.assert_allclose(np.linalg.norm(ref.light_vectors, axis=1), 1.0)
    pixels = {}
    for p in files:
        tl, pl, tv, pv = parse_name(p.name)
        v, l = ref.view_index(tv, pv), ref.light_index(tl, pl)
        pixels[v, l] = np.flipud(read_png(p))
        for s in sets:
            np.testing.assert_array_equal(s.image(v, l, output="srgb"), pixels[v, l])
            np.testing.assert_array_equal(s.angles_to_image(tl, pl, tv, pv), read_png(p))
        np.testing.assert_array_equal(ref.angles_to_image(tl, pl, tv, pv, bgr=True), read_png(p)[..., ::-1])
        assert p.name in ref.file_name(v, l)
    np.testing.assert_array_equal(fbtf.linear_to_srgb8(ref.image(1, 2)), pixels[1, 2])
    texels = [(0, 0), (15, 15), (3, 9)]
    many = [s.abrdfs(texels, output="srgb") for s in sets]
    for t, (i, j) in enumerate(texels):
        want = np.stack([np.stack([pixels[v, l][j, i] for l in range(ref.light_count)]) for v in range(ref.view_count)])
        for s, m in zip(sets, many):
            np.testing.assert_array_equal(s.abrdf(i, j, output="srgb"), want)
            np.testing.assert_array_equal(m[t], want)


def test_classic_equals_the_converted_file_on_a_flat_relief(synth, tmp_path):
    """A flat relief (no parallax) converts losslessly: the classic set and the file agree."""
    out = tmp_path / "flat.fbtf"
    s = fbtf.convert(synth / "classic", out)
    assert s["convert"]["views"] == len(DIRECTIONS) and s["output"] == str(out)
    f, c = fbtf.open(out), fbtf.open_classic(synth / "classic")
    np.testing.assert_array_equal(f.views, c.views)
    for v, l in [(0, 0), (4, 7), (8, 8)]:
        np.testing.assert_array_equal(f.image(v, l, output="srgb"), c.image(v, l, output="srgb"))
    np.testing.assert_array_equal(f.abrdf(5, 6, output="srgb"), c.abrdf(5, 6, output="srgb"))
    comp = fbtf.compress(out, tmp_path / "flat-c4.fbtf", components=4)
    assert comp["output_bytes"] > 0 and fbtf.open(tmp_path / "flat-c4.fbtf").is_factorized()


def test_problems_are_reported_by_file_name(synth, tmp_path):
    folder = tmp_path / "holes"
    folder.mkdir()
    files = sorted((synth / "classic").rglob("*.png"))
    for p in files[1:]:
        (folder / p.name).write_bytes(p.read_bytes())
    (folder / files[3].name).write_bytes(b"not a png")
    with pytest.raises(fbtf.FbtfError) as e:
        fbtf.open_classic(folder)
    assert e.value.kind == "import"
    assert files[0].name.rsplit(".", 1)[0] in str(e.value) and "missing" in str(e.value)
    assert files[3].name in str(e.value)
    (folder / files[3].name).write_bytes(files[3].read_bytes())
    s = fbtf.open_classic(folder, allow_missing=True)
    assert len(s.filled) == 1
    with pytest.raises(fbtf.FbtfError, match="outside"):
        s.abrdf(16, 0)
    with pytest.raises(fbtf.FbtfError):
        s.image(0, 99)
    with pytest.raises(fbtf.FbtfError):
        fbtf.open_classic(tmp_path / "nothing-here")


def test_convert_a_btf_with_its_stored_height_map(tmp_path):
    """`fbtf.convert(x.btf, stored_height=True)` takes the relief from an FMF12 file's own map
    (`fbtf convert --stored-height`); without a scale, without a map or with a second relief it
    is refused by name."""
    ubo = FIXTURES.parent / "ubo"
    out = tmp_path / "fmf12.fbtf"
    s = fbtf.convert(ubo / "fmf12.btf", out, stored_height=True, height_scale=0.1)
    assert "stored in fmf12.btf" in str(s["mesostructure"]), s
    f = fbtf.open(out)
    assert f.views.shape[0] == s["convert"]["views"]
    with pytest.raises(fbtf.FbtfError, match="stored_height needs height_scale"):
        fbtf.convert(ubo / "fmf12.btf", tmp_path / "a.fbtf", stored_height=True)
    with pytest.raises(fbtf.FbtfError, match="stores no height map"):
        fbtf.convert(ubo / "dfmf.btf", tmp_path / "b.fbtf", stored_height=True, height_scale=0.1)
    with pytest.raises(fbtf.FbtfError, match="give none of height, mesh and estimate_height"):
        fbtf.convert(ubo / "fmf12.btf", tmp_path / "c.fbtf", stored_height=True, height_scale=0.1, estimate_height="ao")
    assert not (tmp_path / "a.fbtf").exists() and not (tmp_path / "b.fbtf").exists()
