"""The Mitsuba 3 BSDF (`fbtf.mitsuba`, scalar_rgb) against `fbtf render --cpu` of the same view
and light on the plane.

Two comparisons, both reported as the mean CIE76 ΔE of the 8-bit sRGB images:
* through Mitsuba's ray intersection, shading frames and the BSDF's `eval`, one ray per pixel
  centre (where `fbtf render` samples): the same computation, so the same image to rounding;
* through `mi.render` (a sheared orthographic camera that sees the plane as `fbtf render --shape
  plane` lays it out, the `direct` integrator, a box filter): each pixel is the mean over its
  area of jittered samples, where `fbtf render` takes the pixel centre. The bound is what that
  area average costs on this material (measured, see MAX_RENDER_DE)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fbtf
from conftest import missing, read_png, run

SIZE, TILES, SPP = 48, 2.0, 16
VIEW, LIGHT = (40.0, 30.0), (35.0, 200.0)
# mi.render averages each pixel's area (2/3 of a texel across here: 48 px for 2 tiles of 16
# texels) where fbtf render samples the centre. Measured on this material: mean ΔE76 0.56 at
# 16 spp (docs/python.md); the bound is under 3x that, far below the ΔE76 of the same image
# shifted by a third of a tile (checked below) or of a wrong frame or uv mapping.
MAX_RENDER_DE = 1.5
MAX_CENTRE_DE = 0.1


def srgb8_to_lab(img: np.ndarray) -> np.ndarray:
    """CIE L*a*b* (D65) of 8-bit sRGB pixels."""
    c = img.astype(np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750], [0.0193339, 0.1191920, 0.9503041]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1)


def mean_de76(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(srgb8_to_lab(a) - srgb8_to_lab(b), axis=-1).mean())


def vec(theta: float, phi: float) -> np.ndarray:
    t, p = math.radians(theta), math.radians(phi)
    return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])


@pytest.fixture(scope="module")
def mi():
    try:
        import mitsuba
    except ImportError as e:
        missing(f"mitsuba is not installed: {e}")
    mitsuba.set_variant("scalar_rgb")
    import fbtf.mitsuba

    fbtf.mitsuba.register()
    return mitsuba


@pytest.fixture(scope="module")
def reference(material, tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "cpu.png"
    run("render", material, "-o", out, "--cpu", "--view", f"{VIEW[0]},{VIEW[1]}",
        "--light", f"{LIGHT[0]},{LIGHT[1]}", "--size", f"{SIZE}x{SIZE}", "--tiles", TILES, "--shape", "plane")
    return read_png(out)


def scene_dict(mi, material, spp):
    cam = vec(*VIEW)
    # orthographic rays along -cam whose image axes are the plane's x and y: the plane laid out
    # as fbtf render --shape plane does (Mitsuba's camera x points left, hence -0.5)
    m = np.eye(4)
    m[:3, 0] = [-0.5, 0.0, 0.0]
    m[:3, 1] = [0.0, 0.5, 0.0]
    m[:3, 2] = -cam
    m[:3, 3] = np.array([0.5, 0.5, 0.0]) + 2.0 * cam
    return {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": {
            "type": "orthographic",
            "to_world": mi.ScalarTransform4f(m.tolist()),
            "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "pixel_format": "rgb",
                     "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp},
        },
        # the rectangle [-1, 1]^2 moved onto [0, 1]^2: uv = (x, y)
        "plane": {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f().translate([0.5, 0.5, 0.0]).scale([0.5, 0.5, 1.0]),
            "bsdf": {"type": "fbtf", "filename": str(material), "tiles": TILES},
        },
        "light": {"type": "directional", "direction": (-vec(*LIGHT)).tolist(),
                  "irradiance": {"type": "rgb", "value": 1.0}},
    }


def test_pixel_centres_through_mitsuba_equal_fbtf_render(mi, material, reference, tmp_path):
    scene = mi.load_dict(scene_dict(mi, material, 1))
    bsdf = scene.shapes()[0].bsdf()
    cam, light = vec(*VIEW), vec(*LIGHT)
    out = np.zeros((SIZE, SIZE, 3), np.float32)
    ctx = mi.BSDFContext()
    for gy in range(SIZE):
        for gx in range(SIZE):
            u, v = (gx + 0.5) / SIZE, 1.0 - (gy + 0.5) / SIZE
            o = np.array([u, v, 0.0]) + 2.0 * cam
            si = scene.ray_intersect(mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*(-cam))))
            assert si.is_valid()
            assert abs(si.uv[0] - u) < 1e-5 and abs(si.uv[1] - v) < 1e-5
            wo = si.to_local(mi.Vector3f(*light))
            out[gy, gx] = np.array(bsdf.eval(ctx, si, wo))
    got = fbtf.linear_to_srgb8(out)
    de = mean_de76(got, reference)
    print(f"Mitsuba BSDF at pixel centres vs fbtf render --cpu: mean ΔE76 {de:.4f}")
    assert de <= MAX_CENTRE_DE
    assert np.abs(got.astype(int) - reference.astype(int)).max() <= 1


def test_mitsuba_render_of_the_plane_matches_fbtf_render(mi, material, reference, tmp_path):
    scene = mi.load_dict(scene_dict(mi, material, SPP))
    img = np.array(mi.render(scene), dtype=np.float32)
    got = fbtf.linear_to_srgb8(np.ascontiguousarray(img[..., :3]))
    from PIL import Image

    Image.fromarray(got).save(tmp_path / "mitsuba.png")
    de = mean_de76(got, reference)
    print(f"mi.render ({SPP} spp) vs fbtf render --cpu: mean ΔE76 {de:.2f} (bound {MAX_RENDER_DE})")
    assert de <= MAX_RENDER_DE
    # the test can fail: the same render under another light is far from the reference
    assert mean_de76(got, np.roll(reference, SIZE // 3, axis=1)) > 2 * de


def test_bsdf_sampling_and_bounds(mi, material):
    bsdf = mi.load_dict({"type": "fbtf", "filename": str(material), "tiles": 1.0})
    si = mi.SurfaceInteraction3f()
    si.uv = mi.Point2f(0.3, 0.6)
    si.wi = mi.Vector3f(*vec(20.0, 10.0))
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    ctx = mi.BSDFContext()
    bs, w = bsdf.sample(ctx, si, 0.5, mi.Point2f(0.3, 0.7))
    assert bs.pdf > 0 and bs.wo[2] > 0
    f = bsdf.eval(ctx, si, bs.wo)
    np.testing.assert_allclose(np.array(w), np.array(f) / bs.pdf, rtol=1e-5)
    assert abs(bsdf.pdf(ctx, si, bs.wo) - bs.pdf) < 1e-6
    # below the surface: nothing
    assert np.all(np.array(bsdf.eval(ctx, si, mi.Vector3f(0.3, 0.0, -0.9))) == 0)
    # the sampler itself is the renderer's: its value at a measured pair is that pair's image
    s = fbtf.open(material).sampler()
    x, y = 0.3, 0.6
    r = s.sample(x, y, tuple(vec(20.0, 10.0)), tuple(bs.wo))
    np.testing.assert_allclose(np.array(f), r, rtol=1e-6)
    many = s.sample_many(np.array([[x, y]], np.float32), np.array([vec(20.0, 10.0)], np.float32),
                         np.array([list(bs.wo)], np.float32))
    np.testing.assert_allclose(many[0], r, rtol=1e-6)
