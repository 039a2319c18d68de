"""Which normalisation the paper's λ and β use: both readings fitted and held against its facts.

Usage: python convention.py DELTAC.zarr … [--nmin 60] [--nmax 1920] [--json OUT.json]

Readings (jamcli's ê_k is a unit vector over all 2N′ coordinates, the paper's "ê_i² = 1"):
  T  total: δ_c as stored, E* = ⟨ω_k² δ_c²⟩ the total energy;
  P  per particle: ê normalised to Σ_i |e_i|² = N′, so δ′ = δ_c/√N′ (N′ of each packing) and
     E*′ = ⟨ω_k² δ′²⟩ = E*/N′ the energy per particle (Fig. 3b: "total energy per particle");
  TE total amplitude, E* per particle (E*/N′).
Held against the paper's printed facts: the inset's guide slopes 1 and 0.5 (0.5 < λ < 1), Fig.
3b's slope −1.7, the collapse of P(δ_c) in x = δ_c N/Δφ (the median of x independent of N), and
the cutoff "nearly constant for δ_c/σ < Δφ/N" (the knee of P(x), where x P(x) peaks, at x ≈ 1).
Fits are weighted least squares in logs with errors scaled by √χ²_red (`jamcli scaling`'s),
over the groups with at least 2 MS packings (--min-packings).
"""

import json
import math

import click
import numpy as np
from fig3_groups import load_groups

from jamcli.physics.api import ensemble_mean, fit_delta_scaling, fit_energy_scaling, weighted_lstsq


def reading(grp, name):
    """(M, K) amplitudes [σ] and energies [ε] of one group under reading T, P or TE."""
    d = np.where(np.isfinite(grp["delta_c"]), grp["delta_c"], np.nan)
    e = np.where(np.isfinite(grp["delta_c"]), grp["w2d2"], np.nan)
    n = grp["nprime"][:, None]
    if name == "T":
        return d, e
    if name == "P":
        return d / np.sqrt(n), e / n
    return d, e / n


def knee(x, per_decade=5):
    """x where x P(x) (the density of log x) peaks: the crossover from the flat cutoff of P
    to its power-law tail. Log-binned, the peak refined by a parabola through 3 bins."""
    lx = np.log10(x)
    edges = np.arange(np.floor(lx.min() * per_decade), np.ceil(lx.max() * per_decade) + 1)
    h, e = np.histogram(lx, bins=edges / per_decade)
    i = int(np.argmax(h))
    c = 0.5 * (e[1:] + e[:-1])
    if 0 < i < h.size - 1 and h[i - 1] + h[i + 1] < 2 * h[i]:
        y0, y1, y2 = h[i - 1], h[i], h[i + 1]
        return 10 ** (c[i] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) / per_decade)
    return 10 ** c[i]


def slope_over_N(N, y, yerr=None):
    """(s, err) of log y = c + s log N (errors scaled by √χ²_red; equal weights without yerr)."""
    X = np.column_stack([np.ones(len(N)), np.log(N)])
    f = weighted_lstsq(X, np.log(y), None if yerr is None else yerr)
    return float(f["params"][1]), float(f["errors"][1])


def analyse(groups, nmin, nmax, min_packings=2):
    """Fits per reading over the groups with nmin ≤ N ≤ nmax and ≥ ``min_packings`` MS
    packings (a one-packing group has no standard error over packings: its error over
    correlated modes would carry a false weight)."""
    keys = [
        k
        for k in groups
        if nmin <= k[1] <= nmax
        and int(np.isfinite(groups[k]["delta_c"]).any(axis=1).sum()) >= min_packings
    ]
    out = {}
    for r in ("T", "P", "TE"):
        rows = []
        for k in keys:
            d, e = reading(groups[k], r)
            md, me = ensemble_mean(d), ensemble_mean(e)
            x = (d * k[1] / k[2])[np.isfinite(d)]
            rows.append(
                dict(
                    N=k[1],
                    dphi=k[2],
                    mean=md["mean"],
                    se=md["se"],
                    E=me["mean"],
                    Ese=me["se"],
                    xmed=float(np.median(x)),
                    knee=float(knee(x)),
                    xmed_se=float(_median_se(d, k)),
                )
            )
        N = np.array([q["N"] for q in rows], float)
        D = np.array([q["dphi"] for q in rows], float)
        m = np.array([q["mean"] for q in rows])
        s = np.array([q["se"] for q in rows])
        E = np.array([q["E"] for q in rows])
        Es = np.array([q["Ese"] for q in rows])
        fd = fit_delta_scaling(m, s, N, D)
        fe = fit_energy_scaling(E, Es, N, D)
        per = {}
        for dp in sorted(set(D)):
            sel = D == dp
            if len(set(N[sel])) < 2:
                continue
            a = fit_delta_scaling(m[sel], s[sel], N[sel], D[sel])
            b = fit_energy_scaling(E[sel], Es[sel], N[sel], D[sel])
            xm = np.array([q["xmed"] for q, t in zip(rows, sel) if t])
            xe = np.array([q["xmed_se"] for q, t in zip(rows, sel) if t])
            kn = np.array([q["knee"] for q, t in zip(rows, sel) if t])
            per[f"{dp:g}"] = dict(
                lam=a["lam"],
                lam_err=a["lam_err"],
                beta=b["beta"],
                beta_err=b["beta_err"],
                xmed_slope=slope_over_N(N[sel], xm, xe / xm),
                knee_slope=slope_over_N(N[sel], kn),
                knee_geo=float(np.exp(np.mean(np.log(kn)))),
            )
        out[r] = dict(
            groups=rows,
            a=fd["a"],
            a_err=fd["a_err"],
            lam=fd["lam"],
            lam_err=fd["lam_err"],
            chi2_delta=fd["chi2_red"],
            beta=fe["beta"],
            beta_err=fe["beta_err"],
            chi2_E=fe["chi2_red"],
            gamma=fe["gamma"],
            gamma_err=fe["gamma_err"],
            per_dphi=per,
            knee_all=float(np.exp(np.mean(np.log([q["knee"] for q in rows])))),
            xmed_all=slope_over_N(N, np.array([q["xmed"] for q in rows])),
        )
    return out


def _median_se(d, k):
    """Standard error of the median of x = δ N/Δφ over packings (bootstrap over packings)."""
    rng = np.random.default_rng(0)
    M = d.shape[0]
    meds = []
    for _ in range(200):
        pick = d[rng.integers(0, M, M)]
        v = pick[np.isfinite(pick)]
        meds.append(np.median(v) * k[1] / k[2])
    return np.std(meds, ddof=1)


def _z(val, err, target):
    return (val - target) / err if err and math.isfinite(err) and err > 0 else float("nan")


def report(res):
    lines = []
    for r, label in (
        ("T", "T  (δ over all 2N′ coordinates, E* total)"),
        ("P", "P  (δ′ = δ/√N′ per particle, E*/N′ per particle)"),
        ("TE", "TE (δ total, E*/N′ per particle)"),
    ):
        q = res[r]
        lam_in = "inside" if 0.5 <= q["lam"] <= 1.0 else "outside"
        lines.append(f"reading {label}")
        lines.append(
            f"  a = {q['a']:.3f} ± {q['a_err']:.3f} (paper 1); λ = {q['lam']:.3f} ± "
            f"{q['lam_err']:.3f} ({lam_in} 0.5–1; χ²_red {q['chi2_delta']:.1f}); "
            f"β = {q['beta']:.3f} ± {q['beta_err']:.3f} (paper 1.7: z = "
            f"{_z(q['beta'], q['beta_err'], 1.7):+.1f}; χ²_red {q['chi2_E']:.1f}); "
            f"γ = {q['gamma']:.3f} ± {q['gamma_err']:.3f}"
        )
        s, se = q["xmed_all"]
        lines.append(
            f"  collapse: median of x = δ N/Δφ ∝ N^{s:+.3f} ± {se:.3f} (all groups; "
            f"0 = collapse); knee of P(x) (geometric mean over groups) = "
            f"{q['knee_all']:.3g} (paper: ≈ 1)"
        )
        lines.append(
            f"  {'Δφ':>6} {'λ':>7} {'±':>6} {'β':>7} {'±':>6} {'x_med ∝ N^':>11} "
            f"{'±':>6} {'knee':>7} {'knee ∝ N^':>10} {'±':>6}"
        )
        for dp, p in q["per_dphi"].items():
            lines.append(
                f"  {dp:>6} {p['lam']:>7.3f} {p['lam_err']:>6.3f} {p['beta']:>7.3f} "
                f"{p['beta_err']:>6.3f} {p['xmed_slope'][0]:>11.3f} "
                f"{p['xmed_slope'][1]:>6.3f} {p['knee_geo']:>7.3g} "
                f"{p['knee_slope'][0]:>10.3f} {p['knee_slope'][1]:>6.3f}"
            )
    return "\n".join(lines)


def _figures(groups, res, prefix):
    """Figs. 3a and 3b (inset and E*) with δ′ = δ_c/√N′ and E*/N′ (reading P)."""
    from jamcli.figures import arrays as plots

    dist = [
        dict(N=k[1], dphi=k[2], delta_c=reading(g, "P")[0])
        for k, g in groups.items()
        if k[1] in (60, 240, 1920) and k[2] in (1e-2, 1e-4, 1e-7)
    ]
    fig = plots.deltac_distribution_figure(
        dist, title=r"reading P: $\delta' = \delta_c/\sqrt{N'}$ (per-particle amplitude)"
    )
    plots.save(fig, f"{prefix}-a.png")
    means = [
        dict(
            N=q["N"],
            dphi=q["dphi"],
            delta_c_mean=q["mean"],
            delta_c_err=q["se"],
            E_star=q["E"],
            E_star_err=q["Ese"],
        )
        for q in res["P"]["groups"]
    ]
    fig = plots.deltac_scaling_figure(
        means, title=r"reading P: $\delta' = \delta_c/\sqrt{N'}$, $E^*/N'$ per particle"
    )
    plots.save(fig, f"{prefix}-b.png")
    click.echo(f"figures → {prefix}-a.png, {prefix}-b.png")


@click.command(help=__doc__.split("\n\n")[0])
@click.argument("stores", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--nmin", default=60, show_default=True, help="Smallest N fitted.")
@click.option("--nmax", default=1920, show_default=True, help="Largest N fitted.")
@click.option(
    "--min-packings",
    default=2,
    show_default=True,
    help="Groups with fewer MS packings are left out of the fits.",
)
@click.option("--json", "json_path", type=click.Path(), help="Also write the numbers as JSON.")
@click.option(
    "--png-prefix",
    type=click.Path(),
    help="Draw Fig. 3a (groups at N = 60, 240, 1920 × Δφ = 1e-2, 1e-4, 1e-7) and "
    "3b in reading P: PREFIX-a.png, PREFIX-b.png.",
)
def main(stores, nmin, nmax, min_packings, json_path, png_prefix):
    groups = load_groups(stores)
    res = analyse(groups, nmin, nmax, min_packings)
    if png_prefix:
        _figures(groups, res, png_prefix)
    click.echo(report(res))
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(res, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
