"""Fig. 2c end to end: `perturb` on the N = 58 packing, every mode × 13 offsets δ − δ_c, and
what its step tolerance costs and buys (work-precision).

The scene is configs/fig2.yaml's packing (N = 58, Δφ = 1e-5, springs, seed 1); `pack`, `modes`
and `deltac` run once into ``--dir``, then `perturb` (one-sided, Verlet, bisect off, the 13
offsets of examples/Makefile) for every run length ``--n`` and step tolerance ``--tol``
(``perturb.energy_tol``: the automatic step keeps the fastest mode's harmonic energy error
below it, runs that still miss it are refined, the rest flagged). Per row: the stage's wall
time with ``--workers`` workers, the summed task time (CPU seconds, what a run costs), the
lane-steps actually integrated (Σ n·spp over runs, refinement reruns included) and their cost
per backbone particle-lane-step, the worst energy error and the refined runs; then the
accuracy against the row of the same n at the smallest tolerance (the reference): the largest
change of the mode average ⟨A_k^k⟩ over the offsets (beside its own standard error over modes),
the median |A − A_ref| over runs, and δ* − δ_c (⟨A⟩ = 0.2, ``statistics.delta_star``, bootstrap
error over modes) with its change. Above δ_c the runs are chaotic, so single runs need not
converge with the step: the mode averages are the observables, judged against their errors.

    python -m benchmarks.fig2c                                 # n = 100, tol 1e-3 3e-3 1e-2
    python -m benchmarks.fig2c --n 1000 --tol 1e-3 --tol 1e-2
    python -m benchmarks.fig2c --n 10000 --tol 1e-2            # the paper's n = 1e4, timed
"""

import os
import tempfile
import time

import click
import numpy as np

from jamcli import config
from jamcli.physics.api import bootstrap_delta_star_se, delta_star
from jamcli.stages import deltac, modes, pack, perturb
from jamcli.store.io import open_store

SCENE = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs", "fig2.yaml"
)
OFFSETS = "[1e-10, 3e-10, 1e-9, 3e-9, 1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4]"
LEVEL = 0.2


def prepare(d):
    """pack → modes → deltac of the Fig. 2 packing into directory d (reused if present)."""
    cfg = config.load(SCENE)
    paths = [os.path.join(d, f) for f in ("pack.zarr", "modes.zarr", "deltac.zarr")]
    if not os.path.exists(paths[0]):
        pack.run(cfg, paths[0], quiet=True)
    if not os.path.exists(paths[1]):
        modes.run(cfg, paths[0], paths[1], quiet=True)
    if not os.path.exists(paths[2]):
        deltac.run(cfg, paths[1], paths[2], quiet=True)
    return paths[1], paths[2]


def run_row(d, n, tol, workers, modes_path, deltac_path):
    """One `perturb` run; returns its numbers (dict) and (offsets, A (K, D))."""
    out = os.path.join(d, f"c-n{n}-tol{tol:g}.zarr")
    cfg = config.load(
        SCENE,
        [
            "perturb.bisect=false",
            f"perturb.oscillations={n}",
            "perturb.modes=all",
            f"perturb.delta={{offset: {OFFSETS}}}",
            f"perturb.energy_tol={tol}",
            f"perturb.workers={workers}",
        ],
    )
    t0 = time.perf_counter()
    perturb.run(cfg, modes_path, out, deltac_path, force=True, quiet=True)
    wall = time.perf_counter() - t0
    g, meta = open_store(out, "perturb")
    A = g["A"][0]
    lane_steps = float(meta["metrics"]["lane_steps"])  # every attempt's steps, every run
    task_s = float(sum(v[1] for v in meta["runtime"]["task_log"].values()))
    gm, _ = open_store(modes_path, "modes")
    n_back = int((~gm["rattler"][0]).sum())
    m = meta["metrics"]
    return dict(
        n=n,
        tol=tol,
        wall=wall,
        task_s=task_s,
        lane_steps=lane_steps,
        ns=task_s / lane_steps / n_back * 1e9,
        emax=m["energy_error"],
        refined=m["refined"],
        flagged=m["flagged"],
    ), (g["delta"][...], A)


def compare(row, data, ref):
    """Accuracy of a row against the reference data of the same n."""
    off, A = data
    mean_a = np.nanmean(A, axis=0)
    se_a = np.nanstd(A, axis=0, ddof=1) / np.sqrt(np.isfinite(A).sum(axis=0))
    ds = delta_star(off, mean_a, LEVEL)
    row.update(
        ds=ds,
        ds_se=bootstrap_delta_star_se(off, A[np.isfinite(A).all(axis=1)], LEVEL),
        se_mean_a=float(np.nanmax(se_a)),
    )
    if ref is not None:
        A0 = ref[1]
        row.update(
            d_mean_a=float(np.nanmax(np.abs(mean_a - np.nanmean(A0, axis=0)))),
            d_a_med=float(np.nanmedian(np.abs(A - A0))),
            d_ds=ds - delta_star(off, np.nanmean(A0, axis=0), LEVEL),
        )
    return row


def fmt(r):
    dd = (
        f"{r['d_mean_a']:9.1e} {r['d_a_med']:9.1e} {r['d_ds']:+10.2e}"
        if "d_mean_a" in r
        else f"{'(ref)':>9} {'':9} {'':10}"
    )
    return (
        f"{r['n']:>6} {r['tol']:8.0e} {r['wall']:8.1f} {r['task_s']:8.1f} "
        f"{r['lane_steps']:9.3g} {r['ns']:6.2f} {r['emax']:8.1e} {r['refined']:4d} "
        f"{r['flagged']:3d}  {r['se_mean_a']:8.1e} {dd}  {r['ds']:.3e} ± {r['ds_se']:.1e}"
    )


@click.command(help=__doc__.split("\n\n")[0])
@click.option(
    "--n",
    "ns",
    type=int,
    multiple=True,
    default=(100,),
    show_default=True,
    help="run lengths n (periods)",
)
@click.option(
    "--tol",
    "tols",
    type=float,
    multiple=True,
    default=(1e-3, 3e-3, 1e-2),
    show_default=True,
    help="perturb.energy_tol values; the smallest is the reference",
)
@click.option("--workers", type=int, default=2, show_default=True)
@click.option(
    "--dir",
    "d",
    type=click.Path(file_okay=False),
    default=None,
    help="keep the stores here (default: a temporary directory)",
)
def main(ns, tols, workers, d):
    tmp = None
    if d is None:
        tmp = tempfile.TemporaryDirectory(prefix="jamcli-fig2c-")
        d = tmp.name
    os.makedirs(d, exist_ok=True)
    modes_path, deltac_path = prepare(d)
    print(
        f"# Fig. 2c perturb, N = 58, Δφ = 1e-5, all modes × 13 offsets, {workers} workers; "
        f"load {os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'n':>6} {'tol':>8} {'wall s':>8} {'task s':>8} {'lane-st':>9} {'ns/pls':>6} "
        f"{'E err':>8} {'ref':>4} {'flg':>3}  {'se ⟨A⟩':>8} {'Δ⟨A⟩':>9} {'med|ΔA|':>9} "
        f"{'Δ(δ*−δc)':>10}  δ* − δ_c [σ]"
    )
    for n in ns:
        ref = None
        for tol in sorted(tols):
            row, data = run_row(d, n, tol, workers, modes_path, deltac_path)
            print(fmt(compare(row, data, ref)), flush=True)
            ref = data if ref is None else ref
    print(
        f"# load after {os.getloadavg()[0]:.1f}; ns/pls = task seconds per backbone "
        "particle-lane-step"
    )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
