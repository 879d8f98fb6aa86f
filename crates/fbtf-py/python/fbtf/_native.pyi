"""Type stubs of the native module ``fbtf._native`` (re-exported by ``fbtf``)."""

from os import PathLike
from typing import Any, Dict, List, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike]
_Output = Literal["linear", "srgb", "stored"]

__version__: str

class FbtfError(Exception):
    """An error of the fbtf tool chain.

    ``code`` is the rule of spec Appendix A (``"FB2008"``…) when the error is about a file, else
    None; ``kind`` is ``"format"``, ``"unsupported"``, ``"limit"``, ``"io"``, ``"usage"``,
    ``"import"`` or ``"image"``; ``location`` names the section, array, tile and byte offset.

    >>> try:
    ...     fbtf.open("broken.fbtf")
    ... except fbtf.FbtfError as e:
    ...     print(e.code, e.location)
    FB2008 section 3 (TIDX) at byte 4096
    """

    code: Optional[str]
    kind: str
    location: Optional[str]

def open(path: _Path, verify_checksums: bool = True) -> File:
    """Open a ``.fbtf`` file; every structural rule of the spec is checked now.

    >>> f = fbtf.open("material.fbtf")
    >>> f.view_count, f.light_count, f.encoding_name
    (81, 81, 'u8_srgb')
    """

def open_classic(source: _Path, allow_missing: bool = False) -> ClassicSet:
    """Open a classic BTF: a folder or zip of Bonn-style images, or a manifest (.csv/.json).

    >>> s = fbtf.open_classic("UBO_CORDUROY256.zip")
    >>> s.angles_to_image(15, 60, 30, 90, bgr=True).shape    # as btf-extractor's
    (256, 256, 3)
    """

def write(
    path: str,
    arrays: List[Tuple[str, int, np.ndarray, Optional[List[int]], Optional[str]]],
    views: List[Tuple[float, float]],
    lights: List[Tuple[float, float]],
    name: str,
    channels: Optional[List[str]] = None,
    reference_size: Optional[Tuple[int, int]] = None,
    max_height: Optional[float] = None,
    description: Optional[str] = None,
) -> None:
    """The writer behind :func:`fbtf.write` (use that one)."""

def convert(
    input: _Path,
    output: _Path,
    *,
    height: Optional[_Path] = None,
    height_scale: Optional[float] = None,
    stored_height: bool = False,
    mesh: Optional[_Path] = None,
    estimate_height: Optional[Literal["ao", "photometric"]] = None,
    encoding: Optional[Literal["u8_srgb", "f16_linear", "u8", "f16"]] = None,
    allow_missing: bool = False,
    levels: int = 0,
    rays: int = 1,
    reference_plane: float = 0.0,
    name: Optional[str] = None,
    compress: Optional[int] = None,
) -> Dict[str, Any]:
    """Convert a classic BTF to a ``.fbtf`` (``fbtf convert``); returns the summary.

    >>> fbtf.convert("classic/", "out.fbtf", height="height.png", height_scale=0.08)["convert"]["views"]
    81

    ``input`` may be a UBO ``.btf`` file; ``stored_height=True`` takes the relief from the height
    map an FMF12 ``.btf`` stores (``fbtf convert --stored-height``; ``height_scale`` required).
    """

def compress(
    input: _Path,
    output: _Path,
    *,
    components: int = 32,
    chroma_components: Optional[int] = None,
    vdim: Literal["stored", "cast"] = "stored",
    render_layers_only: bool = False,
    keep_vdim_grid: bool = False,
    shadows: Literal["auto", "on", "off"] = "auto",
    iterations: int = 6,
    quantization: float = 0.02,
) -> Dict[str, Any]:
    """Compress with the factorized codec (``fbtf compress --components N``); returns its report.
    ``iterations`` are the alternations of the fit (``--iterations``); ``quantization``
    (``--quantization``, annex FZ.5) rounds each angular and each spatial factor to a power-of-two
    step that adds at most that fraction of the fit's residual variance (0: the nearest ``f16``).
    ``shadows`` (``fbtf compress --shadows``): with ``"auto"`` a file whose samples show cast
    shadows stores them as ``factor_visibility`` (annex FZ.1.7, version 1.4), and the factors
    model the unshadowed reflectance; ``"on"`` always, ``"off"`` never.
    ``vdim="cast"`` leaves the offsets out, cast by every reader from the heightfield (spec §9.12,
    ``vdim_cast``, version 1.2) or, for a mesh that folds over, from the tile mesh
    (``vdim_cast_mesh``, version 1.3); ``report["vdim_cast"]`` compares the cast with the stored
    offsets. ``render_layers_only`` leaves out the layers a renderer does not read (geometry
    images; the mesostructure unless the cast needs it); ``vdim_grid`` is left out unless
    ``keep_vdim_grid``.

    >>> fbtf.compress("m.fbtf", "m-c32.fbtf", components=32)["output_bytes"]
    """

def validate(path: _Path, *, deep: bool = False, max_findings: int = 1000) -> Dict[str, Any]:
    """Validate a file (spec Appendix A): ``{"file", "valid", "counts", "truncated",
    "findings": [{"code", "severity", "location", "message"}, ...]}``.

    >>> r = fbtf.validate("material.fbtf", deep=True)
    >>> r["valid"], [f["code"] for f in r["findings"]]
    (True, [])
    """

def linear_to_srgb8(values: npt.NDArray[np.float32]) -> npt.NDArray[np.uint8]:
    """Linear values to 8-bit sRGB codes (the transfer of every fbtf PNG)."""

def srgb8_to_linear(codes: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
    """8-bit sRGB codes to linear values."""

def bench_rust_calls(file: File, what: str, a: int, b: int, n: int) -> float:
    """Seconds per call of one read made ``n`` times from Rust (the benchmark's baseline)."""

class File:
    """An opened ``.fbtf`` file. Arrays are in texel order: ``img[j, i]`` is texel ``(i, j)``.

    >>> with fbtf.open("material.fbtf") as f:
    ...     img = f.image(0, 0, output="srgb")        # what `fbtf export` writes, byte for byte
    """

    path: str
    name: str
    version: Tuple[int, int]
    metadata: Dict[str, Any]
    view_count: int
    light_count: int
    views: npt.NDArray[np.float64]
    """``[V, 2]`` (θ, φ) in degrees."""
    lights: npt.NDArray[np.float64]
    view_vectors: npt.NDArray[np.float64]
    """``[V, 3]`` unit vectors, ``+z`` out of the surface (spec §2.4)."""
    light_vectors: npt.NDArray[np.float64]
    reference_size: Tuple[int, int]
    """``(W, H)`` of the classic images."""
    flat_size: Tuple[int, int]
    """``(Wf, Hf)`` of the flat images."""
    channels: List[str]
    encoding_name: str
    levels: List[int]
    arrays: List[Dict[str, Any]]
    def __enter__(self) -> File: ...
    def __exit__(self, *args: Any) -> None: ...
    def has_vdim(self, level: int = 0) -> bool: ...
    def is_factorized(self, level: int = 0) -> bool:
        """Whether the level's reflectance is stored as factors (spec §9.11); reads are the same."""
    def reflectance_shape(self, level: int = 0) -> List[int]:
        """``[V, L, Hf, Wf, C]``."""
    def image(self, view: int, light: int, level: int = 0, output: _Output = "linear") -> np.ndarray:
        """The classic image rebuilt through the VDIM (eq. 5.1): ``[H, W, C]``.

        >>> f.image(3, 10).dtype, f.image(3, 10, output="srgb").dtype
        (dtype('float32'), dtype('uint8'))
        """
    def flat_image(self, view: int, light: int, level: int = 0, output: _Output = "linear") -> np.ndarray:
        """The flat image ``[Hf, Wf, C]``; ``output="stored"`` gives the samples as stored."""
    def abrdf(self, i: int, j: int, level: int = 0, output: _Output = "linear") -> np.ndarray:
        """The classic ABRDF of reference texel ``(i, j)``: ``[V, L, C]``, equal to ``image``'s
        texel ``(i, j)`` of every (view, light)."""
    def flat_abrdf(self, x: int, y: int, level: int = 0, output: _Output = "linear") -> np.ndarray:
        """The ABRDF of flat texel ``(x, y)``: ``[V, L, C]``."""
    def read_reflectance(
        self,
        start: Sequence[int],
        extent: Sequence[int],
        level: int = 0,
        output: _Output = "linear",
        shape: Optional[Sequence[int]] = None,
    ) -> np.ndarray:
        """A box of the reflectance ``[V, L, Hf, Wf, C]``.

        >>> f.read_reflectance([0, 0, 8, 8, 0], [2, 81, 16, 16, 3]).shape
        (2, 81, 16, 16, 3)
        """
    def mask(self, view: int, level: int = 0) -> npt.NDArray[np.bool_]:
        """``bool [Hf, Wf]``, true where the flat sample is defined."""
    def vdim(self, view: int, level: int = 0) -> npt.NDArray[np.float32]:
        """``R + Δ_view``: ``float32 [H, W, 2]`` flat coordinates per reference texel."""
    def vdim_ref(self, level: int = 0) -> Optional[npt.NDArray[np.float32]]: ...
    def vdim_offset(self, view: int, level: int = 0) -> npt.NDArray[np.float32]: ...
    def vdim_grid(self, level: int = 0) -> Optional[Tuple[npt.NDArray[np.float32], float]]: ...
    def height(self, level: int = 0) -> Optional[npt.NDArray[np.float32]]: ...
    def mesh(self) -> Optional[Dict[str, np.ndarray]]: ...
    def appearance_q(self, level: int = 0) -> Optional[npt.NDArray[np.uint32]]: ...
    def region(
        self,
        name: str,
        start: Optional[Sequence[int]] = None,
        extent: Optional[Sequence[int]] = None,
        level: int = 0,
    ) -> np.ndarray:
        """A box of any array as stored (``bit`` as ``bool``).

        >>> f.region("vdim_offset", [5, 0, 0, 0], [1, 16, 16, 2]).shape
        (1, 16, 16, 2)
        """
    def angles_to_image(
        self,
        tl: float,
        pl: float,
        tv: float,
        pv: float,
        bgr: bool = False,
        output: _Output = "srgb",
        level: int = 0,
    ) -> np.ndarray:
        """btf-extractor's call: light (θ, φ), view (θ, φ) in degrees → ``uint8 [H, W, 3]``, row 0
        at the top. RGB; ``bgr=True`` gives btf-extractor's (OpenCV's) BGR order.

        >>> f.angles_to_image(15, 60, 30, 90, bgr=True)    # code written for btf-extractor
        """
    def view_index(self, theta: float, phi: float) -> int: ...
    def light_index(self, theta: float, phi: float) -> int: ...
    def verify(self) -> None:
        """Decode and checksum every tile (spec §11.4); raise on the first error."""
    def sampler(self, level: Optional[int] = None, max_bytes: Optional[int] = None) -> Sampler:
        """Load one level for BTF sampling (the renderer's 3 × 3 direction blending)."""

class ClassicSet:
    """A classic BTF (Bonn-style image set), read lazily through the importer's catalogue."""

    name: str
    view_count: int
    light_count: int
    views: npt.NDArray[np.float64]
    lights: npt.NDArray[np.float64]
    view_vectors: npt.NDArray[np.float64]
    light_vectors: npt.NDArray[np.float64]
    reference_size: Tuple[int, int]
    format: str
    filled: List[Tuple[int, int, int]]
    ignored: List[str]
    def file_name(self, view: int, light: int) -> str: ...
    def image(self, view: int, light: int, output: _Output = "linear") -> np.ndarray:
        """``[H, W, 3]`` in texel order; one file decoded."""
    def abrdf(self, i: int, j: int, output: _Output = "linear") -> np.ndarray:
        """``[V, L, 3]``: every image decoded once, in parallel, keeping one texel."""
    def abrdfs(self, texels: Sequence[Tuple[int, int]], output: _Output = "linear") -> np.ndarray:
        """``[N, V, L, 3]`` for several texels in one pass over the images."""
    def angles_to_image(
        self, tl: float, pl: float, tv: float, pv: float, bgr: bool = False, output: _Output = "srgb"
    ) -> np.ndarray: ...
    def view_index(self, theta: float, phi: float) -> int: ...
    def light_index(self, theta: float, phi: float) -> int: ...

class Sampler:
    """One level of a Flat-BTF decoded for BTF sampling (``File.sampler()``)."""

    level: int
    view_indices: List[int]
    def sample(
        self, x: float, y: float, wi: Tuple[float, float, float], wo: Tuple[float, float, float]
    ) -> Tuple[float, float, float]:
        """Linear RGB at reference-plane point ``(x, y)`` (tile units) for the local view ``wi``
        and light ``wo``, as ``fbtf render --mode btf`` computes a pixel."""
    def sample_many(
        self,
        xy: npt.NDArray[np.float32],
        wi: npt.NDArray[np.float32],
        wo: npt.NDArray[np.float32],
    ) -> npt.NDArray[np.float32]:
        """``[N, 3]`` samples of ``[N, 2]`` points and ``[N, 3]`` directions, in parallel."""
