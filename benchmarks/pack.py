"""Benchmark of the `pack` protocol: wall time per packing and the residuals reached.

For each (potential, N, Δφ) it makes ``--repeats`` packings (seeds 0, 1, …, serially, one core)
and prints the median wall time, median FIRE steps, the worst largest net force |F| (ε/σ)
recomputed by the brute-force reference of tests/reference.py, the same relative to the mean
contact force, the worst |Δφ/target − 1|, the smallest N_c − (2N′ − 1) after rattler removal
(≥ 0 is isostatic or better) and the most random starts (attempts) a packing needed. Failed
packings are counted and their reasons printed. The first packing warms up numba's caches and
is not timed.

    python benchmarks/pack.py                         # 3 laws, N ≤ 240, Δφ = 1e-8 … 1e-1
    python benchmarks/pack.py --N 1920 --dphi 1e-7 1e-2 --repeats 1
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

import reference as ref  # noqa: E402

from jamcli.physics.potentials import POTENTIALS  # noqa: E402
from jamcli.physics.protocol import make_packing  # noqa: E402

TARGETS = "targets (2-core machine): N = 1920 at Δφ = 1e-7 ≤ 60 s per packing; N = 58 ≤ 1 s"


def run_one(n, dphi, pot, seed, check):
    t0 = time.perf_counter()
    try:
        pk = make_packing(n, dphi, pot, seed)
    except Exception as exc:  # report, keep benchmarking
        return {"wall": time.perf_counter() - t0, "reason": f"{type(exc).__name__}: {exc}"}
    pk["wall"] = time.perf_counter() - t0
    if check:
        st = ref.evaluate(pk["positions"], pk["diameters"], pk["box"], pot)
        _, nb, nc = ref.remove_rattlers(n, st["contacts"])
        pk["ref_force"], pk["excess"] = st["max_force"], nc - (2 * nb - 1)
        _, _, d, s = ref.contacts(pk["positions"], pk["diameters"], pk["box"])
        fmean = float(np.mean(np.abs(ref.pair_v_dv(pot, np.sqrt((d * d).sum(1)), s)[1])))
        pk["rel_force"] = st["max_force"] / fmean
    else:
        pk["ref_force"] = pk["max_force"]
        pk["rel_force"] = float("nan")
        pk["excess"] = pk["n_contacts"] - (2 * pk["n_backbone"] - 1)
    pk["dphi_err"] = abs((pk["phi"] - pk["phi_J"]) / dphi - 1)
    return pk


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[12, 58, 240], help="system sizes")
    ap.add_argument("--dphi", type=float, nargs="+",
                    default=[1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1],
                    help="targets Δφ = φ − φ_J")
    ap.add_argument("--repeats", type=int, default=3, help="packings (seeds) per cell")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--potential", nargs="+", default=["spring", "hertz", "rlj"],
                    choices=sorted(POTENTIALS))
    ap.add_argument("--no-check", action="store_true",
                    help="use the kernel's own max force and contacts (skip the brute-force check)")
    a = ap.parse_args(argv)
    print("load average at start: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    for name in a.potential:
        table(a, name)
    print("load average at end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))


def table(a, name):
    """Print the table of one potential."""
    pot = POTENTIALS[name]
    run_one(12, 1e-4, pot, 10**6, check=False)  # compile / load numba caches
    print(f"pack benchmark: {name}, {a.repeats} seed(s) from {a.seed} per cell, serial")
    print(TARGETS)
    hdr = (f"{'N':>5} {'dphi':>7} {'ok':>5} {'wall med [s]':>12} {'wall max':>9} "
           f"{'FIRE steps':>10} {'max|F| ref':>10} {'|F|/<f>':>8} {'|dphi/t-1|':>10} "
           f"{'Nc-(2N-1)':>9} {'attempts':>8}")
    print(hdr)
    print("-" * len(hdr))
    failures = []
    for n in a.N:
        for d in a.dphi:
            rs = [run_one(n, d, pot, s, not a.no_check)
                  for s in range(a.seed, a.seed + a.repeats)]
            good = [r for r in rs if "reason" not in r or not r["reason"]]
            failures += [(n, d, a.seed + k, r["reason"]) for k, r in enumerate(rs)
                         if r.get("reason")]
            walls = [r["wall"] for r in rs]
            if good:
                print(f"{n:>5} {d:>7.0e} {len(good):>2}/{len(rs):<2} {np.median(walls):>12.3f} "
                      f"{max(walls):>9.3f} {np.median([r['fire_steps'] for r in good]):>10.0f} "
                      f"{max(r['ref_force'] for r in good):>10.1e} "
                      f"{max(r['rel_force'] for r in good):>8.0e} "
                      f"{max(r['dphi_err'] for r in good):>10.1e} "
                      f"{min(r['excess'] for r in good):>9d} "
                      f"{max(r['attempts'] for r in good):>8d}", flush=True)
            else:
                print(f"{n:>5} {d:>7.0e} {0:>2}/{len(rs):<2} {np.median(walls):>12.3f} "
                      f"{max(walls):>9.3f} {'all failed':>10}", flush=True)
    for n, d, s, why in failures:
        print(f"FAILED {name} N={n} dphi={d:g} seed={s}: {why}")


if __name__ == "__main__":
    main()
