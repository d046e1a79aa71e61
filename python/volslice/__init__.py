"""volslice: texture-slicing direct volume rendering on wgpu, measured against a ray-cast
reference, for NumPy.

From the top::

    import numpy as np, volslice
    vol = volslice.Volume(array, spacing=(1.0, 1.0, 2.0))   # array indexed [x, y, z]
    img = volslice.render(vol, method="view", size=(512, 512),
                          camera=volslice.Camera(azimuth=30, elevation=20))
    img.shape, img.dtype          # (512, 512, 4) float32, linear premultiplied RGBA
    img.stats["wall_ms"]          # what the renderer measured

A `Renderer` keeps its GPU state (pipelines, the uploaded volume) between frames; `render` makes
one for a single frame. `reference` is the CPU f64 integrator, `compare` measures every method
against it. Images are `volslice.Image`, a NumPy array that Jupyter shows as a PNG.

Axes: a volume is indexed ``[x, y, z]`` (nibabel's order); x varies fastest in volslice's
storage, so an F-ordered ``[x, y, z]`` array (what nibabel returns) is copied with one memcpy.
A ``[z, y, x]`` stack (C-ordered, as scikit-image and imageio read slices) is passed as
``stack.T``. Errors are ``ValueError`` (bad parameters, volumes, transfer functions),
``OSError`` (files), ``MemoryError``, and ``volslice.GpuError`` (the GPU), with the library's
messages.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from . import _volslice
from ._volslice import (
    MAX_VOXELS,
    Camera,
    GpuError,
    TransferFunction,
    Volume,
    __version__,
    gpu_info,
    inspect,
    phantom,
    png_bytes,
    read,
    read_for_view,
    read_exr,
    write_exr,
    write_png,
)
from . import presets

__all__ = [
    "MAX_VOXELS",
    "Camera",
    "GpuError",
    "Image",
    "Renderer",
    "TransferFunction",
    "Volume",
    "compare",
    "gpu_info",
    "inspect",
    "phantom",
    "png_bytes",
    "presets",
    "read",
    "read_for_view",
    "read_exr",
    "reference",
    "render",
    "write_exr",
    "write_png",
]


class Image(np.ndarray):
    """A rendered frame: an ``(H, W, 4)`` float32 NumPy array of linear, premultiplied RGBA
    (alpha is the accumulated opacity), row 0 at the top, with the frame's statistics in
    ``stats`` (a dict, or ``None``). Jupyter shows it as the PNG ``volslice render`` would
    write (sRGB over black; ``to_png`` takes another background)."""

    stats: Optional[dict]

    def __new__(cls, array: Any, stats: Optional[dict] = None) -> "Image":
        obj = np.asarray(array).view(cls)
        obj.stats = stats
        return obj

    def __array_finalize__(self, obj: Any) -> None:
        self.stats = getattr(obj, "stats", None)

    def png(self, background: tuple = (0.0, 0.0, 0.0)) -> bytes:
        """The PNG file's bytes: sRGB, 8 bits, composited over the linear ``background``."""
        return png_bytes(np.asarray(self), background)

    def to_png(self, path: Any, background: tuple = (0.0, 0.0, 0.0)) -> None:
        """Writes the PNG ``volslice render --out x.png`` writes."""
        write_png(np.asarray(self), path, background)

    def to_exr(self, path: Any) -> None:
        """Writes the float EXR ``volslice render --out x.exr`` writes (values unchanged)."""
        write_exr(np.asarray(self), path)

    def _repr_png_(self) -> Optional[bytes]:
        # Slices and reductions of a frame are Images too; only a whole frame is a picture.
        if self.ndim != 3 or self.shape[2] != 4 or self.shape[0] == 0 or self.shape[1] == 0:
            return None
        if not np.all(np.isfinite(self)):
            return None
        return self.png()


class Renderer(_volslice.Renderer):
    __doc__ = _volslice.Renderer.__doc__

    def render(self, volume: Volume, camera: Any = None, tf: Optional[TransferFunction] = None,
               **scene: Any) -> Image:
        """Renders ``volume`` and returns the frame as an :class:`Image` (``stats`` is
        ``last_stats``). Keywords: ``shading``, ``mode``, ``iso``, ``iso_refinement``,
        ``iso_output``, ``clip``, ``crop``, ``size``, ``sample_distance`` (see the stub)."""
        array = super().render(volume, camera, tf, **scene)
        return Image(array, self.last_stats)


def render(volume: Volume, method: Optional[str] = None, size: tuple = (512, 512),
           camera: Any = None, tf: Optional[TransferFunction] = None, **kwargs: Any) -> Image:
    """One frame with a renderer made for it (``Renderer(method, size, **options).render(
    volume, camera, tf, **scene)``; ``method`` defaults to ``"view"``); the scene keywords
    and the options may be mixed.

    ``target_error=E`` (or ``target_psnr=DB``) renders to that RMS error per channel of
    premultiplied RGBA instead of a method and a step, as ``volslice render --target-error``
    does: the fastest GPU method (``method`` restricts it), step, classification and early
    termination that reach it on this device; ``stats["target"]`` says what was chosen and
    weighed (``explain``: the table of candidates). ``measure_error`` (``"auto"``, ``"on"``,
    ``"off"``) measures the frame against the f64 reference at 1/16 voxel or an eighth of its
    step (``auto``: with a target, when the reference is cheap): ``stats["measured_rmse"]``
    and the other ``measured_*`` keys."""
    array, stats = _volslice.render(volume, method, size, camera, tf, **kwargs)
    return Image(array, stats)


def reference(volume: Volume, size: tuple = (512, 512), camera: Any = None,
              tf: Optional[TransferFunction] = None, **kwargs: Any) -> Image:
    """The CPU reference: the emission-absorption integral in f64, exact exponential
    attenuation per segment, stored as float32 (``render(volume, "reference", ...)``; it
    classifies as the GPU methods do by default, ``classification="post"`` for the
    post-classified ground truth)."""
    return render(volume, "reference", size, camera, tf, **kwargs)


def compare(volume: Volume, size: tuple = (160, 160), camera: Any = None,
            tf: Optional[TransferFunction] = None, **kwargs: Any) -> dict:
    """Every method against the CPU reference (``volslice compare``): a dict with ``rows``
    (one dict of metrics per method, with its ``image`` and ``error_map``), ``reference``,
    ``sheet`` (the contact sheet, uint8 RGB), ``heat_scale``, ``adapter``, ``mode``,
    ``left_out``, ``sample_distance`` and ``reference_sample_distance``."""
    out = _volslice.compare(volume, size, camera, tf, **kwargs)
    for row in out["rows"]:
        row["image"] = Image(row["image"])
    out["reference"] = Image(out["reference"])
    return out
