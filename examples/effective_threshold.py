"""Below what energy per particle do effective modes match the harmonic ones (issue 14)?

Usage:
  python effective_threshold.py run --N 64 --dphi 1e-3 [--packings 3 --repeats 3] -o RUNS_DIR
  python effective_threshold.py analyse RUNS_DIR/*.csv [--csv docs/data/effective_threshold.csv]
                                        [--png docs/figures/effective_threshold.png]

`run` makes MS one-sided spring packings (``api.make_packing``, seeds seed, seed+1, …; a seed
whose packing fails is skipped and the next one taken), their harmonic modes and E* per particle,
E*_p = ⟨ω_k² δ_c,k²⟩/N′ (the mean over every mode with a finite δ_c, divided by the backbone size:
reading P of docs/reproduction.md, the paper's Fig. 3b convention). It then runs
``effective_run`` (thermal start: equal harmonic energy in every mode, random phases) at the
energies per particle ε_p = ratio × E*_p of the packing, ratio on a log grid, one-sided springs
with R repeats (phase seeds 0 … R−1) and a two-sided control (seed 0) at the same energies. Run
length: ``--factor`` × ``min_periods`` (the time-bandwidth floor below which C is singular).
One CSV row per run (per-run medians over the 2N′ − 2 modes) goes to
RUNS_DIR/runs_N{N}_dphi{Δφ}.csv.

`analyse` pools run files and writes one row per (N, Δφ) group. The match energy ε_m of a
packing is where its median best overlap (median over modes, then over repeats) first falls
below ``--level`` (0.9), interpolated linearly in log ε_p between the bracketing grid points
(``crossing``); a melted run (``LeftBasin``) counts as not matching. The group's ε_m is the
geometric mean over packings, its error the standard error of log ε_m over packings. Fits
ε_m ∝ Δφ^a N^(−b) and E*_p ∝ Δφ^γ N^(−β) are weighted least squares in logs (errors scaled by
√χ²_red, ``statistics.weighted_lstsq``).
"""

import csv
import glob
import math
import os
import time

import click
import numpy as np
from tables import VERSION_COLUMN, write_table

from jamcli import __version__
from jamcli.physics import api
from jamcli.physics.api import (
    SPRING,
    LeftBasin,
    PackingFailed,
    critical_amplitudes,
    discrete_frequency,
    effective_run,
    min_periods,
    normal_modes,
    sample_mean,
    weighted_lstsq,
)

RUN_COLUMNS = (
    "N",
    "dphi",
    "seed",
    "nprime",
    "E_star_pp",
    "law",
    "ratio",
    "eps",
    "repeat",
    "overlap_median",
    "overlap_q10",
    "werr_median",
    "participation_median",
    "changed",
    "melted",
    "energy_error",
    "mean_shift",
    "min_periods",
    "periods",
    "steps",
    "samples",
    "cpu",
    "wall",
    VERSION_COLUMN,
)
GROUP_COLUMNS = (
    "N",
    "dphi",
    "packings",
    "repeats",
    "seed",
    "eps_match",
    "se_eps_match",
    "E_star_per_particle",
    "se_E_star_per_particle",
    "ratio",
    "se_ratio",
    "nprime_mean",
    "eps_match_80",
    "se_eps_match_80",
    "ratio_80",
    "eps_match_95",
    "se_eps_match_95",
    "ratio_95",
    "ratio_freq",
    "se_ratio_freq",
    "ratio_first_change",
    "energy_error_max",
    "energy_error_over",
    "melted",
    "control_overlap_min",
    "control_werr_max",
    "one_sided_floor",
    "factor",
    "periods",
    "energies",
    "cpu_s",
    "wall_s",
    VERSION_COLUMN,
)
CONVERGENCE_COLUMNS = (
    "N",
    "dphi",
    "periods",
    "per_decade",
    "level",
    "packings",
    "seeds",
    "ratio",
    "se_log_ratio",
    "ci_lo",
    "ci_hi",
    "interval",
    "ratios",
    "energy_error_max",
    "control_overlap_min",
    VERSION_COLUMN,
)
#: energy error max |E − E₀|/E₀ promised (``effective_run``'s default step choice)
ENERGY_TOL = 1e-3
#: levels the threshold is also read at, to show it does not hinge on 0.9
ALT_LEVELS = (0.8, 0.95)


# --------------------------------------------------------------------------------------------
# the logic (tested in tests/physics/test_effective_threshold.py)
# --------------------------------------------------------------------------------------------


def crossing(eps, y, level):
    """ε where y(ε) first falls below ``level``, linear in log ε between grid points.

    eps (E,) ascending energies [ε], y (E,) values (NaN counts as below any level: a melted
    run matches nothing). Returns NaN when y starts below the level (the grid does not reach
    low enough) or never falls below it (not high enough).
    """
    eps = np.asarray(eps, float)
    y = np.where(np.isfinite(y), np.asarray(y, float), -np.inf)
    if eps.ndim != 1 or eps.shape != y.shape or np.any(np.diff(eps) <= 0):
        raise ValueError("eps must be 1-D, ascending, and match y")
    below = np.flatnonzero(y < level)
    if below.size == 0 or below[0] == 0:
        return math.nan
    i = below[0]
    lo, hi = math.log(eps[i - 1]), math.log(eps[i])
    if not np.isfinite(y[i]):
        return math.exp(0.5 * (lo + hi))  # no value to interpolate to: the midpoint
    t = (y[i - 1] - level) / (y[i - 1] - y[i])
    return math.exp(lo + t * (hi - lo))


def rising(eps, y, level):
    """ε where y(ε) first rises above ``level`` (``crossing`` of −y; NaN counts as above)."""
    y = np.asarray(y, float)
    return crossing(eps, np.where(np.isfinite(y), -y, np.nan), -level)


def log_mean(values):
    """(geometric mean, its standard error) over finite positive values: exp⟨log x⟩ and
    exp⟨log x⟩ · std(log x)/√n (NaN error for one value, NaN for none)."""
    v = np.asarray(values, float)
    v = np.log(v[np.isfinite(v) & (v > 0)])
    if v.size == 0:
        return math.nan, math.nan
    m = math.exp(v.mean())
    return m, (m * v.std(ddof=1) / math.sqrt(v.size) if v.size > 1 else math.nan)


def packing_curve(runs, key="overlap_median", melted=0.0):
    """(ratios (E,), eps (E,), y (E,)) of one packing's one-sided runs: per energy the median
    over repeats of ``key``, a melted repeat (NaN) taken as ``melted`` (0 for an overlap: it
    matches nothing; inf for a frequency error)."""
    ratios = sorted({r["ratio"] for r in runs})
    eps, y = [], []
    for q in ratios:
        sel = [r for r in runs if r["ratio"] == q]
        eps.append(sel[0]["eps"])
        v = np.array([r[key] for r in sel], float)
        y.append(float(np.median(np.where(np.isfinite(v), v, melted))))
    return np.array(ratios), np.array(eps), np.array(y)


def tolerance_below(runs, eps_top, tol):
    """(max energy error, runs above ``tol``) over the runs at ε_p ≤ eps_top [ε] that did not
    melt: whether the runs that decide a crossing kept the energy to ``tol``."""
    e = [r["energy_error"] for r in runs if r["eps"] <= eps_top and not r["melted"]]
    return max(e, default=math.nan), sum(x > tol for x in e)


def power_fit(N, dphi, y, se):
    """log y = c + a log Δφ − b log N over the points with a finite positive y and error se
    (a one-packing group has none: it is left out); weights 1/σ_log², σ_log = se/y.
    dict(a, a_err, b, b_err, chi2_red, points)."""
    N, dphi, y, se = (np.asarray(x, float) for x in (N, dphi, y, se))
    ok = np.isfinite(y) & (y > 0) & np.isfinite(se) & (se > 0)
    X = np.column_stack([np.ones(ok.sum()), np.log(dphi[ok]), -np.log(N[ok])])
    f = weighted_lstsq(X, np.log(y[ok]), se[ok] / y[ok])
    return dict(
        a=f["params"][1],
        a_err=f["errors"][1],
        b=f["params"][2],
        b_err=f["errors"][2],
        chi2_red=f["chi2_red"],
        points=int(ok.sum()),
    )


# --------------------------------------------------------------------------------------------
# run: packings, E*, thermal runs
# --------------------------------------------------------------------------------------------


def prepare(n, dphi, seed):
    """A packing's backbone data: dict(R0, d, L, omega (K,), vectors (K, N, 2), nprime,
    E_star_pp = ⟨ω² δ_c²⟩/N′ [ε]); None if the packing or its modes are not MS."""
    try:
        p = api.make_packing(n, dphi, SPRING, seed)
    except PackingFailed:
        return None
    if p.get("reason"):
        return None
    R0, d, L = p["positions"], p["diameters"], p["box"]
    nm = normal_modes(R0, L, d, SPRING)
    if not nm["ok"]:
        return None
    om = nm["omega"]
    dc = critical_amplitudes(R0, L, d, nm["vectors"], om)["delta_c"]
    w2d2 = np.where(np.isfinite(dc), om**2 * dc**2, np.nan)
    nb = int(nm["n_backbone"])
    return dict(
        R0=R0,
        d=d,
        L=L,
        omega=om,
        vectors=nm["vectors"],
        rattler=nm["rattler"],
        nprime=nb,
        w2d2_pp=w2d2 / nb,
        E_star_pp=float(np.nanmean(w2d2)) / nb,
    )


def one_run(system, V, om, eps, periods, seed):
    """effective_run summarised to a CSV row's numbers (medians over modes); a melted run
    (LeftBasin) gives NaN overlaps and melted = 1."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        r = effective_run(system, V, om, eps, periods, seed, energy_tol=ENERGY_TOL)
    except LeftBasin:
        return dict(
            overlap_median=math.nan,
            overlap_q10=math.nan,
            werr_median=math.nan,
            participation_median=math.nan,
            changed=1,
            melted=1,
            energy_error=math.nan,
            mean_shift=math.nan,
            periods=periods,
            steps=0,
            samples=0,
            cpu=time.process_time() - c0,
            wall=time.perf_counter() - t0,
        )
    werr = np.abs(r["omega_eff"] / discrete_frequency(om, r["dt"]) - 1.0)
    return dict(
        overlap_median=float(np.median(r["overlap"])),
        overlap_q10=float(np.quantile(r["overlap"], 0.1)),
        werr_median=float(np.median(werr)),
        participation_median=float(np.median(r["participation"])),
        changed=int(r["changed"]),
        melted=0,
        energy_error=r["energy_error"],
        mean_shift=r["mean_shift"],
        periods=r["periods"],
        steps=r["steps"],
        samples=r["samples"],
        cpu=time.process_time() - c0,
        wall=time.perf_counter() - t0,
    )


def _fmt(v):
    return f"{v:.6e}" if isinstance(v, float) else v


@click.group(help=__doc__.split("\n\n")[0])
def main():
    pass


@main.command("run")
@click.option("--N", "ns", type=int, multiple=True, required=True)
@click.option("--dphi", "dphis", type=float, multiple=True, required=True)
@click.option("--packings", default=3, show_default=True, help="MS packings per (N, Δφ).")
@click.option("--seed", default=0, show_default=True, help="first packing seed")
@click.option("--repeats", default=3, show_default=True, help="one-sided phase seeds per energy")
@click.option(
    "--control-repeats",
    default=1,
    show_default=True,
    help="two-sided phase seeds per energy (0: no control)",
)
@click.option(
    "--factor",
    default=10.0,
    show_default=True,
    help="run length in units of min_periods (time-bandwidth floor)",
)
@click.option(
    "--periods",
    "periods_fixed",
    type=float,
    default=None,
    help="run length in periods of the slowest mode (instead of --factor; ≥ 2 × min_periods)",
)
@click.option("--ratio-from", default=1e-2, show_default=True, help="lowest ε_p/E*_p")
@click.option("--ratio-to", default=1e2, show_default=True, help="highest ε_p/E*_p")
@click.option("--per-decade", default=4, show_default=True, help="grid points per decade")
@click.option("-o", "--out", "out_dir", required=True, type=click.Path(file_okay=False))
def run_cmd(
    ns,
    dphis,
    packings,
    seed,
    repeats,
    control_repeats,
    factor,
    periods_fixed,
    ratio_from,
    ratio_to,
    per_decade,
    out_dir,
):
    """Thermal runs over a log grid of ε_p/E*_p; one CSV per (N, Δφ) in OUT_DIR."""
    if not (0 < ratio_from < ratio_to) or per_decade < 1 or factor <= 1 or repeats < 1:
        raise click.UsageError(
            "need 0 < ratio-from < ratio-to, per-decade ≥ 1, factor > 1, repeats ≥ 1"
        )
    os.makedirs(out_dir, exist_ok=True)
    k = round(per_decade * math.log10(ratio_to / ratio_from))
    ratios = ratio_from * 10.0 ** (np.arange(k + 1) / per_decade)
    for n in ns:
        for dphi in dphis:
            path = os.path.join(out_dir, f"runs_N{n}_dphi{dphi:g}.csv")
            rows, s, made, c0 = [], seed, 0, time.process_time()
            while made < packings and s < seed + 4 * packings:
                pk = prepare(n, dphi, s)
                s += 1
                if pk is None:
                    click.echo(f"N={n} Δφ={dphi:g} seed {s - 1}: not MS, skipped", err=True)
                    continue
                made += 1
                om = pk["omega"]
                periods = factor * min_periods(om) if periods_fixed is None else periods_fixed
                if periods < 2.0 * min_periods(om):
                    raise click.UsageError(
                        f"--periods {periods:g} is below 2 × min_periods = "
                        f"{2 * min_periods(om):.3g} (N={n}, seed {s - 1}): C is near-singular"
                    )
                for law, reps in (("one-sided", repeats), ("two-sided", control_repeats)):
                    system = api.System(pk["R0"], pk["L"], pk["d"], SPRING, law)
                    if not np.array_equal(system.keep, ~pk["rattler"]):
                        raise click.ClickException("System and normal_modes disagree on rattlers")
                    V = pk["vectors"][:, system.keep].reshape(len(om), -1)
                    for q in ratios:
                        for rep in range(reps):
                            res = one_run(system, V, om, q * pk["E_star_pp"], periods, rep)
                            rows.append(
                                dict(
                                    N=n,
                                    dphi=dphi,
                                    seed=s - 1,
                                    nprime=pk["nprime"],
                                    E_star_pp=pk["E_star_pp"],
                                    law=law,
                                    ratio=float(q),
                                    eps=float(q * pk["E_star_pp"]),
                                    repeat=rep,
                                    min_periods=min_periods(om),
                                    **res,
                                    **{VERSION_COLUMN: __version__},
                                )
                            )
                click.echo(
                    f"N={n} Δφ={dphi:g} seed {s - 1}: N′={pk['nprime']}, "
                    f"E*_p={pk['E_star_pp']:.3e} ε, {periods:.1f} periods, "
                    f"cpu so far {time.process_time() - c0:.0f} s",
                    err=True,
                )
            if not rows:
                click.echo(f"N={n} Δφ={dphi:g}: no MS packing", err=True)
                continue
            with open(path, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=RUN_COLUMNS, lineterminator="\n")
                w.writeheader()
                w.writerows({c: _fmt(r[c]) for c in RUN_COLUMNS} for r in rows)
            click.echo(f"{len(rows)} runs → {path} ({time.process_time() - c0:.0f} s cpu)")


# --------------------------------------------------------------------------------------------
# analyse: thresholds per packing and group, fits, figure
# --------------------------------------------------------------------------------------------

_INT = ("N", "seed", "nprime", "repeat", "changed", "melted", "steps", "samples")


def read_runs(paths):
    """Rows of run CSVs with numbers parsed."""
    rows = []
    for p in paths:
        with open(p, newline="") as fh:
            reader = csv.DictReader(fh)
            lack = [c for c in RUN_COLUMNS if c not in (reader.fieldnames or ())]
            if lack:
                raise click.UsageError(f"{p} is not a run file of `run` (no column {lack[0]})")
            for r in reader:
                rows.append(
                    {
                        k: (
                            v if k in ("law", VERSION_COLUMN) else int(v) if k in _INT else float(v)
                        )
                        for k, v in r.items()
                    }
                )
    return rows


def one_version(runs):
    """The one jamcli version that made ``runs`` (click error if they mix versions)."""
    v = sorted({r[VERSION_COLUMN] for r in runs})
    if len(v) != 1:
        raise click.UsageError(f"runs made by jamcli {' and '.join(v)}: rerun with one version")
    return v[0]


def group_row(runs, level, werr_level):
    """One (N, Δφ) group's CSV row and its per-packing curves."""
    seeds = sorted({r["seed"] for r in runs})
    one = {s: [r for r in runs if r["seed"] == s and r["law"] == "one-sided"] for s in seeds}
    two = [r for r in runs if r["law"] == "two-sided"]
    curves, em, ef, alt, e_pp, npr, first = {}, [], [], {a: [] for a in ALT_LEVELS}, [], [], []
    tol_max, tol_bad = 0.0, 0
    for s in seeds:
        q, eps, y = packing_curve(one[s])
        _, _, werr = packing_curve(one[s], "werr_median", math.inf)
        curves[s] = (q, y)
        e_pp.append(one[s][0]["E_star_pp"])
        npr.append(one[s][0]["nprime"])
        em.append(crossing(eps, y, level))
        ef.append(rising(eps, werr, werr_level) / e_pp[-1])
        for a in ALT_LEVELS:
            alt[a].append(crossing(eps, y, a))
        first.append(min((r["ratio"] for r in one[s] if r["changed"]), default=math.nan))
        # the runs that decide ε_m: every energy up to the grid point above the crossing
        top = eps[eps >= em[-1]][0] if np.isfinite(em[-1]) else eps[-1]
        e_max, n_bad = tolerance_below(one[s], top, ENERGY_TOL)
        tol_max, tol_bad = max(tol_max, e_max), tol_bad + n_bad
    eps_m, se_m = log_mean(em)
    freq, se_freq = log_mean(ef)
    # E*_p of the group as docs/reproduction.md (reading P, ``ensemble_mean``): the mean of
    # ω²δ_c²/N′ over every mode of every packing (packing p has 2N′_p − 2 modes, all with a
    # finite δ_c for springs), its standard error over the per-packing means
    E = float(np.average(e_pp, weights=2 * np.array(npr) - 2))
    seE = float(np.std(e_pp, ddof=1) / np.sqrt(len(e_pp))) if len(e_pp) > 1 else math.nan
    # E*_p scatters by up to 100× between packings at small N, so the ratio is taken packing
    # by packing (each packing's grid is in units of its own E*_p), then averaged in logs
    ratio, se_ratio = log_mean(np.array(em) / np.array(e_pp))
    r0 = one[seeds[0]][0]
    lowest = [r for r in runs if r["law"] == "one-sided" and r["ratio"] == min(curves[seeds[0]][0])]
    scatter = (
        np.log(np.array(em)) - np.log(eps_m),
        np.log(np.array(em) / np.array(e_pp)) - np.log(ratio),
    )
    return dict(
        N=r0["N"],
        dphi=f"{r0['dphi']:g}",
        packings=len(seeds),
        repeats=max(r["repeat"] for r in one[seeds[0]]) + 1,
        seed=seeds[0],
        nprime_mean=float(np.mean(npr)),
        eps_match=eps_m,
        se_eps_match=se_m,
        E_star_per_particle=E,
        se_E_star_per_particle=seE,
        ratio=ratio,
        se_ratio=se_ratio,
        **{f"eps_match_{round(100 * a)}": log_mean(alt[a])[0] for a in ALT_LEVELS},
        **{f"se_eps_match_{round(100 * a)}": log_mean(alt[a])[1] for a in ALT_LEVELS},
        **{
            f"ratio_{round(100 * a)}": log_mean(np.array(alt[a]) / np.array(e_pp))[0]
            for a in ALT_LEVELS
        },
        ratio_freq=freq,
        se_ratio_freq=se_freq,
        ratio_first_change=log_mean(first)[0],
        energy_error_max=tol_max,
        energy_error_over=tol_bad,
        melted=sum(r["melted"] for r in runs),
        control_overlap_min=float(min(r["overlap_median"] for r in two)) if two else math.nan,
        control_werr_max=float(max(r["werr_median"] for r in two)) if two else math.nan,
        one_sided_floor=float(np.median([r["overlap_median"] for r in lowest])),
        factor=float(np.median([r["periods"] / r["min_periods"] for r in runs if r["steps"]])),
        periods=float(np.median([r["periods"] for r in runs if r["steps"]])),
        energies=len(curves[seeds[0]][0]),
        cpu_s=float(sum(r["cpu"] for r in runs)),
        wall_s=float(sum(r["wall"] for r in runs)),
        **{VERSION_COLUMN: one_version(runs)},
        scatter=scatter,
    ), curves


@main.command("analyse")
@click.argument("run_files", nargs=-1, required=True)
@click.option(
    "--level",
    default=0.9,
    show_default=True,
    help="median best overlap below which the modes no longer match",
)
@click.option(
    "--werr-level",
    default=1e-2,
    show_default=True,
    help="median |ω_eff/ω_disc − 1| above which the frequencies no longer match",
)
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False))
@click.option("--png", type=click.Path(dir_okay=False))
def analyse_cmd(run_files, level, werr_level, csv_path, png):
    """Threshold per (N, Δφ) group, the power-law fits, the table and figure."""
    paths = sorted({p for f in run_files for p in (glob.glob(f) or [f])})
    missing = [p for p in paths if not os.path.isfile(p)]
    if missing:
        raise click.UsageError(f"no such run file: {missing[0]}")
    runs = read_runs(paths)
    ids = [(r["N"], r["dphi"], r["seed"], r["law"], r["ratio"], r["repeat"]) for r in runs]
    if len(set(ids)) != len(ids):
        raise click.UsageError("the run files hold the same run twice (shards with one seed?)")
    keys = sorted({(r["N"], r["dphi"]) for r in runs})
    rows, curves = [], {}
    for key in keys:
        row, cur = group_row([r for r in runs if (r["N"], r["dphi"]) == key], level, werr_level)
        rows.append(row)
        curves[key] = cur
    click.echo(
        f"{'N':>4} {'Δφ':>6} {'M':>2} {'ε_m [ε]':>10} {'± se':>9} {'E*_p [ε]':>10} "
        f"{'ε_m/E*_p':>9} {'± se':>6} {'@0.8':>6} {'@0.95':>6} {'ε_ω/E*_p':>8} "
        f"{'2-sided min':>11} {'1st chg':>7} {'cpu s':>6}"
    )
    for r in rows:
        click.echo(
            f"{r['N']:>4} {r['dphi']:>6} {r['packings']:>2} {r['eps_match']:>10.3e} "
            f"{r['se_eps_match']:>9.2e} {r['E_star_per_particle']:>10.3e} "
            f"{r['ratio']:>9.3f} {r['se_ratio']:>6.3f} {r['ratio_80']:>6.3f} "
            f"{r['ratio_95']:>6.3f} {r['ratio_freq']:>8.3f} "
            f"{r['control_overlap_min']:>11.4f} {r['ratio_first_change']:>7.3f} "
            f"{r['cpu_s']:>6.0f}"
        )
    sc = [np.concatenate([r["scatter"][i] for r in rows]) for i in (0, 1)]
    dof = sum(r["packings"] - 1 for r in rows)
    click.echo(
        "packing-to-packing scatter (rms of log about the group mean, pooled): "
        f"log ε_m {np.sqrt(np.sum(sc[0] ** 2) / dof):.2f}, "
        f"log ε_m/E*_p {np.sqrt(np.sum(sc[1] ** 2) / dof):.2f} ({dof} dof)"
    )
    click.echo(
        f"runs deciding ε_m (up to the grid point above it): max energy error "
        f"{max(r['energy_error_max'] for r in rows):.1e}, "
        f"{sum(r['energy_error_over'] for r in rows)} above {ENERGY_TOL:g}; melted runs "
        f"(any energy) {sum(r['melted'] for r in rows)} of {len(runs)}"
    )
    pooled = np.concatenate([r["scatter"][1] + np.log(r["ratio"]) for r in rows])
    m, se = log_mean(np.exp(pooled))
    click.echo(f"ε_m/E*_p over all {pooled.size} packings: {m:.3f} ± {se:.3f} (geometric mean)")
    col = {
        c: np.array([r[c] for r in rows], float)
        for c in (
            "N",
            "eps_match",
            "se_eps_match",
            "E_star_per_particle",
            "se_E_star_per_particle",
            "ratio",
            "se_ratio",
            "eps_match_80",
            "se_eps_match_80",
            "eps_match_95",
            "se_eps_match_95",
        )
    }
    col["dphi"] = np.array([float(r["dphi"]) for r in rows])
    fits = {}
    if len(rows) >= 4:
        for name, y, se in (
            ("eps_m", "eps_match", "se_eps_match"),
            ("eps_m@0.8", "eps_match_80", "se_eps_match_80"),
            ("eps_m@0.95", "eps_match_95", "se_eps_match_95"),
            ("E*_p", "E_star_per_particle", "se_E_star_per_particle"),
            ("ratio", "ratio", "se_ratio"),
        ):
            f = fits[name] = power_fit(col["N"], col["dphi"], col[y], col[se])
            click.echo(
                f"fit {name:>10} ∝ Δφ^a N^-b: a = {f['a']:.3f} ± {f['a_err']:.3f}, "
                f"b = {f['b']:.3f} ± {f['b_err']:.3f} (χ²_red {f['chi2_red']:.2f}, "
                f"{f['points']} groups)"
            )
    click.echo(f"total cpu {sum(r['cpu'] for r in runs):.0f} s over {len(runs)} runs")
    if csv_path:
        write_table(
            csv_path,
            GROUP_COLUMNS,
            [
                {c: (f"{r[c]:.4e}" if isinstance(r[c], float) else r[c]) for c in GROUP_COLUMNS}
                for r in rows
            ],
            key=("N", "dphi"),
        )
    if png:
        _figure(rows, curves, level, png)


def subgrid(ratios, per_decade, every):
    """Mask of the grid points kept when a grid of ``per_decade`` points per decade is thinned
    to ``per_decade/every``: the points at whole multiples of ``every`` steps from ratio 1."""
    k = np.rint(np.log10(np.asarray(ratios, float)) * per_decade).astype(int)
    return k % every == 0


def convergence_rows(runs, level, levels_per_decade):
    """ε_m/E*_p (crossing of ``level``) per (N, Δφ, run length) and grid resolution: one row per
    grid, the per-packing ratios, their geometric mean with the standard error of the log over
    packings and its ±1σ-level interval (``sample_mean``: Student-t below 10 packings), the
    largest energy error of the runs that decide the crossings (up to the grid point above) and
    the two-sided control's lowest median overlap."""
    out = []
    keys = sorted({(r["N"], r["dphi"], round(r["periods"], 1)) for r in runs})
    for n, dphi, per in keys:
        sel = [r for r in runs if (r["N"], r["dphi"], round(r["periods"], 1)) == (n, dphi, per)]
        seeds = sorted({r["seed"] for r in sel})
        q_all = sorted({r["ratio"] for r in sel})
        base = round(1.0 / np.median(np.diff(np.log10(q_all))))
        for pd in levels_per_decade:
            if base % pd:
                continue
            keep = set(np.array(q_all)[subgrid(q_all, base, base // pd)].tolist())
            ratios, e_max = [], 0.0
            for s in seeds:
                one = [
                    r
                    for r in sel
                    if r["seed"] == s and r["law"] == "one-sided" and r["ratio"] in keep
                ]
                q, _, y = packing_curve(one)
                ratios.append(crossing(q, y, level))
                # the runs that decide it: every energy up to the grid point above the crossing
                top = q[q >= ratios[-1]][0] if np.isfinite(ratios[-1]) else q[-1]
                e = tolerance_below([dict(r, eps=r["ratio"]) for r in one], top, ENERGY_TOL)[0]
                e_max = max(e_max, e)
            logs = np.log(np.array(ratios))
            m = sample_mean(logs)
            two = [r for r in sel if r["law"] == "two-sided" and r["ratio"] in keep]
            out.append(
                dict(
                    N=n,
                    dphi=f"{dphi:g}",
                    periods=f"{per:g}",
                    per_decade=pd,
                    level=level,
                    packings=m["n"],  # packings whose curve crosses the level inside the grid
                    seeds=";".join(str(s) for s in seeds),
                    ratio=f"{math.exp(m['mean']):.4f}",
                    se_log_ratio=f"{m['se']:.4f}",
                    ci_lo=f"{math.exp(m['lo']):.4f}",
                    ci_hi=f"{math.exp(m['hi']):.4f}",
                    interval=m["interval"],
                    ratios=";".join(f"{x:.4f}" for x in ratios),
                    energy_error_max=f"{e_max:.2e}",
                    control_overlap_min=(
                        f"{min(r['overlap_median'] for r in two):.4f}" if two else ""
                    ),
                    **{VERSION_COLUMN: one_version(sel)},
                )
            )
    return out


@main.command("convergence")
@click.argument("run_files", nargs=-1, required=True)
@click.option("--level", default=0.9, show_default=True, help="median best overlap level")
@click.option(
    "--per-decade",
    "grids",
    multiple=True,
    type=int,
    default=(16, 4, 1),
    show_default=True,
    help="grid resolutions to read the runs at (thinned from the runs' own grid)",
)
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False))
def convergence_cmd(run_files, level, grids, csv_path):
    """ε_m/E*_p against run length and energy grid (issue 25): one row per (N, Δφ, periods,
    grid); the systematic error is the change between the two longest runs at the finest grid
    plus the change between the two finest grids at the longest run."""
    paths = sorted({p for f in run_files for p in (glob.glob(f) or [f])})
    runs = read_runs(paths)
    ids = [
        (r["N"], r["dphi"], r["seed"], r["law"], r["ratio"], r["repeat"], round(r["periods"], 1))
        for r in runs
    ]
    if len(set(ids)) != len(ids):
        raise click.UsageError("the run files hold the same run twice (shards with one seed?)")
    rows = convergence_rows(runs, level, sorted(set(grids), reverse=True))
    click.echo(
        f"{'N':>4} {'Δφ':>6} {'periods':>7} {'/dec':>4} {'M':>2} {'ε_m/E*_p':>9} "
        f"{'interval':>17}  per packing"
    )
    for r in rows:
        click.echo(
            f"{r['N']:>4} {r['dphi']:>6} {r['periods']:>7} {r['per_decade']:>4} "
            f"{r['packings']:>2} {r['ratio']:>9} [{r['ci_lo']}, {r['ci_hi']}]  {r['ratios']}"
        )
    for n, d in sorted({(r["N"], r["dphi"]) for r in rows}):
        g = [r for r in rows if (r["N"], r["dphi"]) == (n, d)]
        lengths = sorted({float(r["periods"]) for r in g})
        fine = max(r["per_decade"] for r in g)
        at = {(float(r["periods"]), r["per_decade"]): float(r["ratio"]) for r in g}
        if len(lengths) < 2:
            continue
        best = at[(lengths[-1], fine)]
        d_len = best - at[(lengths[-2], fine)]
        grids_long = sorted(pd for (p, pd) in at if p == lengths[-1])
        d_grid = best - at[(lengths[-1], grids_long[-2])] if len(grids_long) > 1 else math.nan
        click.echo(
            f"N={n} Δφ={d}: ε_m/E*_p = {best:.3f} at {lengths[-1]:g} periods, {fine}/decade; "
            f"run length {lengths[-2]:g} → {lengths[-1]:g} moves it by {d_len:+.3f}, grid "
            f"{grids_long[-2] if len(grids_long) > 1 else '-'} → {fine}/decade by {d_grid:+.3f}; "
            f"systematic ±{abs(d_len) + abs(d_grid):.3f}"
        )
    if csv_path:
        write_table(csv_path, CONVERGENCE_COLUMNS, rows, key=("N", "dphi", "periods", "per_decade"))


def _log_bars(m, se):
    """(2, n) asymmetric error bars m(1 − e^−s), m(e^s − 1), s = se/m the error of log m."""
    m, s = np.asarray(m, float), np.nan_to_num(np.asarray(se, float) / np.asarray(m, float))
    return np.array([m * (1.0 - np.exp(-s)), m * (np.exp(s) - 1.0)])


def _figure(rows, curves, level, png):
    """(a) median best overlap against ε_p/E*_p per (N, Δφ) (median over packings of the
    per-packing curves; melted runs as 0); (b) ε_m and E*_p against N per Δφ; (c) the
    per-packing ratio ε_m/E*_p against N."""
    from jamcli.figures import arrays as plots

    fig = plots._figure(13.5, 4.2)
    ax, bx, cx = fig.subplots(1, 3)
    dphis = sorted({float(r["dphi"]) for r in rows})
    ns = sorted({r["N"] for r in rows})
    colors = {d: f"C{i}" for i, d in enumerate(dphis)}
    styles = dict(zip(ns, ("-", "--", "-.", ":", (0, (8, 2, 1, 2, 1, 2)))))
    for (n, d), cur in curves.items():
        q = next(iter(cur.values()))[0]
        y = np.nanmedian(np.array([np.nan_to_num(c[1], nan=0.0) for c in cur.values()]), 0)
        ax.semilogx(
            q, y, ls=styles.get(n, "-"), color=colors[d], lw=1.2, label=f"N={n}, Δφ={d:.0e}"
        )
    ax.axhline(level, color="k", lw=0.8, ls=":")
    ax.axvline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel(r"$\varepsilon_p / E^*_p$ (each packing's own $E^*_p$)")
    ax.set_ylabel("median best overlap (one-sided)")
    ax.set_title("(a)", fontsize=9, loc="left")
    ax.legend(fontsize=5.5, ncol=2)
    marks = "os^Dv"
    for i, d in enumerate(dphis):
        sel = sorted((r for r in rows if float(r["dphi"]) == d), key=lambda r: r["N"])
        N = np.array([r["N"] for r in sel], float)
        m = np.array([r["eps_match"] for r in sel])
        bx.errorbar(
            N,
            m,
            yerr=_log_bars(m, [r["se_eps_match"] for r in sel]),
            fmt=marks[i % 5],
            color=colors[d],
            ms=4,
            capsize=2,
            label=rf"$\varepsilon_m$, Δφ={d:.0e}",
        )
        e = np.array([r["E_star_per_particle"] for r in sel])
        bx.errorbar(
            N * 1.06,
            e,
            yerr=_log_bars(e, [r["se_E_star_per_particle"] for r in sel]),
            fmt=marks[i % 5],
            color=colors[d],
            mfc="none",
            ms=6,
            ls="--",
            lw=0.8,
            capsize=2,
            label=rf"$E^*_p$, Δφ={d:.0e}",
        )
        q = np.array([r["ratio"] for r in sel])
        cx.errorbar(
            N * (1 + 0.04 * i),
            q,
            yerr=_log_bars(q, [r["se_ratio"] for r in sel]),
            fmt=marks[i % 5] + "-",
            color=colors[d],
            ms=4,
            capsize=2,
            lw=0.8,
            label=f"Δφ={d:.0e}",
        )
    for x in (bx, cx):
        x.set_xscale("log")
        x.set_yscale("log")
        x.set_xticks(ns, [str(n) for n in ns])
        x.set_xticks([], minor=True)
        x.set_xlabel("N")
    bx.set_ylabel(r"energy per particle [$\varepsilon$]")
    bx.set_title(rf"(b) $\varepsilon_m$ (overlap {level}) and $E^*_p$", fontsize=9, loc="left")
    bx.legend(fontsize=5.5, ncol=2)
    cx.axhline(1.0, color="0.6", lw=0.8)
    cx.set_ylabel(r"$\varepsilon_m / E^*_p$ (geometric mean over packings)")
    cx.set_title("(c)", fontsize=9, loc="left")
    cx.legend(fontsize=6)
    plots.save(fig, png)
    click.echo(f"figure → {png}")


if __name__ == "__main__":
    main()
