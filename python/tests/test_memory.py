"""Memory does not grow over 1000 renders from Python (RSS from /proc/self/status)."""

from __future__ import annotations

import gc

import pytest

import volslice

# Measured on lavapipe and llvmpipe (2 cores, Mesa 22): at most 460 KiB over 1000 frames of any
# method, 0 for most; 8 MiB leaves room for allocator noise while a leak of even one small
# buffer per frame (a 32x32 RGBA32F readback is 16 KiB: 16 MiB over 1000 frames) fails.
GROWTH_KIB = 8 * 1024


def rss_kib() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


@pytest.mark.parametrize("method", ["raycast", "axis", "view"])
def test_1000_frames_do_not_grow_memory(backend, method):
    vol = volslice.phantom("ct", 24)
    r = volslice.Renderer(method, (32, 32), backend=backend)
    for i in range(100):
        r.render(vol, camera=(i, 20))
    gc.collect()
    before = rss_kib()
    for i in range(1000):
        img = r.render(vol, camera=(i % 360, 20))
        assert img.shape == (32, 32, 4)
        _ = r.last_stats
    gc.collect()
    grown = rss_kib() - before
    assert grown < GROWTH_KIB, f"RSS grew {grown} KiB over 1000 frames"


def test_new_volumes_and_renderers_are_freed(backend):
    """A volume and a renderer made per frame (uploads, pipelines, targets): freed with them."""
    def once(i):
        vol = volslice.phantom("sphere", 16 + i % 4)
        r = volslice.Renderer("view", (24, 24), backend=backend)
        r.render(vol)

    for i in range(6):
        once(i)
    gc.collect()
    before = rss_kib()
    for i in range(20):
        once(i)
    gc.collect()
    grown = rss_kib() - before
    assert grown < GROWTH_KIB, f"RSS grew {grown} KiB over 20 volumes and renderers"


def test_1000_reference_frames_do_not_grow_memory():
    vol = volslice.phantom("sphere", 8)
    # Post-classified: `auto` measures both classifications again every reference frame
    # (70 ms here), which would make this test a minute long for nothing.
    r = volslice.Renderer("reference", (8, 8), classification="post")
    for _ in range(50):
        r.render(vol)
    before = rss_kib()
    for i in range(1000):
        r.render(vol, camera=(i % 360, 10))
    assert rss_kib() - before < GROWTH_KIB
