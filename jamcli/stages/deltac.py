"""`deltac` stage: analytic amplitudes δ_c(k) at which the contact network first changes.

For each packing and stored mode k: the smallest |δ| along ±ê_k at which an existing contact
breaks (paper Eq. 3, in a cancellation-free form) and, going past the paper, at which a new
contact forms; δ_c is the smaller. Ensemble statistics (⟨δ_c⟩, E* = ⟨ω_k² δ_c²⟩, P(δ_c) on log
bins and its tail slope) are stored and printed. Each event is verified in plain float64: the
pair's gap at R⁰ ± δ_c ê_k divided by the distance it moved bounds the relative error of δ_c.
Only the present modes of MS packings are computed (``present`` (M, K), carried over from the
modes store; see ``stages.modes``): elsewhere δ_c and energy_c are NaN, event −1, and they
enter no statistic. δ_c = inf is a present mode whose contacts never change. From a modes
store that holds a part of the spectrum (a list, the lowest K, a window) the means are over
the computed modes only: the metrics say so (``all_modes`` false, ``modes_missing``), the
summary line too, and ``scaling`` refuses such a store (no all-mode estimate is made).

With ``deltac.second_order`` (one-sided springs, all modes stored) also δ_c^(2) (``delta_c2``):
the smallest δ at which a pair touches or opens within n_b = 2 periods on the path
R⁰ + δ ê_k cos ω_k t + δ² w(t) that the mode's own force curvature drives
(``breaking.second_order_delta_c``); δ_c^a of a bisection lies far closer to it than to δ_c
when δ_c²/Δφ is not small (docs/reproduction.md).
"""

import time

import numpy as np

from ..errors import UsageError
from ..physics.analysis.statistics import ensemble_summary, log_histogram
from ..physics.api import (
    SPRING,
    ContactEvent,
    critical_amplitudes,
    potential_id,
    root_residual,
    second_order_delta_c,
    tail_slope,
)
from .common import codes_attr, packing_geometry, vector_slices, worst
from .runner import Stage, Task

FIELDS = ("delta_break", "delta_form", "delta_c", "energy_c")


def one_packing(pos, L, diam, vectors, omega, rattler, form, second_order=False):
    """δ_c of every given mode of one packing (vectors (K, N, 2), omega (K,)); with
    ``second_order`` (the K vectors must be all the packing's modes) also δ_c^(2) (K,) [σ]."""
    t0 = time.perf_counter()
    res = critical_amplitudes(
        pos, L, diam, vectors, omega=omega, rattler=rattler, max_reach=None if form else 0.0
    )
    out = {k: res[k] for k in FIELDS + ("event", "pair", "sign")}
    out["root_residual"] = root_residual(pos, L, diam, vectors, res)
    if second_order:
        out["delta_c2"] = np.array(
            [
                second_order_delta_c(pos, L, diam, vectors, omega, k)["delta_c2"]
                if np.isfinite(res["delta_c"][k])
                else np.inf
                for k in range(len(omega))
            ]
        )
    out["wall"] = time.perf_counter() - t0
    return out


class Deltac(Stage):
    """Tasks: the present modes of one MS packing each (its vectors read by the worker from
    the modes store: the driver holds no packing's vectors). Error: the root residual."""

    name = "deltac"
    fixed = ("workers", "bins")

    task_function = "one_packing"

    def prepare(self, modes_path):
        g, meta = self.open(modes_path, "modes")
        self.g = g
        self.pk = meta["config"]["pack"]
        self.ok = g["ok"][...]
        self.present = present = g["present"][...] & self.ok[:, None]
        # every mode of every MS packing present? else the means are over a part of the
        # spectrum (a selection), not the all-mode ⟨δ_c⟩ and E* of the paper
        self.missing = int((g["n_modes"][...][self.ok] - present.sum(1)[self.ok]).sum())
        if self.c.second_order:
            self._check_second_order(g, modes_path)
        vectors = vector_slices(modes_path, meta)
        return [
            Task(
                f"packing-{m}",
                (
                    *packing_geometry(g, m),
                    vectors(m, present[m]),
                    g["omega"][m][present[m]],
                    g["rattler"][m],
                    self.c.form,
                    self.c.second_order,
                ),
                m,
            )
            for m in np.flatnonzero(self.ok)
        ]

    def _check_second_order(self, g, modes_path):
        """δ_c^(2) needs one-sided springs and every mode of each packing in the store."""
        if potential_id(self.pk["potential"]) != SPRING:
            raise UsageError(
                "deltac.second_order: the second-order onset is derived for "
                f"springs only (this packing: {self.pk['potential']})"
            )
        have = self.present.sum(1)[self.ok]
        need = g["n_modes"][...][self.ok]
        if np.any(have != need):
            raise UsageError(
                f"deltac.second_order needs all modes of each packing, {modes_path} "
                "holds a selection: rerun modes with modes.select: all"
            )

    def reduce(self, w, results):
        g, present, ok_in, pk = self.g, self.present, self.ok, self.pk
        M, K = present.shape
        fields = FIELDS + (("delta_c2",) if self.c.second_order else ())
        arr = {k: np.full((M, K), np.nan) for k in fields}
        event = np.full((M, K), ContactEvent.NONE, np.int8)
        sign = np.zeros((M, K), np.int8)
        pair = np.full((M, K, 2), -1, np.int64)
        resid, walls = [], []
        for t, r in results:
            m, have = t.slot, present[t.slot]
            for k in fields:
                arr[k][m, have] = r[k]
            event[m, have], sign[m, have], pair[m, have] = r["event"], r["sign"], r["pair"]
            resid.append(r["root_residual"])
            walls.append(r["wall"])
        w.array("mode", g["mode"][...], ("mode",), chunks=(max(K, 1),))
        for k in fields:
            w.array(k, arr[k], ("packing", "mode"), chunks=(M, max(K, 1)))
        w.array("event", event, ("packing", "mode"), chunks=(M, max(K, 1))).attrs["codes"] = (
            codes_attr(ContactEvent)
        )
        w.array("sign", sign, ("packing", "mode"), chunks=(M, max(K, 1)))
        w.array("pair", pair, ("packing", "mode", "end"), chunks=(M, max(K, 1), 2))
        w.array("ok", ok_in, ("packing",), chunks=(M,))
        w.array("seed", g["seed"][...], ("packing",), chunks=(M,))
        w.array("present", present, ("packing", "mode"), chunks=(M, max(K, 1)))
        dc = np.where(np.isfinite(arr["delta_c"]), arr["delta_c"], np.nan)
        self.summ = summ = ensemble_summary(dc, g["omega"][...])
        self.tail = tail = self._histogram(w, dc[np.isfinite(dc) & (dc > 0)])
        shift = {}
        if self.c.second_order:  # how far the second-order onset moves from δ_c
            rel = np.abs(arr["delta_c2"] / arr["delta_c"] - 1.0)
            rel = rel[np.isfinite(rel)]
            shift = {
                "delta_c2_shift_median": float(np.median(rel)) if rel.size else np.nan,
                "delta_c2_shift_max": worst(rel),
            }
        return {
            **shift,
            "packings": M,
            "ok": int(ok_in.sum()),
            "modes": int(K),
            "present": int(present.sum()),
            "N": pk["N"],
            "dphi": pk["dphi"],
            "potential": pk["potential"],
            "all_modes": self.missing == 0,
            "modes_missing": self.missing,
            "mean_delta_c": summ["mean_delta"],
            "se_delta_c": summ["se_delta"],
            "E_star": summ["E_star"],
            "se_E_star": summ["se_E"],
            "tail_slope": tail["alpha"],
            "tail_slope_err": tail["alpha_err"],
            "events_form_first": int((event == ContactEvent.FORM).sum()),
            "events_total": int((event != ContactEvent.NONE).sum()),
            "root_residual": worst(resid, 0.0),
            "wall_per_packing_median": float(np.median(walls)) if walls else float("nan"),
        }

    def _histogram(self, w, good):
        """Write P(δ_c) on log bins of the finite δ_c ``good``; return its tail slope."""
        if not good.size:
            return {"alpha": float("nan"), "alpha_err": float("nan")}
        h = log_histogram(good, bins=self.c.bins)
        w.array("hist_edges", h["edges"], ("bin_edge",))
        w.array("hist_density", h["density"], ("bin",))
        return tail_slope(good, bins=self.c.bins)

    def summary(self, m, wall):
        pk, summ, tail, n_form = self.pk, self.summ, self.tail, m["events_form_first"]
        table = (
            f"  {'N':>6} {'Δφ':>8} {'⟨δ_c⟩ [σ]':>12} {'± se':>9} {'E* [ε]':>11} "
            f"{'± se':>9} {'α':>6} {'form first':>10}\n"
            f"  {pk['N']:>6} {pk['dphi']:>8.1e} {summ['mean_delta']:>12.4e} "
            f"{summ['se_delta']:>9.1e} {summ['E_star']:>11.4e} {summ['se_E']:>9.1e} "
            + (f"{tail['alpha']:>6.2f}" if np.isfinite(tail["alpha"]) else f"{'—':>6}")
            + f" {n_form:>10d}"
        )
        part = (
            ""
            if m["all_modes"]
            else f" (over the {m['present']} computed modes only, {m['modes_missing']} "
            "not computed: not an all-mode mean)"
        )
        return (
            f"deltac: {m['ok']}/{m['packings']} packings, {m['modes']} modes, "
            f"{m['present']} present; ⟨δ_c⟩{part} = {summ['mean_delta']:.3e} σ, E* = "
            f"{summ['E_star']:.3e} ε, {n_form} new-contact-first; root residual ≤ "
            f"{m['root_residual']:.1e}{self._second_order_note(m)}; wall {wall:.2f} s → "
            f"{self.out}\n{table}"
        )

    @staticmethod
    def _second_order_note(m):
        if "delta_c2_shift_max" not in m:
            return ""
        return (
            f"; |δ_c^(2)/δ_c − 1| median {m['delta_c2_shift_median']:.1e}, "
            f"max {m['delta_c2_shift_max']:.1e}"
        )


def run(cfg, modes_path, out, force=False, quiet=False):
    """Run the stage on the modes store at ``modes_path``; return the summary text."""
    return Deltac(cfg, out, force, quiet).run(modes_path)
