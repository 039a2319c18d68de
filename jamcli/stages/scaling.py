"""`scaling`: ⟨δ_c⟩ and E* across several deltac stores (e.g. all N and Δφ of a study).

Stores are grouped by (N, Δφ, potential) from their provenance (shards of one ensemble pool
together; a packing, identified by its seed, given twice in a group is refused: it would be
counted twice); per group ⟨δ_c⟩ and E* = ⟨ω_k² δ_c²⟩ with standard errors over packings, the
tail slope α of P(δ_c) (the deltac stage's estimate on its ``deltac.bins``: one store gives the
α of its own summary); then the fits ⟨δ_c⟩ ∝ Δφ^a N^(−λ) and E* ∝ Δφ² N^(−β) (and Δφ^γ
free). A deltac store made from a part of the spectrum (``all_modes`` false) is refused: its
means are not the all-mode ⟨δ_c⟩ and E*. An exponent whose variable takes one value over the
groups is not fitted and says so (stored as null with the reason); one group alone fits
nothing and is refused (exit 2).
"""

import math

import numpy as np

from ..config import SCHEMA
from ..errors import UsageError
from ..physics.analysis.statistics import (
    ensemble_mean,
    fit_delta_scaling,
    fit_energy_scaling,
    tail_slope,
)
from ..store.io import check_disjoint_seeds, check_output, seeds_of
from .runner import Stage

#: deltac.bins of a store whose provenance lacks it (the default)
BINS = SCHEMA["deltac"]["bins"].default
#: exponent → (fit: "d" ⟨δ_c⟩ or "e" E*, value key, error key, what the groups must vary in)
EXPONENTS = (
    ("a", "d", "a", "a_err", "dphi"),
    ("lambda", "d", "lam", "lam_err", "N"),
    ("beta", "e", "beta", "beta_err", "N"),
    ("gamma", "e", "gamma", "gamma_err", "both"),
)


def _finite(x):
    return x is not None and math.isfinite(x)


def _read_groups(stage, paths):
    """{(N, Δφ, potential): {delta_c: [...], omega2d2: [...], seeds: [...], paths: [...]}};
    each store is opened as an input of ``stage``."""
    groups = {}
    for p in paths:
        g, meta = stage.open(p, "deltac")
        missing = meta["metrics"].get("modes_missing", 0)
        if missing:
            raise UsageError(
                f"{p}: its modes store holds a part of the spectrum ({missing} modes of its "
                "MS packings not computed), so its ⟨δ_c⟩ and E* are not means over all "
                "modes; rerun modes with modes.select: all"
            )
        pk = meta["config"]["pack"]
        key = (pk["N"], pk["dphi"], pk["potential"])
        grp = groups.setdefault(
            key, {"delta_c": [], "omega2d2": [], "seeds": [], "paths": [], "bins": set()}
        )
        grp["bins"].add(meta["config"].get("deltac", {}).get("bins", BINS))
        grp["delta_c"].append(g["delta_c"][...])
        grp["omega2d2"].append(2.0 * g["energy_c"][...])  # ω_k² δ_c² = 2 energy_c
        grp["seeds"].append(seeds_of(g, meta))
        grp["paths"].append(p)
    for (n, dphi, pot), grp in groups.items():
        what = f"stores of group N = {n}, Δφ = {dphi:g} ({pot})"
        check_disjoint_seeds(grp["paths"], grp["seeds"], what)
        if len(grp["bins"]) > 1:
            raise UsageError(
                f"{what} were made with different deltac.bins ("
                f"{', '.join(map(str, sorted(grp['bins'])))}): their pooled tail "
                "slope α needs one binning; rerun deltac with one value"
            )
    return groups


def _why_not(var, R):
    """Why an exponent needing variation in ``var`` (N, dphi or both) cannot be fitted."""
    Ns = ", ".join(sorted({f"{v:g}" for v in R[:, 0]}, key=float))
    dphis = ", ".join(sorted({f"{v:g}" for v in R[:, 1]}, key=float))
    if var == "N":
        return f"not fitted: needs ≥ 2 values of N, the groups all have N = {Ns}"
    if var == "dphi":
        return f"not fitted: needs ≥ 2 values of Δφ, the groups all have Δφ = {dphis}"
    return f"not fitted: needs ≥ 3 groups spanning ≥ 2 values of both N ({Ns}) and Δφ ({dphis})"


def _exponents(fd, fe, R):
    """{name: (value, error or None) or None (not fitted)}, {name: the reason}."""
    fits = {"d": fd, "e": fe}
    out, notes = {}, {}
    for name, which, vk, ek, var in EXPONENTS:
        val, err = fits[which][vk], fits[which][ek]
        if not _finite(val):
            out[name], notes[name] = None, _why_not(var, R)
            continue
        if not _finite(err):
            notes[name] = "exact through its points: no error estimate"
            err = None
        out[name] = (val, err)
    return out, notes


def _fmt(name, sym, exps, notes):
    v = exps[name]
    if v is None:
        return f"{sym} {notes[name]}"
    val, err = v
    return (
        f"{sym} = {val:.3f} ± {err:.3f}"
        if err is not None
        else f"{sym} = {val:.3f} ({notes[name]})"
    )


def _group_row(grp, key):
    """(N, Δφ, ⟨δ_c⟩, se, E*, se, α, packings) of one group."""
    d = np.concatenate([np.atleast_2d(a) for a in _pad(grp["delta_c"])])
    e = np.concatenate([np.atleast_2d(a) for a in _pad(grp["omega2d2"])])
    finite = np.isfinite(d)  # a mode whose contacts never change has δ_c = inf
    md = ensemble_mean(np.where(finite, d, np.nan))
    me = ensemble_mean(np.where(finite, e, np.nan))
    (bins,) = grp["bins"]
    t = tail_slope(d[finite], bins=bins)  # deltac's own estimate, on deltac's bins
    return (
        key[0],
        key[1],
        md["mean"],
        md["se"],
        me["mean"],
        me["se"],
        t["alpha"],
        md["n_packings"],
    )


class Scaling(Stage):
    """No tasks and no config section: fits across deltac stores. Error: the exponents'
    standard errors and the reduced χ² of the fits."""

    name = "scaling"

    def config(self):
        return {"scaling": {"stores": [str(p) for p in self.paths]}}

    def prepare(self, paths):
        self.paths = paths
        check_output(self.out, paths, self.force)  # before any work: a refusal costs nothing
        groups = _read_groups(self, paths)
        pots = {k[2] for k in groups}
        if len(pots) > 1:
            raise UsageError(
                f"stores mix potentials ({', '.join(sorted(pots))}); fit one at a time"
            )
        keys = sorted(groups)
        if len(keys) < 2:
            n, dphi, pot = keys[0]
            raise UsageError(
                f"scaling fits exponents across ≥ 2 groups (N, Δφ); all "
                f"{len(paths)} store(s) are N = {n}, Δφ = {dphi:g} ({pot}): add "
                "stores at other N or Δφ (one group's ⟨δ_c⟩ and E* are in its "
                "deltac summary, `jamcli info`)"
            )
        self.rows = [_group_row(groups[key], key) for key in keys]
        R = np.array(self.rows, dtype=float)
        try:
            self.fd = fit_delta_scaling(R[:, 2], R[:, 3], R[:, 0], R[:, 1])
        except ValueError:  # fewer groups than parameters: a and λ cannot be told apart
            raise UsageError(
                f"{len(keys)} groups that differ in both N and Δφ cannot "
                "separate a from λ in ⟨δ_c⟩ ∝ Δφ^a N^-λ: add a group at another "
                "N or Δφ"
            ) from None
        self.fe = fit_energy_scaling(R[:, 4], R[:, 5], R[:, 0], R[:, 1])
        self.exps, self.notes = _exponents(self.fd, self.fe, R)
        self.R = R
        return None

    def reduce(self, w, results):
        fd, fe = self.fd, self.fe
        names = (
            "N",
            "dphi",
            "mean_delta_c",
            "se_delta_c",
            "E_star",
            "se_E_star",
            "tail_slope",
            "packings",
        )
        for i, n in enumerate(names):
            w.array(n, self.R[:, i], ("group",))
        metrics = {"groups": len(self.rows), "not_fitted": self.notes}
        for name, v in self.exps.items():
            metrics[name] = None if v is None else v[0]
            metrics[name + "_err"] = None if v is None else v[1]
        metrics["chi2_red_delta"] = fd["chi2_red"] if _finite(fd["chi2_red"]) else None
        metrics["chi2_red_E"] = fe["chi2_red"] if _finite(fe.get("chi2_red")) else None
        return metrics

    def summary(self, m, wall):
        exps, notes = self.exps, self.notes
        lines = [
            f"  {'N':>6} {'Δφ':>8} {'⟨δ_c⟩ [σ]':>11} {'± se':>8} {'E* [ε]':>11} "
            f"{'± se':>8} {'α':>6} {'M':>4}"
        ]
        for r in self.rows:
            alpha = f"{r[6]:>6.2f}" if math.isfinite(r[6]) else f"{'—':>6}"
            lines.append(
                f"  {r[0]:>6.0f} {r[1]:>8.1e} {r[2]:>11.3e} {r[3]:>8.1e} "
                f"{r[4]:>11.3e} {r[5]:>8.1e} {alpha} {r[7]:>4.0f}"
            )
        lines.append(
            f"  fit ⟨δ_c⟩ ∝ Δφ^a N^-λ: {_fmt('a', 'a', exps, notes)}, "
            f"{_fmt('lambda', 'λ', exps, notes)}   (paper: a ≈ 1, 0.5 < λ < 1)"
        )
        lines.append(
            f"  fit E* ∝ Δφ² N^-β: {_fmt('beta', 'β', exps, notes)}; free Δφ "
            f"exponent {_fmt('gamma', 'γ', exps, notes)}   (paper: β ≈ 1.7)"
        )
        return (
            f"scaling: {m['groups']} groups from {len(self.paths)} stores; wall "
            f"{wall:.2f} s → {self.out}\n" + "\n".join(lines)
        )


def run(cfg, paths, out, force=False, quiet=False):
    """Fit the scaling laws across the deltac stores ``paths`` (no config, no tasks: ``cfg``
    and ``quiet`` are accepted like every stage's); return the summary text."""
    return Scaling(None, out, force).run(paths)


def _pad(arrays):
    """Pad (M_i, K_i) arrays with NaN to a common number of modes."""
    K = max(np.atleast_2d(a).shape[1] for a in arrays)
    out = []
    for a in arrays:
        a = np.atleast_2d(a)
        out.append(np.pad(a, ((0, 0), (0, K - a.shape[1])), constant_values=np.nan))
    return out
