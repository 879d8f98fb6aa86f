"""Reading `.fbtf` files: metadata, and images and ABRDFs equal to `fbtf export`'s output byte for
byte, on a stored and on a compressed (factorized, spec §9.11) file."""

from __future__ import annotations

import numpy as np
import pytest

import fbtf
from conftest import DIRECTIONS, export, read_png


def test_metadata(material):
    f = fbtf.open(material)
    assert f.view_count == f.light_count == len(DIRECTIONS)
    assert f.views.shape == (len(DIRECTIONS), 2)
    np.testing.assert_allclose(f.views, np.array(DIRECTIONS, float))
    v = f.view_vectors
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-12)
    th, ph = np.radians(f.views[:, 0]), np.radians(f.views[:, 1])
    np.testing.assert_allclose(v, np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], 1), atol=1e-12)
    assert f.reference_size == (16, 16) and f.flat_size[0] > 0
    assert f.encoding_name == "u8_srgb"
    assert f.channels == ["R", "G", "B"]
    assert f.levels == [0]
    assert not f.is_factorized() and f.has_vdim()
    assert f.version == (1, 0)
    assert f.metadata["material"]["name"] == "tricot"
    names = {a["name"] for a in f.arrays}
    assert {"reflectance", "mask", "vdim_ref", "vdim_offset"} <= names
    assert f.reflectance_shape() == [9, 9, f.flat_size[1], f.flat_size[0], 3]
    assert "9 views x 9 lights" in repr(f)


def check_export_equal(path, tmp_path):
    """Every image and a set of ABRDFs against the PNGs `fbtf export` writes."""
    f = fbtf.open(path)
    files = export(path, tmp_path / "exp")
    assert len(files) == f.view_count * f.light_count
    w, h = f.reference_size
    images = {}
    for (tl, pl, tv, pv), p in files.items():
        v, l = f.view_index(tv, pv), f.light_index(tl, pl)
        png = np.flipud(read_png(p))  # texel order
        got = f.image(v, l, output="srgb")
        assert got.dtype == np.uint8 and got.shape == (h, w, 3)
        np.testing.assert_array_equal(got, png, err_msg=f"image view {v} light {l}")
        # angles_to_image: btf-extractor's arguments and orientation (row 0 at the top)
        top = f.angles_to_image(tl, pl, tv, pv)
        np.testing.assert_array_equal(top, read_png(p))
        np.testing.assert_array_equal(f.angles_to_image(tl, pl, tv, pv, bgr=True), read_png(p)[..., ::-1])
        images[v, l] = png
    # the linear image encodes to the same codes
    lin = f.image(2, 3)
    assert lin.dtype == np.float32
    np.testing.assert_array_equal(fbtf.linear_to_srgb8(lin), images[2, 3])
    for i, j in [(0, 0), (15, 0), (0, 15), (15, 15), (7, 3), (4, 11)]:
        a = f.abrdf(i, j, output="srgb")
        assert a.shape == (f.view_count, f.light_count, 3)
        want = np.stack([np.stack([images[v, l][j, i] for l in range(f.light_count)]) for v in range(f.view_count)])
        np.testing.assert_array_equal(a, want, err_msg=f"abrdf ({i}, {j})")
        np.testing.assert_array_equal(fbtf.linear_to_srgb8(f.abrdf(i, j)), want)
    return f


def test_image_and_abrdf_equal_export(material, tmp_path):
    check_export_equal(material, tmp_path)


def test_compressed_file_reads_through_the_same_calls(compressed, tmp_path):
    f = check_export_equal(compressed, tmp_path)
    names = {a["name"] for a in f.arrays}
    assert "factor_spatial" in names
    # tricot casts shadows: stored as factor_visibility (version 1.4) by `--shadows auto`
    assert f.is_factorized() and f.version == ((1, 4) if "factor_visibility" in names else (1, 1))
    # flat reads decode the factors; stored output is the encoding's codes
    img = f.flat_image(0, 0, output="stored")
    assert img.dtype == np.uint8
    np.testing.assert_array_equal(img, f.flat_image(0, 0, output="srgb"))
    np.testing.assert_array_equal(fbtf.linear_to_srgb8(f.flat_image(0, 0)), img)


def test_shadowed_file_reads_through_the_same_calls(material, tmp_path):
    """`fbtf.compress(shadows="on")` stores `factor_visibility` (annex FZ.1.7, version 1.4): every
    read multiplies it in, as `fbtf export` does; "off" writes none; a bad value is refused."""
    on, off = tmp_path / "on.fbtf", tmp_path / "off.fbtf"
    fbtf.compress(material, on, components=4, shadows="on")
    fbtf.compress(material, off, components=4, shadows="off")
    f = check_export_equal(on, tmp_path / "on")
    assert f.version == (1, 4) and "factor_visibility" in {a["name"] for a in f.arrays}
    g = fbtf.open(off)
    assert g.version == (1, 1) and "factor_visibility" not in {a["name"] for a in g.arrays}
    with pytest.raises(fbtf.FbtfError, match="shadows"):
        fbtf.compress(material, tmp_path / "x.fbtf", shadows="maybe")


def test_compress_rounds_spatial_factors_unless_told_not_to(material, tmp_path):
    """`quantization` (annex FZ.5) is recorded in the report; rounding makes the factors smaller,
    0 keeps the nearest f16; `iterations` is passed on; a fraction outside 0..1 is refused."""
    plain = fbtf.compress(material, tmp_path / "plain.fbtf", components=4, quantization=0.0)
    rounded = fbtf.compress(material, tmp_path / "rounded.fbtf", components=4, iterations=2)
    assert plain["quantization"] == 0.0 and rounded["quantization"] == 0.02
    assert rounded["factor_bytes"] < plain["factor_bytes"]
    with pytest.raises(fbtf.FbtfError, match="quantization"):
        fbtf.compress(material, tmp_path / "x.fbtf", quantization=2.0)


def test_cast_offsets_read_through_the_same_calls(material, tmp_path):
    """`fbtf.compress(vdim="cast")` (spec §9.12): the offsets are left out of the file and cast
    from its heightfield on read; `vdim_offset` and the rebuilt images match the stored ones'."""
    stored, cast = tmp_path / "stored.fbtf", tmp_path / "cast.fbtf"
    # without factor_visibility (version 1.4), so that the cast's own version shows
    fbtf.compress(material, stored, components=4, shadows="off")
    rep = fbtf.compress(material, cast, components=4, vdim="cast", shadows="off")
    assert rep["vdim_cast"][0]["rays"] == 1 and rep["vdim_cast"][0]["max_difference"] <= 1 / 32 + 1e-6
    fs, fc = fbtf.open(stored), fbtf.open(cast)
    assert fc.version == (1, 2) and fc.has_vdim()
    assert "vdim_offset" not in {a["name"] for a in fc.arrays}
    Wf = fc.reflectance_shape()[3]
    for v in range(fc.view_count):
        np.testing.assert_allclose(fc.vdim_offset(v), fs.vdim_offset(v), atol=(1 / 32 + 2e-3) / Wf)
    with pytest.raises(fbtf.FbtfError, match="vdim"):
        fbtf.compress(material, tmp_path / "x.fbtf", vdim="guess")
    # the renderer's layers only: the geometry images go, the mesh the cast reads stays
    lean = tmp_path / "lean.fbtf"
    rep = fbtf.compress(material, lean, components=4, vdim="cast", render_layers_only=True, shadows="off")
    names = {a["name"] for a in fbtf.open(lean).arrays}
    assert not any(n.startswith("geom_") for n in names) and "vdim_cast" in names
    assert rep["output_bytes"] == lean.stat().st_size < cast.stat().st_size


def test_flat_reads_equal_export_flat(material, tmp_path):
    f = fbtf.open(material)
    files = export(material, tmp_path / "flat", "--flat")
    for (tl, pl, tv, pv), p in files.items():
        v, l = f.view_index(tv, pv), f.light_index(tl, pl)
        np.testing.assert_array_equal(f.flat_image(v, l, output="srgb"), np.flipud(read_png(p)))
        np.testing.assert_array_equal(f.flat_image(v, l, output="stored"), np.flipud(read_png(p)))
    for v in range(f.view_count):
        t, ph = f.views[v]
        name = f"tv{int(t):03d} pv{int(ph):03d}.png"
        m = np.flipud(read_png(tmp_path / "flat" / "masks" / name)[..., 0]) > 0
        np.testing.assert_array_equal(f.mask(v), m)


def test_flat_abrdf_region_and_layers(material):
    f = fbtf.open(material)
    V, L, Hf, Wf, C = f.reflectance_shape()
    box = f.read_reflectance([0, 0, 0, 0, 0], [V, L, Hf, Wf, C], output="stored")
    assert box.shape == (V, L, Hf, Wf, C) and box.dtype == np.uint8
    for x, y in [(0, 0), (Wf - 1, Hf - 1), (3, 7)]:
        np.testing.assert_array_equal(f.flat_abrdf(x, y, output="stored"), box[:, :, y, x, :])
        np.testing.assert_array_equal(f.flat_abrdf(x, y), fbtf.srgb8_to_linear(box[:, :, y, x, :]))
    np.testing.assert_array_equal(f.flat_image(4, 5, output="stored"), box[4, 5])
    np.testing.assert_array_equal(f.region("reflectance", [1, 2, 0, 0, 0], [1, 1, Hf, Wf, C])[0, 0], box[1, 2])
    # VDIM: R + Δ, and the parts
    vr, vo = f.vdim_ref(), f.vdim_offset(3)
    assert vr.shape == (16, 16, 2) and vo.shape == (16, 16, 2)
    np.testing.assert_array_equal(f.vdim(3), vr + vo)
    assert f.region("mask").dtype == np.bool_
    np.testing.assert_array_equal(f.region("mask")[5], f.mask(5))
    assert f.height() is not None and f.height().dtype == np.float32
    f.verify()


def test_usage_errors_are_fbtf_errors(material):
    f = fbtf.open(material)
    with pytest.raises(fbtf.FbtfError) as e:
        f.image(99, 0)
    assert e.value.kind == "usage" and e.value.code is None
    with pytest.raises(fbtf.FbtfError, match="outside"):
        f.abrdf(16, 0)
    with pytest.raises(fbtf.FbtfError):
        f.angles_to_image(10, 0, 0, 0)  # no light at θ = 10°
    with pytest.raises(fbtf.FbtfError, match="output"):
        f.image(0, 0, output="bgr")
    with pytest.raises(fbtf.FbtfError):
        f.region("no_such_array")
    with pytest.raises(fbtf.FbtfError) as e:
        fbtf.open(material.parent / "does-not-exist.fbtf")
    assert e.value.kind == "io"
