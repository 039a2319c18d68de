"""Analytic Hessian of the pair energy, as sparse (row, col, value) triplets.

For a contact with r = |r_ij|, n = r_ij / r, the 2×2 pair block is
K = V″ n nᵀ + (V′/r)(I − n nᵀ)  [ε/σ²];
H_ii += K, H_jj += K, H_ij = H_ji −= K. Coordinates are ordered (x_1, y_1, x_2, y_2, …).
With equal unit masses the dynamical matrix is H itself. Duplicate triplets are summed
by scipy's COO → CSR conversion.
"""

import numpy as np
import scipy.sparse as sp
from numba import njit

from .forces import pair_geometry
from .potentials import pair_terms


@njit(cache=True)
def hessian_triplets(pos, L, diam, pairs, pot):
    """COO triplets of the 2N×2N Hessian ∂²V/∂x∂x [ε/σ²]: 16 entries per overlapping pair.

    pos (N, 2) float64 [σ], L [σ], diam (N,) [σ], pairs (P, 4) int64, pot id. Returns rows,
    cols (M,) int64 and vals (M,) float64, M ≤ 16 P; duplicates are to be summed.
    """
    npair = pairs.shape[0]
    rows = np.empty(16 * npair, dtype=np.int64)
    cols = np.empty(16 * npair, dtype=np.int64)
    vals = np.empty(16 * npair)
    m = 0
    for p in range(npair):
        i, j, dx, dy, s, r2 = pair_geometry(pos, L, diam, pairs, p)
        if r2 >= s * s:
            continue
        r = np.sqrt(r2)
        _, dv, d2v = pair_terms(pot, r, s)
        nx = dx / r
        ny = dy / r
        t = dv / r
        kxx = d2v * nx * nx + t * (1.0 - nx * nx)
        kyy = d2v * ny * ny + t * (1.0 - ny * ny)
        kxy = (d2v - t) * nx * ny
        blk = ((kxx, kxy), (kxy, kyy))
        for a in range(2):
            for b in range(2):
                k = blk[a][b]
                rows[m] = 2 * i + a
                cols[m] = 2 * i + b
                vals[m] = k
                m += 1
                rows[m] = 2 * j + a
                cols[m] = 2 * j + b
                vals[m] = k
                m += 1
                rows[m] = 2 * i + a
                cols[m] = 2 * j + b
                vals[m] = -k
                m += 1
                rows[m] = 2 * j + a
                cols[m] = 2 * i + b
                vals[m] = -k
                m += 1
    return rows[:m], cols[:m], vals[:m]


def hessian_csr(pos, L, diam, pairs, pot, keep=None):
    """Sparse CSR Hessian [ε/σ²] (= the dynamical matrix for unit masses), optionally
    restricted to particles where ``keep`` (N,) bool is True.

    pos (N, 2) float64 [σ], L [σ], diam (N,) [σ], pairs (P, 4) int64, pot id. Returns (H, dof):
    H (2N′, 2N′) scipy CSR float64 with coordinates (x_1, y_1, x_2, …) of the kept disks, dof
    (2N′,) int64 the kept coordinate indices into the 2N vector.
    """
    n = pos.shape[0]
    rows, cols, vals = hessian_triplets(pos, L, diam, pairs, pot)
    H = sp.csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))
    if keep is None:
        return H, np.arange(2 * n)
    dof = np.flatnonzero(np.repeat(np.asarray(keep, bool), 2))
    return H[dof][:, dof].tocsr(), dof
