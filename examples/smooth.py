"""Below δ_c: how far A_k^k departs from 1 through each potential's smooth nonlinearity.

Usage: python smooth.py PERTURB.zarr … [--csv F.csv]

Each store is a `perturb` run with a ratio grid δ/δ_c < 1 (no contact changes). Prints one row
per (potential, Δφ, δ/δ_c, n): modes run, max and median |A_k^k − 1| over the modes whose run
kept the contact network, and how many changed it anyway (the onset on the real path lies a
little below δ_c: see onset.py) or were flagged.
"""

import csv

import click
import numpy as np

from jamcli.store.io import open_store


@click.command(help=__doc__.split("\n\n")[0])
@click.argument("stores", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--csv", "csv_path", type=click.Path())
def main(stores, csv_path):
    rows = []
    for path in stores:
        g, meta = open_store(path, "perturb")
        cfg = meta["config"]
        if meta["metrics"].get("delta_kind") != "ratio":
            raise click.ClickException(f"{path}: needs a ratio grid (perturb.delta: {{ratio: …}})")
        ratios = g["delta"][...]
        A, ch, fl = g["A"][...], g["changed"][...], g["flag"][...]
        pres = g["present"][...]
        for d, r in enumerate(ratios):
            have = pres & np.isfinite(A[..., d])
            keep = have & ~ch[..., d] & ~fl[..., d]
            dev = np.abs(A[..., d][keep] - 1.0)
            rows.append(
                dict(
                    potential=cfg["pack"]["potential"],
                    N=cfg["pack"]["N"],
                    dphi=cfg["pack"]["dphi"],
                    ratio=float(r),
                    n=cfg["perturb"]["oscillations"],
                    modes=int(have.sum()),
                    max_dev=float(dev.max()) if dev.size else float("nan"),
                    median_dev=float(np.median(dev)) if dev.size else float("nan"),
                    changed=int((have & ch[..., d]).sum()),
                    flagged=int((have & fl[..., d]).sum()),
                )
            )
    click.echo(
        f"{'potential':>9} {'N':>5} {'Δφ':>7} {'δ/δ_c':>6} {'n':>5} {'modes':>6} "
        f"{'max|A−1|':>9} {'median':>9} {'changed':>8} {'flagged':>8}"
    )
    for r in rows:
        click.echo(
            f"{r['potential']:>9} {r['N']:>5} {r['dphi']:>7.0e} {r['ratio']:>6g} "
            f"{r['n']:>5} {r['modes']:>6} {r['max_dev']:>9.2e} {r['median_dev']:>9.2e} "
            f"{r['changed']:>8} {r['flagged']:>8}"
        )
    if csv_path:
        with open(csv_path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
