"""`effective` stage: effective vibrational modes of thermal runs, against the harmonic ones.

Reads a perturb store made with ``perturb.initial: thermal`` (``stages.thermal``: per run the
sums Σu, Σuuᵀ, Σvvᵀ over its samples). For each run, on the packing's backbone:
C = ⟨(u − ū)(u − ū)ᵀ⟩, K = ⟨v vᵀ⟩, the effective modes K ê = ω² C ê on the complement of the
two translations (``physics.analysis.effective_modes``), for each harmonic mode k its best overlap
max_j |ê_k · ê_eff,j|² and the participation of that overlap row, ω_eff/ω_k − 1 (both
ascending), and the mean shift max_i |ū_i| of the average packing from R⁰. Errors: the
runs' energy error (from the perturb store) and the backward error of the generalised eigen
problem (``eigen_residual``); the summary gives, per energy, the median |ω_eff/ω_k − 1| and
median best overlap. For exactly harmonic dynamics ω_eff is the integrator's
``discrete_frequency`` (Verlet: ω √(1 − (ω dt)²/4)), reached like 1/n in the run length n.

Arrays lead with packing P and run R (= energy level × repeats, ``run_level``,
``run_repeat``); mode K runs to the largest 2N′ − 2 (``present`` marks a packing's own modes,
NaN beyond). A run that escaped, or whose C is singular (too short a run), is flagged and NaN.
"""

import time

import numpy as np

from ..errors import UsageError
from ..physics.analysis.effective_modes import Moments
from ..physics.api import EFFECTIVE_REASONS, FlagReason, moments_modes
from ..store.io import open_store
from .common import flag_counts, flagged_text, worst, write_flags
from .registry import thermal_start
from .runner import Stage, Task

#: flag reasons: the perturb store's (1–4) and the effective stage's own (SINGULAR)
REASONS = EFFECTIVE_REASONS
PER_MODE = ("omega_eff", "overlap", "participation", "frequency_error")


class RunSums:
    """The sums of one run in a perturb store, read when the task uses them or when it is
    pickled for a worker (which then needs no access to the store): memory on the driver is
    one run's, not the ensemble's."""

    def __init__(self, path, a, r, d, data=None):
        self.path, self.a, self.r, self.d, self._data = str(path), a, r, d, data

    def arrays(self):
        """(Σu (d,), Σuuᵀ (d, d), Σvvᵀ (d, d)) of the run, d = 2N′."""
        if self._data is not None:
            return self._data
        g, _ = open_store(self.path, "perturb")
        a, r, d = self.a, self.r, self.d
        return (g["sum_u"][a, r, :d], g["sum_uu"][a, r, :d, :d], g["sum_vv"][a, r, :d, :d])

    def __reduce__(self):
        return RunSums, (self.path, self.a, self.r, self.d, self.arrays())


def one_run(sums, count, harmonic, omega, duration):
    """Effective modes of one run: sums a ``RunSums``, count samples, harmonic (K, D) unit
    backbone modes, omega (K,) ascending [√(ε/m)/σ], duration [σ√(m/ε)]. Returns PER_MODE
    (K,), mean_shift [σ], residual, reason (``FlagReason`` OK, or SINGULAR: C singular),
    wall [s]."""
    t0 = time.perf_counter()
    su, suu, svv = sums.arrays()
    K = len(omega)
    try:
        r = moments_modes(Moments.from_sums(count, su, suu, svv), harmonic, omega, duration)
    except ValueError:
        out = {k: np.full(K, np.nan) for k in PER_MODE}
        out.update(mean_shift=np.nan, residual=np.nan, reason=FlagReason.SINGULAR)
    else:
        out = {k: r[k] for k in ("omega_eff", "overlap", "participation")}
        out.update(
            frequency_error=r["omega_eff"] / omega - 1.0,
            mean_shift=r["mean_shift"],
            residual=r["residual"],
            reason=FlagReason.OK,
        )
    out["wall"] = time.perf_counter() - t0
    return out


class Effective(Stage):
    """Tasks: one run each. Error: the runs' energy error and the eigen-residual."""

    name = "effective"

    task_function = "one_run"

    def prepare(self, perturb_path):
        g, meta = self.open(perturb_path, "perturb")
        if not thermal_start(meta["config"]["perturb"]):
            raise UsageError(
                f"{perturb_path} holds runs from a mode start (perturb.initial: "
                "mode); effective needs thermal runs: rerun perturb with --set "
                "perturb.initial=thermal"
            )
        self.g, self.pc = g, meta["config"]["perturb"]
        self.energy_kind = meta["metrics"]["energy_kind"]  # 'ratio' (E/E*) or 'absolute' (ε_p)
        self.flag0 = g["flag_reason"][...]
        self.present = g["present"][...]
        count, steps, dt = g["samples"][...], g["steps"][...], g["dt"][...]
        rattler, nb = g["rattler"][...], g["n_backbone"][...]
        tasks = []
        for a in range(self.flag0.shape[0]):
            have = self.present[a]
            vec = g["vectors"][a][have][:, ~rattler[a], :].reshape(int(have.sum()), -1)
            om = g["omega"][a][have]
            for r in range(self.flag0.shape[1]):
                if self.flag0[a, r] == FlagReason.ESCAPED:  # no sums
                    continue
                tasks.append(
                    Task(
                        f"p{a}-r{r}",
                        (
                            RunSums(perturb_path, a, r, 2 * int(nb[a])),
                            int(count[a, r]),
                            vec,
                            om,
                            float(steps[a, r] * dt[a, r]),
                        ),
                        (a, r),
                    )
                )
        return tasks

    def reduce(self, w, results):
        g, present = self.g, self.present
        (P, R), K = self.flag0.shape, present.shape[1]
        res = {k: np.full((P, R, K), np.nan) for k in PER_MODE}
        shift, resid = np.full((P, R), np.nan), np.full((P, R), np.nan)
        reason, walls = self.flag0.astype(np.int8), []
        for t, r in results:
            a, j = t.slot
            for k in PER_MODE:
                res[k][a, j, present[a]] = r[k]
            shift[a, j], resid[a, j] = r["mean_shift"], r["residual"]
            if r["reason"]:
                reason[a, j] = r["reason"]
            walls.append(r["wall"])
        dims = ("packing", "run", "mode")
        for k in PER_MODE:
            w.array(k, res[k], dims, chunks=(1, R, K))
        w.array("mean_shift", shift, ("packing", "run"), chunks=(P, R))
        w.array("eigen_residual", resid, ("packing", "run"), chunks=(P, R))
        write_flags(w, reason, ("packing", "run"), (P, R), REASONS)
        for k in ("energy", "energy_error", "dt"):
            w.array(k, g[k][...], ("packing", "run"), chunks=(P, R))
        for k in ("packing", "seed", "n_backbone"):
            w.array(k, g[k][...], ("packing",))
        for k in ("run", "run_level", "run_repeat"):
            w.array(k, g[k][...], ("run",))
        w.array("level", g["level"][...], ("level",), attrs=dict(g["level"].attrs))
        w.array("mode", g["mode"][...], ("mode",))
        w.array("omega", g["omega"][...], ("packing", "mode"), chunks=(P, K))
        w.array("present", present, ("packing", "mode"), chunks=(P, K))
        if "E_star" in g:
            e_star = g["E_star"][...]
            w.array("E_star", e_star, ("packing",))
            w.array(
                "energy_ratio",
                g["energy"][...] * g["n_backbone"][...][:, None] / e_star[:, None],
                ("packing", "run"),
                chunks=(P, R),
            )
        return self._metrics(res, resid, shift, reason, walls)

    def _metrics(self, res, resid, shift, reason, walls):
        """Counts, errors, and per energy level the medians over (packing, repeat, mode)."""
        g = self.g
        levels, run_level = g["level"][...], g["run_level"][...]
        good = reason == 0
        med_err, med_ov = [], []
        for lv in range(levels.size):
            sel = good & (run_level == lv)[None, :]
            e = np.abs(res["frequency_error"][sel])
            o = res["overlap"][sel]
            med_err.append(float(np.nanmedian(e)) if np.isfinite(e).any() else np.nan)
            med_ov.append(float(np.nanmedian(o)) if np.isfinite(o).any() else np.nan)
        P, R = reason.shape
        return {
            "runs": P * R,
            "packings": P,
            "levels": int(levels.size),
            "repeats": int(self.pc["repeats"]),
            "energy_kind": self.energy_kind,
            "level": levels.tolist(),
            "flagged": int((reason != 0).sum()),
            "flag_reasons": flag_counts(reason, REASONS),
            "energy_error": worst(g["energy_error"][...].ravel()),
            "eigen_residual": worst(resid.ravel()),
            "median_frequency_error": med_err,
            "median_overlap": med_ov,
            "mean_shift_max": worst(shift[good].ravel()),
            "wall_per_task_median": float(np.median(walls)) if walls else np.nan,
        }

    def summary(self, m, wall):
        lv = "E/E*" if m["energy_kind"] == "ratio" else "ε_p"
        ends = [i for i in (0, m["levels"] - 1) if np.isfinite(m["median_overlap"][i])]
        span = "; ".join(
            f"{lv} = {m['level'][i]:.3g}: median |ω_eff/ω_k − 1| "
            f"{m['median_frequency_error'][i]:.1e}, median best overlap "
            f"{m['median_overlap'][i]:.3f}"
            for i in dict.fromkeys(ends)
        )
        flagged = flagged_text(m)

        def most(x, unit=""):
            return f"≤ {x:.1e}{unit}" if np.isfinite(x) else "n/a"

        return (
            f"effective: {m['runs']} runs ({m['packings']} packings × {m['levels']} "
            f"energies × {m['repeats']} repeats){flagged}; {span or 'no run solved'}; "
            f"energy error {most(m['energy_error'])}, eigen-residual "
            f"{most(m['eigen_residual'])}; mean shift {most(m['mean_shift_max'], ' σ')}; "
            f"wall {wall:.2f} s → {self.out}"
        )


def run(cfg, perturb_path, out, force=False, quiet=False):
    """Run the stage on the thermal perturb store at ``perturb_path``; the summary text."""
    return Effective(cfg, out, force, quiet).run(perturb_path)
