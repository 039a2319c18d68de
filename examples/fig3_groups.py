"""One row per (potential, N, Δφ) group of `deltac` stores: the table behind Fig. 3.

Usage: python fig3_groups.py DELTAC.zarr … [--csv docs/data/fig3_groups.csv]

Shards of one group (same N, Δφ, potential; disjoint seeds) are pooled. Columns:
potential, N, dphi, packings (packings asked for, seeds seed … seed+packings−1, failed ones
included: rerunning `jamcli pack` with that seed and packings gives the group), seed (the first
seed), modes (present modes with a finite δ_c), mean_delta_c, se_delta_c [σ] (mean over all
modes, standard error over packings), E_star, se_E_star [ε] (E* = ⟨ω_k² δ_c²⟩, total energy with
Σ_i |e_i|² = 1, as the `deltac` stage), tail_slope (slope of log P(δ_c) over its upper half,
24 log bins, as the `deltac` stage), form_first (modes where a new contact forms before any
existing one breaks), jamcli_version (the version that made the group's stores).

With --csv, rows of groups without stores here are kept from the existing table with their own
jamcli_version (tables.write_table): a table can be brought to the current version group by
group.
"""

import csv
import sys

import click
import numpy as np
from tables import VERSION_COLUMN, write_table

from jamcli.errors import UsageError
from jamcli.physics.api import ensemble_mean, tail_slope
from jamcli.store.io import check_disjoint_seeds, open_store, seeds_of

COLUMNS = (
    "potential",
    "N",
    "dphi",
    "packings",
    "seed",
    "modes",
    "mean_delta_c",
    "se_delta_c",
    "E_star",
    "se_E_star",
    "tail_slope",
    "form_first",
    VERSION_COLUMN,
)


def _pad(arrays, fill):
    """Stack (M_i, K_i) arrays along packings, padding the mode axis with ``fill``."""
    K = max(a.shape[1] for a in arrays)
    return np.concatenate(
        [np.pad(a, ((0, 0), (0, K - a.shape[1])), constant_values=fill) for a in arrays]
    )


def load_groups(paths):
    """{(potential, N, Δφ): group} from deltac stores; a group holds (M, K) arrays ``delta_c``
    [σ], ``w2d2`` (ω_k² δ_c² [ε]), ``event``, (M,) ``seeds``, ``ok``, ``nprime`` (backbone
    size N′ = (modes + 2)/2 of each packing), ``asked`` (packings asked for) and ``paths``."""
    raw = {}
    for p in paths:
        g, meta = open_store(p, "deltac")
        pk = meta["config"]["pack"]
        key = (pk["potential"], int(pk["N"]), float(pk["dphi"]))
        r = raw.setdefault(
            key,
            {
                k: []
                for k in (
                    "delta_c",
                    "w2d2",
                    "event",
                    "present",
                    "seeds",
                    "ok",
                    "paths",
                    "asked",
                    "versions",
                )
            },
        )
        r["delta_c"].append(np.atleast_2d(g["delta_c"][...]))
        r["w2d2"].append(np.atleast_2d(2.0 * g["energy_c"][...]))
        r["event"].append(np.atleast_2d(g["event"][...]))
        r["present"].append(np.atleast_2d(g["present"][...]))
        r["seeds"].append(seeds_of(g, meta))
        r["ok"].append(g["ok"][...])
        r["paths"].append(str(p))
        r["asked"].append(int(pk["packings"]))
        r["versions"].append(str(meta.get("version")))
    groups = {}
    for key, r in sorted(raw.items()):
        check_disjoint_seeds(r["paths"], r["seeds"], f"stores of group {key}")
        present = _pad(r["present"], False)
        groups[key] = {
            "delta_c": _pad(r["delta_c"], np.nan),
            "w2d2": _pad(r["w2d2"], np.nan),
            "event": _pad(r["event"], -1),
            "present": present,
            "seeds": np.concatenate(r["seeds"]),
            "ok": np.concatenate(r["ok"]),
            "nprime": (present.sum(axis=1) + 2) / 2.0,
            "asked": sum(r["asked"]),
            "paths": r["paths"],
            "versions": sorted(set(r["versions"])),
        }
    return groups


def group_row(key, grp):
    """The CSV row (dict over COLUMNS) of one group."""
    d = grp["delta_c"]
    fin = np.isfinite(d)
    md = ensemble_mean(np.where(fin, d, np.nan))
    me = ensemble_mean(np.where(fin, grp["w2d2"], np.nan))
    t = tail_slope(d[fin & (d > 0)], bins=24)
    seeds = np.sort(grp["seeds"])
    if seeds.size != grp["asked"] or np.any(np.diff(seeds) != 1):
        raise click.ClickException(
            f"group {key}: seeds {seeds.tolist()} are not one "
            "contiguous range, so no single (seed, packings) remakes it"
        )
    return {
        "potential": key[0],
        "N": key[1],
        "dphi": f"{key[2]:g}",
        "packings": int(seeds.size),
        "seed": int(seeds[0]),
        "modes": int(fin.sum()),
        "mean_delta_c": f"{md['mean']:.6e}",
        "se_delta_c": f"{md['se']:.3e}",
        "E_star": f"{me['mean']:.6e}",
        "se_E_star": f"{me['se']:.3e}",
        "tail_slope": f"{t['alpha']:.3f}",
        "form_first": int((grp["event"] == 1).sum()),
        VERSION_COLUMN: group_version(key, grp),
    }


def group_version(key, grp):
    """The one jamcli version of a group's stores (click error if its shards differ)."""
    if len(grp["versions"]) != 1:
        raise click.ClickException(
            f"group {key}: stores made by jamcli {' and '.join(grp['versions'])}; "
            "remake them with one version"
        )
    return grp["versions"][0]


@click.command(help=__doc__.split("\n\n")[0])
@click.argument("stores", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--csv", "csv_path", type=click.Path(), help="Write the table here (else stdout).")
def main(stores, csv_path):
    try:
        groups = load_groups(stores)
    except UsageError as exc:
        raise click.ClickException(str(exc)) from None
    rows = [group_row(k, g) for k, g in groups.items()]
    for k, g in groups.items():
        bad = int((~g["ok"]).sum())
        if bad:
            click.echo(
                f"{k}: {bad} of {g['ok'].size} packings not MS (skipped, still counted "
                "in `packings`)",
                err=True,
            )
    if csv_path:
        write_table(csv_path, COLUMNS, rows, key=("potential", "N", "dphi"))
        return
    w = csv.DictWriter(sys.stdout, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)


if __name__ == "__main__":
    main()
