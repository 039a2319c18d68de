"""`modes` stage: rattler removal, analytic dynamical matrix, eigenfrequencies and eigenmodes.

For each packing: rattlers (< 3 contacts, iteratively) are removed, the dynamical matrix is
built from the analytic Hessian of the packing's potential, the two uniform translations are
projected out exactly, and the selected modes k (1-based, ascending ω) are computed. A packing
with a negative eigenvalue or an extra zero mode is flagged ``ok = false`` with the reason.

Selection and solver (``physics.harmonic.selection``): all modes or a list by the dense solver;
the lowest K or a frequency window by either (``modes.solver``; ``auto`` picks by the backbone's
mode count), degenerate clusters whole, mode numbers exact (inertia counts on the sparse path).
``degenerate`` (M, K) flags modes in a cluster of two or more (only their span is determined);
the metrics record the solver of each packing (``solvers``) and the residual and orthonormality
errors as for every selection.

Absent modes. A packing has n_modes = 2N′ − 2 modes (N′ backbone disks), and N′ differs
between the packings of an ensemble, so the mode axis (K,) runs to the largest count (or is the
selection). ``present`` (M, K) bool says which (packing, mode) entries hold a result: mode k
exists in packing m (k ≤ n_modes[m]) and packing m was computed (not failed in `pack`). Absent
entries are NaN in ``omega``/``eigenvalue`` and zero in ``vectors``; every downstream stage
skips them, stores NaN there and carries ``present`` on. A selection with a mode that no
packing has is refused (exit 2, naming the mode counts); one that only some packings lack is
run, and the summary says how many entries are absent. A ``lowest`` or ``window`` selection
gives each packing its own mode numbers (a window's depend on the packing): the mode axis is
their union and ``present`` says which are a packing's.
"""

import time

import numpy as np

from ..errors import UsageError
from ..physics.api import build_pairs, contact_mask, find_rattlers, potential_id
from ..physics.harmonic.selection import packing_modes
from .common import copy_packings, packing_geometry, read_packings, worst
from .runner import Stage, Task

#: modes per chunk of the stored ``vectors`` (1, VECTOR_CHUNK, N, 2). One mode per chunk
#: (3662 files at N = 1920) took 3.2 s to write against 0.49 s for 16 (one core); reading a
#: single mode then decodes 16 (0.3 s against 0.19 s for every 16th mode of N = 1920), and 16
#: is perturb's MODES_PER_TASK. docs/benchmarks.md §5.
VECTOR_CHUNK = 16


def one_packing(pos, L, diam, pot, select, zero_tol, solver="auto"):
    """The modes ``select`` (``harmonic.choice.Selection``) of one packing as a dict of arrays
    (``physics.harmonic.selection.packing_modes``)."""
    t0 = time.perf_counter()
    res = packing_modes(pos, L, diam, pot, select, solver=solver, zero_tol=zero_tol)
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


def check_selection(sel, counts, path):
    """Refuse a selection with a mode that none of the packings (mode ``counts``) has."""
    select = sel.numbers() if sel.kind == "list" else None
    if sel.kind == "lowest" and counts.size:
        select = np.array([sel.lowest])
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

    task_function = "one_packing"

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
                [mode_count(*packing_geometry(pk, m)) for m in todo],
                np.int64,
            ),
            pack_path,
        )
        return [
            Task(
                f"packing-{m}",
                (
                    *packing_geometry(pk, m),
                    pot,
                    select,
                    self.c.zero_tol,
                    self.c.solver,
                ),
                m,
            )
            for m in todo
        ]

    def reduce(self, w, results):
        pk, todo, sel = self.pk, self.todo, self.c.select
        M, N = pk["diameters"].shape
        modes = _mode_axis(sel, results)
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
        a = _gather(results, modes, N, vec)
        failures = {str(m): "packing failed in `pack`" for m in range(M) if not pk["ok"][m]}
        failures.update(a.pop("failures"))
        ok, ints, errs = a["ok"], a["ints"], a["errs"]
        w.array("omega", a["omega"], ("packing", "mode"), chunks=(1, max(K, 1)))
        w.array("eigenvalue", a["lam"], ("packing", "mode"), chunks=(1, max(K, 1)))
        w.array("rattler", a["rattler"], ("packing", "particle"), chunks=(1, N))
        present = a["present"]
        w.array("present", present, ("packing", "mode"), chunks=(1, max(K, 1)))
        w.array("degenerate", a["degenerate"], ("packing", "mode"), chunks=(1, max(K, 1)))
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
            "selection": sel.kind,
            "solver": self.c.solver,
            "solvers": a["solvers"],
            "degenerate": int(a["degenerate"].sum()),
        }

    def summary(self, m, wall):
        M, ok, absent, counts = m["packings"], m["ok"], m["absent"], self.counts
        why = (
            "the packings have their own mode numbers in the window"
            if m["selection"] == "window"
            else f"the packings have {counts.min()} to {counts.max()} modes"
            + (" or clusters ending past K" if m["selection"] == "lowest" else "")
        )
        gaps = f" ({absent} absent: {why})" if absent else ""
        skipped, not_ms = M - len(self.todo), len(self.todo) - ok
        n_sparse = sum(v.startswith("sparse:") for v in m["solvers"].values())
        how = (
            f"{len(m['solvers']) - n_sparse} dense"
            if not n_sparse
            else f"{n_sparse} sparse"
            + (f", {len(m['solvers']) - n_sparse} dense" if n_sparse < len(m["solvers"]) else "")
        )
        deg = f", {m['degenerate']} in degenerate clusters" if m["degenerate"] else ""
        return (
            f"modes: {ok}/{M} packings MS ({how}), {m['modes']} modes{gaps}{deg}"
            f"{f', {skipped} packing(s) that failed in `pack` skipped' if skipped else ''}"
            f"{f', {not_ms} not MS (see jamcli info)' if not_ms else ''}; "
            f"eigen-residual ≤ {m['eigen_residual']:.1e}, orthonormality ≤ "
            f"{m['orthonormality']:.1e}; wall {wall:.2f} s → {self.out}"
        )


def _mode_axis(sel, results):
    """The stored mode numbers (K,): the list; for all, 1 … the largest count; for lowest and
    window, the union of the packings' mode numbers (one result in memory at a time)."""
    if sel.kind == "list":
        return sel.numbers()
    if sel.kind == "all":
        return np.arange(1, max([int(r["n_modes"]) for _, r in results] or [0]) + 1)
    have = [r["mode"][r["mode"] <= r["n_modes"]] for _, r in results]
    return np.unique(np.concatenate(have)).astype(np.int64) if have else np.zeros(0, np.int64)


def _gather(results, modes, N, vec):
    """The packings' results as (M, K) / (M, N) / (M,) arrays on the mode axis ``modes`` (K,);
    eigenvectors into ``vec``, one packing at a time."""
    M, K = vec.shape[:2]
    omega, lam = np.full((M, K), np.nan), np.full((M, K), np.nan)
    present, degenerate = np.zeros((M, K), bool), np.zeros((M, K), bool)
    solvers = {}
    rattler = np.zeros((M, N), bool)
    ints = {k: np.full(M, -1, np.int64) for k in ("n_contacts", "n_backbone", "n_modes")}
    errs = {
        k: np.full(M, np.nan)
        for k in ("residual", "orthonormality", "lambda_min", "lambda_max", "wall")
    }
    ok, failures = np.zeros(M, bool), {}
    for t, r in results:
        m, have = t.slot, r["mode"] <= r["n_modes"]
        col = np.searchsorted(modes, r["mode"][have])  # the packing's modes on the axis
        k = col.size
        cols = slice(col[0], col[0] + k) if k and col[-1] - col[0] == k - 1 else col
        omega[m, cols], lam[m, cols] = r["omega"][have], r["eigenvalues"][have]
        present[m, cols], degenerate[m, cols] = True, r["degenerate"][have]
        rattler[m] = r["rattler"]
        solvers[str(m)] = f"{r['method']}:{r['solver']}"
        for name in ints:
            ints[name][m] = r[name]
        for name in errs:
            errs[name][m] = r[name]
        ok[m] = bool(r["ok"])
        if not ok[m]:
            failures[str(m)] = str(r["reason"])
        if k:
            vec[m, cols] = r["vectors"][have]
    return {
        "present": present,
        "degenerate": degenerate,
        "solvers": solvers,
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
