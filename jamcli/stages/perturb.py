"""`perturb` stage: constant-energy response to a displacement δ along eigenmode ê_k.

R(0) = R⁰ + δ ê_k (rattlers removed), zero velocities, then Newton's equations at constant
energy for n periods T_k = 2π/ω_k (an exact whole number of steps per period). Measured on the
fly (``physics.dynamics.nve``): the harmonicity A_k^k (paper Eq. 4), ⟨N_c⟩_t and
ΔN_c = N_c⁰ − ⟨N_c⟩_t,
whether and when (in periods) the contact network first changed, and the energy error
max|E(t) − E₀|/E₀, which is the stage's error measure: runs above ``energy_tol`` are flagged.
Optionally δ_c^a(k) by bisection, compared with the analytic δ_c(k) of a deltac store.
Trajectory samples ΔR(t) are stored only when ``record`` is set (for a power spectrum).
A run whose displacements outgrow every neighbour list the box allows (no skin beyond L/2,
``System.widened``: a perturbation energy far above the packing's own, which melts it) is kept
as NaN with ``escaped`` and ``flag`` set.
Only the present modes of each packing are run (``present`` (P, K), from the modes store; see
``stages.modes``): an absent mode's results are NaN (``changed``, ``escaped``, ``flag`` false)
and it enters no count, error or flag. Amplitudes are checked before any task starts: δ must
be positive and finite, and (one-sided) move no disk by L/4 or more (``check_reach``).
"""

import sys
import time

import numpy as np

from ..errors import UsageError
from ..physics.api import (
    FLAG_REASONS,
    ONE_SIDED,
    LeftBasin,
    RunOptions,
    System,
    bisect_delta_c,
    flag_reasons,
    potential_id,
    run_batch,
    start_skin,
    steps_per_period,
)
from .common import (
    bisection_metrics,
    check_user_step,
    chosen_ms_packings,
    flag_counts,
    flagged_text,
    open_deltac_of,
    packing_geometry,
    vector_slices,
    worst,
    write_flags,
)
from .registry import perturb_needs, thermal_start
from .runner import Stage, Task

#: modes per task at most: one task = one checkpoint unit and one SIMD-batched run.
MODES_PER_TASK = 16
#: a packing's modes are split into at least this many tasks of about equal cost (so that the
#: softest modes, whose runs take the most steps, do not sit in one task that all the others
#: wait for); the split depends on the scene only, never on the worker count.
MIN_TASKS = 8
#: a rough cost of one backbone particle-lane-step [s] on one core (docs/benchmarks.md: ≈ 12
#: ns quiet, 50–130 ns loaded, at N ≤ 240), for the estimate printed before a long run.
SECONDS_PER_PLS = 2e-8
#: print the planned cost of a scene whose estimated time exceeds this [s].
LONG_RUN = 600.0
RESULTS = (
    "A",
    "nc_mean",
    "changed",
    "t_change",
    "energy_error",
    "dt",
    "steps_per_period",
    "refinements",
)


def _runs(R0, L, diam, pot, c, modes, omega, amp, omega_max):
    """Every (mode, δ) run of one task: modes (k, N′, 2), omega (k,), amp (k, D) [σ].

    One SIMD batch; if a run leaves its basin (``LeftBasin``: the perturbation melted the
    packing) the lanes run one by one, the others are kept and the escaped ones are NaN,
    ``changed`` and ``escaped`` (all of them may be). Each batch starts on a ``System`` with
    the ``start_skin`` of its amplitudes. Returns (run_batch results, escaped).
    """
    k, D = amp.shape
    lanes = np.repeat(np.arange(k), D)
    opts = RunOptions(
        c.oscillations,
        omega_max,
        integrator=c.integrator,
        dt=c.dt or None,
        energy_tol=c.energy_tol,
        record=c.record,
    )

    def batch(sel):
        d = amp.ravel()[sel]
        system = System(R0, L, diam, pot, c.contact, start_skin(d))
        return run_batch(system, modes[lanes[sel]], omega[lanes[sel]], d, opts)

    escaped = np.zeros(k * D, bool)
    try:
        return batch(np.arange(k * D)), escaped
    except LeftBasin:
        pass
    parts = []
    for b in range(k * D):
        try:
            parts.append(batch(np.array([b])))
        except LeftBasin:
            escaped[b] = True
            parts.append(None)
    ref = next((r for r in parts if r is not None), None)
    nc0 = ref["nc0"] if ref is not None else System(R0, L, diam, pot, c.contact).nc0
    res = {"nc0": nc0}
    for name in RESULTS + ("steps_total",):
        res[name] = np.array([np.nan if r is None else r[name][0] for r in parts])
    res["changed"] = np.array([True if r is None else r["changed"][0] for r in parts])
    if c.record:
        res["samples"] = [
            np.zeros((1, modes.shape[1], 2)) if r is None else r["samples"][0] for r in parts
        ]
        res["sample_dt"] = np.array([1.0 if r is None else r["sample_dt"][0] for r in parts])
    return res, escaped


def one_task(R0, L, diam, pot, c, vectors, rattler, omega, amp, omega_max, delta_c):
    """All amplitudes of a few modes of one packing. vectors (k, N, 2); amp (k, D) [σ];
    c the ``perturb`` config section; delta_c (k,) [σ] (NaN: unknown)."""
    t0 = time.perf_counter()
    modes = vectors[:, ~rattler, :]
    k, D = amp.shape
    res, escaped = _runs(R0, L, diam, pot, c, modes, omega, amp, omega_max)
    out = {name: np.asarray(res[name]).reshape(k, D) for name in RESULTS}
    out["escaped"] = escaped.reshape(k, D)
    out["nc0"] = res["nc0"]
    out["lane_steps"] = int(np.nansum(res["steps_total"]))
    if c.record:
        for b, s in enumerate(res["samples"]):
            out[f"samples_{b // D}_{b % D}"] = s
        out["sample_dt"] = np.asarray(res["sample_dt"]).reshape(k, D)
    if c.bisect:
        # the bracket starts around 1.1 δ_c so that no bisection point sits on δ_c itself;
        # δ_c^a is the geometric centre of the final bracket [lo, hi] (hi/lo − 1 ≤ rtol)
        guess = 1.1 * delta_c if np.all(np.isfinite(delta_c)) else None
        bis = bisect_delta_c(
            System(R0, L, diam, pot, ONE_SIDED),
            modes,
            omega,
            omega_max,
            n_b=c.bisect_oscillations,
            rtol=c.bisect_rtol,
            guess=guess,
            integrator=c.integrator,
        )
        out["delta_ca"] = bis["delta_ca"]
    out["wall"] = time.perf_counter() - t0
    return out


def _steps_guess(omega, omega_max, c):
    """(K,) steps per period a mode's runs will take before any refinement (the run's cost per
    δ is ∝ n·spp): from the user's dt, or the automatic ``steps_per_period``."""
    if c.dt:
        return 2.0 * np.pi / omega / c.dt
    return steps_per_period(omega, omega_max, c.integrator, c.energy_tol).astype(float)


def split_by_cost(items, cost, min_tasks=MIN_TASKS, most=MODES_PER_TASK):
    """Split ``items`` (K,) into consecutive runs of at most ``most`` items whose summed
    ``cost`` (K,) stays within total/max(min_tasks, ⌈K/most⌉) where it can (an item costlier
    than that is a run alone). Returns a list of arrays, in order."""
    cost = np.asarray(cost, float)
    cap = cost.sum() / max(min_tasks, -(-len(items) // most))
    runs, start, acc = [], 0, 0.0
    for i, w in enumerate(cost):
        if i > start and (acc + w > cap * (1 + 1e-9) or i - start == most):
            runs.append(items[start:i])
            start, acc = i, 0.0
        acc += w
    if len(items):
        runs.append(items[start:])
    return runs


def check_reach(vectors, amp, L, packing, modes):
    """Refuse (exit 2) amplitudes whose start R⁰ + δ ê_k moves a disk by L/4 or more.

    A one-sided run follows the contacts on a neighbour list built at R⁰ with a skin; it is
    valid while every disk stays within skin/2 of R⁰, and the skin is at most half the box
    (``System.widened``), so such a start cannot be run. vectors (k, N, 2),
    amp (k, D) [σ].
    """
    reach = np.sqrt((vectors * vectors).sum(axis=2)).max(axis=1)  # max_i |ê_k,i|
    move = amp * reach[:, None]
    if np.any(move >= 0.25 * L):
        k, d = np.unravel_index(int(np.argmax(move >= 0.25 * L)), move.shape)
        raise UsageError(
            f"perturb.delta: δ = {amp[k, d]:.3g} σ moves a disk of packing "
            f"{packing} by {move[k, d]:.3g} σ along mode {modes[k]}, beyond a "
            f"quarter of its box (L/4 = {0.25 * L:.3g} σ), the most a run can "
            f"follow; use δ < {0.25 * L / reach[k]:.3g} σ for that mode"
        )


def _chosen_modes(g, c, packs, path):
    """(mode numbers k (K,), their columns in the store (K,), present (P, K)).

    ``all`` means the modes the chosen packings have (not the others' padding); an explicit
    mode that is not stored, or that none of the chosen packings has, is refused."""
    stored = g["mode"][...]
    want = stored if c.modes is None else c.modes
    missing = np.setdiff1d(want, stored)
    if missing.size:
        raise UsageError(
            f"mode(s) {missing[:5].tolist()} are not in {path} (it holds "
            f"{stored.size} modes); rerun `modes` with them in modes.select"
        )
    col = np.searchsorted(stored, want)
    present = g["present"][...][np.ix_(packs, col)]  # (P, K): the mode exists in the packing
    held = present.any(axis=0)
    if c.modes is None:
        return want[held], col[held], present[:, held]
    if not held.all():
        counts = np.unique(g["n_modes"][...][packs])
        have = f"{counts[0]}" if counts.size == 1 else f"{counts[0]} to {counts[-1]}"
        raise UsageError(
            f"mode(s) {want[~held][:5].tolist()} exist in none of the chosen "
            f"packings (they have {have} modes)"
        )
    return want, col, present


def _amplitudes(grid, delta_c, packs, want, present):
    """δ [σ] of every (packing, mode, δ) run (P, K, D); NaN where the mode is absent.
    Refuses an amplitude that is not positive and finite (δ − δ_c ≤ 0, δ_c = inf)."""
    amp = np.stack(
        [grid.amplitudes(delta_c[p] if delta_c is not None else np.zeros(want.size)) for p in packs]
    )
    amp[~present] = np.nan  # absent modes are not run
    bad = present[:, :, None] & ~(np.isfinite(amp) & (amp > 0))
    if bad.any():
        a, k, d = (int(i[0]) for i in np.nonzero(bad))
        raise UsageError(
            f"some amplitudes δ are not positive and finite (first: packing "
            f"{packs[a]}, mode {want[k]}, δ = {amp[a, k, d]:g}; δ − δ_c ≤ 0, or "
            "a mode whose contacts never change); adjust perturb.delta"
        )
    return amp


class Perturb(Stage):
    """Tasks: up to ``MODES_PER_TASK`` modes of one packing (about equal cost), every δ.
    Error: the energy error max|E(t) − E₀|/E₀ (runs above energy_tol flagged) and
    |δ_c^a/δ_c − 1|."""

    name = "perturb"

    task_function = "one_task"

    def prepare(self, modes_path, deltac_path=None):
        c = self.c
        g, meta = self.open(modes_path, "modes")
        self.g, self.vectors = g, vector_slices(modes_path, meta)
        packs = chosen_ms_packings(g, c, modes_path)
        want, col, present = _chosen_modes(g, c, packs, modes_path)
        delta_c = self._delta_c(deltac_path, meta, want)
        amp = _amplitudes(c.delta, delta_c, packs, want, present)
        omega_max = np.sqrt(g["lambda_max"][...][packs])
        check_user_step(c, packs, omega_max)
        self.packs, self.want, self.col, self.present = packs, want, col, present
        self.delta_c, self.amp, self.omega_max = delta_c, amp, omega_max
        tasks = self._tasks(potential_id(meta["config"]["pack"]["potential"]))
        self._announce(len(tasks))
        if c.contact == "one-sided":
            for t in tasks:
                check_reach(
                    t.args[5].load(), t.args[8], t.args[1], packs[t.slot[0]], want[t.slot[1]]
                )
        return tasks

    def _delta_c(self, deltac_path, meta, want):
        """δ_c (M, K) [σ] of the chosen modes from the deltac store, or None (not needed)."""
        if deltac_path is None and perturb_needs(self.c) is None:
            return None
        if deltac_path is None:
            raise UsageError(
                "this scene needs δ_c (a ratio/offset δ grid or bisect): pass --deltac DELTAC.zarr"
            )
        gd = open_deltac_of(self, deltac_path, meta)
        return gd["delta_c"][...][:, np.searchsorted(gd["mode"][...], want)]

    def _announce(self, n_tasks):
        """One line on stderr before a run estimated to take more than ``LONG_RUN``: its
        planned lane-steps and a rough time (``SECONDS_PER_PLS``)."""
        from ..execution.tasks import n_workers

        lane_steps, work = self.plan
        nw = n_workers(self.c.workers, n_tasks)
        secs = work * SECONDS_PER_PLS / nw
        if secs > LONG_RUN:
            print(
                f"perturb: planned {lane_steps:.2g} lane-steps (before any step refinement); "
                f"estimated ≈ {secs / 3600:.2g} h on {nw} worker{'s' if nw > 1 else ''} "
                f"(at ≈ {SECONDS_PER_PLS * 1e9:g} ns per particle-lane-step; Ctrl-C stops "
                "it and keeps the finished tasks)",
                file=sys.stderr,
            )

    def _tasks(self, pot):
        """Tasks per packing: runs of consecutive present modes of about equal cost
        (``split_by_cost``); a task's slot is (packing row, mode columns). Sets ``plan``:
        (planned lane-steps, particle-lane-steps) before any refinement."""
        g, c, col, tasks = self.g, self.c, self.col, []
        omega = g["omega"][...]
        D, plan = self.amp.shape[2], np.zeros(2)
        for a, p in enumerate(self.packs):
            have = np.flatnonzero(self.present[a])
            steps = _steps_guess(omega[p, col[have]], float(self.omega_max[a]), c)
            lanes = c.oscillations * D * steps.sum()
            plan += lanes, lanes * (~g["rattler"][p]).sum()
            for ks in split_by_cost(have, steps):
                dc = self.delta_c[p][ks] if self.delta_c is not None else np.full(ks.size, np.nan)
                tasks.append(
                    Task(
                        f"p{p}-k{ks[0]}",
                        (
                            *packing_geometry(g, p),
                            pot,
                            c,
                            self.vectors(p, col[ks]),
                            g["rattler"][p],
                            omega[p, col[ks]],
                            self.amp[a, ks],
                            float(self.omega_max[a]),
                            dc,
                        ),
                        (a, ks),
                    )
                )
        self.plan = plan
        return tasks

    def _gather(self, w, results):
        """The tasks' results as (P, K, D) arrays; trajectories written as they come."""
        P, K, D = self.amp.shape
        res = {name: np.full((P, K, D), np.nan) for name in RESULTS}
        res["changed"] = np.zeros((P, K, D), bool)
        res["escaped"] = np.zeros((P, K, D), bool)
        res["sample_dt"] = np.full((P, K, D), np.nan)
        res["nc0"] = np.full(P, -1, np.int64)  # −1: none of the chosen modes is in the packing
        res["delta_ca"] = np.full((P, K), np.nan)
        res["walls"], res["lane_steps"] = [], 0
        for t, r in results:
            a, kk = t.slot
            for n in RESULTS + ("escaped",) + (("delta_ca",) if self.c.bisect else ()):
                res[n][a, kk] = r[n]
            res["nc0"][a] = r["nc0"]
            res["walls"].append(r["wall"])
            res["lane_steps"] += r["lane_steps"]
            if self.c.record:
                res["sample_dt"][a, kk] = r["sample_dt"]
                _write_trajectories(w, r, self.packs[a], self.want[kk], D)
        return res

    def reduce(self, w, results):
        c, present, packs, res = self.c, self.present, self.packs, self._gather(w, results)
        P, K, D = self.amp.shape
        omega = self.g["omega"][...]
        dims = ("packing", "mode", "delta")
        for n in RESULTS:
            w.array(n, res[n], dims, chunks=(1, K, D))
        w.array("delta_nc", res["nc0"][:, None, None] - res["nc_mean"], dims, chunks=(1, K, D))
        w.array("amplitude", self.amp, dims, chunks=(1, K, D))
        w.array("delta", c.delta.values, ("delta",), chunks=(D,))
        w.array("mode", self.want.astype(np.int64), ("mode",), chunks=(K,))
        w.array("packing", np.asarray(packs, np.int64), ("packing",), chunks=(P,))
        w.array("seed", self.g["seed"][...][packs], ("packing",), chunks=(P,))
        w.array("nc0", res["nc0"], ("packing",), chunks=(P,))
        w.array("omega", omega[np.ix_(packs, self.col)], ("packing", "mode"), chunks=(P, K))
        w.array("present", present, ("packing", "mode"), chunks=(P, K))
        reason = flag_reasons(res["energy_error"], c.energy_tol, bool(c.dt), res["escaped"])
        reason = np.where(present[:, :, None], reason, 0).astype(reason.dtype)  # absent: no run
        w.array("escaped", res["escaped"], dims, chunks=(1, K, D))
        write_flags(w, reason, dims, (1, K, D), FLAG_REASONS)
        w.array("omega_max", self.omega_max, ("packing",), chunks=(P,))
        if c.record:  # what a spectrum needs: sampling steps and every harmonic line
            w.array("sample_dt", res["sample_dt"], dims, chunks=(1, K, D))
            w.array(
                "omega_harmonic", omega[packs], ("packing", "harmonic"), chunks=(P, omega.shape[1])
            )
        if self.delta_c is not None:
            w.array("delta_c", self.delta_c[packs], ("packing", "mode"), chunks=(P, K))
        metrics = _metrics(res, reason, present, c)
        if c.bisect:
            metrics.update(self._bisection(w, res["delta_ca"]))
        return metrics

    def _bisection(self, w, delta_ca):
        """Write δ_c^a and its relative error against δ_c; their metrics."""
        err = delta_ca / self.delta_c[self.packs] - 1.0
        P, K = err.shape
        w.array("delta_ca", delta_ca, ("packing", "mode"), chunks=(P, K))
        w.array("delta_ca_error", err, ("packing", "mode"), chunks=(P, K))
        return bisection_metrics(err)

    def summary(self, m, wall):
        c = self.c
        flagged = flagged_text(m, f"FLAGGED above {c.energy_tol:g}")
        refined = f", step refined in {m['refined']}" if m["refined"] else ""
        skipped = f", {m['absent']} absent (packing, mode) pairs skipped" if m["absent"] else ""
        line = (
            f"perturb: {m['runs']} runs ({m['packings']} packings × {m['modes']} modes × "
            f"{m['deltas']} δ{skipped}), n = {c.oscillations}, {c.contact}, "
            f"{c.integrator}; energy error "
            + (
                f"≤ {m['energy_error']:.1e}"
                if np.isfinite(m["energy_error"])
                else "n/a (no run finished)"
            )
            + f"{flagged}{refined}; network changed in {m['changed']}"
        )
        if c.bisect:
            line += (
                f"; |δ_c^a/δ_c − 1| median {m['delta_ca_error_median']:.1e}, "
                f"max {m['delta_ca_error_max']:.1e}"
            )
        return line + f"; {m['lane_steps']:.2e} lane-steps, wall {wall:.2f} s → {self.out}"


def _write_trajectories(w, r, packing, modes, D):
    """Store the u(t) samples of one task's runs (packing index, mode numbers k) as
    ``trajectories/p<packing>_k<k>_d<d>`` (``store.trajectory_name``)."""
    for kl, k in enumerate(modes):
        for d in range(D):
            w.trajectory(packing, k, d, r[f"samples_{kl}_{d}"], r["sample_dt"][kl, d])


def _metrics(res, reason, present, c):
    """The stage's metrics: run counts, the worst energy error, flags and their reasons."""
    P, K, D = reason.shape
    return {
        "runs": int(present.sum()) * D,
        "packings": P,
        "modes": K,
        "deltas": D,
        "absent": int((~present).sum()),
        "delta_kind": c.delta.kind,
        "energy_error": worst(res["energy_error"].ravel()),
        "flagged": int((reason != 0).sum()),
        "changed": int(res["changed"].sum()),
        "flag_reasons": flag_counts(reason, FLAG_REASONS),
        "refined": int((res["refinements"] > 0).sum()),
        "escaped": int(res["escaped"].sum()),
        "dt_min": -worst(-res["dt"].ravel()),
        "lane_steps": int(res["lane_steps"]),
        "wall_per_task_median": float(np.median(res["walls"])),
    }


def run(cfg, modes_path, out, deltac_path=None, force=False, quiet=False):
    """Run the stage (``perturb.initial: thermal``: ``stages.thermal``); the summary text."""
    if thermal_start(cfg.perturb.raw):
        from .thermal import Thermal

        return Thermal(cfg, out, force, quiet).run(modes_path, deltac_path)
    return Perturb(cfg, out, force, quiet).run(modes_path, deltac_path)
