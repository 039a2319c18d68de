"""Part of the spectrum of a packing's backbone dynamical matrix by shift-invert Lanczos, and the
exact number of modes below a frequency (Sylvester's law of inertia).

Units and layout as in ``eigen.normal_modes``: λ = ω² [ε/(mσ²)], unit masses; the backbone is
what ``rattlers.find_rattlers`` leaves, H (2N′, 2N′) its analytic Hessian (``hessian_csr``, the
contacts with rattlers dropped, so H t = 0 for the unit translations t_x, t_y); vectors (K, N, 2)
with zeros on rattlers and the largest-magnitude component of each vector positive.

Factorisation. F(σ) is SuperLU's LU of H − σI in symmetric mode (``permc_spec`` MMD on AᵀA + A,
``diag_pivot_thresh`` 0, ``SymmetricMode``): a symmetric permutation PᵀAP = L U with diagonal
pivots (checked: ``perm_r == perm_c``), so U = D Lᵀ and PᵀAP = L D Lᵀ. One F(σ) serves both uses:

* **Count.** A is congruent to D, so (Sylvester) the number of negative eigenvalues of H − σI is
  the number of negative pivots. The two translations (λ = 0 to rounding) are among them for
  σ > 0, so the modes (k = 1 … 2N′ − 2) with λ_k < σ number ``neg − 2`` for σ > 0 and ``neg`` for
  σ < 0; near σ = 0 the translations' sign is rounding, which the third check below refuses.
  It relies on the LDLᵀ being backward stable, which pivoting on the diagonal does not guarantee
  for an indefinite matrix: a tiny pivot can make the factors grow, and then the count is that of
  a matrix far from H − σI. Failure is detected instead of returned: ``InertiaError`` when a pivot
  is off the diagonal or not finite, when the solve's normwise backward error
  η = ‖A z − b‖/(‖A‖‖z‖ + ‖b‖) on random b exceeds ``BACKWARD_TOL``, or when an eigenvalue of H
  lies within ``SAFETY``·max(η, ε)·‖A‖ of σ (found by a short Lanczos on F(σ)⁻¹): the count is then
  exact for a matrix within rounding of H − σI but may differ from H − σI's by the modes at σ.
  On element growth ``checked_factor`` retries another ordering, then a nearby σ′ with no
  eigenvalue between σ and σ′ (so the count is the same), before giving up.
* **Solve.** Lanczos (ARPACK ``eigsh``, ``tol`` 0) on OP = P F(σ)⁻¹ P, P = I − t_x t_xᵀ − t_y t_yᵀ.
  As H P = P H, OP has eigenvalues 1/(λ_k − σ) on the modes and 0 on the translations, which are
  never among the largest |1/(λ − σ)|: the translations are deflated exactly whatever σ (even for
  σ just below 0, where H − σI is nearly singular only along them). The Ritz vectors are projected
  with P once more and refined by Rayleigh–Ritz with H on their span, so they are orthonormal
  and orthogonal to t_x, t_y to rounding; λ are the Rayleigh quotients.

Completeness. Every returned set of modes is checked with the count: the number of modes between
two gap points equals the number found, else more Lanczos vectors are asked for (then
``RuntimeError``). ARPACK may otherwise miss a copy of a (near-)degenerate eigenvalue.

Degeneracy. Modes k, k + 1 are one cluster when λ_{k+1} − λ_k ≤ ``DEGEN_TOL``·λ_max: eigenvectors
are determined only to ~ε λ_max/gap (dense or sparse alike), so within a cluster only the subspace
is meaningful. A selection is never cut inside a cluster: the lowest K extend to the end of the
K-th mode's cluster, a window to the ends of its edge clusters. ``cluster`` numbers the clusters,
``degenerate`` flags modes in a cluster of two or more.

MS check. As the dense path (``eigen.ms_check``): λ_1 > ZERO_TOL·λ_max, λ_max from Lanczos on H
(the same call as ``normal_modes``). λ_1 is computed with shift σ = −τλ_max below it; the counts of
negative (λ < −τλ_max) and zero (|λ| < τλ_max) modes are exact (inertia) where needed.

Solver choice. scipy's own SuperLU and ARPACK, nothing new to install. CHOLMOD (scikit-sparse)
and PRIMME were not measured: neither is installed, and CHOLMOD's LDLᵀ of an indefinite matrix
(a window inside the spectrum) has the same no-pivoting caveat as SuperLU's symmetric mode, so it
would change the constant, not the method. ``benchmarks/sparse_modes.py`` measures this path
against the dense one (docs/benchmarks.md).
"""

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..interactions.forces import contact_mask
from ..interactions.hessian import hessian_csr
from ..interactions.neighbors import build_pairs
from ..interactions.rattlers import find_rattlers
from .eigen import (
    ZERO_TOL,
    _orthonormality,
    lambda_max_estimate,
    ms_check,
    reduced_matrix,
    reflect_vectors,
    translation_reflectors,
)

#: modes k, k+1 belong to one cluster when λ_{k+1} − λ_k ≤ DEGEN_TOL · λ_max
DEGEN_TOL = 1e-8
#: largest accepted normwise backward error of a solve with F(σ)
BACKWARD_TOL = 1e-8
#: an eigenvalue within SAFETY · max(η, ε) · ‖A‖ of σ makes the count ambiguous
SAFETY = 1e3
#: SuperLU column orderings tried in turn for a stable LDLᵀ (a structured matrix, e.g. a
#: lattice's, can meet a tiny pivot under one ordering and not under another)
ORDERINGS = ("MMD_AT_PLUS_A", "COLAMD")
_EPS = np.finfo(float).eps


class InertiaError(RuntimeError):
    """The LDLᵀ of H − σI cannot be trusted for an exact count (see the module docstring)."""


class AmbiguousCount(InertiaError):
    """An eigenvalue of H lies within the factorisation's error of σ."""


class EmptyWindow(ValueError):
    """A frequency window that holds no modes."""


def backbone_hessian(pos, L, diam, pot, pairs=None):
    """The backbone's dynamical matrix as in ``normal_modes``: dict H (2N′, 2N′) CSR, dof (2N′,)
    indices into the 2N coordinates, rattler (N,) bool, nb N′, nc backbone contacts."""
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    diam = np.ascontiguousarray(diam, dtype=np.float64)
    if pairs is None:
        pairs = build_pairs(pos, float(L), diam, 0.0)
    pairs = np.ascontiguousarray(pairs, dtype=np.int64)
    touching = contact_mask(pos, float(L), diam, pairs)
    rattler, nc = find_rattlers(pos.shape[0], pairs, touching)
    keep = ~rattler
    nb = int(keep.sum())
    bb = touching & keep[pairs[:, 0]] & keep[pairs[:, 1]]
    H, dof = hessian_csr(pos, float(L), diam, pairs[bb], pot, keep=keep)
    return dict(H=H, dof=dof, rattler=rattler, nb=nb, nc=int(nc))


def _project(Y, nb):
    """Y − T (Tᵀ Y) in place: the translations removed (Y (2N′,) or (2N′, K))."""
    s = 1.0 / np.sqrt(nb)
    Y[0::2] -= s * (s * Y[0::2].sum(0))
    Y[1::2] -= s * (s * Y[1::2].sum(0))
    return Y


class Factor:
    """F(σ): the symmetric-mode LDLᵀ of H − σI (module docstring); ``solve``, ``count``."""

    def __init__(self, H, sigma, lam_max, permc_spec=ORDERINGS[0]):
        n = H.shape[0]
        self.H, self.sigma, self.nb = H, float(sigma), n // 2
        self.A = (H - self.sigma * sp.identity(n, format="csr")).tocsc()
        self.lu = spla.splu(
            self.A, permc_spec=permc_spec, diag_pivot_thresh=0.0, options=dict(SymmetricMode=True)
        )
        self.norm = max(abs(lam_max - self.sigma), abs(self.sigma))
        self._count = None

    def solve(self, b):
        return self.lu.solve(b)

    def op(self):
        """P F(σ)⁻¹ P as a LinearOperator (the translations deflated)."""
        nb = self.nb

        def mv(x):
            return _project(self.lu.solve(_project(np.array(x, dtype=float).ravel(), nb)), nb)

        return spla.LinearOperator(self.A.shape, matvec=mv, dtype=float)

    def backward_error(self, nprobe=2):
        """max over random b of ‖A z − b‖/(‖A‖‖z‖ + ‖b‖), z = F⁻¹ b (2-norms, ‖A‖ = max|λ − σ|)."""
        rng = np.random.default_rng(1)
        b = rng.standard_normal((self.A.shape[0], nprobe))
        z = self.lu.solve(b)
        r = self.A @ z - b
        return float(
            (
                np.linalg.norm(r, axis=0)
                / (self.norm * np.linalg.norm(z, axis=0) + np.linalg.norm(b, axis=0))
            ).max()
        )

    def negatives(self):
        """Negative eigenvalues of H − σI (translations included), or ``InertiaError``."""
        lu, s = self.lu, self.sigma
        if not np.array_equal(lu.perm_r, lu.perm_c):
            raise InertiaError(f"sigma = {s:.6e}: SuperLU pivoted off the diagonal")
        d = lu.U.diagonal()
        if not np.all(np.isfinite(d)) or np.any(d == 0.0):
            raise InertiaError(f"sigma = {s:.6e}: a zero or non-finite pivot")
        eta = self.backward_error()
        if not eta <= BACKWARD_TOL:
            raise InertiaError(
                f"sigma = {s:.6e}: LDL^T backward error {eta:.1e} > "
                f"{BACKWARD_TOL:.0e} (element growth)"
            )
        nu = spla.eigsh(
            spla.LinearOperator(self.A.shape, matvec=self.lu.solve, dtype=float),
            k=1,
            which="LM",
            tol=1e-3,
            v0=np.random.default_rng(2).standard_normal(self.A.shape[0]),
            return_eigenvectors=False,
        )[0]
        self.dist = dist = 1.0 / abs(nu)
        self.bound = bound = SAFETY * max(eta, _EPS) * self.norm
        if dist <= bound:
            raise AmbiguousCount(
                f"sigma = {s:.6e}: an eigenvalue within {dist:.1e} of sigma "
                f"(<= {bound:.1e}): the count is ambiguous there"
            )
        return int((d < 0.0).sum())

    def count(self):
        """Modes (translations excluded) with λ < σ. Near σ = 0 the translations are the
        eigenvalues at σ, so the guard of ``negatives`` refuses |σ| ≲ SAFETY ε λ_max."""
        if self._count is None:
            self._count = self.negatives() - (2 if self.sigma > 0.0 else 0)
        return self._count


def checked_factor(H, sigma, lam_max):
    """A ``Factor`` whose count is that at σ: F(σ) with the orderings of ``ORDERINGS`` in turn;
    if each shows element growth, F(σ′) at σ′ = σ ± 1e-9·4^j λ_max, accepted only when no
    eigenvalue lies between σ and σ′ (its distance to the nearest eigenvalue exceeds |σ′ − σ|
    plus its error bound). An eigenvalue at σ itself raises ``AmbiguousCount``."""
    err = None
    for j in range(12):
        s = sigma if j == 0 else sigma + (-1) ** j * 1e-9 * 4.0 ** ((j - 1) // 2) * lam_max
        for spec in ORDERINGS:
            F = Factor(H, s, lam_max, spec)
            try:
                F.count()
            except AmbiguousCount:
                if j == 0:
                    raise
                break
            except InertiaError as exc:
                err = exc
                continue
            if j == 0 or F.dist > abs(s - sigma) + F.bound:
                return F
            break
    raise err


def count_below(H, sigma, lam_max=None):
    """Exact number of modes of the backbone matrix H with λ < σ (Sylvester's law of inertia on
    the LDLᵀ of H − σI; module docstring for what it relies on and ``InertiaError``)."""
    lam_max = lambda_max_estimate(H) if lam_max is None else lam_max
    return checked_factor(H, sigma, lam_max).count()


def modes_below(pos, L, diam, pot, omega, pairs=None):
    """Exact number of vibrational modes of a packing with ω_k < ω (ω > 0 [√(ε/m)/σ])."""
    if not (np.isfinite(omega) and omega > 0.0):
        raise ValueError(f"omega must be a positive finite frequency, got {omega}")
    H = backbone_hessian(pos, L, diam, pot, pairs)["H"]
    return count_below(H, float(omega) ** 2)


def _clusters(lam, lam_max, tol=DEGEN_TOL):
    """Cluster labels (K,) int64 of sorted λ: a new cluster where the gap exceeds tol·λ_max."""
    if lam.size == 0:
        return np.zeros(0, np.int64)
    return np.concatenate([[0], np.cumsum(np.diff(lam) > tol * lam_max)]).astype(np.int64)


def _lanczos(F, k, nb):
    """(λ ascending, Y (2N′, k) orthonormal ⟂ t) of the k modes nearest σ: shift-invert Lanczos
    on P F⁻¹ P, then Rayleigh–Ritz with H on the span. OP has rank 2N′ − 2, so ARPACK (k < ncv
    ≤ rank) takes k ≤ 2N′ − 3; more (a tiny backbone) is the dense solve of ``reduced_matrix``."""
    nmodes = 2 * nb - 2
    if k >= nmodes:
        lam, U = sla.eigh(reduced_matrix(F.H, nb)[0])
        Y = np.zeros((2 * nb, nmodes))
        Y[2:] = U
        for w in translation_reflectors(nb):
            reflect_vectors(Y, w)
        return lam, Y
    v0 = _project(np.random.default_rng(0).standard_normal(2 * nb), nb)
    _, Y = spla.eigsh(
        F.A,
        k=k,
        sigma=F.sigma,
        which="LM",
        OPinv=F.op(),
        v0=v0,
        tol=0.0,
        ncv=min(max(2 * k + 1, 20), nmodes),
    )
    Q, _ = np.linalg.qr(_project(Y, nb))
    lam, U = sla.eigh(Q.T @ (F.H @ Q))
    return lam, _project(Q @ U, nb)


class _Solver:
    """A packing's backbone, λ_max and factorisations (cached by σ)."""

    def __init__(self, bk, zero_tol=ZERO_TOL):
        self.H, self.nb = bk["H"], bk["nb"]
        self.nmodes = max(2 * self.nb - 2, 0)
        self.lam_max = lambda_max_estimate(self.H)
        self.tau = zero_tol * abs(self.lam_max)
        self._f = {}

    def factor(self, sigma):
        if sigma not in self._f:
            self._f[sigma] = checked_factor(self.H, sigma, self.lam_max)
        return self._f[sigma]

    def count(self, sigma):
        return self.factor(sigma).count()

    def below_spectrum(self):
        """A shift σ < λ_1 (σ = −τλ_max unless there are negative modes) and n_negative."""
        sigma = -self.tau
        n_neg = self.count(sigma)
        if n_neg:
            gersh = float(abs(self.H).sum(1).max())  # |λ| ≤ max row sum
            while self.count(sigma):
                sigma = max(10.0 * sigma, -1.01 * gersh)
        return sigma, n_neg

    def nearest(self, sigma, k):
        """Lanczos for the k modes nearest σ, k capped at the mode count."""
        return _lanczos(self.factor(sigma), min(k, self.nmodes), self.nb)

    def edge_count(self, sigma, outward):
        """(σ′, count at σ′): σ moved ``outward`` (−1 down, +1 up) in steps of 1e-12 λ_max while
        an eigenvalue sits at it (a window edge on a mode: the mode is taken in)."""
        for _ in range(10):
            try:
                return sigma, self.count(sigma)
            except AmbiguousCount:
                sigma += outward * ZERO_TOL * abs(self.lam_max)
        return sigma, self.count(sigma)

    def gap_count(self, lo, hi):
        """Exact count at the midpoint of two consecutive computed eigenvalues."""
        return self.count(0.5 * (lo + hi))


def _lowest(S, K):
    """Modes 1 … K′ (K′ ≥ K the end of mode K's cluster) and σ below λ_1; checked by the count."""
    sigma, n_neg = S.below_spectrum()
    k = K + max(4, K // 10)
    for _ in range(6):
        lam, Y = S.nearest(sigma, k)
        cl = _clusters(lam, S.lam_max)
        end = int(np.flatnonzero(cl == cl[K - 1])[-1]) + 1  # K′
        if end == S.nmodes or (end < lam.size and S.gap_count(lam[end - 1], lam[end]) == end):
            return lam[:end], Y[:, :end], n_neg
        k = min(2 * k, S.nmodes)
    raise RuntimeError(f"Lanczos did not find the lowest {K} modes (count check failed)")


def _window(S, lo, hi):
    """Modes with λ in [lo, hi] and the edge clusters; (mode numbers, λ, Y). An edge on a mode
    (within the count's resolution) moves outward past it."""
    lo, n_lo = S.edge_count(lo, -1)
    hi, n_hi = S.edge_count(hi, +1)
    n_in = n_hi - n_lo
    if n_in == 0:
        raise EmptyWindow(
            f"the window lambda in [{lo:.6e}, {hi:.6e}] holds no modes ({n_lo} modes lie below it)"
        )
    c = 0.5 * (lo + hi)
    k = n_in + max(4, n_in // 10)
    for _ in range(6):
        lam, Y = S.nearest(c, k)
        inside = np.flatnonzero((lam >= lo) & (lam <= hi))
        if inside.size == n_in:
            cl = _clusters(lam, S.lam_max)
            i0 = int(np.flatnonzero(cl == cl[inside[0]])[0])
            i1 = int(np.flatnonzero(cl == cl[inside[-1]])[-1]) + 1
            m0 = n_lo - (inside[0] - i0)  # modes below the returned set
            m1 = n_hi + (i1 - 1 - inside[-1])
            # a computed neighbour beyond each edge cluster (else its extent is unknown), and
            # the count at the gap when the cluster reaches past the window edge
            ok_lo = m0 == 0 or (
                i0 > 0 and (i0 == inside[0] or S.gap_count(lam[i0 - 1], lam[i0]) == m0)
            )
            ok_hi = m1 == S.nmodes or (
                i1 < lam.size and (i1 - 1 == inside[-1] or S.gap_count(lam[i1 - 1], lam[i1]) == m1)
            )
            if ok_lo and ok_hi:
                return np.arange(m0 + 1, m1 + 1, dtype=np.int64), lam[i0:i1], Y[:, i0:i1]
        if k >= S.nmodes:
            break
        k = min(2 * k, S.nmodes)
    raise RuntimeError(f"Lanczos did not find the {n_in} modes of the window (count check)")


def sparse_modes(
    pos, L, diam, pot, lowest=None, window=None, zero_tol=ZERO_TOL, pairs=None, empty_ok=False
):
    """Part of the spectrum of a packing: the ``lowest`` K modes, or the modes with ω in
    ``window`` = (ω_lo, ω_hi) [√(ε/m)/σ], 0 ≤ ω_lo < ω_hi (λ = ω² below ZERO_TOL λ_max counts
    from ZERO_TOL λ_max: zero modes are not vibrations). Exactly one of the two.

    Returns the dict of ``normal_modes`` (mode 1-based numbers of the returned modes, ascending;
    eigenvalues, omega, vectors (K, N, 2), rattler, n_backbone, n_contacts, n_modes, lambda_min,
    lambda_max, residual, orthonormality, ok, reason, solver) and cluster (K,) int64 labels,
    degenerate (K,) bool (module docstring). ``ValueError`` for a bad selection (K < 1 or above
    the mode count; a window that is negative, of zero width or holds no modes — with
    ``empty_ok`` the last gives K = 0 modes instead, the rest of the dict filled).
    """
    if (lowest is None) == (window is None):
        raise ValueError("give exactly one of lowest=K or window=(omega_lo, omega_hi)")
    if window is not None:
        w_lo, w_hi = (float(w) for w in window)
        if not (np.isfinite(w_lo) and np.isfinite(w_hi) and 0.0 <= w_lo < w_hi):
            raise ValueError(
                f"a window needs 0 <= omega_lo < omega_hi (finite), got [{w_lo}, {w_hi}]"
            )
    elif int(lowest) != lowest or lowest < 1:
        raise ValueError(f"lowest must be a positive integer, got {lowest}")
    bk = backbone_hessian(pos, L, diam, pot, pairs)
    n, nb = len(bk["rattler"]), bk["nb"]
    nmodes = max(2 * nb - 2, 0)
    out = dict(
        rattler=bk["rattler"],
        n_backbone=nb,
        n_contacts=bk["nc"],
        n_modes=nmodes,
        lambda_min=np.nan,
        lambda_max=np.nan,
        ok=False,
        reason="",
    )
    if nmodes < 1:
        raise ValueError(f"the backbone of {nb} particle(s) has no vibrational modes")
    if lowest is not None and lowest > nmodes:
        raise ValueError(
            f"lowest = {lowest} modes asked for, but the backbone has {nmodes} "
            f"(2N' - 2, N' = {nb} disks without rattlers)"
        )
    S = _Solver(bk, zero_tol)
    lam, Y, n_neg = _lowest(S, int(lowest) if lowest is not None else 1)
    lam1 = float(lam[0])
    n_zero = 0 if lam1 > S.tau else S.count(S.tau) - n_neg
    out["lambda_min"], out["lambda_max"] = lam1, S.lam_max
    out["ok"], out["reason"] = ms_check(lam1, S.lam_max, n_neg, n_zero, zero_tol)
    if lowest is not None:
        mode = np.arange(1, lam.size + 1, dtype=np.int64)
        out["solver"] = f"lanczos-si[1..{lam.size}]"
    else:
        lo = max(w_lo * w_lo, S.tau)
        hi = w_hi * w_hi
        if hi <= lo:
            raise ValueError(
                f"the window [{w_lo}, {w_hi}] lies within the zero modes (omega^2 <= {S.tau:.1e})"
            )
        try:
            mode, lam, Y = _window(S, lo, hi)
        except EmptyWindow:
            if not empty_ok:
                raise
            mode, lam, Y = np.zeros(0, np.int64), np.zeros(0), np.zeros((2 * nb, 0))
        out["solver"] = f"lanczos-si[{mode[0]}..{mode[-1]}]" if mode.size else "lanczos-si[]"
    big = np.argmax(np.abs(Y), axis=0)
    Y *= np.where(Y[big, np.arange(Y.shape[1])] < 0.0, -1.0, 1.0)
    res = S.H @ Y - Y * lam
    out["residual"] = float(np.sqrt((res * res).sum(0)).max(initial=0.0) / abs(S.lam_max))
    out["orthonormality"] = _orthonormality(Y, nb)
    K = lam.size
    vec = np.zeros((K, n, 2))
    vec.reshape(K, 2 * n)[:, bk["dof"]] = Y.T
    cl = _clusters(lam, S.lam_max)
    with np.errstate(invalid="ignore"):
        omega = np.where(lam >= 0.0, np.sqrt(np.maximum(lam, 0.0)), np.nan)
    out.update(
        mode=mode,
        eigenvalues=lam,
        omega=omega,
        vectors=vec,
        cluster=cl,
        degenerate=np.bincount(cl)[cl] > 1,
    )
    return out
