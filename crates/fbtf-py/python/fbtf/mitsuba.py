"""A Mitsuba 3 BSDF that renders a ``.fbtf`` Flat-BTF with its parallax.

Per intersection the surface ``uv`` (scaled by ``tiles``) gives the point of the reference plane,
the local view and light directions pick the 3 nearest measured views × 3 nearest lights of their
Delaunay triangulations with barycentric weights, each view looks the point up through its own
VDIM, and each sample is bilinear in flat space: the same Rust function that ``fbtf render
--mode btf`` runs on the CPU (``fbtf_gpu::cpu::btf_sample``, through :meth:`fbtf.Sampler.sample`).

The measured values of a BTF are what a camera saw under a light of unit irradiance: they already
hold the light's foreshortening, so ``eval`` returns them as they are (Mitsuba's ``eval`` is the
BSDF times the cosine). A directional emitter of irradiance 1 then reproduces the measured images.

>>> import mitsuba as mi
>>> mi.set_variant("scalar_rgb")
>>> import fbtf.mitsuba
>>> fbtf.mitsuba.register()
>>> bsdf = mi.load_dict({"type": "fbtf", "filename": "material.fbtf", "tiles": 4.0})

Parameters of ``{"type": "fbtf"}``: ``filename`` (the ``.fbtf``), ``tiles`` (tile repetitions per
unit of ``u``; default 1), ``tiles_v`` (per unit of ``v``; default ``tiles``), ``level`` (the
resolution level; default the finest that fits ``max_bytes``), ``max_bytes`` (largest reflectance
buffer to load; default no limit). Only the ``scalar_rgb`` variant is supported.
"""

from __future__ import annotations

from typing import Any

import fbtf

_registered = set()


def _make_class(mi: Any) -> type:
    class FbtfBSDF(mi.BSDF):
        """Flat-BTF BSDF (see the module's documentation)."""

        def __init__(self, props: Any) -> None:
            mi.BSDF.__init__(self, props)
            if not mi.variant().startswith("scalar_rgb"):
                raise fbtf.FbtfError(
                    f"the fbtf BSDF supports the scalar_rgb variant, not {mi.variant()}")
            self.filename = str(props["filename"])
            self.tiles = float(props["tiles"]) if "tiles" in props else 1.0
            self.tiles_v = float(props["tiles_v"]) if "tiles_v" in props else self.tiles
            level = int(props["level"]) if "level" in props else None
            max_bytes = int(props["max_bytes"]) if "max_bytes" in props else None
            self.file = fbtf.open(self.filename)
            self.sampler = self.file.sampler(level=level, max_bytes=max_bytes)
            flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components = [flags]
            self.m_flags = flags

        def _value(self, si: Any, wo: Any) -> Any:
            wi = si.wi
            if wi[2] <= 0.0 or wo[2] <= 0.0:
                return mi.Color3f(0.0)
            x = float(si.uv[0]) * self.tiles
            y = float(si.uv[1]) * self.tiles_v
            r, g, b = self.sampler.sample(
                x, y, (float(wi[0]), float(wi[1]), float(wi[2])),
                (float(wo[0]), float(wo[1]), float(wo[2])))
            return mi.Color3f(r, g, b)

        def sample(self, ctx: Any, si: Any, sample1: Any, sample2: Any, active: Any = True) -> Any:
            # cosine-weighted hemisphere: the BTF has no analytic importance function
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            bs = mi.BSDFSample3f()
            bs.wo = wo
            bs.pdf = pdf
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = 0
            if pdf <= 0.0 or si.wi[2] <= 0.0:
                return bs, mi.Color3f(0.0)
            return bs, self._value(si, wo) / pdf

        def eval(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> Any:
            return self._value(si, wo)

        def pdf(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> Any:
            if si.wi[2] <= 0.0:
                return 0.0
            return mi.warp.square_to_cosine_hemisphere_pdf(wo)

        def eval_pdf(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> Any:
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def to_string(self) -> str:
            return f"FbtfBSDF[filename={self.filename!r}, tiles={self.tiles}, tiles_v={self.tiles_v}]"

    return FbtfBSDF


def register(name: str = "fbtf") -> None:
    """Register the BSDF as ``{"type": name}`` for the current Mitsuba variant (call it after
    ``mi.set_variant``)."""
    import mitsuba as mi

    key = (name, mi.variant())
    if key in _registered:
        return
    cls = _make_class(mi)
    mi.register_bsdf(name, lambda props: cls(props))
    _registered.add(key)
