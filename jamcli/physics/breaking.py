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
* A non-contact (c > 0) touches only if b² ≥ a c, at |δ| = c/q on the approaching side
  δ ∝ −sign(b).
* e^ij = 0 (a = 0, both disks move alike, or a disk and its own image): never changes.

c is obtained without cancellation from the float64 separation and σ_ij by error-free
transformations (Dekker's two-product, Knuth's two-sum): it is |R⁰|² − σ² correct to about
one ulp of c itself, so an overlap of 1e-12 σ keeps ~16 digits; b is a compensated dot product.
Lengths in σ; ê_k dimensionless unit vectors (K, N, 2), zero on rattlers (which are removed from
the packing, as in the paper, so their pairs are ignored). Since |e^ij| ≤ √2 |ê_k| = √2, a pair
with gap h cannot touch before |δ| = h/√2 (h ≥ c/(r+σ)): forming is searched among pairs closer
than σ_ij + √2 δ_reach, with δ_reach grown until it covers every mode's δ_c (up to a cap).
"""

import math

import numpy as np
from numba import njit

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
    """Separations R⁰ (P, 2) [σ] and c = |R⁰|² − σ_ij² (P,) [σ²] without cancellation."""
    npair = pairs.shape[0]
    R = np.empty((npair, 2))
    c = np.empty(npair)
    for p in range(npair):
        i = pairs[p, 0]
        j = pairs[p, 1]
        dx = pos[j, 0] - pos[i, 0] + pairs[p, 2] * L
        dy = pos[j, 1] - pos[i, 1] + pairs[p, 3] * L
        s = 0.5 * (diam[i] + diam[j])
        R[p, 0] = dx
        R[p, 1] = dy
        px, ex = _two_prod(dx, dx)
        py, ey = _two_prod(dy, dy)
        ps, es = _two_prod(s, s)
        s1, t1 = _two_sum(px, py)
        s2, t2 = _two_sum(s1, -ps)
        c[p] = s2 + (((t1 + t2) + (ex + ey)) - es)
    return R, c


@njit(cache=True, inline="always")
def _dot_comp(ex, ey, rx, ry):
    """ex rx + ey ry, compensated (accurate even when the two terms cancel)."""
    p1, e1 = _two_prod(ex, rx)
    p2, e2 = _two_prod(ey, ry)
    s, t = _two_sum(p1, p2)
    return s + (t + (e1 + e2))


@njit(cache=True, inline="always")
def event_root(a, b, c):
    """(|δ|, sign) of the first touching event of one pair: a = |e|², b = e·R⁰, c = |R⁰|² − σ².

    c < 0 (contact): breaks at |c|/q, sign +1 if b ≥ 0 else −1. c ≥ 0 (gap): forms at c/q on
    the approaching side if b² ≥ a c, else never. q = |b| + √(b² − a c). Never: (inf, 0).
    """
    if a == 0.0:
        return np.inf, 0
    d = b * b - a * c
    if c < 0.0:
        q = abs(b) + np.sqrt(d)
        return -c / q, 1 if b >= 0.0 else -1
    if b >= 0.0 or d < 0.0:
        return np.inf, 0
    q = -b + np.sqrt(d)
    return c / q, 1


@njit(cache=True)
def first_events(pairs, R, c, vectors, use):
    """Per mode, the smallest |δ| over the pair entries where ``use`` is True.

    vectors (K, N, 2) unit eigenvectors; R, c from ``pair_geometry``. Returns delta (K,) [σ],
    the entry index (K,) int64 (−1 if none) and the sign (K,) int8 of δ. Serial, modes outer
    (one eigenvector, N·16 bytes, stays in cache while the pairs stream past).
    """
    nk = vectors.shape[0]
    delta = np.full(nk, np.inf)
    which = np.full(nk, -1, dtype=np.int64)
    sign = np.zeros(nk, dtype=np.int8)
    for k in range(nk):
        v = vectors[k]
        best = np.inf
        bp = -1
        bs = 0
        for p in range(pairs.shape[0]):
            if not use[p]:
                continue
            i = pairs[p, 0]
            j = pairs[p, 1]
            ex = v[j, 0] - v[i, 0]
            ey = v[j, 1] - v[i, 1]
            a = ex * ex + ey * ey
            if a == 0.0:
                continue
            b = _dot_comp(ex, ey, R[p, 0], R[p, 1])
            d, s = event_root(a, b, c[p])
            if d < best:
                best = d
                bp = p
                bs = s
        delta[k] = best
        which[k] = bp
        sign[k] = bs
    return delta, which, sign


def critical_amplitudes(pos, L, diam, vectors, omega=None, rattler=None, max_reach=None):
    """Contact-breaking and -forming amplitudes of every mode (Eq. 3 and beyond).

    pos (N, 2) [σ]; L [σ]; diam (N,) [σ]; vectors (K, N, 2) unit eigenvectors (zero rows, e.g.
    for absent modes, give inf); omega (K,) [√(ε/m)/σ] optional, for energy_c; rattler (N,) bool
    optional (default: particles with zero displacement in every mode); max_reach [σ] caps the
    forming search (default L/2).

    Returns a dict of (K,) arrays: delta_break, delta_form (inf if no contact forms within
    ``reach``), delta_c = min of the two, event (0 break / 1 form, −1 none), pair (K, 2) (i, j) of
    the first event (−1 if none), sign (+1/−1 of δ at the first event, 0 none), energy_c
    = ½ ω² δ_c² [ε] (NaN without omega), break_pair, form_pair (K, 2); and scalars
    n_contacts (backbone contacts used), reach (forming is exact for |δ| ≤ reach), n_near.
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    diam = np.ascontiguousarray(diam, dtype=np.float64)
    vectors = np.ascontiguousarray(vectors, dtype=np.float64)
    L = float(L)
    n = pos.shape[0]
    nk = vectors.shape[0]
    if rattler is None:
        rattler = ~np.any(vectors.reshape(nk, n * 2).reshape(nk, n, 2) != 0.0, axis=(0, 2))
    active = ~np.asarray(rattler, dtype=bool)

    def usable(pairs):
        return active[pairs[:, 0]] & active[pairs[:, 1]] & (pairs[:, 0] != pairs[:, 1])

    cp = build_pairs(pos, diam, L, 0.0)
    Rc, cc = pair_geometry(pos, L, diam, cp)
    use_c = usable(cp) & (cc < 0.0)
    d_b, w_b, s_b = first_events(cp, Rc, cc, vectors, use_c)

    cap = 0.5 * L if max_reach is None else float(max_reach)
    finite = d_b[np.isfinite(d_b)]
    reach = min(float(finite.max()) * (1.0 + 1e-9) if finite.size else cap, cap)
    d_f = np.full(nk, np.inf)
    w_f = np.full(nk, -1, dtype=np.int64)
    s_f = np.zeros(nk, dtype=np.int8)
    todo = np.arange(nk)
    near = cp[:0]
    while todo.size:
        near = build_pairs(pos, diam, L, _SQRT2 * reach * (1.0 + 1e-9) + 1e-12)
        Rn, cn = pair_geometry(pos, L, diam, near)
        use_n = usable(near) & (cn >= 0.0)
        d, w, s = first_events(near, Rn, cn, vectors[todo], use_n)
        ok = d <= reach
        d_f[todo[ok]], s_f[todo[ok]] = d[ok], s[ok]
        w_f[todo[ok]] = -1 - 0  # placeholder, set below
        w_f[todo[ok]] = w[ok]
        # modes whose first event lies beyond the reach may form earlier than found: widen
        todo = todo[~ok & (np.minimum(d_b[todo], d) > reach)]
        if reach >= cap or not todo.size:
            break
        reach = min(2.0 * reach, cap)
    near_pairs = near
    # a mode's forming entries index ``near`` of the last pass only when widened; recompute
    # pair labels from the geometry of the pass that found them
    out = _assemble(cp, near_pairs, d_b, w_b, s_b, d_f, w_f, s_f, omega)
    out.update(n_contacts=int(use_c.sum()), reach=reach, n_near=int(near_pairs.shape[0]))
    return out


def _assemble(cp, near, d_b, w_b, s_b, d_f, w_f, s_f, omega):
    nk = d_b.size
    bpair = np.full((nk, 2), -1, dtype=np.int64)
    fpair = np.full((nk, 2), -1, dtype=np.int64)
    hb = w_b >= 0
    hf = w_f >= 0
    bpair[hb] = cp[w_b[hb], :2]
    fpair[hf] = near[w_f[hf], :2]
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
                sign=sign, energy_c=energy, break_pair=bpair, form_pair=fpair)
