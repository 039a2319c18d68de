"""How far δ_c^a = δ_c holds: the bisected onset against the straight-line δ_c and δ_c^(2).

Usage: python onset.py PERTURB.zarr … [--csv docs/data/onset.csv] [--second-order]

Each PERTURB store is a `perturb` run with `bisect: true` (δ_c^a: the smallest δ whose run
changes the contact network within n_b periods). Per store it prints the relative miss
|δ_c^a/δ_c − 1| in bins of δ_c N/Δφ and of δ_c, the fraction of modes missing the paper's 1e-3,
and, with --second-order, the same against δ_c^(2) (`breaking.second_order_delta_c`: the first
contact change on the path expanded to second order in δ about R⁰ + δ ê_k cos ω_k t, within the
same n_b periods; spring packings). The worst mode is explained with numbers: the breaking
pair's largest overlap change along the straight line at δ_c^a, the opening the second-order
path adds, and when. The CSV has one row per mode and the jamcli_version of its perturb store;
rows of cells without a store here are kept (tables.write_table).
"""

import click
import numpy as np
from tables import VERSION_COLUMN, write_table

from jamcli.physics.api import (
    build_pairs,
    second_order_delta_c,
    second_order_projection,
    second_order_weights,
)
from jamcli.store.io import open_store


def _modes_of(gp, meta):
    """The modes store a perturb store was made from (its first input)."""
    path = meta["inputs"][0]["path"]
    return open_store(path, "modes")


def explain(pos, L, diam, V, w, k, pair, d_ca, d_c, n_b):
    """Numbers for one mode: the event pair's overlap h⁰ (breaking; a gap −h⁰ if the pair forms
    a new contact), the straight-line approach at δ_c^a (max over t of the pair's distance
    change, which equals |h⁰| only at δ_c), and the second-order move δ² n̂·w_ij towards the
    event (opening a breaking pair, closing a forming one) at the time it peaks."""
    i, j = pair
    cand = build_pairs(pos, L, diam, 0.5)  # a forming pair is within ~δ of contact
    cand = cand[((cand[:, 0] == i) & (cand[:, 1] == j)) | ((cand[:, 0] == j) & (cand[:, 1] == i))]
    p = cand[:1]
    r0 = pos[p[0, 1]] - pos[p[0, 0]] + p[0, 2:4] * L
    s = 0.5 * (diam[i] + diam[j])
    n = r0 / np.hypot(*r0)
    e = V[k, p[0, 1]] - V[k, p[0, 0]]
    h0 = s - np.hypot(*r0)
    T = 2 * np.pi / w[k]
    t = np.linspace(0, n_b * T, int(64 * n_b * max(1, w.max() / w[k])) + 1)
    C, _ = second_order_projection(pos, L, diam, V, k, p)
    rw = (C @ second_order_weights(w, w[k], t))[0] / np.hypot(*r0)  # n̂ · w_ij(t) [1/σ]
    lin = d_ca * abs(n @ e)
    towards = d_ca**2 * rw * (1.0 if h0 > 0 else -1.0)
    it = int(np.argmax(lin * np.abs(np.cos(w[k] * t)) + towards))
    return dict(
        overlap=h0,
        straight_at_dca=lin,
        second_order_max=float(towards[it]),
        t_peak=float(t[it] / T),
        shortfall=abs(h0) - lin,
    )


@click.command(help=__doc__.split("\n\n")[0])
@click.argument("stores", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--csv", "csv_path", type=click.Path(), help="One row per mode here.")
@click.option("--second-order", is_flag=True, help="Also compare with δ_c^(2) (spring).")
@click.option("--png", type=click.Path(), help="|δ_c^a/δ_c − 1| against δ_c, per (N, Δφ).")
def main(stores, csv_path, second_order, png):
    rows = []
    for path in stores:
        gp, meta = open_store(path, "perturb")
        if "delta_ca" not in gp.array_keys():
            raise click.ClickException(f"{path}: not a bisection run (perturb.bisect: true)")
        gm, mm = _modes_of(gp, meta)
        pk = meta["config"]["pack"]
        N, dphi = int(pk["N"]), float(pk["dphi"])
        n_b = float(meta["config"]["perturb"]["bisect_oscillations"])
        rtol = float(meta["config"]["perturb"]["bisect_rtol"])
        modes = gp["mode"][...]
        for a, m in enumerate(gp["packing"][...]):
            pos, L, diam = gm["positions"][m], float(gm["box"][m]), gm["diameters"][m]
            pres = gm["present"][m]
            V, w = gm["vectors"][m][pres], gm["omega"][m][pres]
            allk = gm["mode"][...][pres]
            dc, dca = gp["delta_c"][a], gp["delta_ca"][a]
            for c, k in enumerate(modes):
                if not np.isfinite(dca[c]) or not np.isfinite(dc[c]):
                    continue
                r = dict(
                    N=N,
                    dphi=dphi,
                    packing=int(m),
                    mode=int(k),
                    n_b=n_b,
                    rtol=rtol,
                    delta_c=float(dc[c]),
                    delta_ca=float(dca[c]),
                    miss=float(dca[c] / dc[c] - 1),
                    **{VERSION_COLUMN: str(meta.get("version"))},
                )
                if second_order:
                    kk = int(np.searchsorted(allk, k))
                    s2 = second_order_delta_c(pos, L, diam, V, w, kk, n_b=n_b)
                    r.update(
                        delta_c2=s2["delta_c2"],
                        miss2=float(dca[c] / s2["delta_c2"] - 1),
                        t_event=s2["t_event"],
                        pair=s2["pair"],
                        kk=kk,
                    )
                rows.append(r)
        sel = [r for r in rows if r["N"] == N and r["dphi"] == dphi]
        _summary(sel, N, dphi, n_b, rtol, second_order)
        if second_order and sel:
            worst = max(sel, key=lambda r: abs(r["miss"]))
            m = worst["packing"]
            pos, L, diam = gm["positions"][m], float(gm["box"][m]), gm["diameters"][m]
            pres = gm["present"][m]
            x = explain(
                pos,
                L,
                diam,
                gm["vectors"][m][pres],
                gm["omega"][m][pres],
                worst["kk"],
                worst["pair"],
                worst["delta_ca"],
                worst["delta_c"],
                n_b,
            )
            w_ = worst
            click.echo(
                f"  worst mode {w_['mode']} (packing {m}): δ_c = {w_['delta_c']:.5e} σ, "
                f"δ_c^a = {w_['delta_ca']:.5e} σ (miss {w_['miss']:+.2e}), δ_c^(2) = "
                f"{w_['delta_c2']:.5e} σ (miss {w_['miss2']:+.2e}); pair {w_['pair']}: "
                + (
                    f"overlap {x['overlap']:.4e} σ"
                    if x["overlap"] > 0
                    else f"gap {-x['overlap']:.4e} σ (a new contact)"
                )
                + f"; at δ_c^a the straight line closes it by "
                f"{x['straight_at_dca']:.4e} σ (short by {x['shortfall']:.3e} σ); the "
                f"second-order path adds {x['second_order_max']:+.3e} σ at t = "
                f"{x['t_peak']:.2f} periods"
            )
    if png and rows:
        _figure(rows, second_order, png)
    if csv_path and rows:
        cols = [
            c
            for c in (
                "N",
                "dphi",
                "packing",
                "mode",
                "n_b",
                "rtol",
                "delta_c",
                "delta_ca",
                "miss",
                "delta_c2",
                "miss2",
                "t_event",
                VERSION_COLUMN,
            )
            if c in rows[0]
        ]
        write_table(
            csv_path,
            cols,
            [{c: (f"{r[c]:.6e}" if isinstance(r[c], float) else r[c]) for c in cols} for r in rows],
            key=("N", "dphi", "packing", "mode"),
        )


def _figure(rows, second_order, png):
    from jamcli.figures import arrays as plots

    fig = plots._figure(10.0 if second_order else 5.4, 4.2)
    axes = np.atleast_1d(fig.subplots(1, 2 if second_order else 1, sharey=True))
    groups = sorted({(r["N"], r["dphi"]) for r in rows})
    marks = "os^Dvx+<>"
    for gi, (N, dp) in enumerate(groups):
        sel = [r for r in rows if (r["N"], r["dphi"]) == (N, dp)]
        x = np.array([r["delta_c"] for r in sel])
        for ax, key in zip(axes, ("miss", "miss2")):
            y = np.abs([r[key] for r in sel])
            ax.loglog(
                x,
                np.maximum(y, 1e-8),
                marks[gi % len(marks)],
                ms=3,
                mfc="none",
                label=f"N = {N}, Δφ = {dp:.0e}",
            )
    for ax, t in zip(
        axes,
        (
            r"straight line: $|\delta_c^a/\delta_c - 1|$",
            r"second order: $|\delta_c^a/\delta_c^{(2)} - 1|$",
        ),
    ):
        ax.axhline(1e-3, color="k", lw=1, ls="--")
        ax.set_xlabel(r"$\delta_c$ [$\sigma$]")
        ax.set_title(t, fontsize=9)
    axes[0].set_ylabel("relative miss (floored at 1e-8)")
    axes[0].legend(fontsize=6, ncol=2)
    plots.save(fig, png)
    click.echo(f"figure → {png}")


def _summary(rows, N, dphi, n_b, rtol, second_order):
    if not rows:
        return
    dc = np.array([r["delta_c"] for r in rows])
    miss = np.abs([r["miss"] for r in rows])
    click.echo(
        f"N = {N}, Δφ = {dphi:g}: {len(rows)} modes, n_b = {n_b:g}, rtol {rtol:g}; "
        f"δ_c from {dc.min():.2e} to {dc.max():.2e} σ"
    )
    click.echo(
        f"  |δ_c^a/δ_c − 1|: median {np.median(miss):.1e}, max {miss.max():.1e}, "
        f"{int((miss > 1e-3).sum())} of {len(rows)} modes above 1e-3"
    )
    if second_order:
        m2 = np.abs([r["miss2"] for r in rows])
        click.echo(
            f"  |δ_c^a/δ_c^(2) − 1|: median {np.median(m2):.1e}, max {m2.max():.1e}, "
            f"{int((m2 > 1e-3).sum())} above 1e-3"
        )
    x = dc * N / dphi
    edges = np.unique(np.quantile(x, [0, 0.25, 0.5, 0.75, 0.9, 1.0]))
    for lo, hi in zip(edges[:-1], edges[1:]):
        s = (x >= lo) & (x <= hi)
        extra = ""
        if second_order:
            extra = f", vs δ_c^(2) median {np.median(m2[s]):.1e} max {m2[s].max():.1e}"
        click.echo(
            f"    δ_c N/Δφ in [{lo:.3g}, {hi:.3g}] (δ_c ≤ {dc[s].max():.2e} σ): "
            f"{int(s.sum())} modes, median {np.median(miss[s]):.1e}, max "
            f"{miss[s].max():.1e}{extra}"
        )


if __name__ == "__main__":
    main()
