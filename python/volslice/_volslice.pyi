"""Type stubs of the extension module (src/*.rs); the package re-exports and wraps it."""

from __future__ import annotations

import os
from typing import Any, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, os.PathLike]
Method = Literal["raycast", "axis", "view", "reference"]
Kind = Literal["scalar", "labels", "auto"]
CameraLike = Union["Camera", Tuple[float, float], None]
Crop = Union[str, Tuple[Tuple[int, int], Tuple[int, int], Tuple[int, int]], None]
Plane = Tuple[float, float, float, float]

__version__: str
MAX_VOXELS: int

class GpuError(RuntimeError):
    """The GPU failed or cannot do what was asked (adapter, device, limits, wgpu errors)."""

class Volume:
    """A volume indexed ``[x, y, z]`` (nibabel's order), spacing in world units.

    Kept sample types: u8, u16, i16, f32; int8 widens to int16, (u)int32, (u)int64 and float64
    become float32 (rounded to nearest), as the NIfTI reader converts them. An F-ordered
    ``[x, y, z]`` array is copied with one memcpy; other layouts are gathered. ``affine``: a 4x4
    voxel-to-RAS+ matrix (nibabel's ``img.affine``)."""

    def __init__(
        self,
        array: npt.NDArray[Any],
        spacing: Optional[Tuple[float, float, float]] = None,
        affine: Optional[npt.ArrayLike] = None,
        kind: Kind = "scalar",
        labels_table: Optional[PathLike] = None,
    ) -> None: ...
    @property
    def lod(self) -> Optional[dict[str, Any]]: ...
    @property
    def shape(self) -> Tuple[int, int, int]: ...
    @property
    def spacing(self) -> Tuple[float, float, float]: ...
    @property
    def dtype(self) -> Literal["u8", "u16", "i16", "f32"]: ...
    @property
    def value_range(self) -> Tuple[float, float]: ...
    @property
    def kind(self) -> Literal["scalar", "labels"]: ...
    @property
    def nbytes(self) -> int: ...
    @property
    def oriented(self) -> bool: ...
    @property
    def affine(self) -> npt.NDArray[np.float64]: ...
    @property
    def default_transfer_function(self) -> TransferFunction: ...
    def to_numpy(self) -> npt.NDArray[Any]:
        """The samples, F-ordered ``[x, y, z]``, in the kept type (a copy)."""
    def __array__(self, dtype: Any = None, copy: Optional[bool] = None) -> npt.NDArray[Any]: ...

class TransferFunction:
    """Piecewise linear: ``(value, r, g, b, opacity)`` points sorted by value, colour and
    opacity in [0, 1]; opacity per ``opacity_unit_distance`` (None: the smallest spacing)."""

    def __init__(
        self,
        points: Union[Sequence[Sequence[float]], npt.NDArray[Any]],
        opacity_unit_distance: Optional[float] = None,
    ) -> None: ...
    @property
    def points(self) -> list[Tuple[float, float, float, float, float]]: ...
    @property
    def opacity_unit_distance(self) -> Optional[float]: ...
    def __call__(self, value: float) -> Tuple[float, float, float, float]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> TransferFunction: ...
    @staticmethod
    def from_file(path: PathLike) -> TransferFunction: ...
    @staticmethod
    def ramp(lo: float, hi: float, max_opacity: float = 1.0) -> TransferFunction: ...
    @staticmethod
    def ct() -> TransferFunction: ...
    @staticmethod
    def mri(lo: float, hi: float) -> TransferFunction: ...
    @staticmethod
    def for_volume(volume: Volume) -> TransferFunction: ...
    @staticmethod
    def preset(name: Literal["ct", "mri"], lo: float = 0.0, hi: float = 1.0) -> TransferFunction: ...

class Camera:
    """Orbit camera: angles in degrees from ``view`` (30, 20 with view="auto", else 0, 0)."""

    def __init__(
        self,
        azimuth: Optional[float] = None,
        elevation: Optional[float] = None,
        view: str = "auto",
        distance: Optional[float] = None,
        projection: Literal["ortho", "perspective"] = "ortho",
        fov: float = 40.0,
    ) -> None: ...
    @property
    def azimuth(self) -> float: ...
    @property
    def elevation(self) -> float: ...
    @property
    def view(self) -> str: ...

class Renderer:
    """A method and its options, holding GPU state between frames.

    Options (``volslice render``'s flags, underscores for dashes): format, volume_format,
    slices_per_pass, early_termination, empty_space_skipping, jitter, stack, interpolation,
    slice_spacing, opacity_correction, classification, compositing, crossfade, brick_size,
    gpu_memory_budget (MiB), sample_distance.

    ``target_error`` (or ``target_psnr``) renders each frame to that RMSE instead of a method
    and a step: the fastest GPU method (``method`` restricts it), step, classification and
    early termination reaching it, chosen per frame; ``last_stats["target"]`` says what."""

    def __init__(
        self,
        method: Optional[Method] = None,
        size: Tuple[int, int] = (512, 512),
        *,
        backend: Optional[str] = None,
        adapter: Optional[str] = None,
        target_error: Optional[float] = None,
        target_psnr: Optional[float] = None,
        measure_error: Literal["auto", "on", "off"] = "auto",
        **options: Any,
    ) -> None: ...
    def render(
        self,
        volume: Volume,
        camera: CameraLike = None,
        tf: Optional[TransferFunction] = None,
        *,
        shading: bool = False,
        mode: Optional[Literal["composite", "mip", "minip", "average", "iso"]] = None,
        iso: Optional[Sequence[float]] = None,
        iso_refinement: Optional[int] = None,
        iso_output: Optional[Literal["shaded", "depth"]] = None,
        clip: Optional[Sequence[Plane]] = None,
        crop: Crop = None,
        size: Optional[Tuple[int, int]] = None,
        sample_distance: Optional[float] = None,
    ) -> npt.NDArray[np.float32]:
        """(H, W, 4) float32 linear premultiplied RGBA, row 0 at the top (the package's
        ``Renderer.render`` returns it as a ``volslice.Image``)."""
    @property
    def last_stats(self) -> Optional[dict[str, Any]]: ...
    @property
    def method(self) -> str: ...
    @property
    def target_error(self) -> Optional[float]: ...
    @property
    def size(self) -> Tuple[int, int]: ...
    @property
    def gpu_memory_bytes(self) -> int: ...
    @property
    def adapter(self) -> Optional[str]: ...
    @property
    def backend(self) -> Optional[str]: ...

def read(
    path: PathLike,
    kind: Kind = "auto",
    raw: Optional[str] = None,
    series: Optional[str] = None,
    level: Optional[int] = None,
    time: Optional[int] = None,
    channel: Optional[int] = None,
    labels_table: Optional[PathLike] = None,
) -> Volume: ...
def read_for_view(
    path: PathLike,
    camera: CameraLike = None,
    size: Tuple[int, int] = (512, 512),
    lod_error: float = 1.0,
    cpu_memory_budget: Optional[int] = None,
    crop: Optional[str] = None,
    kind: Kind = "auto",
    time: int = 0,
    channel: int = 0,
) -> Volume: ...
def phantom(name: str = "ct", size: int = 128) -> Volume: ...
def inspect(
    path: PathLike, raw: Optional[str] = None, series: Optional[str] = None, gpu: bool = True
) -> dict[str, Any]: ...
def render(
    volume: Volume,
    method: Optional[Method] = None,
    size: Tuple[int, int] = (512, 512),
    camera: CameraLike = None,
    tf: Optional[TransferFunction] = None,
    *,
    target_error: Optional[float] = None,
    target_psnr: Optional[float] = None,
    measure_error: Literal["auto", "on", "off"] = "auto",
    **kwargs: Any,
) -> Tuple[npt.NDArray[np.float32], dict[str, Any]]: ...
def compare(
    volume: Volume,
    size: Tuple[int, int] = (160, 160),
    camera: CameraLike = None,
    tf: Optional[TransferFunction] = None,
    **kwargs: Any,
) -> dict[str, Any]: ...
def read_exr(path: PathLike) -> npt.NDArray[np.float32]: ...
def write_exr(image: npt.ArrayLike, path: PathLike) -> None: ...
def write_png(
    image: npt.ArrayLike, path: PathLike, background: Tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> None: ...
def png_bytes(
    image: npt.ArrayLike, background: Tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> bytes: ...
def gpu_info(backend: Optional[str] = None, adapter: Optional[str] = None) -> str: ...
