"""Cost of reading untrusted files safely: ``hexmap.read`` of a large valid ``.vtu`` with
the isolated child reader (default) against ``HEXMAP_ISOLATE=0`` (in-process VTK).

    python bench/bench_guard.py [--cells 1000000] [--repeat 5]

Runs alternate between the two modes in one process so machine load hits both alike;
prints each mode's best and median time and the ratio of medians.
"""

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    import hexmap
    from hexmap.meshing.samples import box_grid
    n = round(args.cells ** (1 / 3))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "big.vtu"
        mesh = box_grid((n, n, n))
        mesh.structured_shape = None
        hexmap.write(path, mesh)
        print(f"{path.name}: {n ** 3:,} cells, {path.stat().st_size / 1e6:.1f} MB")
        times = {"isolated": [], "in-process": []}
        hexmap.read(path)                                   # warm caches and imports
        for _ in range(args.repeat):
            for mode, flag in (("isolated", "1"), ("in-process", "0")):
                os.environ["HEXMAP_ISOLATE"] = flag
                t = time.perf_counter()
                hexmap.read(path)
                times[mode].append(time.perf_counter() - t)
        os.environ.pop("HEXMAP_ISOLATE")
    for mode, ts in times.items():
        print(f"{mode:>10}: best {min(ts):.3f} s, median {statistics.median(ts):.3f} s")
    ratio = statistics.median(times["isolated"]) / statistics.median(times["in-process"])
    print(f"isolated / in-process (medians): {ratio:.3f} ({100 * (ratio - 1):+.1f} %)")


if __name__ == "__main__":
    main()
