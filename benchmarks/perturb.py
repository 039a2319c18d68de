"""Throughput of the batched NVE kernel and wall time of a full N = 58 δ_c bisection.

Usage (from the repository root): python -m benchmarks.perturb [--quick]

Throughput counts backbone particle-steps (N′ × steps × lanes) per second on one core, one-sided
spring, Δφ = 1e-5, δ = 1e-10 along a random backbone direction (δ ≪ δ_c: no contact change,
checked), median of 3 repeats after a warm-up (compile) run. Packings (N = 1920 included) are
real ``make_packing`` packings, cached in benchmarks/.cache/ (``cached_packing``).
"""

import os
import time

import click
import numpy as np
import scipy.sparse.linalg as sla

from jamcli.physics.api import (
    SPRING,
    RunOptions,
    System,
    bisect_delta_c,
    build_pairs,
    hessian_csr,
    make_packing,
    run_batch,
    steps_per_period,
)

CACHE = os.path.join(os.path.dirname(os.path.abspath(__file__)), ".cache")


def cached_packing(n, dphi=1e-5, seed=0, pot=SPRING, tries=5):
    """A stable spring packing from ``make_packing(n, dphi, pot, seed')`` for the first seed'
    ≥ seed that passes its checks, cached as benchmarks/.cache/pack_<n>_<dphi>_s<seed>.npz
    (N = 1920 takes ≈ 1 min). Returns (dict, wall seconds of the make_packing call that made it,
    NaN when read from the cache)."""
    os.makedirs(CACHE, exist_ok=True)
    for sd in range(seed, seed + tries):
        path = os.path.join(CACHE, f"pack_{n}_{dphi:.0e}_s{sd}.npz")
        if os.path.exists(path):
            with np.load(path) as z:
                return {k: (z[k] if z[k].ndim else z[k].item()) for k in z.files}, float("nan")
        t = time.perf_counter()
        try:
            p = make_packing(n, dphi, pot, sd)
        except Exception:
            continue
        wall = time.perf_counter() - t
        if "reason" not in p:
            np.savez(path, **{k: np.asarray(v) for k, v in p.items()})
            return p, wall
    raise RuntimeError(f"no packing for N={n}")


def packing(n, seed=0):
    return cached_packing(n, 1e-5, seed)[0]


def hessian(p, sysm):
    R0, d, L = p["positions"], p["diameters"], p["box"]
    H, _ = hessian_csr(R0, L, d, build_pairs(R0, L, d, 0.0), SPRING, sysm.keep)
    return H


def throughput(n, lanes, reps=3, target=3e7):
    p = packing(n)
    sysm = System(p["positions"], p["box"], p["diameters"], SPRING, "one-sided")
    wmax = float(np.sqrt(sla.eigsh(hessian(p, sysm), k=1, which="LA")[0][0]))
    rng = np.random.default_rng(0)
    modes = rng.normal(size=(lanes, 2 * sysm.n))
    w = np.full(lanes, wmax / 10)
    spp = steps_per_period(w[:1], wmax)[0]
    nper = max(1, int(round(target / (sysm.n * lanes * spp))))
    run_batch(sysm, modes, w, 1e-10, RunOptions(1, wmax, spp=spp, lanes=lanes))
    opts = RunOptions(nper, wmax, spp=spp, lanes=lanes)
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        r = run_batch(sysm, modes, w, 1e-10, opts)
        ts.append(time.perf_counter() - t)
        assert not r["changed"].any()
    return sysm.n, sysm.n * lanes * spp * nper / np.median(ts), r["energy_error"].max()


def brute_delta_c(sysm, modes):
    """Smallest |δ| with |r⁰ + δ e_ij|² = σ² over every listed pair (quadratic roots)."""
    m = sysm.modes_layout(modes)
    best = np.full(len(m), np.inf)
    for i, j, r0, s in (
        (sysm.ci, sysm.cj, sysm.cg[:, :2], sysm.cg[:, 7]),
        (sysm.ni, sysm.nj, sysm.ng[:, :2], sysm.ng[:, 6]),
    ):
        de = m[:, j] - m[:, i]
        a = (de * de).sum(-1)
        b = (de * r0[None]).sum(-1)
        c = (r0 * r0).sum(-1) - s**2
        disc = b * b - a * c
        ok = disc >= 0
        sq = np.sqrt(np.where(ok, disc, 0.0))
        q = -(b + np.copysign(sq, b))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1, r2 = np.abs(q / a), np.abs(c / q)
        rr = np.where(ok, np.fmin(r1, r2), np.inf)
        best = np.minimum(best, rr.min(axis=1))
    return best


def bisection(n=58, rtol=1e-4):
    p = packing(n)
    sysm = System(p["positions"], p["box"], p["diameters"], SPRING, "one-sided")
    H = hessian(p, sysm).toarray()
    w2, V = np.linalg.eigh(H)
    w, V = np.sqrt(w2[2:]), V[:, 2:].T.copy()
    dc = brute_delta_c(sysm, V)
    t = time.perf_counter()
    b = bisect_delta_c(sysm, V, w, w.max(), n_b=2, rtol=rtol)
    wall = time.perf_counter() - t
    return wall, np.abs(b["hi"] / dc - 1.0), b, dc


@click.command(help=__doc__.splitlines()[0])
@click.option("--quick", is_flag=True, help="skip N = 1920")
def main(quick):
    print("one-sided spring, Δφ = 1e-5, δ = 1e-10, Verlet; particle-steps/s per core (median of 3)")
    print(f"{'N':>6} {'N′':>6} {'lanes':>6} {'throughput':>12} {'energy err':>11}")
    for n in (12, 58, 240) + (() if quick else (1920,)):
        for lanes in (32, 64):
            nb, tp, ee = throughput(n, lanes)
            print(f"{n:>6} {nb:>6} {lanes:>6} {tp:>12.3g} {ee:>11.2e}", flush=True)
    wall, err, b, dc = bisection()
    print(
        f"\nN = 58 bisection over {len(err)} modes (n_b = 2, rtol = 1e-4): {wall:.1f} s, "
        f"{b['runs'].sum()} runs"
    )
    print(
        "|δ_c^a/δ_c − 1| quantiles 0/50/90/99/100%: "
        + " ".join(f"{q:.2e}" for q in np.quantile(err, [0, 0.5, 0.9, 0.99, 1]))
    )
    bad = np.flatnonzero(err > 1e-3)
    print(f"modes above 1e-3: {bad.tolist()} (δ_c = {dc[bad].tolist()})")


if __name__ == "__main__":
    main()
