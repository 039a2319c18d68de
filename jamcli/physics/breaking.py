"""Critical amplitudes: the smallest |δ| along ±ê_k at which the contact network changes.

Displacing the packing to R = R⁰ + δ ê_k (linear path, paper Eq. 2) changes the separation of
pair entry (i, j, s) to R⁰_ij + δ e^ij with e^ij = e_j − e_i (the same convention as
r_ij = x_j − x_i + sL in ``neighbors``). The pair touches where |R⁰_ij + δ e^ij|² = σ_ij², i.e.

    a δ² + 2 b δ + c = 0,   a = |e^ij|²,  b = e^ij · R⁰_ij,  c = |R⁰_ij|² − σ_ij²,

with roots δ = (−b ± √(b² − a c))/a. With q = |b| + √(b² − a c) (no cancellation: a sum of
non-negative terms) the small-magnitude root is |δ| = |c|/q, the other q/a ≥ |c|/q.

* An existing contact (c < 0) breaks first at |δ| = |c|/q on the side δ ∝ sign(b) (b = 0: +);
  the other side breaks at q/a, never earlier. This replaces the paper's Eq. 3,
  (|b|/a)(√(1 + |c| a/b²) − 1), which loses all digits for tiny overlaps or b → 0.
* A non-contact (c ≥ 0) touches only if b ≠ 0 and b² ≥ a c, at |δ| = c/q on the approaching
  side δ ∝ −sign(b) (both roots lie on that side; the nearer one is the first touch).
* e^ij = 0 (a = 0, both disks move alike, or a disk and its own image): never changes.

R⁰, σ_ij and c are formed from the float64 positions and diameters by error-free
transformations (Dekker's two-product, Knuth's two-sum; ``pair_geometry``): c is |R⁰|² − σ²
correct to ~1e-32 σ², so an overlap of 1e-12 σ keeps ~16 digits; b = e·R⁰ is summed plainly
and redone error-free when its two terms cancel (to 1e-3). Contacts are the pairs with this
exact c < 0 (``forces.contact_mask`` decides in plain float64; the two can differ only for
|c| ≲ 1e-16).
Lengths in σ; ê_k dimensionless unit vectors (K, N, 2), zero on rattlers (which are removed from
the packing, as in the paper, so their pairs are ignored). Since |e^ij| ≤ √2 |ê_k| = √2, a pair
with gap h cannot touch before |δ| = h/√2 (h ≥ c/(r+σ)): forming is searched among pairs closer
than σ_ij + √2 r, with r doubled (from the median δ_break) until it covers every mode's δ_c
(up to a cap, default L/2).
"""

import math

import numba
import numpy as np
from numba import njit, prange

from .neighbors import build_pairs

BREAK, FORM = 0, 1
_SQRT2 = math.sqrt(2.0)
_SPLIT = 134217729.0  # 2^27 + 1 (Veltkamp splitting)


@njit(cache=True, inline="always")
def _two_prod(x, y):
    """(p, e) with p = fl(x y) and p + e = x y exactly (Dekker)."""
    p = x * y
    t = _SPLIT * x
    xh = t - (t - x)
    xl = x - xh
    t = _SPLIT * y
    yh = t - (t - y)
    yl = y - yh
    e = ((xh * yh - p) + xh * yl + xl * yh) + xl * yl
    return p, e


@njit(cache=True, inline="always")
def _two_sum(x, y):
    """(s, e) with s = fl(x + y) and s + e = x + y exactly (Knuth)."""
    s = x + y
    z = s - x
    e = (x - (s - z)) + (y - z)
    return s, e


@njit(cache=True)
def pair_geometry(pos, L, diam, pairs):
    """Separations R⁰ = x_j − x_i + sL as double-double (hi (P, 2), lo (P, 2)) [σ], and
    c = |R⁰|² − σ_ij² (P,) [σ²] with σ_ij = (σ_i + σ_j)/2, all exact to ~1e-32 for the float64
    inputs (error-free transformations; plain float64 would leave ~ulp(L) in R⁰ and ~ulp(σ)
    in σ_ij, i.e. relative errors ~1e-16/overlap in δ)."""
    npair = pairs.shape[0]
    hi = np.empty((npair, 2))
    lo = np.empty((npair, 2))
    c = np.empty(npair)
    for p in range(npair):
        i = pairs[p, 0]
        j = pairs[p, 1]
        for d in range(2):
            t, e1 = _two_sum(pos[j, d], -pos[i, d])
            sl, e2 = _two_prod(np.float64(pairs[p, 2 + d]), L)
            h, e3 = _two_sum(t, sl)
            hh, e4 = _two_sum(h, (e1 + e2) + e3)
            hi[p, d] = hh
            lo[p, d] = e4
        sh, sl = _two_sum(diam[i], diam[j])
        sh *= 0.5
        sl *= 0.5
        px, ex = _two_prod(hi[p, 0], hi[p, 0])
        py, ey = _two_prod(hi[p, 1], hi[p, 1])
        ps, es = _two_prod(sh, sh)
        s1, t1 = _two_sum(px, py)
        s2, t2 = _two_sum(s1, -ps)
        corr = 2.0 * (hi[p, 0] * lo[p, 0] + hi[p, 1] * lo[p, 1] - sh * sl)
        corr += lo[p, 0] * lo[p, 0] + lo[p, 1] * lo[p, 1] - sl * sl
        c[p] = s2 + ((((t1 + t2) + (ex + ey)) - es) + corr)
    return hi, lo, c


@njit(cache=True, inline="always")
def _dot_comp(ex, ey, hx, hy, lx, ly):
    """e · (h + l) for a double-double vector, compensated (accurate when the terms cancel)."""
    p1, e1 = _two_prod(ex, hx)
    p2, e2 = _two_prod(ey, hy)
    s, t = _two_sum(p1, p2)
    return s + (t + (e1 + e2) + (ex * lx + ey * ly))


@njit(cache=True, inline="always")
def event_root(a, b, c):
    """(|δ|, sign) of the first touching event of one pair: a = |e|², b = e·R⁰, c = |R⁰|² − σ².

    c < 0 (contact): breaks at |c|/q, sign +1 if b ≥ 0 else −1. c ≥ 0 (gap): forms at c/q on
    the approaching side (sign −sign(b)) if b ≠ 0 and b² ≥ a c, else never.
    q = |b| + √(b² − a c). Never: (inf, 0).
    """
    if a == 0.0:
        return np.inf, 0
    d = b * b - a * c
    if c < 0.0:
        q = abs(b) + np.sqrt(d)
        return -c / q, 1 if b >= 0.0 else -1
    if b == 0.0 or d < 0.0:
        return np.inf, 0
    return c / (abs(b) + np.sqrt(d)), -1 if b > 0.0 else 1


@njit(cache=True, parallel=True)
def _first_events_kernel(ii, jj, hi, lo, c, vectors):
    nk = vectors.shape[0]
    delta = np.full(nk, np.inf)
    which = np.full(nk, -1, dtype=np.int64)
    sign = np.zeros(nk, dtype=np.int8)
    for k in prange(nk):  # modes are independent: no cross-thread reduction
        v = vectors[k]
        best = np.inf
        bp = -1
        bs = 0
        for p in range(ii.shape[0]):
            i = ii[p]
            j = jj[p]
            ex = v[j, 0] - v[i, 0]
            ey = v[j, 1] - v[i, 1]
            a = ex * ex + ey * ey
            if a == 0.0:
                continue
            tx = ex * hi[p, 0]
            ty = ey * hi[p, 1]
            b = tx + ty
            if abs(b) < 1e-3 * (abs(tx) + abs(ty)):  # cancellation: redo error-free
                b = _dot_comp(ex, ey, hi[p, 0], hi[p, 1], lo[p, 0], lo[p, 1])
            else:
                b += ex * lo[p, 0] + ey * lo[p, 1]
            d, s = event_root(a, b, c[p])
            if d < best:
                best = d
                bp = p
                bs = s
        delta[k] = best
        which[k] = bp
        sign[k] = bs
    return delta, which, sign


def first_events(pairs, hi, lo, c, vectors, use, parallel=True):
    """Per mode, the smallest |δ| over the pair entries where ``use`` is True.

    vectors (K, N, 2) unit eigenvectors; hi, lo, c from ``pair_geometry``. Returns delta (K,)
    [σ], the entry index (K,) int64 into ``pairs`` (−1 if none) and the sign (K,) int8 of δ.
    Modes outer (one eigenvector, N·16 bytes, stays in cache while the pairs stream past),
    threaded over modes when ``parallel`` (else one numba thread; the results are bitwise
    identical since each mode is reduced by one thread).
    b = e·R⁰ is summed plainly unless its two terms cancel to 1e-3, then error-free.
    """
    idx = np.flatnonzero(use)
    nk = vectors.shape[0]
    if idx.size == 0:
        return np.full(nk, np.inf), np.full(nk, -1, dtype=np.int64), np.zeros(nk, dtype=np.int8)
    if idx.size == 0:  # no candidate pair: nothing ever changes
        nk = vectors.shape[0]
        return np.full(nk, np.inf), np.full(nk, -1, np.int64), np.zeros(nk, np.int8)
    args = (np.ascontiguousarray(pairs[idx, 0]), np.ascontiguousarray(pairs[idx, 1]),
            np.ascontiguousarray(hi[idx]), np.ascontiguousarray(lo[idx]),
            np.ascontiguousarray(c[idx]), np.ascontiguousarray(vectors))
    nthreads = numba.get_num_threads()
    if not parallel:
        numba.set_num_threads(1)
    try:
        d, w, s = _first_events_kernel(*args)
    finally:
        numba.set_num_threads(nthreads)
    return d, np.where(w >= 0, idx[np.maximum(w, 0)], -1), s


def critical_amplitudes(pos, L, diam, vectors, omega=None, rattler=None, max_reach=None):
    """Contact-breaking and -forming amplitudes of every mode (Eq. 3 and beyond).

    pos (N, 2) [σ]; L [σ]; diam (N,) [σ]; vectors (K, N, 2) unit eigenvectors (all-zero rows,
    e.g. for absent modes, give inf/−1); omega (K,) [√(ε/m)/σ] optional, for energy_c;
    rattler (N,) bool optional (default: particles with zero displacement in every mode);
    max_reach [σ] caps the forming search (default L/2).

    Returns a dict of (K,) arrays: delta_break [σ], delta_form [σ] (inf if no contact forms
    within ``reach``), delta_c = min of the two, event (0 break / 1 form / −1 none), pair (K, 2)
    (i, j) of the first event (−1 if none), sign (+1/−1: the side of δ of the first event, 0 none),
    energy_c = ½ ω² δ_c² [ε] (NaN without omega), break_pair and form_pair (K, 2), reach (K,)
    [σ] (delta_form is exact up to it; reach ≥ delta_c whenever reach < max_reach); and the
    scalar n_contacts (backbone contacts considered).
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    diam = np.ascontiguousarray(diam, dtype=np.float64)
    vectors = np.ascontiguousarray(vectors, dtype=np.float64)
    L = float(L)
    nk = vectors.shape[0]
    moving = np.any(vectors != 0.0, axis=2)
    if rattler is None:
        rattler = ~np.any(moving, axis=0)
    active = ~np.asarray(rattler, dtype=bool)
    live = np.any(moving, axis=1)

    def usable(pairs):
        return active[pairs[:, 0]] & active[pairs[:, 1]] & (pairs[:, 0] != pairs[:, 1])

    cp = build_pairs(pos, diam, L, 1e-9)  # contacts are then decided by the exact c < 0
    hc, lc, cc = pair_geometry(pos, L, diam, cp)
    use_c = usable(cp) & (cc < 0.0)
    d_b, w_b, s_b = first_events(cp, hc, lc, cc, vectors, use_c)
    bpair = np.full((nk, 2), -1, dtype=np.int64)
    hb = w_b >= 0
    bpair[hb] = cp[w_b[hb], :2]

    # Forming is searched in passes of growing reach r (doubling from the median δ_break), each
    # over the modes not yet settled: a mode is settled once a contact forms within r or its
    # break lies within r (then nothing beyond r can come first).
    cap = 0.5 * L if max_reach is None else float(max_reach)
    finite = d_b[np.isfinite(d_b) & live]
    r = min(float(np.median(finite)) if finite.size else cap, cap)
    d_f = np.full(nk, np.inf)
    s_f = np.zeros(nk, dtype=np.int8)
    fpair = np.full((nk, 2), -1, dtype=np.int64)
    reach = np.zeros(nk)
    todo = np.flatnonzero(live)
    while todo.size:
        near = build_pairs(pos, diam, L, _SQRT2 * r * (1.0 + 1e-9) + 1e-12)
        hn, ln, cn = pair_geometry(pos, L, diam, near)
        use_n = usable(near) & (cn >= 0.0)
        d, w, s = first_events(near, hn, ln, cn, vectors[todo], use_n)
        hit = d <= r
        d_f[todo[hit]] = d[hit]
        s_f[todo[hit]] = s[hit]
        fpair[todo[hit]] = near[w[hit], :2]
        reach[todo] = r
        todo = todo[~hit & (d_b[todo] > r)]
        if r >= cap:
            break
        r = min(2.0 * r, cap)

    form = d_f < d_b
    delta_c = np.where(form, d_f, d_b)
    event = np.where(form, FORM, BREAK).astype(np.int8)
    event[~np.isfinite(delta_c)] = -1
    pair = np.where(form[:, None], fpair, bpair)
    sign = np.where(form, s_f, s_b).astype(np.int8)
    if omega is None:
        energy = np.full(nk, np.nan)
    else:
        energy = 0.5 * np.asarray(omega, dtype=np.float64) ** 2 * delta_c**2
    return dict(delta_break=d_b, delta_form=d_f, delta_c=delta_c, event=event, pair=pair,
                sign=sign, energy_c=energy, break_pair=bpair, form_pair=fpair, reach=reach,
                n_contacts=int(use_c.sum()))
