"""Flat Bidirectional Texture Functions (``.fbtf``) in Python.

A BTF is one image per (view, light) direction pair. A Flat-BTF stores the reflectance on the
mesostructure's own surface plus view-dependent indirection maps (VDIM) that put the parallax back:
``BTF_{v,l}(i, j) = FlatBTF_{v,l}(VDIM_v(i, j))``. This package reads and writes ``.fbtf`` files
with the Rust reader and writer of the fbtf tool chain: every read decodes only the tiles it
needs, long calls release the GIL, and arrays come back as NumPy arrays (moved, not copied).

>>> import fbtf
>>> f = fbtf.open("material.fbtf")                # every structural rule checked on open
>>> f.views.shape, f.encoding_name                 # (V, 2) degrees, e.g. 'u8_srgb'
>>> img = f.image(view=3, light=10)                # classic image through the VDIM, [H, W, 3] float32
>>> a = f.abrdf(12, 40, output="srgb")             # ABRDF of reference texel (12, 40), [V, L, 3] uint8

Arrays are in the spec's texel order: ``img[j, i]`` is texel ``(i, j)`` and row ``j = 0`` is the
bottom of an image file (``plt.imshow(img, origin="lower")``). ``angles_to_image`` follows
btf-extractor instead (row 0 at the top). Errors are :class:`FbtfError`, with the spec's rule code
in ``.code`` (e.g. ``"FB2008"``).

Classic image sets (Bonn-style folders, zips, manifests) open with :func:`open_classic` and have the
same ``image``/``abrdf``/``angles_to_image`` calls. :mod:`fbtf.mitsuba` is a Mitsuba 3 BSDF.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence, Union

import json

import numpy as np

from ._native import (
    ClassicSet,
    FbtfError,
    File,
    Sampler,
    __version__,
    compress,
    convert,
    linear_to_srgb8,
    open,
    open_classic,
    srgb8_to_linear,
    validate,
)
from ._native import write as _write

__all__ = [
    "ClassicSet",
    "FbtfError",
    "File",
    "Sampler",
    "__version__",
    "compress",
    "convert",
    "linear_to_srgb8",
    "open",
    "open_classic",
    "srgb8_to_linear",
    "validate",
    "write",
]

# Errors raised from Python (argument checks) have the attributes of those raised from Rust.
FbtfError.code = None
FbtfError.kind = "usage"
FbtfError.location = None

ArrayOrLevels = Union[np.ndarray, Sequence[np.ndarray]]


def _levels(a: Optional[ArrayOrLevels]) -> list:
    if a is None:
        return []
    if isinstance(a, np.ndarray):
        return [a]
    return list(a)


def _dirs(d: Any) -> list:
    arr = np.asarray(d, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise FbtfError(f"directions of shape {arr.shape}, expected [N, 2] (theta, phi in degrees)")
    return [(float(t), float(p)) for t, p in arr]


def write(
    path: str,
    reflectance: ArrayOrLevels,
    views: Any,
    lights: Any,
    *,
    mask: Optional[ArrayOrLevels] = None,
    vdim_ref: Optional[ArrayOrLevels] = None,
    vdim_offset: Optional[ArrayOrLevels] = None,
    vdim_grid: Optional[ArrayOrLevels] = None,
    vdim_grid_theta_max: Optional[float] = None,
    height: Optional[np.ndarray] = None,
    mesh: Optional[Mapping[str, np.ndarray]] = None,
    appearance_q: Optional[ArrayOrLevels] = None,
    appearance_scheme: str = "cube17-rgb555-rep",
    geometry: Optional[Mapping[str, ArrayOrLevels]] = None,
    name: str = "material",
    description: Optional[str] = None,
    channels: Optional[Sequence[str]] = None,
    reference_size: Optional[tuple] = None,
    max_height: Optional[float] = None,
    chunks: Optional[Mapping[str, Sequence[int]]] = None,
    attrs: Optional[Mapping[str, Mapping[str, Any]]] = None,
) -> None:
    """Write a ``.fbtf`` file from NumPy arrays, atomically (a temporary file renamed over ``path``
    once complete; nothing is left behind on error).

    ``reflectance`` is ``[V, L, Hf, Wf, C]``; its dtype picks the sample encoding: ``uint8`` →
    ``u8_srgb`` (8-bit sRGB codes), ``float16`` → ``f16_linear``, ``float32`` (or ``float64``,
    narrowed) → ``f32_linear``. ``views`` and ``lights`` are ``[N, 2]`` (θ, φ) in degrees. The
    per-level layers (``reflectance``, ``mask``, ``vdim_ref``, ``vdim_offset``, ``vdim_grid``,
    ``appearance_q``, ``geometry``) take one array (level 0) or a list (levels 0, 1, …, each half
    the size of the previous, spec §9.8):

    * ``mask``: ``bool [V, Hf, Wf]`` (true = defined sample),
    * ``vdim_ref``: ``float32 [H, W, 2]``, ``vdim_offset``: ``float32`` or ``float16 [V, H, W, 2]``,
    * ``vdim_grid``: ``float32 [Gθ, Gφ, H, W, 3]`` with ``vdim_grid_theta_max`` (degrees),
    * ``height``: ``float32 [Hm, Wm]`` in tile widths; ``mesh``: ``{"vertices": [N, 3],
      "uv": [N, 2], "triangles": uint32 [T, 3]}``,
    * ``appearance_q``: ``uint32 [Hf, Wf]`` words of ``appearance_scheme`` (annex AQ); ``geometry``: ``{"position": [Hg, Wg, 3],
      "normal": [Hg, Wg, 3], "face": uint32 [Hg, Wg]}``.

    Shapes, types and layer dependencies are checked by the Rust writer (spec §9); a violation
    raises :class:`FbtfError`. ``chunks`` maps a layer name to its chunk shape, ``attrs`` to
    attributes of its descriptor (spec §8.1), e.g. ``{"geom_position": {"supersampling": 1}}``.

    >>> import numpy as np, fbtf
    >>> refl = np.zeros((1, 2, 4, 4, 3), np.uint8)
    >>> fbtf.write("tiny.fbtf", refl, views=[(0, 0)], lights=[(0, 0), (45, 90)])
    >>> fbtf.open("tiny.fbtf").flat_image(0, 1, output="stored").shape
    (4, 4, 3)
    """
    chunks = dict(chunks or {})
    extra = {k: dict(v) for k, v in (attrs or {}).items()}
    arrays: list = []

    def add(layer: str, level: int, arr: Any, dtype: Any = None, attrs: Optional[dict] = None) -> None:
        attrs = {**(attrs or {}), **extra.get(layer, {})} or None
        a = np.asarray(arr)
        if dtype is not None and a.dtype != dtype:
            a = a.astype(dtype)
        a = np.ascontiguousarray(a)
        c = chunks.get(layer)
        arrays.append(
            (layer, level, a, None if c is None else [int(x) for x in c],
             None if attrs is None else json.dumps(attrs))
        )

    for k, a in enumerate(_levels(reflectance)):
        a = np.asarray(a)
        if a.dtype == np.float64:
            a = a.astype(np.float32)
        add("reflectance", k, a)
    for k, a in enumerate(_levels(mask)):
        add("mask", k, np.asarray(a) != 0, np.bool_)
    for k, a in enumerate(_levels(vdim_ref)):
        add("vdim_ref", k, a, np.float32)
    for k, a in enumerate(_levels(vdim_offset)):
        a = np.asarray(a)
        add("vdim_offset", k, a, None if a.dtype == np.float16 else np.float32)
    grid_attrs = None if vdim_grid_theta_max is None else {"theta_max_deg": float(vdim_grid_theta_max)}
    for k, a in enumerate(_levels(vdim_grid)):
        add("vdim_grid", k, a, np.float32, grid_attrs)
    if height is not None:
        add("meso_height", 0, height, np.float32)
    if mesh is not None:
        add("meso_vertices", 0, mesh["vertices"], np.float32)
        add("meso_uv", 0, mesh["uv"], np.float32)
        add("meso_triangles", 0, mesh["triangles"], np.uint32)
    for k, a in enumerate(_levels(appearance_q)):
        add("appearance_q", k, a, np.uint32, {"scheme": appearance_scheme})
    for key, layer, dt in (("position", "geom_position", np.float32),
                           ("normal", "geom_normal", np.float32),
                           ("face", "geom_face", np.uint32)):
        if geometry is not None and key in geometry:
            for k, a in enumerate(_levels(geometry[key])):
                add(layer, k, a, dt)
    _write(
        str(path),
        arrays,
        _dirs(views),
        _dirs(lights),
        name,
        channels=None if channels is None else list(channels),
        reference_size=None if reference_size is None else (int(reference_size[0]), int(reference_size[1])),
        max_height=max_height,
        description=description,
    )
