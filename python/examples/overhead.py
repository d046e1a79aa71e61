"""The per-frame cost of calling volslice from Python, over the library's own render call.

For each size and GPU method: a warm renderer draws N frames of the default scene (the CT
phantom); each frame's Python wall time around `Renderer.render` (scene assembly, the GIL
released and taken back, the (H, W, 4) NumPy array, the `Image` wrapper) is set against
`last_stats["call_ms"]`, the wall time of the library's `Renderer::render` itself (measured in
Rust around that one call: upload checks, encode, submit, GPU, readback). Prints the medians.

    python examples/overhead.py [--frames 30] [--backend vulkan] [--sizes 256,1024]
"""

from __future__ import annotations

import argparse
import statistics
import time

import volslice


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--backend", default=None)
    ap.add_argument("--sizes", default="256,1024")
    ap.add_argument("--methods", default="raycast,axis,view")
    ap.add_argument("--phantom-size", type=int, default=128)
    a = ap.parse_args()
    vol = volslice.phantom("ct", a.phantom_size)
    print(f"{'method':8} {'size':>9} {'python ms':>10} {'library ms':>11} {'overhead ms':>12} "
          f"{'overhead %':>10}")
    for size in [int(s) for s in a.sizes.split(",")]:
        for method in a.methods.split(","):
            r = volslice.Renderer(method, (size, size), backend=a.backend)
            for _ in range(2):
                r.render(vol)
            py, lib, over = [], [], []
            for _ in range(a.frames):
                t = time.perf_counter()
                r.render(vol)
                p = (time.perf_counter() - t) * 1e3
                c = r.last_stats["call_ms"]
                py.append(p)
                lib.append(c)
                over.append(p - c)
            m = statistics.median
            print(f"{method:8} {size:>4}x{size:<4} {m(py):>10.3f} {m(lib):>11.3f} {m(over):>12.3f} "
                  f"{100 * m(over) / m(lib):>9.2f}%")
        print(f"# {r.adapter.splitlines()[0] if r.adapter else ''}, backend {r.backend}")


if __name__ == "__main__":
    main()
