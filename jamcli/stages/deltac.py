"""`deltac` stage: analytic amplitudes δ_c(k) at which the contact network first changes.

For each packing and stored mode k: the smallest |δ| along ±ê_k at which an existing contact
breaks (paper Eq. 3, in a cancellation-free form) and, going past the paper, at which a new
contact forms; δ_c is the smaller. Ensemble statistics (⟨δ_c⟩, E* = ⟨ω_k² δ_c²⟩, P(δ_c) on log
bins and its tail slope) are stored and printed. Each event is verified in plain float64: the
pair's gap at R⁰ ± δ_c ê_k divided by the distance it moved bounds the relative error of δ_c.
Only the present modes of MS packings are computed (``present`` (M, K), carried over from the
modes store; see ``stages.modes``): elsewhere δ_c and energy_c are NaN, event −1, and they
enter no statistic. δ_c = inf is a present mode whose contacts never change.
"""

import time

import numpy as np

from ..physics.breaking import critical_amplitudes
from ..physics.statistics import ensemble_summary, log_histogram, tail_slope
from ..physics.threshold import root_residual
from ..store import Checkpoint, StoreWriter, fingerprint, input_ref, open_store
from ..tasks import run_tasks
from .common import worst

FIELDS = ("delta_break", "delta_form", "delta_c", "energy_c")


def one_packing(pos, L, diam, vectors, omega, rattler, form):
    t0 = time.perf_counter()
    res = critical_amplitudes(pos, L, diam, vectors, omega=omega, rattler=rattler,
                              max_reach=None if form else 0.0)
    out = {k: res[k] for k in FIELDS + ("event", "pair", "sign")}
    out["root_residual"] = root_residual(pos, L, diam, vectors, res)
    out["wall"] = time.perf_counter() - t0
    return out


def run(cfg, modes_path, out, force=False, quiet=False):
    """Run the stage on the modes store at ``modes_path``; return the summary text."""
    t0 = time.perf_counter()
    g, meta = open_store(modes_path, "modes")
    c = cfg.deltac
    mode = g["mode"][...]
    ok_in = g["ok"][...]
    M, K = g["omega"].shape
    present = g["present"][...] & ok_in[:, None]
    section = cfg.as_dict()["deltac"]
    config = {**meta["config"], "deltac": section}
    key = {"stage": "deltac", "input": meta["id"],
           "config": {k: v for k, v in section.items() if k not in ("workers", "bins")}}
    with StoreWriter(out, "deltac", config, [input_ref(modes_path, meta)], force=force) as w:
        ckpt = Checkpoint(out, fingerprint(key))
        todo = np.flatnonzero(ok_in)
        tasks = [(f"packing-{m}", (g["positions"][m], float(g["box"][m]), g["diameters"][m],
                                   g["vectors"][m][present[m]], g["omega"][m][present[m]],
                                   g["rattler"][m], c.form)) for m in todo]
        run_tasks(one_packing, tasks, ckpt, c.workers, quiet, desc="deltac")
        arr = {k: np.full((M, K), np.nan) for k in FIELDS}
        event = np.full((M, K), -1, np.int8)
        sign = np.zeros((M, K), np.int8)
        pair = np.full((M, K, 2), -1, np.int64)
        resid, walls = [], []
        for m in todo:
            r = ckpt.load(f"packing-{m}")
            have = present[m]
            for k in FIELDS:
                arr[k][m, have] = r[k]
            event[m, have], sign[m, have], pair[m, have] = r["event"], r["sign"], r["pair"]
            resid.append(r["root_residual"])
            walls.append(r["wall"])
        w.array("mode", mode, ("mode",), chunks=(max(K, 1),))
        for k in FIELDS:
            w.array(k, arr[k], ("packing", "mode"), chunks=(M, max(K, 1)))
        w.array("event", event, ("packing", "mode"), chunks=(M, max(K, 1)))
        w.array("sign", sign, ("packing", "mode"), chunks=(M, max(K, 1)))
        w.array("pair", pair, ("packing", "mode", "end"), chunks=(M, max(K, 1), 2))
        w.array("ok", ok_in, ("packing",), chunks=(M,))
        w.array("present", present, ("packing", "mode"), chunks=(M, max(K, 1)))
        dc = np.where(np.isfinite(arr["delta_c"]), arr["delta_c"], np.nan)
        summ = ensemble_summary(dc, g["omega"][...])
        good = dc[np.isfinite(dc) & (dc > 0)]
        if good.size:
            h = log_histogram(good, bins=c.bins)
            w.array("hist_edges", h["edges"], ("bin_edge",))
            w.array("hist_density", h["density"], ("bin",))
            tail = tail_slope(good, bins=c.bins)
        else:
            tail = {"alpha": float("nan"), "alpha_err": float("nan")}
        n_form = int((event == 1).sum())
        pk = meta["config"]["pack"]
        metrics = {
            "packings": M, "ok": int(ok_in.sum()), "modes": int(K),
            "present": int(present.sum()),
            "N": pk["N"], "dphi": pk["dphi"], "potential": pk["potential"],
            "mean_delta_c": summ["mean_delta"], "se_delta_c": summ["se_delta"],
            "E_star": summ["E_star"], "se_E_star": summ["se_E"],
            "tail_slope": tail["alpha"], "tail_slope_err": tail["alpha_err"],
            "events_form_first": n_form, "events_total": int((event >= 0).sum()),
            "root_residual": worst(resid, 0.0),
            "wall_per_packing_median": float(np.median(walls)) if walls else float("nan"),
        }
        wall = time.perf_counter() - t0
        w.finish(metrics, wall, runtime=ckpt.runtime)
        ckpt.clear()
    table = (f"  {'N':>6} {'Δφ':>8} {'⟨δ_c⟩ [σ]':>12} {'± se':>9} {'E* [ε]':>11} {'± se':>9} "
             f"{'α':>6} {'form first':>10}\n"
             f"  {pk['N']:>6} {pk['dphi']:>8.1e} {summ['mean_delta']:>12.4e} "
             f"{summ['se_delta']:>9.1e} {summ['E_star']:>11.4e} {summ['se_E']:>9.1e} "
             + (f"{tail['alpha']:>6.2f}" if np.isfinite(tail["alpha"]) else f"{'—':>6}")
             + f" {n_form:>10d}")
    return (f"deltac: {int(ok_in.sum())}/{M} packings, {K} modes, {int(present.sum())} "
            f"present; ⟨δ_c⟩ = "
            f"{summ['mean_delta']:.3e} σ, E* = {summ['E_star']:.3e} ε, "
            f"{n_form} new-contact-first; root residual ≤ {metrics['root_residual']:.1e}; "
            f"wall {wall:.2f} s → {out}\n{table}")
