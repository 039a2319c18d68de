"""Energy, forces, pressure and contacts of a disk configuration.

Forces F_i = −∂V/∂x_i [ε/σ]; the virial W = −Σ_pairs r V′(r) [ε] gives the pressure
p = W / (2 L²) [ε/σ²] (2D, positive for repulsion). Pairs come from ``neighbors.build_pairs``.
"""

import numpy as np
from numba import njit

from .neighbors import pair_vector
from .potentials import HERTZ, SPRING, pair_terms


@njit(cache=True, inline="always")
def pair_geometry(pos, L, diam, pairs, p):
    """Geometry of pair entry p: (i, j, dx, dy, s, r²) with (dx, dy) = x_j − x_i + shift·L [σ]
    the image separation (``neighbors.pair_vector``) and s = σ_ij = (d_i + d_j)/2 [σ]."""
    i = pairs[p, 0]
    j = pairs[p, 1]
    dx, dy = pair_vector(pos, L, pairs, p)
    return i, j, dx, dy, 0.5 * (diam[i] + diam[j]), dx * dx + dy * dy


@njit(cache=True)
def energy_forces(pos, L, diam, pairs, pot, forces):
    """Total pair energy, virial and forces of a configuration.

    pos (N, 2) float64 [σ], L box side [σ], diam (N,) [σ], pairs (P, 4) int64 from
    ``build_pairs``, pot potential id; ``forces`` (N, 2) float64 is overwritten with
    F_i = −∂V/∂x_i [ε/σ]. Returns (V [ε], W = −Σ r V′(r) [ε], contacts = image pairs with
    r < σ_ij). The loop is compiled once per potential (a constant ``pot`` folds
    ``pair_terms``' branches: 25% faster at N = 1920).
    """
    if pot == SPRING:
        return _energy_forces(pos, L, diam, pairs, SPRING, forces)
    if pot == HERTZ:
        return _energy_forces(pos, L, diam, pairs, HERTZ, forces)
    return _energy_forces(pos, L, diam, pairs, pot, forces)


@njit(cache=True, inline="always")
def _energy_forces(pos, L, diam, pairs, pot, forces):
    forces[:] = 0.0
    e = 0.0
    w = 0.0
    nc = 0
    for p in range(pairs.shape[0]):
        i, j, dx, dy, s, r2 = pair_geometry(pos, L, diam, pairs, p)
        if r2 >= s * s:
            continue
        r = np.sqrt(r2)
        v, dv, _ = pair_terms(pot, r, s)
        e += v
        w -= dv * r
        nc += 1
        fx = dv * dx / r
        fy = dv * dy / r
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[j, 0] -= fx
        forces[j, 1] -= fy
    return e, w, nc


@njit(cache=True)
def max_force(forces):
    """Largest per-particle |F_i| [ε/σ] of forces (N, 2) float64: the force-balance residual."""
    m = 0.0
    for i in range(forces.shape[0]):
        f = forces[i, 0] ** 2 + forces[i, 1] ** 2
        if f > m:
            m = f
    return np.sqrt(m)


@njit(cache=True)
def contact_mask(pos, L, diam, pairs):
    """(P,) bool: pair entry overlaps (r < σ_ij), i.e. is a contact; pos (N, 2) [σ], L [σ],
    diam (N,) [σ], pairs (P, 4) int64 from ``build_pairs``."""
    out = np.zeros(pairs.shape[0], dtype=np.bool_)
    for p in range(pairs.shape[0]):
        _, _, _, _, s, r2 = pair_geometry(pos, L, diam, pairs, p)
        out[p] = r2 < s * s
    return out


def pressure(w, L):
    """Pressure p = W / (2 L²) [ε/σ²] of a 2D box of side L [σ] from the virial W [ε]."""
    return w / (2.0 * L * L)
