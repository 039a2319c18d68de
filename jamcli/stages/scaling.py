"""`scaling`: ⟨δ_c⟩ and E* across several deltac stores (e.g. all N and Δφ of a study).

Stores are grouped by (N, Δφ, potential) from their provenance (shards of one ensemble pool
together); per group ⟨δ_c⟩ and E* = ⟨ω_k² δ_c²⟩ with standard errors over packings, the tail
slope α of P(δ_c); then the fits ⟨δ_c⟩ ∝ Δφ^a N^(−λ) and E* ∝ Δφ² N^(−β) (and Δφ^γ free).
"""

import time

import numpy as np

from ..errors import UsageError
from ..physics.statistics import (
    ensemble_mean,
    fit_delta_scaling,
    fit_energy_scaling,
    tail_slope,
)
from ..store import StoreWriter, input_ref, open_store


def run(paths, out, force=False):
    t0 = time.perf_counter()
    groups = {}
    refs = []
    for p in paths:
        g, meta = open_store(p, "deltac")
        pk = meta["config"]["pack"]
        key = (pk["N"], pk["dphi"], pk["potential"])
        dc = g["delta_c"][...]
        groups.setdefault(key, {"delta_c": [], "omega2d2": []})
        groups[key]["delta_c"].append(dc)
        groups[key]["omega2d2"].append(2.0 * g["energy_c"][...])  # ω_k² δ_c² = 2 energy_c
        refs.append(input_ref(p, meta))
    pots = {k[2] for k in groups}
    if len(pots) > 1:
        raise UsageError(f"stores mix potentials ({', '.join(sorted(pots))}); fit one at a time")
    keys = sorted(groups)
    rows = []
    for key in keys:
        d = np.concatenate([np.atleast_2d(a) for a in _pad(groups[key]["delta_c"])])
        e = np.concatenate([np.atleast_2d(a) for a in _pad(groups[key]["omega2d2"])])
        finite = np.isfinite(d)  # a mode whose contacts never change has δ_c = inf
        md = ensemble_mean(np.where(finite, d, np.nan))
        me = ensemble_mean(np.where(finite, e, np.nan))
        t = tail_slope(d[finite])
        rows.append((key[0], key[1], md["mean"], md["se"], me["mean"], me["se"],
                     t["alpha"], md["n_packings"]))
    R = np.array(rows, dtype=float)
    fd = fit_delta_scaling(R[:, 2], R[:, 3], R[:, 0], R[:, 1])
    fe = fit_energy_scaling(R[:, 4], R[:, 5], R[:, 0], R[:, 1])
    with StoreWriter(out, "scaling", {"scaling": {"stores": [str(p) for p in paths]}}, refs,
                     force=force) as w:
        names = ("N", "dphi", "mean_delta_c", "se_delta_c", "E_star", "se_E_star",
                 "tail_slope", "packings")
        for i, n in enumerate(names):
            w.array(n, R[:, i], ("group",))
        metrics = {"groups": len(keys), "a": fd["a"], "a_err": fd["a_err"],
                   "lambda": fd["lam"], "lambda_err": fd["lam_err"],
                   "beta": fe["beta"], "beta_err": fe["beta_err"],
                   "gamma": fe["gamma"], "gamma_err": fe["gamma_err"],
                   "chi2_red_delta": fd["chi2_red"], "chi2_red_E": fe["chi2_red"]}
        wall = time.perf_counter() - t0
        w.finish(metrics, wall)
    lines = [f"  {'N':>6} {'Δφ':>8} {'⟨δ_c⟩ [σ]':>11} {'± se':>8} {'E* [ε]':>11} {'± se':>8} "
             f"{'α':>6} {'M':>4}"]
    for r in rows:
        lines.append(f"  {r[0]:>6.0f} {r[1]:>8.1e} {r[2]:>11.3e} {r[3]:>8.1e} {r[4]:>11.3e} "
                     f"{r[5]:>8.1e} {r[6]:>6.2f} {r[7]:>4.0f}")
    lines.append(f"  fit ⟨δ_c⟩ ∝ Δφ^a N^-λ: a = {fd['a']:.3f} ± {fd['a_err']:.3f}, "
                 f"λ = {fd['lam']:.3f} ± {fd['lam_err']:.3f}   (paper: a ≈ 1, 0.5 < λ < 1)")
    lines.append(f"  fit E* ∝ Δφ² N^-β: β = {fe['beta']:.3f} ± {fe['beta_err']:.3f}; "
                 f"free Δφ exponent γ = {fe['gamma']:.3f} ± {fe['gamma_err']:.3f}   "
                 f"(paper: β ≈ 1.7)")
    return (f"scaling: {len(keys)} groups from {len(paths)} stores; wall {wall:.2f} s → {out}\n"
            + "\n".join(lines))


def _pad(arrays):
    """Pad (M_i, K_i) arrays with NaN to a common number of modes."""
    K = max(np.atleast_2d(a).shape[1] for a in arrays)
    out = []
    for a in arrays:
        a = np.atleast_2d(a)
        out.append(np.pad(a, ((0, 0), (0, K - a.shape[1])), constant_values=np.nan))
    return out
