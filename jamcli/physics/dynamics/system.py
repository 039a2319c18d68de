"""The backbone of a packing and the force and energy kernels of its displacement lanes.

Units: ε, σ, unit masses m; time √(m/ε)σ, frequencies in its inverse.

State. Only the backbone (rattlers removed, N′ disks) moves. The state is the displacement
u = R − R⁰ [σ] and velocity v [σ/time] of every backbone disk, never absolute positions. Each
pair p = (i, j) keeps its reference vector r⁰ = x⁰_j − x⁰_i + s L (from ``build_pairs`` at R⁰), so
r = r⁰ + du with du = u_j − u_i, and

    r² − r⁰² = 2 r⁰·du + du²,   dr = r − r⁰ = (2 r⁰·du + du²) / (r + r⁰)

is exact to rounding even for |du| ~ 1e-12σ (no cancellation against |r⁰| ~ 1σ). The simulated
force is F(R) − F(R⁰), accumulated pair by pair as f_p(u) − f_p(0), so R⁰ is an *exact*
equilibrium (u = 0 gives force 0 bit for bit) and a 1e-15 residual force cannot swamp a 1e-12
perturbation. The conserved energy is E = K + Σ_p [V(r) − V(r⁰) − g⁰_p r⁰·du], g⁰ = V′(r⁰)/r⁰,
evaluated as Σ_p ρ_p − g⁰_p r⁰_p x_p with the Taylor remainder ρ = V(r) − V(r⁰) − V′(r⁰) dr
(``potentials.taylor_remainder``) and x = r⁰·du/r⁰ − dr, both of second order in du and
free of cancellation, so E − E(R⁰) is accurate to ~1e-15 relative even at δ = 1e-12σ (the
direct difference V(r) − V(r⁰) would lose everything). The generic force change likewise
uses ``potentials.derivative_change`` instead of V′(r⁰ + dr) − V′(r⁰).

Contact laws. ``one-sided`` (id 0): the potential of ``potentials.pair_terms`` on every pair
of the neighbour list built at R⁰ with a skin; contacts of R⁰ and near pairs (gaps < skin) are
looped separately, a near pair costing only a gap test until it overlaps in some trajectory.
The list is valid while max_i |u_i| < skin/2, checked every step; a trajectory that violates it
is rerun from scratch with twice the skin (``System.widened``: so results never depend on a
stale list) while that is at most L/2, else ``LeftBasin``.
``two-sided`` (id 1): the contact network of R⁰ frozen (paper, comparison runs), each contact
a bond whose energy is the second-order Taylor expansion of the packing's own potential about
its R⁰ length, V_b(r) = V(r⁰) + V′(r⁰)(r − r⁰) + ½V″(r⁰)(r − r⁰)² for all r (it also pulls).
It is exact for the spring (the paper's two-sided spring, V = ε/2 (1 − r/σ_ij)²), has the
packing's dynamical matrix at R⁰ for every potential (so the harmonic modes are its linear
modes and A_k^k → 1 as δ → 0), and is defined for every r. In the kernel's terms
g − g⁰ = (dr/r)(V″⁰ − g⁰) = (dr/r) c5, c5 stored per contact. N_c is the (constant) bond count.
"""

from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.core.errors import TypingError
from numba.extending import overload

from ..interactions.forces import contact_mask
from ..interactions.neighbors import build_pairs
from ..interactions.potentials import (
    HERTZ,
    SPRING,
    derivative_change,
    hertz_dv,
    pair_terms,
    spring_remainder,
    taylor_remainder,
)
from ..interactions.rattlers import find_rattlers
from ..names import CONTACTS, ONE_SIDED, TWO_SIDED  # noqa: F401 (re-exported)

# kernels: 0 = one-sided spring (specialised), 1 = two-sided (any potential), 2 = one-sided generic
_K_SPRING1, _K_TWO, _K_GENERIC = 0, 1, 2
#: pair tables of a ``System`` as the kernels take them: kernel id, potential id, N_c⁰ (float),
#: contacts ci, cj (Pc,) int64 with cg (Pc, 8), near pairs ni, nj (Pn,) with ng (Pn, 8).
Tables = namedtuple("Tables", "kernel pot nc0 ci cj cg ni nj ng")

# --------------------------------------------------------------------------------------------
# the backbone system
# --------------------------------------------------------------------------------------------


class LeftBasin(ValueError):
    """A one-sided run whose displacements outgrew every neighbour list the box allows (no
    skin beyond L/2, ``System.widened``): some disk moved more than half the largest skin
    within L/2 from R⁰; the perturbation melted the packing, the run has no result."""


def start_skin(delta):
    """Skin [σ] of a run's first neighbour list: max(0.1σ, 4 max δ) for amplitudes δ [σ]."""
    return max(0.1, 4.0 * float(np.max(delta)))


class System:
    """Backbone of a packing prepared for ``run_batch``.

    R0 (N, 2) positions [σ], L box side [σ], diam (N,) [σ] (the argument order of all of
    ``physics``: positions, box, diameters), pot potential id, contact ``"one-sided"`` /
    ``"two-sided"`` (or its id), skin [σ] of the one-sided neighbour list.

    Attributes: ``keep`` (N,) bool backbone mask; ``n`` = N′; ``nc0`` backbone contacts at R⁰;
    contact pair arrays ``ci, cj`` (Pc,) int64 and ``cg`` (Pc, 8) float64 =
    (r⁰x, r⁰y, |r⁰|, |r⁰|², s − |r⁰|, c5 = V″(r⁰) − g⁰, g⁰ = V′(r⁰)/r⁰, s) of the packing's
    potential (spring: c5 = 1/(s|r⁰|)); near pairs ``ni, nj`` and
    ``ng`` (Pn, 8) = (r⁰x, r⁰y, |r⁰|, |r⁰|², |r⁰|² − s², 1/s², s, 0) (empty for two-sided);
    ``skin`` [σ]; ``tables`` all of them as the kernels take them (``Tables``). Backbone
    coordinates are ordered as ``hessian_csr(..., keep)``: (x, y) of kept disks in increasing
    original index.
    """

    def __init__(self, R0, L, diam, pot, contact, skin=0.1):
        R0 = np.ascontiguousarray(R0, float)
        diam = np.ascontiguousarray(diam, float)
        law = CONTACTS[contact] if isinstance(contact, str) else int(contact)
        self.pot, self.law, self.skin, self.L = int(pot), law, float(skin), float(L)
        self.R0, self.diam = R0, diam
        n = R0.shape[0]
        pairs = build_pairs(R0, L, diam, self.skin if law == ONE_SIDED else 0.0)
        touch = contact_mask(R0, L, diam, pairs)
        rattler, nc = find_rattlers(n, pairs, touch)
        self.keep = ~rattler
        self.n = int(self.keep.sum())
        new = -np.ones(n, dtype=np.int64)
        new[self.keep] = np.arange(self.n)
        both = self.keep[pairs[:, 0]] & self.keep[pairs[:, 1]]
        pairs, c = pairs[both], touch[both]
        i, j = pairs[:, 0], pairs[:, 1]
        r0 = R0[j] - R0[i] + pairs[:, 2:4] * L
        s = 0.5 * (diam[i] + diam[j])
        r0n = np.sqrt(r0[:, 0] ** 2 + r0[:, 1] ** 2)
        self.nc0 = int(c.sum())
        assert self.nc0 == nc
        self.ci, self.cj = new[i[c]], new[j[c]]
        terms = np.array(
            [pair_terms(self.pot, r, ss) for r, ss in zip(r0n[c], s[c], strict=True)]
        ).reshape(-1, 3)
        g0 = terms[:, 1] / r0n[c]
        # c5 = V″(r⁰) − g⁰: the bond law's g − g⁰ = (dr/r) c5; for the spring 1/(s r⁰) exactly
        c5 = 1.0 / (s[c] * r0n[c]) if self.pot == SPRING else terms[:, 2] - g0
        self.cg = np.ascontiguousarray(
            np.column_stack([r0[c, 0], r0[c, 1], r0n[c], r0n[c] ** 2, s[c] - r0n[c], c5, g0, s[c]])
        )
        f = ~c if law == ONE_SIDED else np.zeros(len(c), bool)
        self.ni, self.nj = new[i[f]], new[j[f]]
        self.ng = np.ascontiguousarray(
            np.column_stack(
                [
                    r0[f, 0],
                    r0[f, 1],
                    r0n[f],
                    r0n[f] ** 2,
                    r0n[f] ** 2 - s[f] ** 2,
                    1.0 / s[f] ** 2,
                    s[f],
                    np.zeros(f.sum()),
                ]
            ).reshape(-1, 8)
        )
        self.kernel = (
            _K_TWO if law == TWO_SIDED else _K_SPRING1 if self.pot == SPRING else _K_GENERIC
        )
        self.tables = Tables(
            self.kernel,
            self.pot,
            float(self.nc0),
            self.ci,
            self.cj,
            self.cg,
            self.ni,
            self.nj,
            self.ng,
        )

    def widened(self):
        """This system with twice the skin, for a one-sided run in which some disk moved more
        than skin/2 from R⁰ (the one skin-retry policy: ``run_batch`` and the thermal runs
        both retry through it); ``LeftBasin`` if twice the skin exceeds L/2.

        The pair table holds every image pair closer than σ_ij + skin at R⁰ with its image
        shift fixed; it is valid while every disk stays within skin/2 of R⁰, so that no pair's
        separation changes by skin or more. Under the minimum-image convention that change
        must stay below L/2 (beyond it the pair's nearest image is another one), so no list
        with a skin above L/2 is built: a run that outgrows the last doubling of the skin
        within L/2 (a disk moved by more than half that skin, i.e. > L/8) has left its
        basin. ``stages.perturb.check_reach`` refuses starts that move a disk by L/4.
        """
        wide = 2.0 * self.skin
        if self.law != ONE_SIDED or wide > 0.5 * self.L:
            raise LeftBasin(
                f"a disk moved more than skin/2 = {0.5 * self.skin:.3g} σ from R⁰ and twice "
                f"the skin is beyond half the box (L/2 = {0.5 * self.L:.3g} σ): the "
                "perturbation melted the packing"
            )
        return System(self.R0, self.L, self.diam, self.pot, self.law, wide)

    def modes_layout(self, modes):
        """(B, 2N′) or (B, N′, 2) mode vectors → unit-normalised (B, N′, 2) float64."""
        m = np.asarray(modes, float).reshape(len(modes), self.n, 2)
        return m / np.sqrt((m * m).sum(axis=(1, 2)))[:, None, None]


# --------------------------------------------------------------------------------------------
# kernels (no I/O). Arrays of lanes are (N′, 2, B) C-contiguous; the innermost loop is over B.
# --------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _row(g, p):
    """The 8 geometry entries of pair p (``System.cg`` / ``System.ng`` layout)."""
    return g[p, 0], g[p, 1], g[p, 2], g[p, 3], g[p, 4], g[p, 5], g[p, 6], g[p, 7]


@njit(cache=True, inline="always")
def _pair_du(u, i, j, b, x0, y0):
    """Pair geometry in lane b: du = u_j − u_i [σ] as (du_x, du_y), r⁰·du and |du|² [σ²]."""
    dux = u[j, 0, b] - u[i, 0, b]
    duy = u[j, 1, b] - u[i, 1, b]
    return dux, duy, x0 * dux + y0 * duy, dux * dux + duy * duy


@njit(cache=True, inline="always")
def _add_pair(f, i, j, b, fx, fy):
    """f_i += (fx, fy), f_j −= (fx, fy) in lane b (Newton's third law)."""
    f[i, 0, b] += fx
    f[i, 1, b] += fy
    f[j, 0, b] -= fx
    f[j, 1, b] -= fy


@njit(cache=True, inline="always")
def _add_bond(f, i, j, b, x0, y0, dux, duy, g0, dg):
    """Force change of a contact with g = V′(r)/r = g⁰ + dg: g r − g⁰ r⁰ = dg r⁰ + g du."""
    g = g0 + dg
    _add_pair(f, i, j, b, dg * x0 + g * dux, dg * y0 + g * duy)


@njit(cache=True, inline="always")
def _excess(rdu, du2, dr, r0, rr0):
    """x = r⁰·du/r⁰ − dr [σ] of a contact without cancellation, from r⁰·du, du², dr and
    rr0 = r + r⁰: x = (r⁰·du dr − r⁰ du²)/(r⁰(r + r⁰))."""
    return (rdu * dr - r0 * du2) / (r0 * rr0)


@njit(cache=True, inline="always")
def _stretch(u, i, j, b, x0, y0, r0, r02):
    """(dr = r − r⁰ [σ], x = r⁰·du/r⁰ − dr [σ]) of a contact in lane b, both free of
    cancellation: dr = t/(r + r⁰), t = 2r⁰·du + du², x by ``_excess``."""
    _, _, rdu, du2 = _pair_du(u, i, j, b, x0, y0)
    t = 2.0 * rdu + du2
    rr0 = np.sqrt(r02 + t) + r0
    dr = t / rr0
    return dr, _excess(rdu, du2, dr, r0, rr0)


# Pair bodies: one pair in one lane, on scalars (du from ``_pair_du``; the caller adds the
# force with ``_add_pair``: array arguments of inlined functions with branches cost numba
# reference counts in the pair loop). ``energy`` is a constant at every call site (True in
# ``lane_forces_energy``, False in ``lane_forces``): with it, the pair's V_sim term ρ(dr) −
# g⁰ r⁰ x of ``lane_energy`` with g⁰ r⁰ x = g⁰ (r⁰·du dr − r⁰ du²)/(r + r⁰) and one division
# 1/(r + r⁰) for dr and x (a few ulp from ``lane_energy``'s terms), else 0.


@njit(cache=True, inline="always")
def _spring_body(dux, duy, rdu, du2, x0, y0, r0, r02, ov0, c5, g0, is2, energy):
    """One-sided spring contact of R⁰ → (fx, fy, broken, V_sim term): in contact
    (dr = t/(r + r⁰) < ov⁰) g − g⁰ = dr/(s r r⁰) = t c5/((r + r⁰) r); broken g = 0."""
    t = 2.0 * rdu + du2
    r = np.sqrt(r02 + t)
    den = r + r0
    ov = ov0 * den - t
    dg = t * c5 / (den * r) if ov > 0.0 else -g0
    g = g0 + dg
    e = 0.0
    if energy:
        inv = 1.0 / den
        dr = t * inv
        e = spring_remainder(dr, ov0, is2) - g0 * (rdu * dr - r0 * du2) * inv
    return dg * x0 + g * dux, dg * y0 + g * duy, 1.0 if ov <= 0.0 else 0.0, e


@njit(cache=True, inline="always")
def _bond_body(dux, duy, rdu, du2, x0, y0, r0, r02, c5, g0, half_k, energy):
    """Two-sided bond → (fx, fy, V_sim term): g − g⁰ = (dr/r) c5 for every r; energy
    ½V″⁰ dr² − g⁰ r⁰ x."""
    t = 2.0 * rdu + du2
    r = np.sqrt(r02 + t)
    den = r + r0
    dg = t * c5 / (den * r)
    g = g0 + dg
    e = 0.0
    if energy:
        inv = 1.0 / den
        dr = t * inv
        e = half_k * dr * dr - g0 * (rdu * dr - r0 * du2) * inv
    return dg * x0 + g * dux, dg * y0 + g * duy, e


@njit(cache=True, inline="always")
def _generic_body(pot, dux, duy, rdu, du2, x0, y0, r0, r02, ov0, g0, s, inv_ov, kh, energy):
    """One-sided contact of any potential → (fx, fy, broken, V_sim term): g − g⁰ =
    (ΔV′ − g⁰ dr)/r, ΔV′ = V′(r) − V′(r⁰) without cancellation (``hertz_dv`` /
    ``derivative_change``)."""
    t = 2.0 * rdu + du2
    r = np.sqrt(r02 + t)
    dr = t / (r + r0)
    dv = hertz_dv(dr, inv_ov, kh) if pot == HERTZ else derivative_change(pot, r0, dr, s, r)
    dg = (dv - g0 * dr) / r
    g = g0 + dg
    e = 0.0
    if energy:
        e = taylor_remainder(pot, r0, dr, s) - g0 * (rdu * dr - r0 * du2) / (r + r0)
    return dg * x0 + g * dux, dg * y0 + g * duy, 1.0 if dr >= ov0 else 0.0, e


@njit(cache=True, inline="always")
def _near_body(kernel, pot, dux, duy, rdu, du2, x0, y0, r02, is2, s, energy):
    """A pair apart at R⁰ → (fx, fy, formed, V): its full force V′(r)/r r (0 if r ≥ s)."""
    r = np.sqrt(r02 + 2.0 * rdu + du2)
    ov = s - r
    if kernel == _K_SPRING1:
        g = -ov * is2 / r if ov > 0.0 else 0.0
    else:
        g = pair_terms(pot, r, s)[1] / r
    e = 0.0
    if energy and ov > 0.0:
        e = pair_terms(pot, r, s)[0]
    return g * (x0 + dux), g * (y0 + duy), 1.0 if ov > 0.0 else 0.0, e


@njit(cache=True, inline="always")
def _contacts(tab, u, f, brk, pe, energy, kernel, pot, one):
    """f += F − F⁰ of the contacts of R⁰ in every lane (and pe += their V_sim if ``energy``);
    brk += contacts broken. ``kernel``, ``pot``: ids; ``one``: u has one lane."""
    if one:
        _contacts_one(tab, u, f, brk, pe, energy, kernel, pot)
        return
    B = u.shape[2]
    ci, cj, cg = tab.ci, tab.cj, tab.cg
    for p in range(ci.shape[0]):
        i = ci[p]
        j = cj[p]
        x0, y0, r0, r02, ov0, c5, g0, s = _row(cg, p)
        if kernel == _K_SPRING1:
            is2 = 1.0 / (s * s)
            for b in range(B):
                dux, duy, rdu, du2 = _pair_du(u, i, j, b, x0, y0)
                fx, fy, nb, e = _spring_body(
                    dux, duy, rdu, du2, x0, y0, r0, r02, ov0, c5, g0, is2, energy
                )
                _add_pair(f, i, j, b, fx, fy)
                brk[b] += nb
                if energy:
                    pe[b] += e
        elif kernel == _K_TWO:
            half_k = 0.5 * (c5 + g0)  # ½V″(r⁰)
            for b in range(B):
                dux, duy, rdu, du2 = _pair_du(u, i, j, b, x0, y0)
                fx, fy, e = _bond_body(dux, duy, rdu, du2, x0, y0, r0, r02, c5, g0, half_k, energy)
                _add_pair(f, i, j, b, fx, fy)
                if energy:
                    pe[b] += e
        else:
            inv_ov = 1.0 / ov0
            kh = (ov0 / s) * np.sqrt(ov0 / s) / s
            for b in range(B):
                dux, duy, rdu, du2 = _pair_du(u, i, j, b, x0, y0)
                fx, fy, nb, e = _generic_body(
                    pot, dux, duy, rdu, du2, x0, y0, r0, r02, ov0, g0, s, inv_ov, kh, energy
                )
                _add_pair(f, i, j, b, fx, fy)
                brk[b] += nb
                if energy:
                    pe[b] += e


@njit(cache=True, inline="always")
def _contacts_one(tab, u, f, brk, pe, energy, kernel, pot):
    """``_contacts`` of one trajectory (lane 0), with u_i and f_i of the pair's first disk held
    in registers while consecutive contacts share it (f_j ≠ f_i: no self pairs); f_i gets the
    same additions in the same order as through memory, so f is the same bit for bit."""
    ci, cj, cg = tab.ci, tab.cj, tab.cg
    cur = -1
    uix = uiy = fix = fiy = 0.0
    nbs = brk[0]
    es = pe[0]
    for p in range(ci.shape[0]):
        i = ci[p]
        j = cj[p]
        if i != cur:
            if cur >= 0:
                f[cur, 0, 0] = fix
                f[cur, 1, 0] = fiy
            cur = i
            uix, uiy, fix, fiy = u[i, 0, 0], u[i, 1, 0], f[i, 0, 0], f[i, 1, 0]
        x0, y0, r0, r02, ov0, c5, g0, s = _row(cg, p)
        dux = u[j, 0, 0] - uix
        duy = u[j, 1, 0] - uiy
        rdu = x0 * dux + y0 * duy
        du2 = dux * dux + duy * duy
        if kernel == _K_SPRING1:
            fx, fy, nb, e = _spring_body(
                dux, duy, rdu, du2, x0, y0, r0, r02, ov0, c5, g0, 1.0 / (s * s), energy
            )
        elif kernel == _K_TWO:
            fx, fy, e = _bond_body(
                dux, duy, rdu, du2, x0, y0, r0, r02, c5, g0, 0.5 * (c5 + g0), energy
            )
            nb = 0.0
        else:
            fx, fy, nb, e = _generic_body(
                pot,
                dux,
                duy,
                rdu,
                du2,
                x0,
                y0,
                r0,
                r02,
                ov0,
                g0,
                s,
                1.0 / ov0,
                (ov0 / s) * np.sqrt(ov0 / s) / s,
                energy,
            )
        fix += fx
        fiy += fy
        f[j, 0, 0] -= fx
        f[j, 1, 0] -= fy
        nbs += nb
        if energy:
            es += e
    if cur >= 0:
        f[cur, 0, 0] = fix
        f[cur, 1, 0] = fiy
    brk[0] = nbs
    if energy:
        pe[0] = es


@njit(cache=True, inline="always")
def _nears(tab, u, f, frm, pe, energy, kernel, pot, one):
    """f += F of near pairs (apart at R⁰) that overlap in some lane (pe += their V if
    ``energy``); frm += contacts formed. A pair overlapping in no lane costs the gap test."""
    B = 1 if one else u.shape[2]
    ni, nj, ng = tab.ni, tab.nj, tab.ng
    for p in range(ni.shape[0]):
        i = ni[p]
        j = nj[p]
        x0, y0, _, r02, gap0, is2, s, _ = _row(ng, p)
        hit = 0
        for b in range(B):
            _, _, rdu, du2 = _pair_du(u, i, j, b, x0, y0)
            hit += 1 if gap0 + 2.0 * rdu + du2 < 0.0 else 0
        if hit == 0:
            continue
        for b in range(B):
            dux, duy, rdu, du2 = _pair_du(u, i, j, b, x0, y0)
            fx, fy, nf, e = _near_body(kernel, pot, dux, duy, rdu, du2, x0, y0, r02, is2, s, energy)
            _add_pair(f, i, j, b, fx, fy)
            frm[b] += nf
            if energy:
                pe[b] += e


# The passes take the kernel id, the potential id and whether u has one lane (``one``) as
# arguments. ``lane_forces``, ``lane_forces_energy`` and ``lane_energy`` read them at run time,
# so they compile every kernel; ``kernel_forces`` / ``kernel_energy`` take them as constants
# (``nve``'s integrator, compiled per scene) and compile that kernel only: numba prunes the
# other branches before it types them. One trajectory runs with the lane count the constant 1
# (no lane loop: its setup and alias checks cost more than the pair body; the arithmetic is the
# same). (One shared inlined dispatcher for both widths measured slower.)


@njit(cache=True, inline="always")
def forces_pass(tab, u, f, brk, frm, pe, energy, kernel, pot, one):
    """``lane_forces`` (``energy`` False; pe unused) or ``lane_forces_energy`` (True) for the
    kernel ``kernel``, potential ``pot`` and lane width ``one`` (u has one lane)."""
    f[:] = 0.0
    if energy:
        pe[:] = 0.0
    _contacts(tab, u, f, brk, pe, energy, kernel, pot, one)
    _nears(tab, u, f, frm, pe, energy, kernel, pot, one)


@njit(cache=True, nogil=True, error_model="numpy")
def lane_forces(tab, u, f, brk, frm):
    """Force change f = F(R⁰+u) − F(R⁰) [ε/σ] of every lane, exact at u = 0.

    tab ``Tables``; u, f (N′, 2, B) float64 [σ], [ε/σ] (f overwritten); brk, frm (B,) float64:
    += contacts of R⁰ broken / new contacts formed per lane.
    """
    if u.shape[2] == 1:
        forces_pass(tab, u, f, brk, frm, brk, False, tab.kernel, tab.pot, True)
    else:
        forces_pass(tab, u, f, brk, frm, brk, False, tab.kernel, tab.pot, False)


@njit(cache=True, nogil=True, error_model="numpy")
def lane_forces_energy(tab, u, f, brk, frm, pe):
    """``lane_forces`` and, in the same pass over the pairs, pe (B,) = V_sim [ε] of every lane
    (overwritten; the potential part of ``lane_energy``, to a few ulp per pair; add the kinetic
    part with ``add_kinetic`` for the total)."""
    if u.shape[2] == 1:
        forces_pass(tab, u, f, brk, frm, pe, True, tab.kernel, tab.pot, True)
    else:
        forces_pass(tab, u, f, brk, frm, pe, True, tab.kernel, tab.pot, False)


@njit(cache=True, nogil=True, error_model="numpy")
def add_kinetic(v, out):
    """out (B,) += K = Σ ½ v² [ε] per lane (unit masses); v (N′, 2, B) [σ/time]."""
    B = v.shape[2]
    for i in range(v.shape[0]):
        for c in range(2):
            if B == 1:
                out[0] += 0.5 * v[i, c, 0] * v[i, c, 0]
            else:
                for b in range(B):
                    out[b] += 0.5 * v[i, c, b] * v[i, c, b]


@njit(cache=True, nogil=True, error_model="numpy")
def lane_energy(tab, u, v, out):
    """out (B,) = K + V_sim [ε] of every lane, V_sim = Σ_p V(r) − V(r⁰) − g⁰ r⁰·du.

    tab ``Tables``; u, v (N′, 2, B) float64 [σ], [σ/time]. Per contact, without cancellation
    (the change is ~1e-16 of V(r⁰) at δ ~ 1e-12): V(r) − V(r⁰) − g⁰ r⁰·du = ρ(dr) − g⁰ r⁰ x,
    with ρ = V(r⁰+dr) − V(r⁰) − V′(r⁰) dr (``taylor_remainder``; ½V″(r⁰) dr² for the
    two-sided bond) and x = (r⁰·du dr − r⁰ du²)/(r⁰(r + r⁰)) = (r⁰·du)/r⁰ − dr, of second
    order in du. Near pairs that overlap add V(r) (zero at R⁰).
    """
    if u.shape[2] == 1:
        energy_pass(tab, u, v, out, tab.kernel, tab.pot, True)
    else:
        energy_pass(tab, u, v, out, tab.kernel, tab.pot, False)


@njit(cache=True, inline="always")
def energy_pass(tab, u, v, out, kernel, pot, one):
    """``lane_energy`` for the kernel ``kernel``, potential ``pot`` and lane width ``one``."""
    B = 1 if one else u.shape[2]
    out[:] = 0.0
    for i in range(u.shape[0]):
        for c in range(2):
            for b in range(B):
                out[b] += 0.5 * v[i, c, b] * v[i, c, b]
    for p in range(tab.ci.shape[0]):
        i = tab.ci[p]
        j = tab.cj[p]
        x0, y0, r0, r02, ov0, c5, g0, s = _row(tab.cg, p)
        half_k = 0.5 * (c5 + g0)  # ½V″(r⁰)
        g0r0 = g0 * r0  # V′(r⁰)
        is2 = 1.0 / (s * s)
        if kernel == _K_TWO:
            for b in range(B):
                dr, x = _stretch(u, i, j, b, x0, y0, r0, r02)
                out[b] += half_k * dr * dr - g0r0 * x
        elif kernel == _K_SPRING1:
            for b in range(B):
                dr, x = _stretch(u, i, j, b, x0, y0, r0, r02)
                out[b] += spring_remainder(dr, ov0, is2) - g0r0 * x
        else:
            for b in range(B):
                dr, x = _stretch(u, i, j, b, x0, y0, r0, r02)
                out[b] += taylor_remainder(pot, r0, dr, s) - g0r0 * x
    for p in range(tab.ni.shape[0]):
        i = tab.ni[p]
        j = tab.nj[p]
        x0, y0, _, r02, _, _, s, _ = _row(tab.ng, p)
        for b in range(B):
            _, _, rdu, du2 = _pair_du(u, i, j, b, x0, y0)
            r2 = r02 + 2.0 * rdu + du2
            if r2 < s * s:
                out[b] += pair_terms(pot, np.sqrt(r2), s)[0]


# --------------------------------------------------------------------------------------------
# the passes of one kernel, compiled on their own (called from jitted code with constant ids)
# --------------------------------------------------------------------------------------------


def kernel_forces(tab, u, f, brk, frm, pe, energy, kernel, pot, one):
    """``forces_pass`` compiled as a function of its own for the constants ``energy``,
    ``kernel``, ``pot`` and ``one`` only (callable from jitted code only)."""
    raise NotImplementedError("kernel_forces is called from jitted code only")


def kernel_energy(tab, u, v, out, kernel, pot, one):
    """``energy_pass`` compiled on its own for the constants ``kernel``, ``pot``, ``one``."""
    raise NotImplementedError("kernel_energy is called from jitted code only")


def _constants(name, *args):
    """The values of numba literal types ``args`` (the caller passed constants)."""
    if not all(isinstance(a, types.Literal) for a in args):
        raise TypingError(f"{name} needs constant kernel, potential and lane ids")
    return tuple(a.literal_value for a in args)


_PASS_OPTIONS = dict(nogil=True, error_model="numpy")


@overload(kernel_forces, prefer_literal=True, jit_options=_PASS_OPTIONS)
def _kernel_forces(tab, u, f, brk, frm, pe, energy, kernel, pot, one):
    en, k, p, o = _constants("kernel_forces", energy, kernel, pot, one)

    def impl(tab, u, f, brk, frm, pe, energy, kernel, pot, one):
        forces_pass(tab, u, f, brk, frm, pe, en, k, p, o)

    return impl


@overload(kernel_energy, prefer_literal=True, jit_options=_PASS_OPTIONS)
def _kernel_energy(tab, u, v, out, kernel, pot, one):
    k, p, o = _constants("kernel_energy", kernel, pot, one)

    def impl(tab, u, v, out, kernel, pot, one):
        energy_pass(tab, u, v, out, k, p, o)

    return impl
