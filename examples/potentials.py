"""Spring, Hertz and repulsive LJ against N (issue 25): ⟨δ_c⟩ and the form-first fraction per
packing and per group, λ_T with scaled errors, and each potential's difference from the spring.

Usage:
  python potentials.py groups DELTAC.zarr … [--csv potentials.csv] [--packings-csv F.csv]
  python potentials.py fits potentials.csv [--csv potential_fits.csv]
  python potentials.py compare potentials_packings.csv

`groups` pools the `deltac` stores of a (potential, N, Δφ) group (shards of one packing each,
or stores of several, disjoint seeds) and writes one row per group and, with --packings-csv, one
row per packing. The packings are the independent samples: a group's ⟨δ_c⟩ is the mean of its
packings' mean δ_c (over the modes with a finite δ_c), its error the standard error over
packings, its interval ``sample_mean``'s ±1σ-level one (Student-t below 10 packings); the same
for the fraction of modes whose first event is a new contact (``event`` = 1, `form_first`).
Rows of groups without stores here are kept from the existing table (tables.write_table).

`compare` reads the per-packing table and prints, per (N, Δφ), each potential's ⟨δ_c⟩ and
form-first fraction against the spring's (``welch_test`` over packings: difference, σ, p).

`fits` reads that table and fits ⟨δ_c⟩ ∝ N^(−λ_T) per potential and Δφ over every N of the
current jamcli version and over N ≤ 960 (``power_law_fit``: weighted by the standard errors,
scaled by √χ²_red when it is above 1); each potential's λ_T is compared with the spring's at the
same Δφ and N set (``difference_test``: Welch's t, two-sided p, difference in σ; an error scaled
by the scatter has the fit's degrees of freedom, an unscaled one those of the least-sampled
point's standard error, packings − 1).
"""

import csv
import math
import sys

import click
import numpy as np
from fig3_groups import group_version, load_groups
from tables import VERSION_COLUMN, read_table, write_table

from jamcli import __version__
from jamcli.physics.api import (
    difference_test,
    power_law_fit,
    sample_mean,
    welch_test,
)

GROUP_COLUMNS = (
    "potential",
    "N",
    "dphi",
    "packings",
    "seeds",
    "modes",
    "mean_delta_c",
    "se_delta_c",
    "ci_lo",
    "ci_hi",
    "interval",
    "form_first_fraction",
    "se_form_first_fraction",
    VERSION_COLUMN,
)
PACKING_COLUMNS = (
    "potential",
    "N",
    "dphi",
    "seed",
    "modes",
    "mean_delta_c",
    "form_first",
    "form_first_fraction",
    VERSION_COLUMN,
)
FIT_COLUMNS = (
    "potential",
    "dphi",
    "Ns",
    "packings",
    "lambda_T",
    "lambda_T_err",
    "chi2_red",
    "dof",
    "scaled",
    "err_dof",
    "diff_vs_spring",
    "se_diff",
    "sigma",
    "p",
    VERSION_COLUMN,
)


def seed_ranges(seeds):
    """'0-3,5,7-9' for sorted unique seeds."""
    s = sorted(int(x) for x in seeds)
    out, i = [], 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        out.append(str(s[i]) if i == j else f"{s[i]}-{s[j]}")
        i = j + 1
    return ",".join(out)


def packing_rows(key, grp):
    """One dict per MS packing of a group: its mean δ_c [σ] and form-first fraction."""
    rows = []
    version = group_version(key, grp)
    for i in np.flatnonzero(grp["ok"]):
        d = grp["delta_c"][i]
        fin = np.isfinite(d)
        if not fin.any():
            continue
        form = int((grp["event"][i][fin] == 1).sum())
        rows.append(
            {
                "potential": key[0],
                "N": key[1],
                "dphi": f"{key[2]:g}",
                "seed": int(grp["seeds"][i]),
                "modes": int(fin.sum()),
                "mean_delta_c": f"{d[fin].mean():.6e}",
                "form_first": form,
                "form_first_fraction": f"{form / fin.sum():.6f}",
                VERSION_COLUMN: version,
            }
        )
    return rows


def group_row(key, grp, per):
    """The group's row from its packings' rows (``packing_rows``)."""
    m = sample_mean([float(r["mean_delta_c"]) for r in per])
    f = sample_mean([float(r["form_first_fraction"]) for r in per])
    return {
        "potential": key[0],
        "N": key[1],
        "dphi": f"{key[2]:g}",
        "packings": m["n"],
        "seeds": seed_ranges(r["seed"] for r in per),
        "modes": sum(r["modes"] for r in per),
        "mean_delta_c": f"{m['mean']:.6e}",
        "se_delta_c": f"{m['se']:.3e}",
        "ci_lo": f"{m['lo']:.6e}",
        "ci_hi": f"{m['hi']:.6e}",
        "interval": m["interval"],
        "form_first_fraction": f"{f['mean']:.6f}",
        "se_form_first_fraction": f"{f['se']:.6f}",
        VERSION_COLUMN: group_version(key, grp),
    }


@click.group(help=__doc__.split("\n\n")[0])
def main():
    pass


@main.command()
@click.argument("stores", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--csv", "csv_path", type=click.Path(), help="one row per group (else stdout)")
@click.option("--packings-csv", type=click.Path(), help="one row per packing")
def groups(stores, csv_path, packings_csv):
    """Rows per group (and per packing) from DELTAC stores."""
    rows, prow = [], []
    for key, grp in load_groups(stores).items():
        per = packing_rows(key, grp)
        prow += per
        if len(per) < 2:
            click.echo(
                f"{key}: {len(per)} MS packing(s), no standard error: in the per-packing table "
                "only",
                err=True,
            )
            continue
        rows.append(group_row(key, grp, per))
    if csv_path:
        write_table(csv_path, GROUP_COLUMNS, rows, key=("potential", "N", "dphi"))
    else:
        w = csv.DictWriter(sys.stdout, GROUP_COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    if packings_csv:
        write_table(packings_csv, PACKING_COLUMNS, prow, key=("potential", "N", "dphi", "seed"))


def fit_rows(table_rows, version=__version__):
    """λ_T fits (dicts over FIT_COLUMNS) from potentials.csv rows of ``version``."""
    rows = [
        dict(r, dphi=f"{float(r['dphi']):g}") for r in table_rows if r[VERSION_COLUMN] == version
    ]
    out = []
    fits = {}
    for nmax in (math.inf, 960):
        for pot in sorted({r["potential"] for r in rows}):
            for dphi in sorted({float(r["dphi"]) for r in rows}, reverse=True):
                sel = [
                    r
                    for r in rows
                    if r["potential"] == pot and float(r["dphi"]) == dphi and int(r["N"]) <= nmax
                ]
                if len({int(r["N"]) for r in sel}) < 3:
                    continue
                sel.sort(key=lambda r: int(r["N"]))
                f = power_law_fit(
                    [int(r["N"]) for r in sel],
                    [float(r["mean_delta_c"]) for r in sel],
                    [float(r["se_delta_c"]) for r in sel],
                )
                Ns = "-".join(r["N"] for r in sel)
                if (pot, dphi, Ns) in fits:
                    continue  # every N is ≤ 960: the same fit
                # degrees of freedom of λ_T's error: the fit's when it is scaled by the scatter
                # about the power law, else those of the least-sampled point's standard error
                f["err_dof"] = f["dof"] if f["scaled"] else min(int(r["packings"]) for r in sel) - 1
                fits[(pot, dphi, Ns)] = f
                out.append(
                    {
                        "potential": pot,
                        "dphi": f"{dphi:g}",
                        "Ns": Ns,
                        "packings": "-".join(r["packings"] for r in sel),
                        "lambda_T": f"{-f['p']:.4f}",
                        "lambda_T_err": f"{f['p_err']:.4f}",
                        "chi2_red": f"{f['chi2_red']:.3f}",
                        "dof": f["dof"],
                        "scaled": int(f["scaled"]),
                        "err_dof": f["err_dof"],
                        VERSION_COLUMN: version,
                    }
                )
    for r in out:
        s = fits.get(("spring", float(r["dphi"]), r["Ns"]))
        if r["potential"] == "spring" or s is None:
            r.update(diff_vs_spring="", se_diff="", sigma="", p="")
            continue
        f = fits[(r["potential"], float(r["dphi"]), r["Ns"])]
        d = difference_test(-f["p"], f["p_err"], f["err_dof"], -s["p"], s["p_err"], s["err_dof"])
        r.update(
            diff_vs_spring=f"{d['diff']:.4f}",
            se_diff=f"{d['se']:.4f}",
            sigma=f"{d['sigma']:.2f}",
            p=f"{d['p']:.3g}",
        )
    return out


@main.command()
@click.argument("table", type=click.Path(exists=True, dir_okay=False))
@click.option("--csv", "csv_path", type=click.Path(), help="write the fits here (else stdout)")
@click.option(
    "--version",
    "version",
    default=__version__,
    show_default=True,
    help="fit the rows of this version (a table without the column: all its rows, e.g. the "
    "0.1.0 table of `git show 11cee9f:docs/data/potentials.csv`)",
)
def fits(table, csv_path, version):
    """λ_T per potential and Δφ from a potentials.csv table (rows of one jamcli version)."""
    cols, rows = read_table(table)
    if VERSION_COLUMN not in cols:
        rows = [dict(r, **{VERSION_COLUMN: version}) for r in rows]
    out = fit_rows(rows, version)
    if not out:
        raise click.ClickException(f"{table}: no potential with 3 N of jamcli {version}")
    if csv_path:
        write_table(csv_path, FIT_COLUMNS, out)
    else:
        w = csv.DictWriter(sys.stdout, FIT_COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(out)


@main.command()
@click.argument("table", type=click.Path(exists=True, dir_okay=False))
def compare(table):
    """Each potential against the spring per (N, Δφ), from a potentials_packings.csv table
    (rows of this jamcli version): Welch's t over packings."""
    _, rows = read_table(table)
    rows = [r for r in rows if r[VERSION_COLUMN] == __version__]
    groups = {}
    for r in rows:
        groups.setdefault((r["potential"], int(r["N"]), float(r["dphi"])), []).append(r)
    click.echo(
        f"{'potential':>9} {'N':>5} {'Δφ':>6} {'M':>3} {'M_s':>3} {'quantity':>10} "
        f"{'mean':>10} {'spring':>10} {'diff':>10} {'σ':>5} {'p':>7}"
    )
    for (pot, n, d), g in sorted(groups.items()):
        s = groups.get(("spring", n, d))
        if pot == "spring" or not s or len(g) < 2 or len(s) < 2:
            continue
        for q in ("mean_delta_c", "form_first_fraction"):
            x = [float(r[q]) for r in g]
            y = [float(r[q]) for r in s]
            w = welch_test(x, y)
            click.echo(
                f"{pot:>9} {n:>5} {d:>6g} {len(x):>3} {len(y):>3} {q[:10]:>10} "
                f"{np.mean(x):>10.3e} {np.mean(y):>10.3e} {w['diff']:>+10.3e} "
                f"{w['sigma']:>5.2f} {w['p']:>7.3g}"
            )


if __name__ == "__main__":
    main()
