"""Fig. 2c and its inset: ⟨A_k^k⟩ against δ − δ_c for several run lengths n, and δ* − δ_c
(where ⟨A_k^k⟩ has decayed to 0.2) against n, with the fitted slope (the paper: −1).

Usage: python delta_star.py C-N1.zarr C-N100.zarr … [--png FIG.png] [--level 0.2] [--csv F.csv]
Each store is a `perturb` store over the same modes with an offset grid (δ − δ_c [σ]). The
standard error of δ* − δ_c is a bootstrap over modes (modes resampled with replacement, 400
times); the slope is fitted in logs weighted by those errors (its error: from those errors,
not rescaled by the scatter). The CSV carries each store's jamcli_version; rows of run
lengths not given are kept (tables.write_table).
"""

import argparse

import numpy as np
from tables import VERSION_COLUMN, write_table

from jamcli.physics.api import bootstrap_delta_star_se, delta_star
from jamcli.store.io import open_store


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stores", nargs="+")
    ap.add_argument("--level", type=float, default=0.2)
    ap.add_argument("--png")
    ap.add_argument("--csv", help="write n,modes,delta_star_minus_delta_c,se here")
    a = ap.parse_args()
    rows, curves = [], []
    for path in a.stores:
        g, meta = open_store(path, "perturb")
        if meta["metrics"]["delta_kind"] != "offset":
            raise SystemExit(f"{path}: needs an offset grid (perturb.delta: {{offset: [...]}})")
        n = meta["config"]["perturb"]["oscillations"]
        off = g["delta"][...]
        A = g["A"][0]  # (K, D), packing 0
        mean_a = np.nanmean(A, axis=0)
        ds = delta_star(off, mean_a, a.level)
        have = np.isfinite(A).all(axis=1)
        se = bootstrap_delta_star_se(off, A[have], a.level)
        rows.append((n, ds, se, int(have.sum()), str(meta.get("version"))))
        curves.append((n, off, A))
        print(
            f"n = {n:>6}: ⟨A_k^k⟩ = "
            + " ".join(f"{v:.3f}" for v in mean_a)
            + f"   δ* − δ_c = {ds:.3e} ± {se:.1e} σ ({int(have.sum())} modes)"
        )
    n = np.array([r[0] for r in rows], float)
    ds = np.array([r[1] for r in rows])
    se = np.array([r[2] for r in rows])
    ok = np.isfinite(ds)
    if ok.sum() >= 2:
        w = np.where(np.isfinite(se) & (se > 0), ds / np.where(se > 0, se, 1), 1.0)
        (slope, icpt), cov = np.polyfit(np.log(n[ok]), np.log(ds[ok]), 1, w=w[ok], cov="unscaled")
        print(
            f"fit δ* − δ_c ∝ n^s: s = {slope:.3f} ± {np.sqrt(cov[0, 0]):.3f} (paper: −1), "
            f"from {ok.sum()} run lengths"
        )
    if a.csv:
        cols = ("n", "modes", "delta_star_minus_delta_c", "se", VERSION_COLUMN)
        out = [dict(zip(cols, (r[0], r[3], f"{r[1]:.6e}", f"{r[2]:.3e}", r[4]))) for r in rows]
        write_table(a.csv, cols, out, key=("n",))
    if a.png:
        from jamcli.figures import arrays as array_figures

        off = curves[0][1]
        A = np.stack([c[2] for c in curves])
        fig = array_figures.harmonicity_offset_figure(off, A, [c[0] for c in curves])
        array_figures.save(fig, a.png)
        print(f"figure → {a.png}")


if __name__ == "__main__":
    main()
