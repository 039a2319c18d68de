"""Wall time of each jamcli stage's physics as N doubles, with the fitted exponent t ∝ N^a.

Stages are timed at the physics level (the functions the CLI stages call, without zarr I/O),
serially on one core, spring potential, Δφ = 1e-5, median over repeats after a warm-up:

    pack     make_packing(N, 1e-5, spring, seed) for seeds 0, 1, …
    modes    normal_modes(...): all 2N′ − 2 modes (dense symmetric eigensolver)
    deltac   critical_amplitudes(...): δ_c of every mode (Eq. 5, breaking and forming)
    perturb  run_batch over the 32 highest modes at δ = δ_c/2, n = 10 periods, automatic step
             (verlet, matched step): per run and per lane-particle-step

The exponent is a least-squares fit of log t against log N over N ≥ 60. N = 7680 is skipped:
``modes`` there is a dense 15000² eigenproblem (1.8 GB, tens of minutes on two cores) and
``pack`` several minutes per packing.

    python -m benchmarks.scaling                       # N = 12, 30, 60, …, 1920
    python -m benchmarks.scaling --N 12 --N 30 --N 60 --N 120 --repeats 3
"""

import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core: BLAS/LAPACK threads off (set before numpy loads)

import click  # noqa: E402
import numpy as np  # noqa: E402

from jamcli.physics.api import (  # noqa: E402
    SPRING,
    RunOptions,
    System,
    critical_amplitudes,
    make_packing,
    normal_modes,
    run_batch,
)

STAGES = ("pack", "modes", "deltac", "perturb")


def med_time(f, reps):
    ts, out = [], None
    for _ in range(reps):
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), out


def one_size(n, reps, pack_reps):
    packs, walls = [], []
    seed = 0
    while len(walls) < pack_reps and seed < pack_reps + 5:
        t = time.perf_counter()
        try:
            p = make_packing(n, 1e-5, SPRING, seed)
        except Exception:
            p = {"reason": "failed"}
        walls.append(time.perf_counter() - t)  # failed packings cost time too
        if "reason" not in p:
            packs.append(p)
        seed += 1
    if not packs:
        raise RuntimeError(f"no packing at N={n}")
    p = packs[0]
    R, L, d = p["positions"], p["box"], p["diameters"]
    t_modes, m = med_time(lambda: normal_modes(R, L, d, SPRING), reps)
    t_dc, ca = med_time(
        lambda: critical_amplitudes(R, L, d, m["vectors"], m["omega"], m["rattler"]), reps
    )
    K = m["n_modes"]
    sel = np.arange(max(0, K - 32), K)
    sysm = System(R, L, d, SPRING, "one-sided")
    V = m["vectors"][sel][:, sysm.keep].reshape(len(sel), -1)
    om, wmax = m["omega"][sel], float(m["omega"][-1])

    def perturb():
        return run_batch(sysm, V, om, 0.5 * ca["delta_c"][sel], RunOptions(10, wmax))

    t_pt, r = med_time(perturb, reps)
    work = sysm.n * float(np.sum(r["steps"]))  # lane-particle-steps of the 32 lanes
    return dict(
        n=n,
        nb=sysm.n,
        K=K,
        pack=float(np.median(walls)),
        pack_n=len(walls),
        modes=t_modes,
        deltac=t_dc,
        perturb=t_pt,
        per_step=t_pt / work,
    )


def fit(ns, ts):
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = (ns >= 60) & np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return np.nan
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0])


@click.command(help=__doc__.splitlines()[0])
@click.option(
    "--N",
    "sizes",
    type=int,
    multiple=True,
    default=(12, 30, 60, 120, 240, 480, 960, 1920),
    show_default=True,
    help="packing sizes (repeat the option)",
)
@click.option(
    "--repeats",
    type=click.IntRange(1),
    default=3,
    show_default=True,
    help="repeats of modes/deltac/perturb",
)
@click.option(
    "--pack-repeats",
    type=click.IntRange(1),
    default=3,
    show_default=True,
    help="packings (seeds) per N below 960 (one at N ≥ 960)",
)
def main(sizes, repeats, pack_repeats):
    print(f"uptime: {os.popen('uptime').read().strip()}")
    one_size(12, 1, 1)  # warm-up: load numba caches
    rows = []
    hdr = (
        f"{'N':>5} {'N′':>5} {'K':>5} {'pack[s]':>9} {'#':>2} {'modes[s]':>9} "
        f"{'deltac[s]':>9} {'perturb[s]':>10} {'perturb/step[ns]':>16}"
    )
    print("stage wall times (median), spring, Δφ = 1e-5, one core")
    print(hdr)
    print("-" * len(hdr))
    for n in sizes:
        big = n >= 960
        r = one_size(n, 1 if big else repeats, 1 if big else pack_repeats)
        rows.append(r)
        print(
            f"{r['n']:>5} {r['nb']:>5} {r['K']:>5} {r['pack']:>9.3f} {r['pack_n']:>2} "
            f"{r['modes']:>9.3f} {r['deltac']:>9.3f} {r['perturb']:>10.3f} "
            f"{1e9 * r['per_step']:>16.2f}",
            flush=True,
        )
    ns = [r["n"] for r in rows]
    print(
        "\nfitted exponent a in t ∝ N^a (N ≥ 60): "
        + ", ".join(f"{s} {fit(ns, [r[s] for r in rows]):.2f}" for s in STAGES)
        + f", perturb per lane-particle-step {fit(ns, [r['per_step'] for r in rows]):.2f}"
    )
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
