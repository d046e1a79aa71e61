"""Transfer-function presets (``volslice::scene::transfer::presets``)."""

from __future__ import annotations

from ._volslice import TransferFunction, Volume

__all__ = ["ct", "mri", "for_volume", "by_name"]


def ct() -> TransferFunction:
    """CT in Hounsfield units: air and fat transparent, soft tissue faint, bone opaque."""
    return TransferFunction.ct()


def mri(lo: float, hi: float) -> TransferFunction:
    """MRI over ``[lo, hi]``: the darkest tenth transparent, the brightest more opaque."""
    return TransferFunction.mri(lo, hi)


def for_volume(volume: Volume) -> TransferFunction:
    """The preset that suits ``volume``'s values: CT for Hounsfield units, else MRI between the
    1st and the 99.5th percentile."""
    return TransferFunction.for_volume(volume)


def by_name(name: str, lo: float = 0.0, hi: float = 1.0) -> TransferFunction:
    """``"ct"``, or ``"mri"`` over ``[lo, hi]``."""
    return TransferFunction.preset(name, lo, hi)
