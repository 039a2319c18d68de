"""Normal modes of a packing: the dynamical matrix on the backbone, translations removed exactly.

Units: eigenvalues λ = ω² [ε/(mσ²)], frequencies ω [√(ε/m)/σ]; unit masses, so the
dynamical matrix D is the Hessian of the energy restricted to the backbone (rattlers removed
iteratively, ``rattlers.find_rattlers``; contacts with rattlers dropped too, so D t = 0 for
the uniform translations t).

Translations. On the 2N′ backbone coordinates (x_1, y_1, x_2, …) the unit translation vectors
t_x, t_y have disjoint supports (x resp. y entries). The Householder reflections
R_a = I − 2 w_a w_aᵀ/|w_a|² with w_x = t_x − e_0, w_y = t_y − e_1 commute, and Q = R_x R_y is a
symmetric orthogonal matrix with Q e_0 = t_x, Q e_1 = t_y. Its remaining 2N′ − 2 columns are an
orthonormal basis of the complement of the translations, so D′ = (Q D Q)[2:, 2:] is D on that
complement — built by two O(N′²) rank-2 updates, no O(N′³) products. Eigenvectors are
v = Q [0, 0, u]ᵀ: orthogonal to t_x, t_y to rounding, whatever D t is.

MS check. D′ has 2N′ − 2 eigenvalues λ_1 ≤ … ≤ λ_{2N′−2}; the packing is mechanically stable
iff λ_1 > τ λ_max with τ = ``ZERO_TOL`` = 1e-12. Rationale: dense symmetric eigensolvers are
backward stable, |δλ| ≲ √(2N′) ε_mach λ_max ≈ 1e-14 λ_max at N′ = 1920, so anything below
1e-12 λ_max is indistinguishable from zero. A genuine floppy mode of a repulsive packing is
pushed *negative* by the stress term Σ (V′/r)|δr_⊥|², of relative size ~ the overlaps
(~Δφ ≥ 1e-8), far above τ. Real MS spring packings at Δφ = 1e-8 have λ_1/λ_max = 7e-3, 1e-4,
7e-6 at N = 12, 58, 240 (seed 1); the ~N⁻² trend puts N = 1920 near 1e-7, still 1e5 τ.
λ_1 < −τ λ_max: "negative eigenvalue"; |λ_1| ≤ τ λ_max:
"extra zero mode".

Solver. All modes: LAPACK divide-and-conquer (``syevd``, scipy driver "evd"). Measured on one
core (OpenBLAS SkylakeX kernels, D′ of 3662², N = 1920; ``benchmarks/modes_deltac.py
--solvers``, docs/benchmarks.md §5): evd 7.3 s, MRRR ("evr") 7.3 s with orthonormality 1e-12
against 8e-15, numpy's syevd 7.3 s, "evx"/"ev" (both QR iteration with all modes) 48 s;
LAPACK's two-stage drivers (``dsyevd_2stage``, 2.1 s for eigenvalues only, not wrapped by scipy)
refuse eigenvectors. Of evd's 7.3 s the Householder tridiagonalisation (``sytrd``, half
memory-bound symmetric matrix-vector products) is 3.3 s. With ``select`` (1-based mode
numbers) whose largest entry is at most ``SUBSET_FRACTION`` of the modes, MRRR computes only
modes 1 … max(select) (``subset_by_index``; the tridiagonalisation is the common cost). Mode 1 is
always computed, so the MS check is the same for every selection. λ_max comes from the solve
when the top mode is computed, else from sparse Lanczos (``eigsh``) on D.
"""

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from ..interactions.forces import contact_mask
from ..interactions.hessian import hessian_csr
from ..interactions.neighbors import build_pairs
from ..interactions.rattlers import find_rattlers

#: |λ| ≤ ZERO_TOL · λ_max counts as a zero mode (see module docstring).
ZERO_TOL = 1e-12
#: subset solver (MRRR) when the highest selected mode is at most this fraction of all modes.
SUBSET_FRACTION = 0.25


def reflect_update(D, w):
    """D ← R D R in place for R = I − 2 w wᵀ/|w|² (D symmetric); O(m²)."""
    beta = 2.0 / (w @ w)
    p = D @ w
    q = beta * p - (0.5 * beta * beta * (w @ p)) * w
    D -= np.outer(w, q)
    D -= np.outer(q, w)


def reflect_vectors(Y, w):
    """Y ← R Y in place for R = I − 2 w wᵀ/|w|²."""
    Y -= np.outer((2.0 / (w @ w)) * w, w @ Y)


def translation_reflectors(nb):
    """w_x, w_y (2N′,) for the reflections mapping e_0 → t_x, e_1 → t_y."""
    m = 2 * nb
    wx = np.zeros(m)
    wy = np.zeros(m)
    wx[0::2] = 1.0 / np.sqrt(nb)
    wy[1::2] = 1.0 / np.sqrt(nb)
    wx[0] -= 1.0
    wy[1] -= 1.0
    return wx, wy


def reduce_translations(D, nb):
    """(D′, w_x, w_y): D′ = (Q D Q)[2:, 2:] (2N′ − 2, 2N′ − 2) contiguous for a dense symmetric
    D (2N′, 2N′), which is overwritten; Q = R_x R_y the translation reflections (module
    docstring); O(N′²)."""
    wx, wy = translation_reflectors(nb)
    reflect_update(D, wx)
    reflect_update(D, wy)
    return np.ascontiguousarray(D[2:, 2:]), wx, wy


def reduced_matrix(H, nb):
    """``reduce_translations`` of the sparse dynamical matrix H (2N′, 2N′)."""
    return reduce_translations(H.toarray(), nb)


def _orthonormality(Y, nb):
    """max |WᵀW − I| for W = [t_x, t_y, Y] (Y (2N′, K) the modes, t the unit translations):
    YᵀY by a symmetric rank-k product (numpy's syrk path, K²·2N′ flops), tᵀY in O(N′K)."""
    G = Y.T @ Y
    G[np.diag_indices_from(G)] -= 1.0
    tY = np.stack([Y[0::2].sum(0), Y[1::2].sum(0)]) / np.sqrt(nb)
    return float(max(np.abs(G).max(initial=0.0), np.abs(tY).max(initial=0.0)))


def ms_check(lam_min, lam_max, n_negative, n_zero, zero_tol=ZERO_TOL):
    """(ok, reason) from the lowest eigenvalue and the counts below ∓τλ_max; reason '' if ok."""
    if not np.isfinite(lam_max) or lam_max <= 0.0:
        return False, f"not MS: largest eigenvalue {lam_max:.3e} is not positive"
    if n_negative > 0:
        return False, (
            f"not MS: {n_negative} negative eigenvalue(s), lowest {lam_min:.3e} "
            f"= {lam_min / lam_max:.2e} lambda_max"
        )
    if n_zero > 0:
        return False, (
            f"not MS: {n_zero} extra zero mode(s) (|lambda| <= {zero_tol:.0e} "
            f"lambda_max), lowest {lam_min:.3e}"
        )
    return True, ""


def lambda_max_estimate(H):
    """λ_max of the symmetric (sparse) H by Lanczos from a fixed start: ``normal_modes`` for a
    subset of the spectrum and the sparse path."""
    rng = np.random.default_rng(0)
    return float(
        spla.eigsh(
            H,
            k=1,
            which="LA",
            tol=0.0,
            v0=rng.standard_normal(H.shape[0]),
            return_eigenvectors=False,
        )[0]
    )


def normal_modes(pos, L, diam, pot, select=None, zero_tol=ZERO_TOL, pairs=None):
    """Eigenmodes of the dynamical matrix of a packing, k = 1 … 2N′ − 2, ascending.

    pos (N, 2) [σ]; L box side [σ]; diam (N,) [σ]; pot potential id; select None (all modes)
    or 1-based mode numbers (sorted and de-duplicated; numbers above 2N′ − 2 give NaN/zeros);
    pairs (P, 4) optional pair entries (default ``build_pairs`` with skin 0; only overlapping
    entries are used — pass a reduced list to drop contacts).

    Returns a dict:
      rattler (N,) bool; n_backbone N′; n_contacts (backbone-backbone contacts);
      n_modes 2N′ − 2; mode (K,) int64; eigenvalues (K,) λ_k = ω_k² [ε/(mσ²)];
      omega (K,) ω_k = √λ_k (NaN where λ_k < 0 or the mode does not exist);
      vectors (K, N, 2) unit eigenvectors, zeros on rattlers; lambda_min (λ_1), lambda_max;
      residual max_k |D v_k − λ_k v_k| / λ_max; orthonormality max |WᵀW − I| with
      W = [t_x, t_y, V] (so it also measures leakage into the translations);
      ok bool, reason str ('' if ok); solver ('evd', or 'evr[1..m]' for a subset).
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    diam = np.ascontiguousarray(diam, dtype=np.float64)
    n = pos.shape[0]
    if pairs is None:
        pairs = build_pairs(pos, float(L), diam, 0.0)
    pairs = np.ascontiguousarray(pairs, dtype=np.int64)
    touching = contact_mask(pos, float(L), diam, pairs)
    rattler, nc = find_rattlers(n, pairs, touching)
    keep = ~rattler
    nb = int(keep.sum())
    nmodes = max(2 * nb - 2, 0)
    bb = touching & keep[pairs[:, 0]] & keep[pairs[:, 1]]
    if select is None:
        mode = np.arange(1, nmodes + 1, dtype=np.int64)
    else:
        mode = np.unique(np.asarray(select, dtype=np.int64).ravel())
        if mode.size and mode[0] < 1:
            raise ValueError(f"mode numbers start at 1, got {mode[0]}")
    K = mode.size
    out = dict(
        rattler=rattler,
        n_backbone=nb,
        n_contacts=int(nc),
        n_modes=nmodes,
        mode=mode,
        eigenvalues=np.full(K, np.nan),
        omega=np.full(K, np.nan),
        vectors=np.zeros((K, n, 2)),
        lambda_min=np.nan,
        lambda_max=np.nan,
        residual=np.nan,
        orthonormality=np.nan,
        ok=False,
        reason="",
        solver="",
    )
    if nmodes < 1:
        out["reason"] = f"not MS: backbone of {nb} particle(s) has no vibrational modes"
        return out

    H, dof = hessian_csr(pos, float(L), diam, pairs[bb], pot, keep=keep)
    Dp, wx, wy = reduced_matrix(H, nb)

    have = mode[mode <= nmodes]
    top = int(have[-1]) if have.size else 1
    if top <= SUBSET_FRACTION * nmodes:
        lam, U = sla.eigh(
            Dp, subset_by_index=[0, top - 1], driver="evr", overwrite_a=True, check_finite=False
        )
        out["solver"] = f"evr[1..{top}]"
    else:
        lam, U = sla.eigh(Dp, driver="evd", overwrite_a=True, check_finite=False)
        out["solver"] = "evd"
    del Dp
    if lam.size == nmodes:
        lam_max = float(lam[-1])
    else:
        lam_max = lambda_max_estimate(H)
    tau = zero_tol * abs(lam_max)
    out["lambda_min"], out["lambda_max"] = float(lam[0]), lam_max
    out["ok"], out["reason"] = ms_check(
        float(lam[0]), lam_max, int((lam < -tau).sum()), int((np.abs(lam) <= tau).sum()), zero_tol
    )

    idx = have - 1  # sorted indices into lam
    lam_k = lam[idx]
    Y = np.zeros((2 * nb, idx.size))
    Y[2:] = U if idx.size == U.shape[1] else U[:, idx]
    del U
    reflect_vectors(Y, wx)
    reflect_vectors(Y, wy)
    # deterministic sign: the largest-magnitude component of each vector is positive
    big = np.argmax(np.abs(Y), axis=0)
    Y *= np.where(Y[big, np.arange(Y.shape[1])] < 0.0, -1.0, 1.0)

    # over the selected modes this packing has (none: residual and orthonormality 0)
    res = H @ Y - Y * lam_k
    out["residual"] = float(np.sqrt((res * res).sum(0)).max(initial=0.0) / abs(lam_max))
    del res
    out["orthonormality"] = _orthonormality(Y, nb)
    k = idx.size  # the existing modes are a prefix of ``mode``
    out["eigenvalues"][:k] = lam_k
    with np.errstate(invalid="ignore"):
        out["omega"][:k] = np.where(lam_k >= 0.0, np.sqrt(np.maximum(lam_k, 0.0)), np.nan)
    out["vectors"].reshape(K, 2 * n)[:k, dof] = Y.T
    return out
