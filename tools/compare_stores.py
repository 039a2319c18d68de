"""Compare every array of the jamcli stores under two directories, bit for bit.

usage: python tools/compare_stores.py DIR_A DIR_B

For each ``*.zarr`` store found under DIR_A (recursively) with the same relative path under
DIR_B, every array is compared with ``np.array_equal(equal_nan=True)`` (shape, dtype and
values). Arrays that hold timings (``wall``) are reported apart, not compared. Prints one line
per differing array and a count; exit 1 if any array differs or a store is missing.
Used to show that a refactor leaves results bit-identical (CONTRIBUTING.md, "Results").
"""

import sys
from pathlib import Path

import numpy as np
import zarr

TIMINGS = {"wall"}


def arrays(group, prefix=""):
    """(path, array) of every array below ``group``."""
    for name, a in group.arrays():
        yield prefix + name, a
    for name, g in group.groups():
        yield from arrays(g, f"{prefix}{name}/")


def main(a_dir, b_dir):
    a_dir, b_dir = Path(a_dir), Path(b_dir)
    same = differ = timing = missing = 0
    for sa in sorted(a_dir.rglob("*.zarr")):
        rel = sa.relative_to(a_dir)
        sb = b_dir / rel
        if not sb.exists():
            print(f"missing: {rel}")
            missing += 1
            continue
        ga, gb = zarr.open_group(sa, mode="r"), zarr.open_group(sb, mode="r")
        xa, xb = dict(arrays(ga)), dict(arrays(gb))
        for name in sorted(set(xa) | set(xb)):
            if name not in xa or name not in xb:
                print(f"{rel}/{name}: only in {'A' if name in xa else 'B'}")
                differ += 1
                continue
            if name.split("/")[-1] in TIMINGS:
                timing += 1
                continue
            va, vb = xa[name][...], xb[name][...]
            eq = va.shape == vb.shape and va.dtype == vb.dtype
            eq = eq and np.array_equal(va, vb, equal_nan=va.dtype.kind in "fc")
            if eq:
                same += 1
            else:
                print(f"{rel}/{name}: differs")
                differ += 1
    print(
        f"{same} arrays bit-identical, {differ} differ, {missing} stores missing, "
        f"{timing} timing arrays not compared"
    )
    return 1 if differ or missing else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(*sys.argv[1:]))
