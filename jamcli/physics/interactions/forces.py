"""Energy, forces, pressure and contacts of a disk configuration.

Forces F_i = −∂V/∂x_i [ε/σ]; the virial W = −Σ_pairs r V′(r) [ε] gives the pressure
p = W / (2 L²) [ε/σ²] (2D, positive for repulsion). Pairs come from ``neighbors.build_pairs``.
"""

import numpy as np
from numba import njit

from .neighbors import pair_vector
from .potentials import HERTZ, SPRING, force_terms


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
    r < σ_ij). Builds the pair table (``pair_table``) and runs ``table_energy_forces``; a
    caller that evaluates one list many times (FIRE) keeps the table instead.
    """
    table = table_buffers(pairs.shape[0])
    m = pair_table(L, diam, pairs, *table)
    return table_energy_forces(pos, m, *table, pot, forces)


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


@njit(cache=True)
def table_buffers(cap):
    """Preallocated pair table (``pair_table``) of at most ``cap`` entries: (ii, jj) uint32
    (unsigned: no negative-index wraparound in the force loop), (shx, shy, s, s2, inv_s)
    float64."""
    return (
        np.empty(cap, np.uint32),
        np.empty(cap, np.uint32),
        np.empty(cap),
        np.empty(cap),
        np.empty(cap),
        np.empty(cap),
        np.empty(cap),
    )


@njit(cache=True)
def pair_table(L, diam, pairs, ii, jj, shx, shy, s, s2, inv_s):
    """Fill the structure-of-arrays table of ``pairs`` (P, 4) from ``build_pairs``, in list
    order: particles ii, jj, image shift (shx, shy) = (sx, sy)·L [σ], s = σ_ij, s2 = σ_ij²,
    inv_s = 1/σ_ij (the values ``pair_geometry`` derives for every entry at every call).
    Returns P."""
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        ii[p] = i
        jj[p] = j
        shx[p] = pairs[p, 2] * L
        shy[p] = pairs[p, 3] * L
        sp = 0.5 * (diam[i] + diam[j])
        s[p] = sp
        s2[p] = sp * sp
        inv_s[p] = 1.0 / sp
    return pairs.shape[0]


@njit(cache=True)
def table_energy_forces(pos, m, ii, jj, shx, shy, s, s2, inv_s, pot, forces):
    """V [ε], W = −Σ r V′(r) = −Σ g r² [ε], contacts (image pairs with r < σ_ij) and
    ``forces`` (N, 2) overwritten with F_i = −∂V/∂x_i [ε/σ], over the first m entries of a pair
    table (``pair_table``). σ_ij, 1/σ_ij and the image shift are read, not re-derived, the
    indices are unsigned (no wraparound), and a contact costs one √ and one division
    (``potentials.force_terms``). The loop is compiled once per potential (a constant ``pot``
    folds the branches: 25% faster at N = 1920)."""
    if pot == SPRING:
        return _table_energy_forces(pos, m, ii, jj, shx, shy, s, s2, inv_s, SPRING, forces)
    if pot == HERTZ:
        return _table_energy_forces(pos, m, ii, jj, shx, shy, s, s2, inv_s, HERTZ, forces)
    return _table_energy_forces(pos, m, ii, jj, shx, shy, s, s2, inv_s, pot, forces)


@njit(cache=True, inline="always")
def _table_energy_forces(pos, m, ii, jj, shx, shy, s, s2, inv_s, pot, forces):
    forces[:] = 0.0
    e = 0.0
    w = 0.0
    nc = 0
    for p in range(m):
        i = ii[p]
        j = jj[p]
        dx = pos[j, 0] - pos[i, 0] + shx[p]
        dy = pos[j, 1] - pos[i, 1] + shy[p]
        r2 = dx * dx + dy * dy
        if r2 >= s2[p]:
            continue
        v, g = force_terms(pot, np.sqrt(r2), s[p], inv_s[p])
        e += v
        w -= g * r2
        nc += 1
        fx = g * dx
        fy = g * dy
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[j, 0] -= fx
        forces[j, 1] -= fy
    return e, w, nc
