"""Arrays to volumes: both memory orders, every dtype, the affine, against the equivalent file."""

from __future__ import annotations

import numpy as np
import pytest

import volslice
from conftest import backend_or_skip, bits, write_nifti

SHAPE = (20, 14, 9)  # x, y, z: every axis different, so a transposition cannot hide


def field(dtype) -> np.ndarray:
    """Integer-valued samples that every dtype holds exactly (0..120, a blob plus a ramp)."""
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, n) for n in SHAPE], indexing="ij")
    v = np.round(100 * np.exp(-2 * (x**2 + y**2 + z**2)) + 20 * (x + 1) / 2)
    return v.astype(dtype)


DTYPES = [np.uint8, np.int8, np.uint16, np.int16, np.uint32, np.int32, np.float32, np.float64]
KEPT = {np.uint8: "u8", np.int8: "i16", np.uint16: "u16", np.int16: "i16",
        np.uint32: "f32", np.int32: "f32", np.float32: "f32", np.float64: "f32"}


def frame(vol, backend="vulkan", method="raycast"):
    backend_or_skip(backend)
    return volslice.render(vol, method, (40, 32), backend=backend)


def test_x_is_the_first_index():
    a = np.zeros(SHAPE, np.uint8)
    a[3, 5, 7] = 9
    v = volslice.Volume(a)
    assert v.shape == SHAPE
    back = v.to_numpy()
    assert back.flags.f_contiguous and back.shape == SHAPE and back[3, 5, 7] == 9
    assert np.array_equal(back, a)


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: np.dtype(d).name)
def test_orders_and_strides_give_one_volume_and_one_image(dtype):
    a = field(dtype)
    c, f = np.ascontiguousarray(a), np.asfortranarray(a)
    # A strided view (every other voxel of a bigger array) and a [z, y, x] stack passed as .T.
    big = np.zeros((SHAPE[0] * 2, SHAPE[1], SHAPE[2] * 3), dtype)
    big[::2, :, ::3] = a
    strided = big[::2, :, ::3]
    zyx = np.ascontiguousarray(a.transpose(2, 1, 0))
    vols = [volslice.Volume(x, spacing=(1.0, 1.5, 2.0)) for x in (c, f, strided, zyx.T)]
    for v in vols:
        assert v.dtype == KEPT[dtype]
        assert np.array_equal(v.to_numpy(), vols[0].to_numpy())
    images = [frame(v) for v in vols]
    for im in images[1:]:
        assert np.array_equal(bits(im), bits(images[0]))


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: np.dtype(d).name)
def test_array_equals_the_equivalent_nifti_file(tmp_path, backend, dtype):
    """The same samples in the same dtype as an array and as a NIfTI file (read by volslice's
    reader): the same stored samples, the same image, on each backend."""
    a = field(dtype)
    path = write_nifti(tmp_path / "v.nii", a, spacing=(1.0, 1.5, 2.0))
    from_file = volslice.read(path, kind="scalar")
    from_array = volslice.Volume(a, spacing=(1.0, 1.5, 2.0))
    assert from_file.dtype == from_array.dtype == KEPT[dtype]
    assert np.array_equal(from_file.to_numpy(), from_array.to_numpy())
    assert from_file.value_range == from_array.value_range
    assert np.array_equal(bits(frame(from_file, backend)), bits(frame(from_array, backend)))


def test_types_converted_to_f32_give_the_f32_image():
    """int32, uint32, float64 (and int64) land in float32: exactly the image of the float32 array."""
    want = frame(volslice.Volume(field(np.float32)))
    for dtype in (np.int32, np.uint32, np.float64, np.int64):
        got = frame(volslice.Volume(field(dtype)))
        assert np.array_equal(bits(got), bits(want)), dtype


def test_int8_widens_to_int16_exactly():
    a = (field(np.int16) - 60).astype(np.int8)
    assert a.min() < 0
    assert np.array_equal(volslice.Volume(a).to_numpy(), a.astype(np.int16))
    assert np.array_equal(bits(frame(volslice.Volume(a))),
                          bits(frame(volslice.Volume(a.astype(np.int16)))))


def test_float64_rounds_to_nearest_float32():
    a = np.full(SHAPE, 1 / 3, np.float64)
    a[0, 0, 0] = 16777217.0  # 2**24 + 1: not a float32
    got = volslice.Volume(a).to_numpy()
    assert got.dtype == np.float32 and got[1, 1, 1] == np.float32(1 / 3) and got[0, 0, 0] == 2**24


def test_affine_places_the_volume_as_the_nifti_sform_does(tmp_path):
    a = field(np.uint8)
    # Voxel axes flipped in x (LAS), spacing 0.9 x 1.1 x 2.5, an origin: nibabel's img.affine.
    affine = np.array([[-0.9, 0, 0, 40.0], [0, 1.1, 0, -20.0], [0, 0, 2.5, 7.0], [0, 0, 0, 1]])
    v = volslice.Volume(a, affine=affine)
    f = volslice.read(write_nifti(tmp_path / "o.nii", a, spacing=(0.9, 1.1, 2.5), affine=affine))
    assert v.oriented and f.oriented
    assert np.allclose(v.spacing, (0.9, 1.1, 2.5))
    assert np.allclose(v.affine, affine) and np.allclose(f.affine, affine, atol=1e-5)
    assert np.array_equal(bits(frame(v)),
                          bits(frame(volslice.Volume(a, spacing=v.spacing, affine=affine))))
    with pytest.raises(ValueError, match="disagrees with the affine"):
        volslice.Volume(a, spacing=(1, 1, 1), affine=affine)


def test_labels_kind():
    a = np.zeros(SHAPE, np.uint8)
    a[4:12, 3:9, 2:6] = 1
    a[12:18, 3:9, 2:6] = 2
    assert volslice.Volume(a).kind == "scalar"
    assert volslice.Volume(a, kind="labels").kind == "labels"
    assert volslice.Volume(a, kind="auto").kind == "labels"
    img = frame(volslice.Volume(a, kind="labels"))
    assert img[..., 3].max() > 0
    with pytest.raises(ValueError, match="not a label map"):
        volslice.Volume(a + np.float32(0.5), kind="labels")


def test_labels_table(tmp_path):
    """labels_table= colours a label map as --labels-table does: label 1 pure red, label 2 left
    out (transparent); the same from read() of the file; refused for a scalar volume."""
    a = np.zeros(SHAPE, np.uint8)
    a[4:12, 3:9, 2:6] = 1
    a[12:18, 3:9, 2:6] = 2
    table = tmp_path / "labels.csv"
    table.write_text("value,name,r,g,b,a\n1,red,1,0,0,0.8\n")
    v = volslice.Volume(a, kind="labels", labels_table=table)
    assert v.kind == "labels"
    img = frame(v)
    assert img[..., 0].max() > 0.5
    assert img[..., 1].max() == 0 and img[..., 2].max() == 0
    # Label 2 is left out: only label 1's half of the volume's width is coloured.
    default = frame(volslice.Volume(a, kind="labels"))
    assert (img[..., 3] > 0).sum() < (default[..., 3] > 0).sum()
    assert np.array_equal(bits(img), bits(frame(volslice.Volume(a, kind="auto",
                                                                labels_table=table))))
    path = tmp_path / "labels.nii"
    write_nifti(path, a)
    assert np.array_equal(bits(img), bits(frame(volslice.read(path, labels_table=table))))
    with pytest.raises(ValueError, match="applies to a label map"):
        volslice.Volume(field(np.float32), kind="auto", labels_table=table)
    with pytest.raises(ValueError, match="applies to a label map"):
        volslice.Volume(a, kind="scalar", labels_table=table)
    with pytest.raises(OSError):
        volslice.Volume(a, kind="labels", labels_table=tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("1,red,1,0\n")
    with pytest.raises(ValueError, match="4 fields"):
        volslice.Volume(a, kind="labels", labels_table=bad)


def test_nibabel_example_from_the_readme(tmp_path):
    """The README's nibabel recipe: the array and affine nibabel gives equal volslice.read."""
    nib = pytest.importorskip("nibabel")
    a = field(np.int16)
    affine = np.diag([1.5, 1.5, 3.0, 1.0])
    affine[:3, 3] = [-10, 5, 2]
    path = tmp_path / "nib.nii.gz"
    nib.save(nib.Nifti1Image(a, affine), path)
    img = nib.load(path)
    vol = volslice.Volume(np.asanyarray(img.dataobj), affine=img.affine)
    ref = volslice.read(path)
    assert vol.dtype == ref.dtype == "i16"
    assert np.array_equal(vol.to_numpy(), ref.to_numpy())
    assert np.allclose(vol.affine, ref.affine)
    assert np.array_equal(bits(frame(vol)), bits(frame(ref)))


def test_asarray_copies():
    a = field(np.uint16)
    v = volslice.Volume(a)
    assert np.array_equal(np.asarray(v), a) and np.asarray(v, dtype=np.float64).dtype == np.float64
    if np.lib.NumpyVersion(np.__version__) >= "2.0.0":
        with pytest.raises(ValueError, match="always copied"):
            np.asarray(v, copy=False)
