"""Which modes and which solver a scene asks for (``modes.select``, ``modes.solver``), without
importing numba: the parsed selection, the solver choice and its crossover. ``selection``
computes what this names."""

from typing import NamedTuple

import numpy as np

#: ``auto`` uses the sparse solver from this many backbone modes on (the crossover measured by
#: ``benchmarks/sparse_modes.py``, docs/benchmarks.md §8)
AUTO_SPARSE_MODES = 900
#: ... and, for ``lowest`` K, when K is at most this fraction of the modes (docs/benchmarks.md
#: §8: one measured point, K/n = 0.108)
AUTO_SPARSE_FRACTION = 0.125
SOLVERS = ("auto", "dense", "sparse")
KINDS = ("all", "list", "lowest", "window")


class Selection(NamedTuple):
    """A parsed ``modes.select``: kind (``KINDS``); modes (sorted 1-based numbers, ``list``);
    lowest K (``lowest``); window (ω_lo, ω_hi) [√(ε/m)/σ] (``window``)."""

    kind: str
    modes: tuple[int, ...] = ()
    lowest: int = 0
    window: tuple[float, float] = (0.0, 0.0)

    def numbers(self):
        """The mode numbers of a ``list`` (int64 array), None for every other kind."""
        return np.asarray(self.modes, np.int64) if self.kind == "list" else None


def choose_solver(solver, sel, n_modes):
    """'dense' or 'sparse' for ``solver`` (``SOLVERS``), selection ``sel`` and a backbone of
    ``n_modes`` modes; ValueError for sparse with a selection it cannot compute."""
    if solver == "sparse":
        if sel.kind not in ("lowest", "window"):
            raise ValueError(
                "the sparse solver computes {lowest: K} or {window: [w_lo, w_hi]}, "
                f"not a selection of kind {sel.kind!r}"
            )
        return "sparse"
    if solver == "dense" or sel.kind not in ("lowest", "window"):
        return "dense"
    if n_modes < AUTO_SPARSE_MODES:
        return "dense"
    if sel.kind == "lowest" and sel.lowest > AUTO_SPARSE_FRACTION * n_modes:
        return "dense"
    return "sparse"
