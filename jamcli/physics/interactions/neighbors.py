"""Periodic neighbour lists for disks in a square box of side L.

A pair entry is (i, j, sx, sy): the separation vector used everywhere is

    r_ij = x_j − x_i + (sx, sy) · L,

with *unwrapped* positions x (they may leave [0, L) during a minimisation; the integer image
shift makes the vector exact and unambiguous). Each unordered pair of images appears once, so
boxes smaller than twice the interaction range (N ≈ 4–12) are handled exactly, including a disk
touching two images of the same neighbour. Lists include every pair closer than
σ_ij + skin; they stay valid until some particle has moved more than skin/2 since the build
(``max_displacement``) or the box has been rescaled.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def _grown(buf):
    """``buf`` (P, 4) copied into one of twice the rows (the pair buffer is full), element by
    element: numba's array-to-array assignment would compile its shape-mismatch message, seconds
    of string formatting code on a cold cache."""
    new = np.empty((2 * buf.shape[0], 4), dtype=np.int64)
    for p in range(buf.shape[0]):
        for c in range(4):
            new[p, c] = buf[p, c]
    return new


@njit(cache=True, inline="always")
def _put(buf, n, i, j, sx, sy):
    """Row n of the pair buffer = (i, j, sx, sy). It returns nothing: the caller rebinds the
    buffer only when it grows (``_grown``), since handing the array back on every entry made
    numba count references per pair, 3/4 of a build."""
    buf[n, 0] = i
    buf[n, 1] = j
    buf[n, 2] = sx
    buf[n, 3] = sy


@njit(cache=True)
def build_pairs(pos, L, diam, skin):
    """(P, 4) int64 array of (i, j, sx, sy) for all image pairs with |r_ij| < σ_ij + skin.

    pos (N, 2) unwrapped positions [σ]; L box side [σ]; diam (N,) [σ]; skin ≥ 0 [σ].
    Uses a cell list when the box holds at least 3 cells of the interaction range, else an
    exhaustive search over images.
    """
    n = pos.shape[0]
    dmax = 0.0
    for i in range(n):
        if diam[i] > dmax:
            dmax = diam[i]
    rc = dmax + skin
    buf = np.empty((max(16, 8 * n), 4), dtype=np.int64)
    cnt = 0
    nc = int(L // rc)
    if nc >= 3:
        wrapped = np.empty((n, 2))
        img = np.empty((n, 2), dtype=np.int64)
        cell = np.empty(n, dtype=np.int64)
        for i in range(n):
            for d in range(2):
                w = np.floor(pos[i, d] / L)
                img[i, d] = np.int64(w)
                wrapped[i, d] = pos[i, d] - w * L
            cx = min(int(wrapped[i, 0] / L * nc), nc - 1)
            cy = min(int(wrapped[i, 1] / L * nc), nc - 1)
            cell[i] = cx * nc + cy
        head = -np.ones(nc * nc, dtype=np.int64)
        nxt = -np.ones(n, dtype=np.int64)
        for i in range(n):
            nxt[i] = head[cell[i]]
            head[cell[i]] = i
        offs = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [-1, 1]])
        for cx in range(nc):
            for cy in range(nc):
                a = cx * nc + cy
                for o in range(5):
                    b = ((cx + offs[o, 0]) % nc) * nc + (cy + offs[o, 1]) % nc
                    i = head[a]
                    while i >= 0:
                        j = nxt[i] if o == 0 else head[b]
                        while j >= 0:
                            dx = wrapped[j, 0] - wrapped[i, 0]
                            dy = wrapped[j, 1] - wrapped[i, 1]
                            sx = -np.round(dx / L)
                            sy = -np.round(dy / L)
                            dx += sx * L
                            dy += sy * L
                            c = 0.5 * (diam[i] + diam[j]) + skin
                            if dx * dx + dy * dy < c * c:
                                if cnt == buf.shape[0]:
                                    buf = _grown(buf)
                                _put(
                                    buf,
                                    cnt,
                                    i,
                                    j,
                                    np.int64(sx) - img[j, 0] + img[i, 0],
                                    np.int64(sy) - img[j, 1] + img[i, 1],
                                )
                                cnt += 1
                            j = nxt[j]
                        i = nxt[i]
    else:
        m = int(np.ceil(rc / L)) + 1
        for i in range(n):
            for j in range(i, n):
                bx = -np.round((pos[j, 0] - pos[i, 0]) / L)
                by = -np.round((pos[j, 1] - pos[i, 1]) / L)
                c = 0.5 * (diam[i] + diam[j]) + skin
                for ax in range(-m, m + 1):
                    for ay in range(-m, m + 1):
                        sx = np.int64(bx) + ax
                        sy = np.int64(by) + ay
                        if i == j and not (sx > 0 or (sx == 0 and sy > 0)):
                            continue
                        dx = pos[j, 0] - pos[i, 0] + sx * L
                        dy = pos[j, 1] - pos[i, 1] + sy * L
                        if dx * dx + dy * dy < c * c:
                            if cnt == buf.shape[0]:
                                buf = _grown(buf)
                            _put(buf, cnt, i, j, sx, sy)
                            cnt += 1
    return buf[:cnt].copy()


@njit(cache=True)
def max_displacement(pos, ref):
    """Largest |x_i − ref_i| over particles [σ]."""
    m = 0.0
    for i in range(pos.shape[0]):
        dx = pos[i, 0] - ref[i, 0]
        dy = pos[i, 1] - ref[i, 1]
        d = dx * dx + dy * dy
        if d > m:
            m = d
    return np.sqrt(m)


@njit(cache=True)
def pair_vector(pos, L, pairs, p):
    """Separation r_ij = x_j − x_i + s L of pair entry p, as (dx, dy)."""
    i = pairs[p, 0]
    j = pairs[p, 1]
    return (pos[j, 0] - pos[i, 0] + pairs[p, 2] * L, pos[j, 1] - pos[i, 1] + pairs[p, 3] * L)
