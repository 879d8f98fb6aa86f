"""Render a `.fbtf` material on a sphere under a directional light with Mitsuba 3 (scalar_rgb).

    fbtf synth tricot -o out/tricot --size 64
    python crates/fbtf-py/examples/sphere.py out/tricot/tricot.fbtf sphere.png --view 45,30 --light 30,200

The BSDF is `fbtf.mitsuba` (3 nearest views x 3 nearest lights, each view through its VDIM);
the camera is orthographic along the view direction and the light directional of irradiance 1,
as `fbtf render --shape sphere` draws it. Scalar mode evaluates the BSDF in Python per sample:
keep the image small (128² at 4 samples per pixel takes about 10 s).
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def direction(s: str) -> np.ndarray:
    t, p = (math.radians(float(x)) for x in s.split(","))
    return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])


def scene(mi, material: str, size: int, spp: int, view: np.ndarray, light: np.ndarray, tiles: float) -> dict:
    up = [0.0, 0.0, 1.0] if abs(view[2]) < 0.99 else [0.0, 1.0, 0.0]
    return {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": {
            "type": "orthographic",
            "to_world": mi.ScalarTransform4f().look_at(origin=(3.0 * view).tolist(), target=[0, 0, 0], up=up)
            @ mi.ScalarTransform4f().scale([1.05, 1.05, 1.0]),
            "film": {"type": "hdrfilm", "width": size, "height": size, "pixel_format": "rgb",
                     "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp},
        },
        "sphere": {
            "type": "sphere",
            # Mitsuba's sphere: u = azimuth / 2π, v = polar angle / π; tiles/2 along v keeps the
            # texels square at the equator
            "bsdf": {"type": "fbtf", "filename": material, "tiles": tiles, "tiles_v": tiles / 2},
        },
        "light": {"type": "directional", "direction": (-light).tolist(),
                  "irradiance": {"type": "rgb", "value": 1.0}},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("material")
    ap.add_argument("output", help="PNG file")
    ap.add_argument("--view", default="45,30", help="θ,φ in degrees (towards the viewer)")
    ap.add_argument("--light", default="30,200", help="θ,φ in degrees (towards the light)")
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--tiles", type=float, default=8.0, help="tile repetitions around the equator")
    a = ap.parse_args()

    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    import fbtf.mitsuba

    fbtf.mitsuba.register()
    s = mi.load_dict(scene(mi, a.material, a.size, a.spp, direction(a.view), direction(a.light), a.tiles))
    img = np.array(mi.render(s), dtype=np.float32)[..., :3]
    from PIL import Image

    Image.fromarray(fbtf.linear_to_srgb8(np.ascontiguousarray(img))).save(a.output)
    print(f"wrote {a.output}")


if __name__ == "__main__":
    main()
