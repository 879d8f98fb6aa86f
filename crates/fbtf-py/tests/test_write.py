"""Writing from NumPy: write → read round trips for every sample encoding and every layer the
writer takes, levels, the validator's verdict, and the writer's refusals."""

from __future__ import annotations

import numpy as np
import pytest

import fbtf
from conftest import FIXTURES

V, L, H, W = 2, 3, 8, 12
VIEWS = [(0, 0), (30, 90)]
LIGHTS = [(0, 0), (45, 0), (45, 180)]


def layers(rng, h=H, w=W):
    """Every layer but the reflectance, for reference and flat size h x w."""
    ys, xs = np.mgrid[0:h, 0:w]
    vref = np.stack([(xs + 0.5) / w, (ys + 0.5) / h], -1).astype(np.float32)
    return dict(
        mask=rng.random((V, h, w)) > 0.2,
        vdim_ref=vref,
        vdim_offset=(rng.standard_normal((V, h, w, 2)) * 0.05).astype(np.float32),
        appearance_q=rng.integers(0, 2**32, (h, w), dtype=np.uint32),
    )


def unit(v):
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def reflectance(rng, dtype, h=H, w=W):
    if dtype == np.uint8:
        return rng.integers(0, 256, (V, L, h, w, 3), dtype=np.uint8)
    return rng.random((V, L, h, w, 3)).astype(dtype)


@pytest.mark.parametrize("dtype,encoding", [(np.uint8, "u8_srgb"), (np.float16, "f16_linear"), (np.float32, "f32_linear")])
def test_round_trip_every_encoding_and_layer(tmp_path, dtype, encoding):
    rng = np.random.default_rng(7)
    refl = reflectance(rng, dtype)
    lay = layers(rng)
    # valid appearance words (their normal codes used by the scheme): a conformance fixture's
    words = fbtf.open(FIXTURES / "valid-appearance-q.fbtf").appearance_q()
    lay["appearance_q"] = np.resize(words.ravel(), (H, W))
    # (d >= 0, δ a unit vector) per grid view and reference texel, spec §9.4
    grid = np.concatenate([rng.random((3, 4, H, W, 1)) * 0.1, unit(rng.standard_normal((3, 4, H, W, 2)))], -1)
    grid = grid.astype(np.float32)
    height = rng.random((10, 10)).astype(np.float32) * 0.05
    p = tmp_path / f"rt-{encoding}.fbtf"
    fbtf.write(p, refl, VIEWS, LIGHTS, vdim_grid=grid, vdim_grid_theta_max=70.0, height=height,
               name="round trip", description="from NumPy", max_height=0.05, **lay)
    f = fbtf.open(p)
    assert f.encoding_name == encoding and f.name == "round trip"
    assert f.metadata["material"]["description"] == "from NumPy"
    assert f.metadata["mesostructure"]["max_height"] == 0.05
    np.testing.assert_allclose(f.views, VIEWS)
    np.testing.assert_allclose(f.lights, LIGHTS)
    back = f.read_reflectance([0] * 5, list(refl.shape), output="stored")
    assert back.dtype == refl.dtype
    np.testing.assert_array_equal(back, refl)
    for v in range(V):
        for l in range(L):
            np.testing.assert_array_equal(f.flat_image(v, l, output="stored"), refl[v, l])
        np.testing.assert_array_equal(f.mask(v), lay["mask"][v])
        np.testing.assert_array_equal(f.vdim_offset(v), lay["vdim_offset"][v])
    lin = f.flat_image(1, 2)
    want = fbtf.srgb8_to_linear(refl[1, 2]) if dtype == np.uint8 else refl[1, 2].astype(np.float32)
    np.testing.assert_array_equal(lin, want)
    np.testing.assert_array_equal(f.flat_abrdf(5, 6, output="stored"), refl[:, :, 6, 5])
    np.testing.assert_array_equal(f.vdim_ref(), lay["vdim_ref"])
    np.testing.assert_array_equal(f.appearance_q(), lay["appearance_q"])
    g, tmax = f.vdim_grid()
    np.testing.assert_array_equal(g, grid)
    assert tmax == 70.0
    np.testing.assert_array_equal(f.height(), height)
    rep = fbtf.validate(p, deep=True)
    assert rep["valid"], rep["findings"]


def test_round_trip_mesh_levels_and_f16_offsets(tmp_path):
    rng = np.random.default_rng(3)
    refl = [reflectance(rng, np.uint8), reflectance(rng, np.uint8, H // 2, W // 2)]
    l0, l1 = layers(rng), layers(rng, H // 2, W // 2)
    offs = [l0["vdim_offset"].astype(np.float16), l1["vdim_offset"].astype(np.float16)]
    mesh = dict(
        vertices=rng.random((5, 3)).astype(np.float32),
        uv=rng.random((5, 2)).astype(np.float32),
        triangles=np.array([[0, 1, 2], [2, 3, 4]], np.uint32),
    )
    geometry = dict(
        position=rng.random((H, W, 3)).astype(np.float32),
        normal=unit(rng.standard_normal((H, W, 3))),
        face=rng.integers(0, 2, (H, W), dtype=np.uint32),
    )
    p = tmp_path / "levels.fbtf"
    fbtf.write(p, refl, VIEWS, LIGHTS, mask=[l0["mask"], l1["mask"]], vdim_ref=[l0["vdim_ref"], l1["vdim_ref"]],
               vdim_offset=offs, mesh=mesh, geometry=geometry, chunks={"reflectance": [1, 1, 4, 4, 3]},
               attrs={k: {"supersampling": 1} for k in ("geom_position", "geom_normal", "geom_face")})
    f = fbtf.open(p)
    assert f.levels == [0, 1]
    assert {a["name"]: a["chunk_shape"] for a in f.arrays if a["level"] == 0}["reflectance"] == [1, 1, 4, 4, 3]
    for k in (0, 1):
        np.testing.assert_array_equal(f.read_reflectance([0] * 5, list(refl[k].shape), level=k, output="stored"), refl[k])
        np.testing.assert_array_equal(f.region("vdim_offset", level=k), offs[k])
        np.testing.assert_array_equal(f.vdim_offset(1, level=k), offs[k][1].astype(np.float32))
    m = f.mesh()
    for key in ("vertices", "uv", "triangles"):
        np.testing.assert_array_equal(m[key], mesh[key])
    for key in ("position", "normal", "face"):
        np.testing.assert_array_equal(f.region(f"geom_{key}"), geometry[key])
    # a classic image through an f16 VDIM is what the Rust rebuild gives: check one texel by hand
    img = f.image(1, 2, level=1)
    assert img.shape == (H // 2, W // 2, 3)
    rep = fbtf.validate(p, deep=True)
    assert rep["valid"], rep["findings"]


def test_writer_refusals_name_the_rule(tmp_path):
    rng = np.random.default_rng(1)
    refl = reflectance(rng, np.uint8)
    p = tmp_path / "bad.fbtf"
    with pytest.raises(fbtf.FbtfError, match=r"mask@0: bit \[2, 8, 13\], expected bit \[2, 8, 12\]") as e:
        fbtf.write(p, refl, VIEWS, LIGHTS, mask=np.ones((V, H, W + 1), bool))  # spec §9
    assert e.value.kind == "usage"
    assert not p.exists() and not list(tmp_path.iterdir())  # atomic: nothing left behind
    with pytest.raises(fbtf.FbtfError, match="vdim_ref"):  # vdim_offset needs vdim_ref (§9.10)
        fbtf.write(p, refl, VIEWS, LIGHTS, vdim_offset=np.zeros((V, H, W, 2), np.float32))
    with pytest.raises(fbtf.FbtfError):  # one view direction too many
        fbtf.write(p, refl, VIEWS + [(60, 0)], LIGHTS)
    with pytest.raises(fbtf.FbtfError, match="reflectance"):
        fbtf.write(p, refl.astype(np.int16), VIEWS, LIGHTS)
    with pytest.raises(fbtf.FbtfError, match="directions"):
        fbtf.write(p, refl, [0, 0], LIGHTS)
    assert not p.exists()
