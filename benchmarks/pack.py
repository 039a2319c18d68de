"""Benchmark of the `pack` protocol: wall time per packing and the residuals reached.

For each (potential, N, Δφ) it makes ``--repeats`` packings (seeds 0, 1, …, serially, one core)
and prints the median wall time, median FIRE steps, the worst largest net force |F| (ε/σ)
recomputed by the brute-force reference of tests/reference.py, the same relative to the mean
contact force, the worst |Δφ/target − 1|, the smallest N_c − (2N′ − 1) after rattler removal
(≥ 0 is isostatic or better) and the most random starts (attempts) a packing needed. Failed
packings are counted and their reasons printed. The first packing warms up numba's caches and
is not timed.

    python -m benchmarks.pack                         # 3 laws, N ≤ 240, Δφ = 1e-8 … 1e-1
    python -m benchmarks.pack --N 1920 --dphi 1e-7 --dphi 1e-2 --repeats 1
"""

import os
import time
from types import SimpleNamespace

import click
import numpy as np

from jamcli.physics.api import POTENTIALS, make_packing
from tests import reference as ref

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


@click.command(help=__doc__.splitlines()[0])
@click.option(
    "--N",
    "N",
    type=int,
    multiple=True,
    default=(12, 58, 240),
    show_default=True,
    help="system sizes (repeat the option)",
)
@click.option(
    "--dphi",
    type=float,
    multiple=True,
    default=(1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1),
    show_default=True,
    help="targets Δφ = φ − φ_J (repeat the option)",
)
@click.option(
    "--repeats",
    type=click.IntRange(1),
    default=3,
    show_default=True,
    help="packings (seeds) per cell",
)
@click.option("--seed", type=int, default=0, show_default=True, help="first seed")
@click.option(
    "--potential",
    type=click.Choice(sorted(POTENTIALS)),
    multiple=True,
    default=("spring", "hertz", "rlj"),
    show_default=True,
)
@click.option(
    "--no-check",
    is_flag=True,
    help="use the kernel's own max force and contacts (skip the brute-force check)",
)
def main(**kw):
    a = SimpleNamespace(**kw)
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
    hdr = (
        f"{'N':>5} {'dphi':>7} {'ok':>5} {'wall med [s]':>12} {'wall max':>9} "
        f"{'FIRE steps':>10} {'max|F| ref':>10} {'|F|/<f>':>8} {'|dphi/t-1|':>10} "
        f"{'Nc-(2N-1)':>9} {'attempts':>8}"
    )
    print(hdr)
    print("-" * len(hdr))
    failures = []
    for n in a.N:
        for d in a.dphi:
            rs = [run_one(n, d, pot, s, not a.no_check) for s in range(a.seed, a.seed + a.repeats)]
            good = [r for r in rs if "reason" not in r or not r["reason"]]
            failures += [
                (n, d, a.seed + k, r["reason"]) for k, r in enumerate(rs) if r.get("reason")
            ]
            walls = [r["wall"] for r in rs]
            if good:
                print(
                    f"{n:>5} {d:>7.0e} {len(good):>2}/{len(rs):<2} {np.median(walls):>12.3f} "
                    f"{max(walls):>9.3f} {np.median([r['fire_steps'] for r in good]):>10.0f} "
                    f"{max(r['ref_force'] for r in good):>10.1e} "
                    f"{max(r['rel_force'] for r in good):>8.0e} "
                    f"{max(r['dphi_err'] for r in good):>10.1e} "
                    f"{min(r['excess'] for r in good):>9d} "
                    f"{max(r['attempts'] for r in good):>8d}",
                    flush=True,
                )
            else:
                print(
                    f"{n:>5} {d:>7.0e} {0:>2}/{len(rs):<2} {np.median(walls):>12.3f} "
                    f"{max(walls):>9.3f} {'all failed':>10}",
                    flush=True,
                )
    for n, d, s, why in failures:
        print(f"FAILED {name} N={n} dphi={d:g} seed={s}: {why}")


if __name__ == "__main__":
    main()
