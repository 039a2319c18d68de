"""The analytic Hessian equals a central finite difference of the kernel's forces.

Float64 sets the floor: a pair distance carries a rounding error δr ≈ 1e-16 σ, so a force
difference over a step h has relative error ~δr/h, while h must stay below the smallest
|r − σ_ij| of the perturbed particle (else a contact opens or closes inside the stencil and V″
jumps). At Δφ = 1e-8 overlaps reach ~1e-10 σ, so each column gets its own step, a power of two
(x ± h exact) ≤ 2^-20, with the particle moved to the origin and its neighbours unwrapped
around it (pair vectors then carry no ulp(L) error). Hertz (V″ ∝ u^½) is curved on the scale of
the overlap itself. Each column is the slope of a least-squares cubic through 2M + 1 force
evaluations on [−h, h], which absorbs the O(h²) curvature and averages the rounding noise. The
tolerance is 1e-6 of the largest entry, or the float64 floor 8 ε σ/h for a column forced to a
step h below ~1e-10 σ by a near-zero overlap (seen at Δφ = 1e-8: overlaps of 3.5e-11 σ).
"""

import numpy as np
import pytest

from jamcli.physics.interactions.forces import energy_forces
from jamcli.physics.interactions.hessian import hessian_csr
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import HERTZ, RLJ, SPRING

SKIN = 0.3


M = 16  # stencil points each side


def _forces(q, L, diam, pairs, pot):
    f = np.zeros_like(q)
    energy_forces(q, L, diam, pairs, pot, f)
    return f


def fd_hessian(pos, L, diam, pot):
    """(2N, 2N) −∂F/∂x by central differences, the analytic H at the same geometry, and the
    (2N,) step used for each column [σ]."""
    n = pos.shape[0]
    steps = np.zeros(2 * n)
    fd = np.zeros((2 * n, 2 * n))
    an = np.zeros((2 * n, 2 * n))
    frac = 0.1 if pot == HERTZ else 0.5
    for b in range(n):
        q = pos - pos[b]
        q -= L * np.round(q / L)  # b at the origin, neighbours unwrapped around it
        pairs = build_pairs(q, L, diam, SKIN)
        H, _ = hessian_csr(q, L, diam, pairs, pot)
        an[:, 2 * b : 2 * b + 2] = H[:, 2 * b : 2 * b + 2].toarray()
        mine = (pairs[:, 0] == b) | (pairs[:, 1] == b)
        pm = pairs[mine]
        d = q[pm[:, 1]] - q[pm[:, 0]] + pm[:, 2:] * L
        gap = np.abs(np.hypot(d[:, 0], d[:, 1]) - 0.5 * (diam[pm[:, 0]] + diam[pm[:, 1]]))
        h = 2.0 ** min(-20, int(np.floor(np.log2(frac * gap.min()))))
        ts = h * np.arange(-M, M + 1) / M  # exact multiples of a power of two
        for a in range(2):
            F = np.empty((ts.size, 2 * n))
            for m, t in enumerate(ts):
                qt = q.copy()
                qt[b, a] += t
                F[m] = _forces(qt, L, diam, pairs, pot).ravel()
            # least-squares cubic in t: the slope is −H[:, 2b+a]; fitting all 2M + 1 points
            # averages the rounding noise and the cubic term absorbs the O(h²) curvature
            V = np.vander(ts / h, 4, increasing=True)
            coef = np.linalg.lstsq(V, F, rcond=None)[0]
            fd[:, 2 * b + a] = -coef[1] / h
            steps[2 * b + a] = h
    return fd, an, steps


@pytest.mark.parametrize("pot", [SPRING, HERTZ, RLJ])
@pytest.mark.parametrize("n", [12, 58])
@pytest.mark.parametrize("dphi", [1e-8, 1e-4, 1e-1])
def test_hessian_matches_finite_difference(packings, pot, n, dphi):
    p = packings.ms(n, dphi, pot)
    fd, an, steps = fd_hessian(p["positions"], p["box"], p["diameters"], pot)
    scale = np.abs(an).max()
    assert scale > 0
    err = np.abs(fd - an).max(axis=0) / scale  # per column, relative to the largest entry
    # 1e-6, except where float64 itself forbids it: a column whose particle has a contact
    # with overlap ~1e-11 σ must use h < overlap, and forces carry ~1e-16 σ·V″ rounding
    floor = 8.0 * np.finfo(float).eps / steps
    bad = err > np.maximum(1e-6, floor)
    assert not bad.any(), (
        f"FD relative error {err.max():.2e} in columns {np.flatnonzero(bad)} (steps {steps[bad]})"
    )
    # and the analytic matrix is symmetric and annihilates the translations
    pairs = build_pairs(p["positions"], p["box"], p["diameters"], 0.0)
    H, _ = hessian_csr(p["positions"], p["box"], p["diameters"], pairs, pot)
    assert abs(H - H.T).max() <= 1e-15 * scale
    t = np.zeros((2 * n, 2))
    t[0::2, 0] = t[1::2, 1] = 1.0
    assert np.abs(H @ t).max() <= 1e-13 * scale
