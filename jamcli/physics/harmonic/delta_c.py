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
transformations (Dekker's two-product, Knuth's two-sum; ``exact_separations``): c is |R⁰|² − σ²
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
from enum import IntEnum

import numba
import numpy as np
from numba import njit, prange

from ..interactions.neighbors import build_pairs


class ContactEvent(IntEnum):
    """``event`` of a mode (deltac stores): what happens first as δ grows along it."""

    NONE = -1  # nothing ever changes (δ_c = inf, or an absent mode)
    BREAK = 0  # a contact of R⁰ breaks
    FORM = 1  # a new contact forms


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
def exact_separations(pos, L, diam, pairs):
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

    vectors (K, N, 2) unit eigenvectors; hi, lo, c from ``exact_separations``. Returns delta (K,)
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
    args = (
        np.ascontiguousarray(pairs[idx, 0]),
        np.ascontiguousarray(pairs[idx, 1]),
        np.ascontiguousarray(hi[idx]),
        np.ascontiguousarray(lo[idx]),
        np.ascontiguousarray(c[idx]),
        np.ascontiguousarray(vectors),
    )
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
    within ``reach``), delta_c = min of the two, event int8 ``ContactEvent``, pair (K, 2)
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

    cp = build_pairs(pos, L, diam, 1e-9)  # contacts are then decided by the exact c < 0
    hc, lc, cc = exact_separations(pos, L, diam, cp)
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
        near = build_pairs(pos, L, diam, _SQRT2 * r * (1.0 + 1e-9) + 1e-12)
        hn, ln, cn = exact_separations(pos, L, diam, near)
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
    event = np.where(form, ContactEvent.FORM, ContactEvent.BREAK).astype(np.int8)
    event[~np.isfinite(delta_c)] = ContactEvent.NONE
    pair = np.where(form[:, None], fpair, bpair)
    sign = np.where(form, s_f, s_b).astype(np.int8)
    if omega is None:
        energy = np.full(nk, np.nan)
    else:
        energy = 0.5 * np.asarray(omega, dtype=np.float64) ** 2 * delta_c**2
    return dict(
        delta_break=d_b,
        delta_form=d_f,
        delta_c=delta_c,
        event=event,
        pair=pair,
        sign=sign,
        energy_c=energy,
        break_pair=bpair,
        form_pair=fpair,
        reach=reach,
        n_contacts=int(use_c.sum()),
    )


# --------------------------------------------------------------------------------------------
# Second order: the path leaves the straight line R⁰ + δ ê_k cos ω_k t
# --------------------------------------------------------------------------------------------
#
# With u = R − R⁰ and unit masses, ü = −H u + ½ D²F[u, u] + O(u³), where D²F[e, e] =
# d²F(R⁰ + h e)/dh² at h = 0 (the force's curvature along e; it comes from the rotation of the
# contact normals, and for springs from nothing else). Starting at rest from u(0) = δ ê_k:
#
#   u(t) = δ ê_k cos ω t + δ² w(t) + O(δ³),   ẅ + H w = g (1 + cos 2ωt),  g = ¼ D²F[ê_k, ê_k],
#   w(t) = Σ_j ê_j (ê_j · g) [ (1 − cos ω_j t)/ω_j² + (cos 2ωt − cos ω_j t)/(ω_j² − 4ω²) ],
#
# w(0) = ẇ(0) = 0. A pair's squared separation along this path is, to second order in δ,
#   |R_ij(t)|² − σ² = c + 2δ b cos ωt + δ² (a cos² ωt + 2 R⁰_ij · w_ij(t)),
# so δ_c^(2) = min over pairs and t ∈ [0, n_b T_k] of the smallest positive root of that
# quadratic in δ (at t = 0 it is exactly the straight-line δ_c of Eq. 3). The first-order
# miss of δ_c^a/δ_c − 1 is O(δ_c ‖g‖/ω²); what is left after this correction is O(δ_c²).


def force_curvature(pos, L, diam, e, pairs):
    """D²F[e, e] = d²F(R⁰ + h e)/dh² at h = 0, (N, 2) [ε/σ], for one-sided springs.

    pos (N, 2) [σ]; e (N, 2) a displacement direction (zero on rattlers); pairs (P, 4) contact
    entries (i, j, sx, sy) as from ``neighbors.build_pairs`` (only overlapping pairs of moving
    disks contribute: pass the backbone contacts). For a pair with r = R_j − R_i, s = |r|,
    w = e_j − e_i, p = r̂·w and ψ(s) = V′(s)/s: the force on j is −ψ r, and
      d²(ψ r)/dh² = (ψ″ p² + ψ′ (|w|² − p²)/s) r + 2 ψ′ p w,
    with V′ = −(1 − s/σ)/σ, V″ = 1/σ², V‴ = 0 (spring), ψ′ = V″/s − V′/s²,
    ψ″ = −2V″/s² + 2V′/s³.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    r = pos[j] - pos[i] + pairs[:, 2:4] * L
    sig = 0.5 * (diam[i] + diam[j])
    s = np.hypot(r[:, 0], r[:, 1])
    w = e[j] - e[i]
    p = (r * w).sum(1) / s
    v1 = -(1.0 - s / sig) / sig
    v2 = 1.0 / sig**2
    d1 = v2 / s - v1 / s**2
    d2 = -2.0 * v2 / s**2 + 2.0 * v1 / s**3
    D2 = (d2 * p**2 + d1 * ((w * w).sum(1) - p**2) / s)[:, None] * r + (2.0 * d1 * p)[:, None] * w
    q = np.zeros_like(pos)
    np.add.at(q, j, -D2)
    np.add.at(q, i, D2)
    return q


def second_order_weights(omega_j, omega_k, t):
    """(J, T) time factors of w(t): (1 − cos ω_j t)/ω_j² + (cos 2ω_k t − cos ω_j t)/(ω_j² − 4ω_k²),
    written without cancellation (exact limit at ω_j = 2ω_k). omega_j (J,), t (T,)."""
    wj = np.asarray(omega_j, float)[:, None]
    t = np.asarray(t, float)[None, :]
    first = 2.0 * np.sin(0.5 * wj * t) ** 2 / wj**2
    S, D = wj + 2.0 * omega_k, wj - 2.0 * omega_k
    second = (t / S) * np.sin(0.5 * S * t) * np.sinc(D * t / (2.0 * np.pi))
    return first + second


def second_order_projection(pos, L, diam, vectors, k, pairs):
    """(P, J) coefficients C and the forcing g (N, 2) [1/(σ τ²), τ = σ√(m/ε)] of mode index
    k (0-based into ``vectors``), such that R⁰_ij · w_ij(t) = C @ ``second_order_weights``(ω,
    ω_k, t) on each pair entry of ``pairs`` (P, 4): C_pj = (R⁰_p · ê_j^p)(ê_j · g).

    vectors (J, N, 2) all unit eigenvectors of the packing (rattlers zero). The forcing
    g = ¼ D²F[ê_k, ê_k] uses the backbone contacts of R⁰ (one-sided springs); R⁰ must be
    force-balanced.
    """
    active = np.any(vectors != 0.0, axis=(0, 2))
    cp = build_pairs(pos, L, diam, 1e-9)
    _, _, cc = exact_separations(pos, L, diam, cp)
    cp = cp[(cc < 0.0) & active[cp[:, 0]] & active[cp[:, 1]] & (cp[:, 0] != cp[:, 1])]
    g = 0.25 * force_curvature(pos, L, diam, vectors[k], cp)
    gj = np.einsum("jnd,nd->j", vectors, g)  # (J,)
    r0 = pos[pairs[:, 1]] - pos[pairs[:, 0]] + pairs[:, 2:4] * L  # (P, 2)
    ej = vectors[:, pairs[:, 1]] - vectors[:, pairs[:, 0]]  # (J, P, 2)
    return np.einsum("jpd,pd->pj", ej, r0) * gj[None, :], g


def second_order_path(pos, L, diam, vectors, omega, k, pairs, t):
    """R⁰_ij · w_ij(t) (P, T), dimensionless (w in 1/σ; δ² R⁰·w in σ²), on the pair entries
    ``pairs`` at times t (T,) [σ√(m/ε)], and g (N, 2); see ``second_order_projection``."""
    C, g = second_order_projection(pos, L, diam, vectors, k, pairs)
    return C @ second_order_weights(omega, omega[k], t), g


def _positive_root(A, B, c):
    """Smallest positive root of A δ² + 2B δ + c = 0, elementwise (inf if none):
    |c|/q with q = B + √D for c < 0 (contact), q = √D − B for c ≥ 0 (gap), D = B² − A c."""
    D = B * B - A * c
    sq = np.sqrt(np.maximum(D, 0.0))
    q = np.where(c < 0.0, B + sq, sq - B)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where((D >= 0.0) & (q > 0.0), np.abs(c) / q, np.inf)


def second_order_delta_c(
    pos, L, diam, vectors, omega, k, n_b=2.0, window=1.25, samples_per_period=32
):
    """δ_c^(2)(k) [σ]: the smallest δ at which some pair touches or opens within n_b periods on
    the second-order path (see the block comment above), against the straight-line δ_c.

    pos, L, diam: an MS spring packing; vectors (J, N, 2), omega (J,): all its modes; k the
    0-based mode index. Candidate pairs: contacts and gaps whose straight-line event lies
    within ``window`` × δ_c (the correction is a few percent at most). Time grid: ≥
    ``samples_per_period`` samples per period of the fastest mode, the minimum over t refined
    by golden-section search around the best sample. Returns dict(delta_c2, delta_c1, pair
    (i, j), t_event [periods], candidates, at_window (True if the winner's straight-line
    event sits beyond window/1.1 of δ_c: widen ``window``)).
    """
    pos = np.ascontiguousarray(pos, float)
    e = vectors[k]
    active = np.any(vectors != 0.0, axis=(0, 2))
    res = critical_amplitudes(pos, L, diam, e[None], rattler=~active)
    d1 = float(res["delta_c"][0])
    reach = _SQRT2 * window * d1 * (1.0 + 1e-9) + 1e-12
    pairs = build_pairs(pos, L, diam, reach)
    pairs = pairs[active[pairs[:, 0]] & active[pairs[:, 1]] & (pairs[:, 0] != pairs[:, 1])]
    _, _, c = exact_separations(pos, L, diam, pairs)
    r0 = pos[pairs[:, 1]] - pos[pairs[:, 0]] + pairs[:, 2:4] * L
    ew = e[pairs[:, 1]] - e[pairs[:, 0]]
    a = (ew * ew).sum(1)
    b = (ew * r0).sum(1)
    lin = np.minimum(_positive_root(a, b, c), _positive_root(a, -b, c))
    cand = lin <= window * d1
    pairs, c, a, b, lin = pairs[cand], c[cand], a[cand], b[cand], lin[cand]
    wk = float(omega[k])
    T = 2.0 * np.pi / wk
    nt = int(np.ceil(n_b * samples_per_period * max(1.0, float(np.max(omega)) / wk))) + 1
    t = np.linspace(0.0, n_b * T, nt)

    C, _ = second_order_projection(pos, L, diam, vectors, k, pairs)

    step = max(1, (1 << 22) // max(len(omega), 1))  # time chunks: (J, chunk) ≤ 4M doubles

    def roots(tt):
        rw = np.concatenate(
            [
                C @ second_order_weights(omega, wk, tt[i : i + step])
                for i in range(0, len(tt), step)
            ],
            axis=1,
        )
        cs = np.cos(wk * tt)[None, :]
        return _positive_root(a[:, None] * cs**2 + 2.0 * rw, b[:, None] * cs, c[:, None])

    R = roots(t)
    p, it = np.unravel_index(np.argmin(R), R.shape)
    lo, hi = t[max(it - 1, 0)], t[min(it + 1, nt - 1)]
    g = 0.5 * (np.sqrt(5.0) - 1.0)
    for _ in range(40):  # golden section on the winning pair's root in t
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        r = roots(np.array([x1, x2]))[p]
        lo, hi = (lo, x2) if r[0] <= r[1] else (x1, hi)
    tb = 0.5 * (lo + hi)
    best = min(float(R[p, it]), float(roots(np.array([tb]))[p, 0]))
    return dict(
        delta_c2=best,
        delta_c1=d1,
        pair=(int(pairs[p, 0]), int(pairs[p, 1])),
        t_event=(tb if best < R[p, it] else t[it]) / T,
        candidates=int(cand.sum()),
        at_window=bool(lin[p] > window * d1 / 1.1),
    )
