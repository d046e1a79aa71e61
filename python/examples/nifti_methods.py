"""Read a NIfTI file with nibabel, render it with every volslice method, and plot each
method's error against the CPU f64 reference with matplotlib.

    python examples/nifti_methods.py [HEAD.nii.gz] [--out nifti_methods.png] [--size 256]

Without a path it reads ../shared/data/KmeansTest_T1UCharRaw.nii.gz (a T1 MRI head, 2 x 2 x 3
mm voxels) where that is present. Without nibabel it falls back to volslice.read, without
matplotlib it writes each frame as a PNG instead of the figure. Written cell by cell, as a
notebook would run it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import volslice

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parent.parent.parent / "shared" / "data" / "KmeansTest_T1UCharRaw.nii.gz"

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("path", nargs="?", default=str(DEFAULT))
ap.add_argument("--out", default=str(HERE / "nifti_methods.png"))
ap.add_argument("--size", type=int, default=256)
args = ap.parse_args()
if not Path(args.path).exists():
    sys.exit(f"{args.path} does not exist: give a NIfTI file")

# %% The volume. nibabel indexes voxels [i, j, k], which is volslice's [x, y, z]; its dataobj is
# F-ordered (one memcpy into volslice) and keeps the file's type (int16 here); img.affine is
# the voxel-to-RAS+ matrix, from which volslice takes the spacing and the patient orientation.
try:
    import nibabel as nib

    img = nib.load(args.path)
    vol = volslice.Volume(np.asanyarray(img.dataobj), affine=img.affine)
    source = "nibabel"
except ImportError:
    vol = volslice.read(args.path)
    source = "volslice.read"
print(vol, f"(through {source})")

# %% Every method on one scene: the preset transfer function for MRI, the anterior view turned
# 30 degrees, gradient shading. One Renderer per method keeps its GPU state; the first frame
# pays for pipelines and the upload.
camera = volslice.Camera(azimuth=30, elevation=15, view="anterior")
size = (args.size, args.size)
reference = volslice.reference(vol, size, camera, shading=True)
frames = {"reference (CPU f64)": reference}
for method, label in [("raycast", "raycast (GPU)"), ("axis", "axis-aligned slicing"),
                      ("view", "view-aligned slicing")]:
    r = volslice.Renderer(method, size)
    frames[label] = r.render(vol, camera, shading=True)
    s = r.last_stats
    print(f"{label}: {s['wall_ms']:.1f} ms wall, {s['format_label']}, {s['classification']}, "
          f"{s['backend']} on {s['adapter']}")

# %% The error of each frame against the reference: the largest |difference| of any RGBA
# channel per pixel (what volslice compare's heat maps show), on one logarithmic scale.
errors = {k: np.abs(np.asarray(v, np.float64) - reference).max(axis=2)
          for k, v in frames.items() if v is not reference}
for k, e in errors.items():
    rmse = np.sqrt(np.mean((np.asarray(frames[k])[..., :3] - reference[..., :3]) ** 2))
    print(f"{k}: RMSE {rmse:.2e}, max {e.max():.2e}")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
except ImportError:
    for k, v in frames.items():
        v.to_png(Path(args.out).with_suffix("").as_posix() + "_" + k.split()[0] + ".png")
    sys.exit("matplotlib is not installed: wrote the frames as PNGs")


def srgb(a):
    """Linear premultiplied RGBA over black, as sRGB for display (what volslice's PNGs do)."""
    c = np.clip(np.asarray(a)[..., :3], 0, 1)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


# %% The figure: frames above, error maps below.
top = max(e.max() for e in errors.values())
norm = LogNorm(vmin=top / 1e4, vmax=top)
fig, axes = plt.subplots(2, 4, figsize=(13, 7), constrained_layout=True)
for ax, (k, v) in zip(axes[0], frames.items()):
    ax.imshow(srgb(v))
    ax.set_title(k, fontsize=10)
axes[1][0].text(0.5, 0.5, f"{Path(args.path).name}\n{vol.shape} voxels\n"
                f"spacing {vol.spacing} mm\n{args.size}x{args.size} px",
                ha="center", va="center", fontsize=10)
for ax, (k, e) in zip(axes[1][1:], errors.items()):
    im = ax.imshow(np.maximum(e, norm.vmin), norm=norm, cmap="inferno")
    ax.set_title(f"|error| vs reference, max {e.max():.1e}", fontsize=9)
fig.colorbar(im, ax=axes[1][1:].tolist(), shrink=0.8, label="max |diff| of RGBA (log)")
for ax in axes.flat:
    ax.set_xticks([])
    ax.set_yticks([])
fig.savefig(args.out, dpi=72)
print(f"wrote {args.out}")
