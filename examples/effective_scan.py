"""Below what energy do the effective modes match the harmonic ones? A scan over N and Δφ.

For each (N, Δφ): pack → modes → deltac → perturb (thermal, one-sided springs, E/E* on a grid
of half decades, repeats) → effective, in OUT/<N>_<Δφ>/; then E_match = the energy where the
median best overlap (over repeats and modes) falls through ``THRESHOLD``, interpolated in
log E, printed as E/E* and as ε_p = E/N′ beside E*/N′.

    python examples/effective_scan.py OUT [--ns 16 32 64] [--dphis 1e-4 1e-3 1e-2] [--csv F]
"""

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

from jamcli.store import open_store

THRESHOLD = 0.99
RATIOS = [float(f"{x:.3g}") for x in 10.0 ** np.arange(-2.0, 2.01, 0.5)]


def jamcli(*args):
    subprocess.run([str(Path(sys.executable).parent / "jamcli"), *map(str, args), "-q"],
                   check=True, stdout=subprocess.DEVNULL)


def cell(out, n, dphi, packings, repeats, oscillations):
    """Run the chain of one (N, Δφ) cell; the effective store's path."""
    d = Path(out) / f"{n}_{dphi:g}"
    d.mkdir(parents=True, exist_ok=True)
    s = {k: d / f"{k}.zarr" for k in ("pack", "modes", "deltac", "perturb", "effective")}
    if not s["effective"].exists():
        jamcli("pack", "--set", f"pack.N={n}", "--set", f"pack.dphi={dphi}", "--set",
               f"pack.packings={packings}", "-o", s["pack"], "--force")
        jamcli("modes", s["pack"], "-o", s["modes"], "--force")
        jamcli("deltac", s["modes"], "-o", s["deltac"], "--force")
        jamcli("perturb", s["modes"], "--deltac", s["deltac"], "--set",
               "perturb.initial=thermal", "--set", f"perturb.energy={{ratio: {RATIOS}}}",
               "--set", f"perturb.repeats={repeats}", "--set",
               f"perturb.oscillations={oscillations}", "-o", s["perturb"], "--force")
        jamcli("effective", s["perturb"], "-o", s["effective"], "--force")
    return s["effective"]


def crossing(x, y, level):
    """First x (log-interpolated) where y falls below ``level``; NaN if it never does."""
    below = np.flatnonzero(y < level)
    if not below.size:
        return np.nan
    i = below[0]
    if i == 0:
        return x[0]
    t = (y[i - 1] - level) / (y[i - 1] - y[i])
    return float(np.exp(np.log(x[i - 1]) + t * (np.log(x[i]) - np.log(x[i - 1]))))


def summarise(path):
    """(E_match/E*, E*/N′ [ε], N′ mean) of an effective store."""
    g, meta = open_store(path, "effective")
    m = meta["metrics"]
    r = crossing(np.array(m["level"]), np.array(m["median_overlap"]), THRESHOLD)
    e_per = g["E_star"][...] / g["n_backbone"][...]
    return r, float(np.mean(e_per)), float(np.mean(g["n_backbone"][...]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--ns", type=int, nargs="+", default=[16, 32, 64])
    ap.add_argument("--dphis", type=float, nargs="+", default=[1e-4, 1e-3, 1e-2])
    ap.add_argument("--packings", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--oscillations", type=int, default=50)
    ap.add_argument("--csv")
    a = ap.parse_args()
    rows = []
    print(f"{'N':>5} {'Δφ':>8} {'N′':>6} {'E*/N′ [ε]':>11} {'E_match/E*':>11} "
          f"{'ε_match [ε]':>11}")
    for n in a.ns:
        for dphi in a.dphis:
            r, e_per, nb = summarise(cell(a.out, n, dphi, a.packings, a.repeats,
                                          a.oscillations))
            rows.append({"N": n, "dphi": dphi, "n_backbone": nb, "E_star_per_particle": e_per,
                         "match_ratio": r, "match_per_particle": r * e_per})
            print(f"{n:>5} {dphi:>8.0e} {nb:>6.1f} {e_per:>11.3e} {r:>11.3g} "
                  f"{r * e_per:>11.3e}", flush=True)
    if a.csv:
        with open(a.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
