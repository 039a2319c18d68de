"""`modes` stage: rattler removal, analytic dynamical matrix, eigenfrequencies and eigenmodes.

For each packing: rattlers (< 3 contacts, iteratively) are removed, the dynamical matrix is
built from the analytic Hessian of the packing's potential, the two uniform translations are
projected out exactly, and the selected modes k (1-based, ascending ω) are computed. A packing
with a negative eigenvalue or an extra zero mode is flagged ``ok = false`` with the reason.

Absent modes. A packing has n_modes = 2N′ − 2 modes (N′ backbone disks), and N′ differs
between the packings of an ensemble, so the mode axis (K,) runs to the largest count (or is the
selection). ``present`` (M, K) bool says which (packing, mode) entries hold a result: mode k
exists in packing m (k ≤ n_modes[m]) and packing m was computed (not failed in `pack`). Absent
entries are NaN in ``omega``/``eigenvalue`` and zero in ``vectors``; every downstream stage
skips them, stores NaN there and carries ``present`` on. A selection with a mode that no
packing has is refused (exit 2, naming the mode counts); one that only some packings lack is
run, and the summary says how many entries are absent.
"""

import time

import numpy as np

from ..errors import UsageError
from ..physics.api import build_pairs, contact_mask, find_rattlers, normal_modes, potential_id
from .common import copy_packings, read_packings, worst
from .runner import Stage, Task

#: modes per chunk of the stored ``vectors`` (1, VECTOR_CHUNK, N, 2). One mode per chunk
#: (3662 files at N = 1920) took 3.2 s to write against 0.49 s for 16 (one core); reading a
#: single mode then decodes 16 (0.3 s against 0.19 s for every 16th mode of N = 1920), and 16
#: is perturb's MODES_PER_TASK. docs/benchmarks.md §5.
VECTOR_CHUNK = 16


def one_packing(pos, L, diam, pot, select, zero_tol):
    """Normal modes of one packing as a dict of arrays (``physics.harmonic.eigen.normal_modes``)."""
    t0 = time.perf_counter()
    res = normal_modes(pos, L, diam, pot, select=select, zero_tol=zero_tol)
    res["wall"] = time.perf_counter() - t0
    return res


def mode_count(pos, L, diam):
    """2N′ − 2: the number of vibrational modes of a packing's backbone (rattlers removed
    iteratively as in ``normal_modes``); cheap next to the eigensolve."""
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    diam = np.ascontiguousarray(diam, dtype=np.float64)
    pairs = build_pairs(pos, float(L), diam, 0.0)
    rattler, _ = find_rattlers(pos.shape[0], pairs, contact_mask(pos, float(L), diam, pairs))
    return max(2 * int((~rattler).sum()) - 2, 0)


def check_selection(select, counts, path):
    """Refuse a selection with a mode that none of the packings (mode ``counts``) has."""
    if select is None or not counts.size or select[-1] <= counts.max():
        return
    lo, hi = int(counts.min()), int(counts.max())
    have = (
        f"the packing of {path} has {hi} modes"
        if counts.size == 1
        else f"the {counts.size} packings of {path} have {lo} to {hi} modes"
        if lo < hi
        else f"each of the {counts.size} packings of {path} has {hi} modes"
    )
    raise UsageError(
        f"modes.select asks for mode {int(select[-1])}, but {have} (2N′ − 2, N′ "
        f"the disks left after removing rattlers): select within 1-{hi}"
        + (" (a mode only some packings lack is stored as absent)" if lo < hi else "")
    )


class Modes(Stage):
    """Tasks: one packing each. Error: the eigen-residual and the orthonormality defect."""

    name = "modes"
    carries = ("pack",)

    @property
    def task(self):  # looked up when the stage runs (a test may replace it)
        return one_packing

    def prepare(self, pack_path):
        g, meta = self.open(pack_path, "pack")
        self.pk = pk = read_packings(g)
        M = pk["ok"].size
        pot = potential_id(meta["config"]["pack"]["potential"])
        self.todo = todo = [m for m in range(M) if pk["ok"][m]]
        select = self.c.select
        check_selection(
            select,
            np.array(
                [mode_count(pk["positions"][m], pk["box"][m], pk["diameters"][m]) for m in todo],
                np.int64,
            ),
            pack_path,
        )
        return [
            Task(
                f"packing-{m}",
                (
                    pk["positions"][m],
                    float(pk["box"][m]),
                    pk["diameters"][m],
                    pot,
                    select,
                    self.c.zero_tol,
                ),
                m,
            )
            for m in todo
        ]

    def reduce(self, w, results):
        pk, todo, select = self.pk, self.todo, self.c.select
        M, N = pk["diameters"].shape
        kmax = max([int(r["mode"].size) for _, r in results] or [0])
        modes = np.arange(1, kmax + 1) if select is None else select
        K = modes.size
        copy_packings(w, pk)
        w.array("mode", modes.astype(np.int64), ("mode",), chunks=(max(K, 1),))
        vec = w.create(
            "vectors",
            (M, K, N, 2),
            "f8",
            ("packing", "mode", "particle", "xy"),
            chunks=(1, VECTOR_CHUNK, N, 2),
            fill_value=0.0,
        )
        a = _gather(results, M, K, N, vec)
        failures = {str(m): "packing failed in `pack`" for m in range(M) if not pk["ok"][m]}
        failures.update(a.pop("failures"))
        ok, ints, errs = a["ok"], a["ints"], a["errs"]
        w.array("omega", a["omega"], ("packing", "mode"), chunks=(1, max(K, 1)))
        w.array("eigenvalue", a["lam"], ("packing", "mode"), chunks=(1, max(K, 1)))
        w.array("rattler", a["rattler"], ("packing", "particle"), chunks=(1, N))
        present = modes[None, :] <= ints["n_modes"][:, None]  # n_modes = -1: not computed
        w.array("present", present, ("packing", "mode"), chunks=(1, max(K, 1)))
        for name, v in ints.items():
            w.array(name, v, ("packing",), chunks=(M,))
        for name in ("residual", "orthonormality", "lambda_min", "lambda_max"):
            w.array(name, errs[name], ("packing",), chunks=(M,))
        w.array("ok", ok, ("packing",), chunks=(M,))
        self.counts = ints["n_modes"][todo]
        return {
            "packings": M,
            "ok": int(ok.sum()),
            "failures": failures,
            "modes": int(K),
            "present": int(present.sum()),
            "absent": int((~present[todo]).sum()),
            "eigen_residual": worst(errs["residual"][ok]),
            "orthonormality": worst(errs["orthonormality"][ok]),
            "wall_per_packing_median": float(np.nanmedian(errs["wall"])) if todo else float("nan"),
        }

    def summary(self, m, wall):
        M, ok, absent, counts = m["packings"], m["ok"], m["absent"], self.counts
        gaps = (
            f" ({absent} absent: the packings have {counts.min()} to {counts.max()} modes)"
            if absent
            else ""
        )
        skipped, not_ms = M - len(self.todo), len(self.todo) - ok
        return (
            f"modes: {ok}/{M} packings MS, {m['modes']} modes{gaps}"
            f"{f', {skipped} packing(s) that failed in `pack` skipped' if skipped else ''}"
            f"{f', {not_ms} not MS (see jamcli info)' if not_ms else ''}; "
            f"eigen-residual ≤ {m['eigen_residual']:.1e}, orthonormality ≤ "
            f"{m['orthonormality']:.1e}; wall {wall:.2f} s → {self.out}"
        )


def _gather(results, M, K, N, vec):
    """The packings' results as (M, K) / (M, N) / (M,) arrays; eigenvectors into ``vec``."""
    omega, lam = np.full((M, K), np.nan), np.full((M, K), np.nan)
    rattler = np.zeros((M, N), bool)
    ints = {k: np.full(M, -1, np.int64) for k in ("n_contacts", "n_backbone", "n_modes")}
    errs = {
        k: np.full(M, np.nan)
        for k in ("residual", "orthonormality", "lambda_min", "lambda_max", "wall")
    }
    ok, failures = np.zeros(M, bool), {}
    for t, r in results:
        m, k = t.slot, r["mode"].size
        omega[m, :k], lam[m, :k], rattler[m] = r["omega"], r["eigenvalues"], r["rattler"]
        for name in ints:
            ints[name][m] = r[name]
        for name in errs:
            errs[name][m] = r[name]
        ok[m] = bool(r["ok"])
        if not ok[m]:
            failures[str(m)] = str(r["reason"])
        if k:
            vec[m, :k] = r["vectors"]
    return {
        "omega": omega,
        "lam": lam,
        "rattler": rattler,
        "ints": ints,
        "errs": errs,
        "ok": ok,
        "failures": failures,
    }


def run(cfg, pack_path, out, force=False, quiet=False):
    """Run the stage on the pack store at ``pack_path``; return the summary line."""
    return Modes(cfg, out, force, quiet).run(pack_path)
