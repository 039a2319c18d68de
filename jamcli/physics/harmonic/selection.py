"""Which modes of a packing to compute, and with which solver: the one entry point of the
``modes`` stage for every selection (``Selection``) and solver (dense | sparse | auto).

Selections (mode numbers k are 1-based, ascending ω, over the 2N′ − 2 modes of the backbone):

* ``all``: every mode (dense only);
* ``list``: the given mode numbers (dense only; ``eigen.normal_modes``, MRRR for a prefix);
* ``lowest`` K: modes 1 … K′, K′ ≥ K the end of mode K's degenerate cluster;
* ``window`` (ω_lo, ω_hi) [√(ε/m)/σ]: the modes with ω in the window and their edge clusters
  (zero modes, λ ≤ ``zero_tol``·λ_max, are no vibrations: the window starts above them); a
  window may hold no modes of a packing (K = 0).

Both solvers return the same modes for ``lowest`` and ``window``: the cluster rule is
``sparse_eigen._clusters`` (λ_{k+1} − λ_k ≤ DEGEN_TOL·λ_max) on the dense eigenvalues too. The
sparse path's mode numbers are exact by inertia counts (``sparse_eigen``), the dense path's by
construction. ``auto`` takes the sparse solver for ``lowest`` / ``window`` when the backbone has
at least ``AUTO_SPARSE_MODES`` modes (and, for ``lowest``, K ≤ ``AUTO_SPARSE_FRACTION`` of them),
else the dense one: the crossover measured by ``benchmarks/sparse_modes.py``
(docs/benchmarks.md §8).
"""

import numpy as np

from .choice import choose_solver
from .eigen import ZERO_TOL, normal_modes
from .sparse_eigen import DEGEN_TOL, EmptyWindow, _clusters, backbone_hessian, sparse_modes


def _degenerate(mode, lam, lam_max):
    """(cluster labels, degenerate flags) of the returned modes; two modes are compared only
    where their numbers are consecutive (a ``list`` may leave out a cluster partner)."""
    if lam.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, bool)
    gap = (np.diff(lam) > DEGEN_TOL * lam_max) | (np.diff(mode) != 1)  # ``_clusters``' rule
    cl = np.concatenate([[0], np.cumsum(gap)]).astype(np.int64)
    return cl, np.bincount(cl)[cl] > 1


def _subset(r, keep):
    """``normal_modes`` result ``r`` restricted to the entries ``keep`` of its mode axis."""
    for k in ("mode", "eigenvalues", "omega", "vectors"):
        r[k] = r[k][keep]
    return r


def _dense_lowest(pos, L, diam, pot, K, zero_tol, n_modes):
    """Modes 1 … K′ by the dense solver (MRRR prefix), K′ the end of mode K's cluster."""
    top = min(K + 8, n_modes)
    while True:
        r = normal_modes(pos, L, diam, pot, select=np.arange(1, top + 1), zero_tol=zero_tol)
        cl = _clusters(r["eigenvalues"], r["lambda_max"])
        end = int(np.flatnonzero(cl == cl[K - 1])[-1]) + 1
        if end < top or top == n_modes:
            return _subset(r, slice(0, end))
        top = min(2 * top, n_modes)


def _dense_window(pos, L, diam, pot, window, zero_tol):
    """Modes with ω in ``window`` and their edge clusters, by the dense solver (all modes)."""
    r = normal_modes(pos, L, diam, pot, zero_tol=zero_tol)
    lam = r["eigenvalues"]
    lo = max(window[0] ** 2, zero_tol * abs(r["lambda_max"]))
    inside = np.flatnonzero((lam >= lo) & (lam <= window[1] ** 2))
    if inside.size == 0:
        return _subset(r, slice(0, 0))
    cl = _clusters(lam, r["lambda_max"])
    i0 = int(np.flatnonzero(cl == cl[inside[0]])[0])
    i1 = int(np.flatnonzero(cl == cl[inside[-1]])[-1]) + 1
    return _subset(r, slice(i0, i1))


def packing_modes(pos, L, diam, pot, sel, solver="auto", zero_tol=ZERO_TOL):
    """The modes ``sel`` (``Selection``) of one packing by ``solver`` (``SOLVERS``).

    Returns the dict of ``eigen.normal_modes`` (mode, eigenvalues, omega, vectors (K, N, 2),
    rattler, n_backbone, n_contacts, n_modes, lambda_min, lambda_max, residual, orthonormality,
    ok, reason, solver: the LAPACK driver or ``lanczos-si[a..b]``) with ``degenerate`` (K,) bool
    and ``method`` ('dense' | 'sparse'). A ``list`` keeps ``normal_modes``' layout (numbers a
    packing lacks stay in ``mode`` with NaN); the other kinds return only existing modes
    (``lowest`` K of a packing with fewer modes: all of them).
    """
    n_modes = 0
    if sel.kind in ("lowest", "window"):
        n_modes = max(2 * int((~backbone_hessian(pos, L, diam, pot)["rattler"]).sum()) - 2, 0)
    method = choose_solver(solver, sel, n_modes)
    if sel.kind in ("all", "list") or n_modes == 0:  # no modes: normal_modes says why
        r = normal_modes(pos, L, diam, pot, select=sel.numbers(), zero_tol=zero_tol)
    elif method == "sparse":
        kw = (
            dict(lowest=min(sel.lowest, n_modes))
            if sel.kind == "lowest"
            else dict(window=sel.window)
        )
        r = sparse_modes(pos, L, diam, pot, zero_tol=zero_tol, empty_ok=True, **kw)
        r.pop("cluster")
    elif sel.kind == "lowest":
        r = _dense_lowest(pos, L, diam, pot, min(sel.lowest, n_modes), zero_tol, n_modes)
    else:
        r = _dense_window(pos, L, diam, pot, sel.window, zero_tol)
    have = r["mode"] <= r["n_modes"]
    lam_max = r["lambda_max"] if np.isfinite(r["lambda_max"]) else 1.0
    deg = np.zeros(r["mode"].size, bool)
    if have.any():
        deg[have] = _degenerate(r["mode"][have], r["eigenvalues"][have], lam_max)[1]
    r.update(degenerate=deg, method=method)
    return r


__all__ = ["EmptyWindow", "packing_modes"]
