"""`perturb` with ``initial: thermal``: constant-energy runs from a thermal start, and the running
sums the `effective` stage needs (never the trajectories).

A run starts at ``effective.thermal_start``: every one of the packing's 2N′ − 2 modes with the
same harmonic energy and a random phase, total harmonic energy ε_p N′ for an energy ε_p per
backbone particle (``perturb.energy``: a list [ε], a log range, or ``{ratio: [...]}`` of the
packing's E* from ``--deltac``). E* is the deltac stage's ⟨ω_k² δ_c²⟩ [ε] restricted to the
packing's own modes — a TOTAL energy — so a ratio r gives ε_p = r E*/N′ (total energy r E*).
One run per (packing, energy, repeat); the phases of a run are drawn from
``numpy.random.default_rng((packing seed, energy index, repeat))``, so a run is reproducible
alone (same packing seed, grid position and repeat), whatever else the scene holds.

A run lasts ``perturb.oscillations`` periods 2π/ω_min of the slowest mode; (u, v) are sampled
every ``sample_stride`` steps (2× Nyquist of ω_max, as ``record`` is) into the sums Σu, Σuuᵀ,
Σvvᵀ (``effective.Moments``, accumulated in place: 2 × 8 (2N′)² bytes per run). The automatic
step meets ``energy_tol`` for the fastest mode; a run whose measured energy error misses it is
rerun at a step ``integrators.refine_factor`` finer, up to ``nve.REFINE`` times (then
flagged, reason 2); a user step is never refined (reason 1). A run that melts the packing
(displacements beyond half the box) is kept with ``escaped`` (reason 3) and empty sums.
Stored per run (leading axes packing P, run R = levels × repeats): the sums (zero-padded to 2 max
N′; lower triangles), samples, energy ε_p, the simulated start energy per particle, energy_error,
dt, steps, sample_stride, refinements, wall; per packing the harmonic ω, unit eigenvectors and
rattlers, and E* when a deltac store was given.
"""

import time

import numpy as np

from ..errors import UsageError
from ..physics.api import (
    FLAG_REASONS,
    REFINE,
    LeftBasin,
    System,
    flag_reasons,
    potential_id,
    refine_factor,
    thermal_moments,
)
from . import common
from .registry import perturb_needs
from .runner import Stage, Task

#: per-run results stored as (P, R) arrays, with their fill for an escaped run
RUN_FIELDS = {
    "energy_start": np.nan,
    "energy_error": np.nan,
    "dt": np.nan,
    "steps": 0,
    "sample_stride": 0,
    "samples": 0,
    "refinements": 0,
    "changed": True,
    "escaped": False,
    "wall": np.nan,
}


def thermal_task(R0, L, diam, pot, c, vectors, rattler, omega, energy, seed):
    """One thermal run of one packing: vectors (K, N, 2) all its unit modes (zero on
    rattlers), rattler (N,), omega (K,) [√(ε/m)/σ], energy ε_p [ε per backbone particle],
    seed (packing seed, energy index, repeat); c the ``perturb`` section. Returns the sums
    Σu (D,), Σuuᵀ, Σvvᵀ (D, D) lower triangles (D = 2N′) and the run's RUN_FIELDS."""
    t0 = time.perf_counter()
    system = System(R0, L, diam, pot, c.contact)
    if not np.array_equal(system.keep, ~np.asarray(rattler, bool)):
        raise RuntimeError(
            "the backbone of the packing differs from the modes store's "
            "(rattlers); remake the modes store"
        )
    modes = vectors[:, system.keep, :]
    dt = c.dt or None
    out = {"refinements": 0}
    for attempt in range(REFINE + 1):
        try:
            mom, info = thermal_moments(
                system, modes, omega, energy, c.oscillations, seed, c.integrator, dt, c.energy_tol
            )
        except LeftBasin:
            D = 2 * system.n
            out = dict(RUN_FIELDS, escaped=True)
            out.update(sum_u=np.zeros(D), sum_uu=np.zeros((D, D)), sum_vv=np.zeros((D, D)))
            break
        out = {
            "sum_u": mom.sum_u,
            "sum_uu": np.ascontiguousarray(mom.sum_uu),
            "sum_vv": np.ascontiguousarray(mom.sum_vv),
            "samples": mom.count,
            "energy_start": info["energy_start"] / system.n,
            "energy_error": info["energy_error"],
            "dt": info["dt"],
            "steps": info["steps"],
            "sample_stride": info["stride"],
            "changed": info["changed"],
            "escaped": False,
            "refinements": attempt,
        }
        if c.dt or info["energy_error"] <= c.energy_tol:
            break
        dt = info["dt"] / float(refine_factor(info["energy_error"], c.energy_tol))
    out["wall"] = time.perf_counter() - t0
    return out


def packing_e_star(omega, delta_c):
    """E* [ε] of each packing (P,): ⟨ω_k² δ_c,k²⟩ over its modes with a finite δ_c (the
    deltac stage's E*, per packing; a total energy). omega, delta_c (P, K); NaN if none."""
    e = np.asarray(omega, float) ** 2 * np.asarray(delta_c, float) ** 2
    ok = np.isfinite(e)
    with np.errstate(invalid="ignore"):
        return np.where(ok.any(1), np.where(ok, e, 0.0).sum(1) / ok.sum(1), np.nan)


class Thermal(Stage):
    """Tasks: one run each (packing, energy, repeat). Error: the energy error."""

    name = "perturb"

    task_function = "thermal_task"

    def prepare(self, modes_path, deltac_path=None):
        c = self.c
        g, meta = self.open(modes_path, "modes")
        self.g, self.vectors = g, common.vector_slices(modes_path, meta)
        self.packs = packs = common.chosen_ms_packings(g, c, modes_path)
        n_modes, present = g["n_modes"][...][packs], g["present"][...][packs]
        if np.any(present.sum(1) != n_modes):
            raise UsageError(
                f"perturb.initial: thermal excites every mode, but {modes_path} "
                "holds a selection: rerun modes with modes.select: all"
            )
        self.present, self.n_backbone = present, (n_modes + 2) // 2
        self.e_star = self._e_star(deltac_path, meta)
        grid = c.energy
        if perturb_needs(c) is not None and self.e_star is None:
            raise UsageError(
                "perturb.energy: a {ratio: [...]} grid needs E* of each "
                "packing: pass --deltac DELTAC.zarr"
            )
        if grid.kind == "ratio":
            bad = ~np.isfinite(self.e_star)
            if bad.any():
                raise UsageError(
                    f"perturb.energy: packing {packs[np.argmax(bad)]} has no "
                    "finite δ_c (no contact ever changes), so no E* for a ratio; "
                    "give energies in ε"
                )
            scale = self.e_star / self.n_backbone  # E*/N′: ratio → ε_p [ε per particle]
        else:
            scale = np.ones(len(packs))
        self.energy = np.repeat(scale[:, None] * grid.values[None, :], c.repeats, axis=1)
        self.omega_max = np.sqrt(g["lambda_max"][...][packs])
        common.check_user_step(c, packs, self.omega_max)
        return self._tasks(potential_id(meta["config"]["pack"]["potential"]))

    def _e_star(self, deltac_path, meta):
        """E* (P,) [ε] of the chosen packings from the deltac store, or None without one."""
        if deltac_path is None:
            return None
        gd = common.open_deltac_of(self, deltac_path, meta)
        return packing_e_star(self.g["omega"][...][self.packs], gd["delta_c"][...][self.packs])

    def _tasks(self, pot):
        """One task per run; slot (packing row, run column). A packing's arrays are read
        once and shared by its runs' tasks."""
        g, c, tasks = self.g, self.c, []
        seeds = g["seed"][...]
        for a, p in enumerate(self.packs):
            have = self.present[a]
            vec, om = self.vectors(p, have), g["omega"][p][have]
            base = (
                *common.packing_geometry(g, p),
                pot,
                c,
                vec,
                g["rattler"][p],
                om,
            )
            for r, eps in enumerate(self.energy[a]):
                e, rep = divmod(r, c.repeats)
                tasks.append(
                    Task(f"p{p}-e{e}-r{rep}", base + (float(eps), (int(seeds[p]), e, rep)), (a, r))
                )
        return tasks

    def reduce(self, w, results):
        c = self.c
        P, R = self.energy.shape
        D = 2 * int(self.n_backbone.max())
        sums = {
            "sum_u": w.create(
                "sum_u", (P, R, D), "f8", ("packing", "run", "coord"), (1, 1, D), fill_value=0.0
            )
        }
        for n in ("sum_uu", "sum_vv"):
            sums[n] = w.create(
                n,
                (P, R, D, D),
                "f8",
                ("packing", "run", "coord", "coord_j"),
                (1, 1, D, D),
                fill_value=0.0,
            )
        res = {k: np.full((P, R), v) for k, v in RUN_FIELDS.items()}
        for t, r in results:
            a, j = t.slot
            d = len(r["sum_u"])
            for k in res:
                res[k][a, j] = r[k]
            pad = np.zeros(D)
            pad[:d] = r["sum_u"]
            sums["sum_u"][a, j] = pad
            for n in ("sum_uu", "sum_vv"):
                block = np.zeros((D, D))
                block[:d, :d] = r[n]
                sums[n][a, j] = block
        dims = ("packing", "run")
        for k, v in res.items():
            w.array(k, v, dims, chunks=(P, R))
        w.array("energy", self.energy, dims, chunks=(P, R))
        reason = flag_reasons(res["energy_error"], c.energy_tol, bool(c.dt), res["escaped"])
        common.write_flags(w, reason, dims, (P, R), FLAG_REASONS)
        self._coordinates(w)
        return self._metrics(res, reason)

    def _coordinates(self, w):
        """Packing, run and mode coordinates and the harmonic modes of the packings."""
        c, g, packs = self.c, self.g, self.packs
        P, R = self.energy.shape
        K, N = int(self.present.sum(1).max()), g["rattler"].shape[1]
        levels = c.energy.values
        w.array("packing", np.asarray(packs, np.int64), ("packing",))
        w.array("seed", g["seed"][...][packs], ("packing",))
        w.array("run", np.arange(R, dtype=np.int64), ("run",))
        w.array("run_level", np.arange(R, dtype=np.int64) // c.repeats, ("run",))
        w.array("run_repeat", np.arange(R, dtype=np.int64) % c.repeats, ("run",))
        units = (
            ("1", "energy grid E/E* (total energy over the packing's E*)")
            if c.energy.kind == "ratio"
            else ("epsilon", "energy grid eps_p per backbone particle")
        )
        w.array("level", levels, ("level",), attrs={"units": units[0], "long_name": units[1]})
        w.array("mode", np.arange(1, K + 1, dtype=np.int64), ("mode",))
        w.array("present", self.present[:, :K], ("packing", "mode"), chunks=(P, K))
        w.array("omega", g["omega"][...][packs][:, :K], ("packing", "mode"), chunks=(P, K))
        vec = w.create(
            "vectors",
            (P, K, N, 2),
            "f8",
            ("packing", "mode", "particle", "xy"),
            chunks=(1, 16, N, 2),
            fill_value=0.0,
        )
        for a, p in enumerate(packs):
            vec[a] = g["vectors"][p][:K]
        w.array("rattler", g["rattler"][...][packs], ("packing", "particle"), chunks=(P, N))
        w.array("n_backbone", self.n_backbone.astype(np.int64), ("packing",))
        w.array("omega_max", self.omega_max, ("packing",))
        if self.e_star is not None:
            w.array("E_star", self.e_star, ("packing",))

    def _metrics(self, res, reason):
        c = self.c
        P, R = reason.shape
        return {
            "initial": "thermal",
            "runs": P * R,
            "packings": P,
            "levels": int(c.energy.values.size),
            "repeats": c.repeats,
            "energy_kind": c.energy.kind,
            "energy_error": common.worst(res["energy_error"].ravel()),
            "flagged": int((reason != 0).sum()),
            "escaped": int(res["escaped"].sum()),
            "changed": int(res["changed"].sum()),
            "flag_reasons": common.flag_counts(reason, FLAG_REASONS),
            "refined": int((res["refinements"] > 0).sum()),
            "dt_min": -common.worst(-res["dt"].ravel()),
            "samples_min": int(res["samples"][~res["escaped"]].min(initial=0)),
            "wall_per_task_median": float(np.nanmedian(res["wall"])),
        }

    def summary(self, m, wall):
        c = self.c
        flagged = common.flagged_text(m)
        refined = f", step refined in {m['refined']}" if m["refined"] else ""
        err = (
            f"≤ {m['energy_error']:.1e}"
            if np.isfinite(m["energy_error"])
            else "n/a (every run escaped)"
        )
        return (
            f"perturb: {m['runs']} thermal runs ({m['packings']} packings × {m['levels']} "
            f"energies × {m['repeats']} repeats), n = {c.oscillations} periods of ω_min, "
            f"{c.contact}, {c.integrator}; energy error {err}{flagged}{refined}; network "
            f"changed in {m['changed']}; wall {wall:.2f} s → {self.out}"
        )
