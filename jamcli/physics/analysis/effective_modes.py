"""Effective vibrational modes from the dynamics: covariances of a run, K ê = ω² C ê.

A run on the backbone gives displacements u(t) = R(t) − R⁰ and velocities v(t), each (2N′,)
in the ordering (x_1, y_1, x_2, …) of ``nve.System`` [σ, √(ε/m)]. Its time averages give

    C = ⟨(u − ū)(u − ū)ᵀ⟩ [σ²],   K = ⟨v vᵀ⟩ [ε/m],

and the effective modes solve the generalised symmetric problem K ê = ω² C ê on the complement
of the two uniform translations (reflected away exactly as in ``eigen``). For a harmonic system
u = Σ_k a_k cos(ω_k t + φ_k) e_k, time averages give C = Σ a_k²/2 e_k e_kᵀ and
K = Σ a_k² ω_k²/2 e_k e_kᵀ (cross terms average out when the ω_k are distinct), so
K e_k = ω_k² C e_k for every amplitude: the effective modes are the harmonic ones whatever the
energy distribution. A cross term of two modes averages to zero only as
sin(Δω T)/(Δω T), so over a run of T = n periods of the slowest mode the error of C and K of an
exactly harmonic (deterministic, quasi-periodic) run falls like 1/n — faster than the 1/√n of a
chaotic, sampled one. ``thermal_start`` builds the paper's "dynamic steady state" start: equal
energy in every mode, random phases.

Moments are accumulated in place (``Moments.add``, BLAS syrk on a block of samples), so memory
is two (2N′)² matrices: 2 × 8 (2N′)² bytes, 215 MB at N′ = 1834.
"""

import numpy as np
import scipy.linalg as sla
from scipy.linalg.blas import dsyrk

from ..harmonic.eigen import reduce_translations, reflect_vectors


def thermal_start(modes, omega, energy, rng):
    """Initial (u, v) (2N′,) with energy ``energy`` [ε] split equally over the K given modes.

    modes (K, 2N′) orthonormal harmonic eigenvectors (translations excluded), omega (K,) their
    frequencies [√(ε/m)/σ], rng a numpy Generator. Mode k gets E_k = energy/K in harmonic
    energy ½ ω_k² a_k² and phase φ_k uniform on [0, 2π):
    u = Σ a_k cos φ_k e_k, v = −Σ a_k ω_k sin φ_k e_k, a_k = √(2 E_k)/ω_k (unit masses).
    """
    modes = np.asarray(modes, float)
    omega = np.asarray(omega, float)
    if modes.ndim != 2 or modes.shape[0] != omega.size:
        raise ValueError(f"modes {modes.shape} do not match {omega.size} frequencies")
    if not np.all(np.isfinite(omega)) or np.any(omega <= 0.0):
        raise ValueError("thermal start needs positive finite frequencies for every mode")
    if not (np.isfinite(energy) and energy > 0.0):
        raise ValueError(f"energy must be positive and finite, got {energy}")
    phase = rng.uniform(0.0, 2.0 * np.pi, omega.size)
    a = np.sqrt(2.0 * energy / omega.size) / omega
    return (a * np.cos(phase)) @ modes, (-a * omega * np.sin(phase)) @ modes


class Moments:
    """Running sums Σ u, Σ uuᵀ, Σ vvᵀ over samples of one run; D = 2N′ coordinates.

    ``add(U, V)`` takes a block of S samples, U, V (S, D); the lower triangles of the (D, D)
    sums are updated in place by BLAS syrk (no (D, D) temporary).
    """

    def __init__(self, dim):
        self.dim = int(dim)
        self.count = 0
        self.sum_u = np.zeros(self.dim)
        self.sum_v = np.zeros(self.dim)
        self.sum_uu = np.zeros((self.dim, self.dim), order="F")
        self.sum_vv = np.zeros((self.dim, self.dim), order="F")

    @classmethod
    def from_sums(cls, count, sum_u, sum_uu, sum_vv):
        """Moments of stored sums: count samples, Σu (D,), Σuuᵀ and Σvvᵀ (D, D) (the lower
        triangle is read; a full symmetric matrix will do). Σv is not kept (K is ⟨v vᵀ⟩)."""
        mom = cls.__new__(cls)
        mom.dim, mom.count = len(sum_u), int(count)
        mom.sum_u = np.asarray(sum_u, float)
        mom.sum_v = None
        mom.sum_uu, mom.sum_vv = np.asarray(sum_uu, float), np.asarray(sum_vv, float)
        return mom

    def add(self, U, V):
        U = np.asarray(U, float)
        V = np.asarray(V, float)
        if U.ndim != 2 or U.shape[1] != self.dim or V.shape != U.shape:
            raise ValueError(f"samples {U.shape}, {V.shape} do not match dimension {self.dim}")
        self.count += U.shape[0]
        self.sum_u += U.sum(0)
        self.sum_v += V.sum(0)
        # C ← αAᵀA + βC with trans=1 on a C-ordered (S, D) block is the Fortran (D, S) A
        for X, acc in ((U, self.sum_uu), (V, self.sum_vv)):
            out = dsyrk(1.0, np.asfortranarray(X), beta=1.0, c=acc, trans=1, lower=1, overwrite_c=1)
            if out is not acc:  # syrk must have worked in place on the Fortran array
                acc[...] = out

    def covariances(self):
        """(ū (D,), C (D, D), K (D, D)): displacement covariance about the mean, ⟨v vᵀ⟩."""
        if self.count < 2:
            raise ValueError(f"need at least 2 samples, have {self.count}")
        n = float(self.count)
        ubar = self.sum_u / n
        C = _symmetric(self.sum_uu) / n - np.outer(ubar, ubar)
        K = _symmetric(self.sum_vv) / n
        return ubar, C, K


def _symmetric(lower):
    """Full symmetric matrix from one whose lower triangle holds the values."""
    return np.tril(lower) + np.tril(lower, -1).T


def effective_modes(C, K):
    """Effective frequencies and modes of covariances C [σ²], K [ε/m] (D, D), D = 2N′.

    Solves K′ y = ω² C′ y on the complement of the translations (C′, K′ reduced as in
    ``eigen``) and maps back, ê = Q [0, 0, y] normalised to unit length. Returns
    omega_eff (D − 2,) ascending [√(ε/m)/σ] and vectors (D − 2, D) unit rows. Raises
    ValueError if C′ is not positive definite (a coordinate that never moved).
    """
    D = C.shape[0]
    nb = D // 2
    Cr, wx, wy = reduce_translations(np.array(C, dtype=float), nb)
    Kr, _, _ = reduce_translations(np.array(K, dtype=float), nb)
    try:
        lam, Y = sla.eigh(Kr, Cr, check_finite=False)
    except np.linalg.LinAlgError as exc:
        raise ValueError(
            f"displacement covariance is singular: some direction never moved ({exc})"
        ) from None
    V = np.zeros((D, Y.shape[1]))
    V[2:] = Y
    reflect_vectors(V, wx)
    reflect_vectors(V, wy)
    V /= np.linalg.norm(V, axis=0)
    return np.sqrt(np.maximum(lam, 0.0)), np.ascontiguousarray(V.T)


def generalised_residual(C, K, omega_eff, vectors):
    """Backward error of K ê = ω² C ê: max_j ‖P(K − ω_j² C) ê_j‖ / (‖K‖_F + ω_j² ‖C‖_F).

    C, K (D, D); omega_eff (K′,), vectors (K′, D) unit rows from ``effective_modes``; P
    removes the two uniform translations (the problem is solved on their complement). A
    stable solve gives ~ D × machine epsilon. C and K are first scaled by one power of two
    that brings max|K| near 1: exact, so the ratio is unchanged, but the norms of a run at
    tiny energy (K ~ 1e-300 ε/m: squares underflow to 0, 0/0) stay finite."""
    e = -np.frexp(np.max(np.abs(K), initial=0.0))[1]
    C, K = np.ldexp(C, e), np.ldexp(K, e)
    V = np.asarray(vectors, float).T
    R = K @ V - (C @ V) * np.square(omega_eff)
    for axis in (0, 1):  # P = I − Σ t tᵀ, t the unit translation along x / y
        t = np.zeros(C.shape[0])
        t[axis::2] = 1.0 / np.sqrt(C.shape[0] // 2)
        R -= np.outer(t, t @ R)
    scale = np.linalg.norm(K) + np.square(omega_eff) * np.linalg.norm(C)
    return float(np.max(np.linalg.norm(R, axis=0) / scale, initial=0.0))


def overlaps(harmonic, effective):
    """Best overlap and spread of each harmonic mode over the effective ones.

    harmonic (K, D), effective (K′, D) unit rows. O_kj = (ê_k · ê_eff,j)². Returns
    best (K,) = max_j O_kj and participation (K,) = (Σ_j O_kj)² / Σ_j O_kj² — 1 when the
    harmonic mode is one effective mode, m when it is spread evenly over m of them.
    """
    O = np.square(np.asarray(harmonic, float) @ np.asarray(effective, float).T)
    s = O.sum(1)
    return O.max(1), s * s / np.square(O).sum(1)


def mean_shift(ubar):
    """max over particles |ū_i| [σ] of the mean displacement ū (2N′,) from R⁰."""
    u = np.asarray(ubar, float).reshape(-1, 2)
    return float(np.sqrt((u * u).sum(1)).max(initial=0.0))
