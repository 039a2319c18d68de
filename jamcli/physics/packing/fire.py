"""Energy minimisation: FIRE (numba) and a Newton polish with the analytic Hessian.

FIRE: Bitzek, Bulatov, Gumbsch & Gaehler, PRL 97, 170201 (2006), with the FIRE 2.0
refinements of Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020): semi-implicit Euler,
half-step back-off on uphill motion, and a delay before the time step grows. Unit masses.

Newton: at a mechanically stable state the Hessian restricted to the backbone (non-rattlers)
is positive definite apart from the two uniform translations. Pinning one backbone particle
removes them; since Σ F_i = 0 the pinned particle's equation holds automatically. Each step
solves H dx = F with a sparse LU factorisation and is accepted only if it lowers the largest
force; rattlers are relaxed separately by FIRE with the backbone frozen.
"""

from enum import IntEnum

import numpy as np
import scipy.sparse.linalg as spla
from numba import njit

from ..interactions.forces import (
    contact_mask,
    energy_forces,
    max_force,
    pair_table,
    table_buffers,
    table_energy_forces,
)
from ..interactions.hessian import hessian_csr
from ..interactions.neighbors import build_pairs, pair_vector
from ..interactions.potentials import pair_terms
from ..interactions.rattlers import find_rattlers

# FIRE 2.0 parameters (Guénolé et al. 2020, Table 1)
_N_DELAY = 20
_F_INC = 1.1
_F_DEC = 0.5
_ALPHA0 = 0.25
_F_ALPHA = 0.99
#: α below this is 0: after ~46 000 steps of positive power α = 0.25·0.99ⁿ nears the subnormal
#: range, where the mixing products α|v|F̂ cost a microcode assist each (measured:
#: docs/benchmarks.md §9, "Subnormal α in FIRE"); the term is then ≥ 10¹⁸⁴ times below the
#: velocities it is added to, so the trajectory is the same
_ALPHA_FLUSH = 1e-200


class FireStatus(IntEnum):
    """How a ``fire`` run ended (``fire`` returns the plain int; ``FireStatus(status)``)."""

    CONVERGED = 0  # the largest force met the tolerance
    ZERO_ENERGY = 1  # the energy per particle fell below etol: an unjammed state
    MAX_STEPS = 2  # the step budget ran out


#: the codes as plain ints, the constants the numba kernel returns
CONVERGED, ZERO_ENERGY, MAX_STEPS = (int(s) for s in FireStatus)

#: FIRE budget and neighbour skin [σ] of the rattler relaxation inside ``newton_polish``
RATTLER_STEPS = 100_000
RATTLER_SKIN = 0.3
#: backtracking halvings of a Newton step before it counts as failed
NEWTON_HALVINGS = 6


def fire(
    pos, L, diam, pot, mobile, ftol, etol, max_steps, dt_max, skin, frel=0.0, fcoef=2.0, fpow=1.0
):
    """Relax ``pos`` (N, 2, modified in place) by FIRE 2.0.

    Stops when the largest force on a mobile particle is below ``ftol`` [ε/σ] or below
    ``frel`` times the energy's own force scale f_V = sqrt(fcoef (V/N)^fpow) (CONVERGED: a
    coarse but size-independent criterion for jammed states; the defaults give the spring's
    f_V = sqrt(2V/N), see ``protocol.force_scale_law`` for other laws),
    when the energy per particle falls below ``etol`` [ε] (ZERO_ENERGY: an unjammed state),
    or after ``max_steps`` (MAX_STEPS). Returns (status, steps, V [ε], W [ε], max |F|).

    Frozen particles (``mobile`` false) never move, so only the pairs with a mobile particle
    and the mobile particles' loops are visited (relaxing 88 rattlers of N = 1920 costs 1/20
    of a full step); V and W then count those pairs only. The trajectory is the same, bit for
    bit, as with every pair and particle visited: the others only ever add exact zeros.

    Per step: forces over the neighbour list as a structure of arrays (``forces.pair_table``),
    one pass for max |F|, the power F·v, ΣF² and — assuming F·v > 0, the common case — the
    new velocities and Σv² (``_scan``), one for mixing and drift (``_drift``): the same
    arithmetic in the same order as the textbook loop (v += dt F, Σv², ΣF², mix, drift, F;
    tests/unit/test_fire_kernel.py), so the same trajectory bit for bit.

    The scalars are passed on as float64 / int64 whatever their Python type, so the kernel
    (``_fire``) is compiled once, not once per combination of types and omitted defaults.
    """
    return _fire(
        pos,
        float(L),
        diam,
        int(pot),
        mobile,
        float(ftol),
        float(etol),
        int(max_steps),
        float(dt_max),
        float(skin),
        float(frel),
        float(fcoef),
        float(fpow),
    )


@njit(cache=True)
def _fire(pos, L, diam, pot, mobile, ftol, etol, max_steps, dt_max, skin, frel, fcoef, fpow):
    """``fire``'s kernel (all arguments given)."""
    n = pos.shape[0]
    idx = np.nonzero(mobile)[0]
    partial = idx.shape[0] < n
    pairs = _fire_pairs(pos, L, diam, skin, mobile, partial)
    table = table_buffers(pairs.shape[0])
    m = pair_table(L, diam, pairs, *table)
    ref = pos.copy()
    f = np.empty((n, 2))
    v = np.zeros((n, 2))
    vn = np.zeros((n, 2))  # the velocities of the next step if F·v > 0
    e, w, _ = table_energy_forces(pos, m, *table, pot, f)
    dt = 0.1 * dt_max
    dt_min = 0.02 * dt_max
    alpha = _ALPHA0
    npos = 0
    fm, pw, ff, vv = _scan(f, v, vn, idx, _grown(dt, dt_max, npos))
    half_skin2 = 0.25 * skin * skin
    coarse = frel > 0.0  # the relative test cannot pass otherwise (fm² ≥ 0)
    frel2 = frel * frel * fcoef
    npow = n**fpow
    for step in range(max_steps):
        if fm < ftol or (coarse and fm * fm < frel2 * (e if fpow == 1.0 else e**fpow) / npow):
            return CONVERGED, step, e, w, fm
        if e < etol * n:
            return ZERO_ENERGY, step, e, w, fm
        if pw > 0.0:
            npos += 1
            if npos > _N_DELAY:
                dt = min(dt * _F_INC, dt_max)
                alpha = _decayed(alpha)
            v, vn = vn, v  # _scan's velocities, made with this dt
        else:
            npos = 0
            if dt * _F_DEC >= dt_min:
                dt *= _F_DEC
            alpha = _ALPHA0
            vv = 0.0
            for i in idx:
                pos[i, 0] -= 0.5 * dt * v[i, 0]
                pos[i, 1] -= 0.5 * dt * v[i, 1]
                v[i, 0] = 0.0
                v[i, 1] = 0.0
                v[i, 0] += dt * f[i, 0]
                v[i, 1] += dt * f[i, 1]
                vv += v[i, 0] ** 2 + v[i, 1] ** 2
        mix = pw > 0.0 and ff > 0.0
        c = alpha * np.sqrt(vv / ff) if mix else 0.0
        if _drift(pos, v, f, ref, idx, partial, mix, alpha, c, dt) > half_skin2:
            pairs = _fire_pairs(pos, L, diam, skin, mobile, partial)
            for i in range(n):  # ref[:] = pos (see ``neighbors._grown``)
                ref[i, 0] = pos[i, 0]
                ref[i, 1] = pos[i, 1]
            if pairs.shape[0] > table[0].shape[0]:
                table = table_buffers(2 * pairs.shape[0])
            m = pair_table(L, diam, pairs, *table)
        e, w, _ = table_energy_forces(pos, m, *table, pot, f)
        fm, pw, ff, vv = _scan(f, v, vn, idx, _grown(dt, dt_max, npos))
    return MAX_STEPS, max_steps, e, w, fm


@njit(cache=True, inline="always")
def _decayed(alpha):
    """FIRE's mixing weight after one more step of positive power: α·f_α, or exactly 0 once
    α ≤ ``_ALPHA_FLUSH`` (never subnormal)."""
    return alpha * _F_ALPHA if alpha > _ALPHA_FLUSH else 0.0


@njit(cache=True, inline="always")
def _grown(dt, dt_max, npos):
    """FIRE's time step after one more step with F·v > 0."""
    return min(dt * _F_INC, dt_max) if npos + 1 > _N_DELAY else dt


@njit(cache=True, inline="always")
def _scan(f, v, vn, idx, dt):
    """Over the mobile particles ``idx``, in order: max |F_i|, the power Σ F·v, ΣF², and
    vn = v + dt F with Σ vn² (FIRE's next velocities if the power is positive): four
    independent chains in one pass."""
    fm = 0.0
    pw = 0.0
    ff = 0.0
    vv = 0.0
    for i in idx:
        f0 = f[i, 0]
        f1 = f[i, 1]
        fm = max(fm, f0**2 + f1**2)
        pw += f0 * v[i, 0] + f1 * v[i, 1]
        ff += f0**2 + f1**2
        a = v[i, 0] + dt * f0
        b = v[i, 1] + dt * f1
        vn[i, 0] = a
        vn[i, 1] = b
        vv += a**2 + b**2
    return np.sqrt(fm), pw, ff, vv


@njit(cache=True, inline="always")
def _drift(pos, v, f, ref, idx, partial, mix, alpha, c, dt):
    """FIRE mixing v ← (1 − α) v + c F (if ``mix``) and drift x += dt v of the mobile
    particles ``idx``; returns the largest squared displacement since ``ref``. The loop over
    all particles (not ``partial``) is a plain range: 2× faster than through ``idx``."""
    d2 = 0.0
    a = 1.0 - alpha
    if partial:
        for i in idx:
            if mix:
                v[i, 0] = a * v[i, 0] + c * f[i, 0]
                v[i, 1] = a * v[i, 1] + c * f[i, 1]
            pos[i, 0] += dt * v[i, 0]
            pos[i, 1] += dt * v[i, 1]
            d2 = max(d2, (pos[i, 0] - ref[i, 0]) ** 2 + (pos[i, 1] - ref[i, 1]) ** 2)
    else:
        for i in range(pos.shape[0]):
            if mix:
                v[i, 0] = a * v[i, 0] + c * f[i, 0]
                v[i, 1] = a * v[i, 1] + c * f[i, 1]
            pos[i, 0] += dt * v[i, 0]
            pos[i, 1] += dt * v[i, 1]
            d2 = max(d2, (pos[i, 0] - ref[i, 0]) ** 2 + (pos[i, 1] - ref[i, 1]) ** 2)
    return d2


@njit(cache=True)
def _fire_pairs(pos, L, diam, skin, mobile, partial):
    """Neighbour list for FIRE: all pairs, or (``partial``) those with a mobile particle, in
    build order."""
    pairs = build_pairs(pos, L, diam, skin)
    if not partial:
        return pairs
    keep = np.zeros(pairs.shape[0], dtype=np.bool_)
    for p in range(pairs.shape[0]):
        keep[p] = mobile[pairs[p, 0]] or mobile[pairs[p, 1]]
    return pairs[keep]


@njit(cache=True)
def max_stiffness(pos, L, diam, pairs, pot):
    """Largest V″(r) over overlapping pairs [ε/σ²] (0 if none): sets FIRE's time step."""
    k = 0.0
    for p in range(pairs.shape[0]):
        dx, dy = pair_vector(pos, L, pairs, p)
        s = 0.5 * (diam[pairs[p, 0]] + diam[pairs[p, 1]])
        r2 = dx * dx + dy * dy
        if r2 < s * s:
            d2v = pair_terms(pot, np.sqrt(r2), s)[2]
            if d2v > k:
                k = d2v
    return k


def state(pos, L, diam, pot):
    """Energy V [ε], virial W [ε], forces (N, 2), pairs, contact mask at ``pos``."""
    pairs = build_pairs(pos, L, diam, 0.0)
    f = np.zeros_like(pos)
    e, w, _ = energy_forces(pos, L, diam, pairs, pot, f)
    return e, w, f, pairs, contact_mask(pos, L, diam, pairs)


def newton_polish(pos, L, diam, pot, ftol, max_iter=12, dt_max=0.2):
    """Drive the largest force below ``ftol`` [ε/σ] by Newton steps on the backbone.

    ``pos`` (N, 2) is modified in place. Rattlers are relaxed by FIRE (time step ≤ ``dt_max``,
    the backbone frozen) to ``0.01 ftol`` in at most RATTLER_STEPS steps.
    Returns (max |F| reached, iterations, rattler mask).
    Stops early when a step no longer lowers the largest force (the round-off floor).
    """
    rattler_ftol = 0.01 * ftol
    n = pos.shape[0]
    it = 0
    while True:
        e, w, f, pairs, touching = state(pos, L, diam, pot)
        rattler, _ = find_rattlers(n, pairs, touching)
        if rattler.any() and max_force(f[rattler]) > rattler_ftol:
            # rattlers only touch through near-zero overlaps: FIRE pushes them free
            fire(
                pos,
                L,
                diam,
                pot,
                rattler.copy(),
                rattler_ftol,
                0.0,
                RATTLER_STEPS,
                dt_max,
                RATTLER_SKIN,
            )
            e, w, f, pairs, touching = state(pos, L, diam, pot)
            rattler, _ = find_rattlers(n, pairs, touching)
        fcur = max_force(f)
        keep = ~rattler
        if fcur <= ftol or it >= max_iter or keep.sum() < 2:
            return fcur, it, rattler
        it += 1
        H, dof = hessian_csr(pos, L, diam, pairs, pot, keep)
        rhs = f.reshape(-1)[dof]
        # pin the first backbone particle: removes the two translations
        try:
            dx = spla.spsolve(H[2:, 2:].tocsc(), rhs[2:])
        except RuntimeError:
            return fcur, it, rattler
        if not np.all(np.isfinite(dx)):
            return fcur, it, rattler
        step = np.zeros(2 * n)
        step[dof[2:]] = dx
        step = step.reshape(n, 2)
        # judge the step on backbone-backbone forces: a rattler it touches is relaxed next
        bb = pairs[keep[pairs[:, 0]] & keep[pairs[:, 1]]]
        fb = np.zeros_like(f)
        energy_forces(pos, L, diam, bb, pot, fb)
        fref = max_force(fb)
        lam = 1.0
        for _ in range(NEWTON_HALVINGS):
            trial = pos + lam * step
            energy_forces(trial, L, diam, bb, pot, fb)
            if max_force(fb) < fref:
                pos[:] = trial
                break
            lam *= 0.5
        else:
            return fcur, it, rattler


def lowest_mode(pos, L, diam, pot, rattler):
    """Lowest eigenvalue [ε/σ²] and unit eigenvector (N, 2) of the backbone Hessian, with
    the two translations removed by pinning one particle (a negative value marks a saddle)."""
    n = pos.shape[0]
    keep = ~rattler
    pairs = build_pairs(pos, L, diam, 0.0)
    H, dof = hessian_csr(pos, L, diam, pairs, pot, keep)
    A = H[2:, 2:].tocsc()
    vec = np.zeros(2 * n)
    if A.shape[0] == 0:
        return -np.inf, vec.reshape(n, 2)
    if A.shape[0] <= 20:
        w, v = np.linalg.eigh(A.toarray())
        lam, x = w[0], v[:, 0]
    else:
        try:
            w, v = spla.eigsh(A, k=1, sigma=-1e-3 * abs(A.diagonal()).max(), which="LM")
        except (RuntimeError, spla.ArpackNoConvergence):
            return -np.inf, vec.reshape(n, 2)
        lam, x = w[0], v[:, 0]
    vec[dof[2:]] = x
    return float(lam), vec.reshape(n, 2)


@njit(cache=True)
def _pair_force(pos, L, diam, pairs, pot, p):
    """Force on pair entry p's first particle i (the second gets minus it)."""
    dx, dy = pair_vector(pos, L, pairs, p)
    s = 0.5 * (diam[pairs[p, 0]] + diam[pairs[p, 1]])
    r2 = dx * dx + dy * dy
    if r2 >= s * s or r2 == 0.0:
        return 0.0, 0.0
    r = np.sqrt(r2)
    dv = pair_terms(pot, r, s)[1]
    return dv * dx / r, dv * dy / r


@njit(cache=True)
def _force_on(pos, L, diam, pairs, pot, count, inc, q):
    """Net force on particle q from its incident pair entries."""
    fx = 0.0
    fy = 0.0
    for a in range(count[q], count[q + 1]):
        p = inc[a]
        gx, gy = _pair_force(pos, L, diam, pairs, pot, p)
        if pairs[p, 0] == q:
            fx += gx
            fy += gy
        if pairs[p, 1] == q:
            fx -= gx
            fy -= gy
    return fx, fy


@njit(cache=True)
def _local_sq(pos, L, diam, pairs, pot, count, inc, i, use_max):
    """Σ |F_q|² (or max |F_q|² if ``use_max``) over q = i and its pair partners."""
    fx, fy = _force_on(pos, L, diam, pairs, pot, count, inc, i)
    tot = fx * fx + fy * fy
    for a in range(count[i], count[i + 1]):
        p = inc[a]
        q = pairs[p, 1] if pairs[p, 0] == i else pairs[p, 0]
        if q != i:
            fx, fy = _force_on(pos, L, diam, pairs, pot, count, inc, q)
            f2 = fx * fx + fy * fy
            tot = max(tot, f2) if use_max else tot + f2
    return tot


@njit(cache=True)
def ulp_polish(pos, L, diam, pairs, pot, sweeps):
    """Greedy last-bit descent on the float64 grid of positions (modified in place).

    Once Newton has reached the round-off floor (~ V″ ulp(L)), force balance is decided by
    which representable positions are chosen: each coordinate is moved by one ulp along its
    force while that lowers Σ|F|² over the particle and its partners. Matters for stiff
    potentials (rlj, V″ = 72 ε/σ² at contact). Returns the number of accepted moves.
    """
    n = pos.shape[0]
    npair = pairs.shape[0]
    count = np.zeros(n + 1, dtype=np.int64)
    for p in range(npair):
        count[pairs[p, 0] + 1] += 1
        count[pairs[p, 1] + 1] += 1
    for i in range(n):
        count[i + 1] += count[i]
    fill = count[:-1].copy()
    inc = np.empty(2 * npair, dtype=np.int64)
    for p in range(npair):
        inc[fill[pairs[p, 0]]] = p
        fill[pairs[p, 0]] += 1
        inc[fill[pairs[p, 1]]] = p
        fill[pairs[p, 1]] += 1
    moves = 0
    for use_max in (False, True):  # first the sum of squares, then the local maximum
        for _ in range(sweeps):
            changed = False
            for i in range(n):
                for d in range(2):
                    fx, fy = _force_on(pos, L, diam, pairs, pot, count, inc, i)
                    fd = fx if d == 0 else fy
                    if fd == 0.0:
                        continue
                    x0 = pos[i, d]
                    before = _local_sq(pos, L, diam, pairs, pot, count, inc, i, use_max)
                    pos[i, d] = np.nextafter(x0, np.inf if fd > 0 else -np.inf)
                    if _local_sq(pos, L, diam, pairs, pot, count, inc, i, use_max) < before:
                        moves += 1
                        changed = True
                    else:
                        pos[i, d] = x0
            if not changed:
                break
    return moves
