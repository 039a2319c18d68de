"""Constant-energy dynamics of perturbations along normal modes, with on-the-fly observables.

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
is rerun from scratch with twice the skin (so results never depend on a stale list).
``two-sided`` (id 1): the contact network of R⁰ frozen (paper, comparison runs), each contact
a bond whose energy is the second-order Taylor expansion of the packing's own potential about
its R⁰ length, V_b(r) = V(r⁰) + V′(r⁰)(r − r⁰) + ½V″(r⁰)(r − r⁰)² for all r (it also pulls).
It is exact for the spring (the paper's two-sided spring, V = ε/2 (1 − r/σ_ij)²), has the
packing's dynamical matrix at R⁰ for every potential (so the harmonic modes are its linear
modes and A_k^k → 1 as δ → 0), and is defined for every r. In the kernel's terms
g − g⁰ = (dr/r)(V″⁰ − g⁰) = (dr/r) c5, c5 stored per contact. N_c is the (constant) bond count.

Batching. ``B`` trajectories of one packing (different modes and/or amplitudes) advance together
with the batch as the innermost, contiguous axis: arrays are (N′, 2, B), so the pair loop is a
SIMD loop over trajectories sharing one pair list. All lanes share the number of steps per
period ``spp``; lane b has its own step dt_b = T_b / spp, T_b = 2π/ω_b, so every lane runs an
exact whole number of steps per period of its own mode, and cos(ω_b t_m) = cos(2π m/spp) is one
table for all lanes. Lanes are grouped by ``spp`` (modes of similar ω) by ``run_batch``.

Integrators are symmetric kick-drift-kick splittings (coefficients ``INTEGRATORS``):
``verlet`` (velocity Verlet, order 2, 1 force/step), ``bm4`` (Blanes & Moan 2002, J. Comput.
Appl. Math. 142, 313, Table 3 SRKN₆ᵇ: order 4, 6 forces/step, error constant ~1e-3 of
Yoshida's), ``fr4`` (Forest–Ruth / Yoshida triple jump, order 4, 3 forces/step, for comparison).

Observables per lane, from exact running sums over the M + 1 = n·spp + 1 grid times
t_m = m dt_b with trapezoid weights w_m (½ at both ends):

* A_k^k (paper Eq. 4): q_m = u_m·ê_b, c_m = cos(2π m/spp),
  A = |Σ w q c − (Σ w q)(Σ w c)/Σ w| / (δ Σ w c²), i.e. ΔR = R − ⟨R⟩_t expanded algebraically;
* ⟨N_c⟩_t (overlapping backbone pairs, r < σ_ij) and the first step at which any contact of R⁰
  broke or any new one formed (``t_change`` in periods T_b; NaN if never);
* energy error max_m |E_m − E₀| / E₀ over steps m ≡ 0 mod ``energy_every`` (default
  ``energy_stride``: ≥ 32 samples per period of the excited mode and ≥ 8 per period of the
  fastest), E₀ = V_sim(δ ê) > 0 the energy the perturbation put in (inf if E₀ ≤ 0).

Step control (``run_batch``): the automatic step is the ``steps_per_period`` harmonic guess
for ``energy_tol``; a lane whose measured energy error still misses it (contact changes feed
the fast modes and the one-sided force has a kink) is rerun at twice its spp, ≤ ``REFINE``
times. Measured (``benchmarks/step_refine.py``): splitting steps at contact crossings instead
changes the error little at N = 58 for up to 3× the force evaluations, so refinement it is.
Runs that still miss, or whose step the user fixed, carry a ``flag_reason``.
* optionally u_m at every ``stride``-th step (samples for the power spectrum).
"""

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from .forces import contact_mask
from .neighbors import build_pairs
from .potentials import (
    HERTZ,
    SPRING,
    derivative_change,
    hertz_dv,
    pair_terms,
    spring_remainder,
    taylor_remainder,
)
from .rattlers import find_rattlers

ONE_SIDED, TWO_SIDED = 0, 1
#: max |u_i| [σ] below which |r² − r⁰²|/r⁰² < 1e-3 for every pair (r⁰ > 0.9σ): series path.
U_SMALL = 2e-4
#: lanes are padded to a multiple of this (LLVM vectorises the lane loop 4 × 4 wide).
PAD = 16
CONTACTS = {"one-sided": ONE_SIDED, "two-sided": TWO_SIDED}


class LeftBasin(ValueError):
    """A one-sided run whose displacements outgrew every neighbour list the box allows (skin
    beyond L/2): the perturbation melted the packing, the run has no result."""

# kernels: 0 = one-sided spring (specialised), 1 = two-sided (any potential), 2 = one-sided generic
_K_SPRING1, _K_TWO, _K_GENERIC = 0, 1, 2


def _bm4():
    a1, a2 = 0.245298957184271, 0.604872665711080
    a3 = 0.5 - (a1 + a2)
    b1, b2, b3 = 0.0829844064174052, 0.396309801498368, -0.0390563049223486
    b4 = 1.0 - 2.0 * (b1 + b2 + b3)
    return [a1, a2, a3, a3, a2, a1], [b1, b2, b3, b4, b3, b2, b1]


def _fr4():
    th = 1.0 / (2.0 - 2.0 ** (1.0 / 3.0))
    return [th, 1.0 - 2.0 * th, th], [th / 2, (1.0 - th) / 2, (1.0 - th) / 2, th / 2]


#: name → (drift coefficients (S,), kick coefficients (S+1,)), step = K₀ D₀ K₁ D₁ … D_{S−1} K_S.
INTEGRATORS = {
    "verlet": ([1.0], [0.5, 0.5]),
    "bm4": _bm4(),
    "fr4": _fr4(),
}
ORDER = {"verlet": 2, "bm4": 4, "fr4": 4}


# --------------------------------------------------------------------------------------------
# harmonic analysis of the integrators: exact for a normal mode of the linearised dynamics
# --------------------------------------------------------------------------------------------

def harmonic_propagator(x, integrator="verlet"):
    """One-step map (..., 2, 2) of ``integrator`` on a harmonic mode, z = (ω q, p), x = ω dt."""
    drifts, kicks = INTEGRATORS[integrator]
    x = np.asarray(x, dtype=float)
    M = np.broadcast_to(np.eye(2), x.shape + (2, 2)).copy()
    for s in range(len(drifts) + 1):
        K = np.broadcast_to(np.eye(2), x.shape + (2, 2)).copy()
        K[..., 1, 0] = -kicks[s] * x
        M = K @ M
        if s < len(drifts):
            D = np.broadcast_to(np.eye(2), x.shape + (2, 2)).copy()
            D[..., 0, 1] = drifts[s] * x
            M = D @ M
    return M


def harmonic_errors(x, integrator="verlet"):
    """(phase error per step [rad], relative energy fluctuation, stable) at x = ω dt.

    Phase: θ − x with cos θ = tr M / 2 (NaN where unstable). Energy: the orbit lies on the
    invariant ellipse of M, so E/E₀ ranges within [λ_min/λ_max, λ_max/λ_min] of that form;
    returned as λ_max/λ_min − 1, a sharp bound on max |E − E₀|/E₀.
    """
    M = harmonic_propagator(x, integrator)
    tr = 0.5 * (M[..., 0, 0] + M[..., 1, 1])
    stable = np.abs(tr) < 1.0
    theta = np.arccos(np.clip(tr, -1.0, 1.0))
    phase = np.where(stable, theta - np.asarray(x, float), np.nan)
    a = -M[..., 1, 0]
    c = M[..., 0, 1]
    b = 0.5 * (M[..., 0, 0] - M[..., 1, 1])
    # eigenvalues of [[a, b], [b, c]]; for a stable map a c − b² > 0
    m = 0.5 * (a + c)
    d = np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b * b, 0.0))
    lam_max = np.abs(m) + d
    lam_min = np.maximum(np.abs(m) - d, 1e-300)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # unstable x: inf
        energy = np.where(stable, lam_max / lam_min - 1.0, np.inf)
    return phase, energy, stable


def stability_limit(integrator="verlet"):
    """Largest x = ω dt such that the integrator is stable on all of (0, x] (Verlet: 2)."""
    xs = np.linspace(1e-3, 6.0, 60001)
    _, _, st = harmonic_errors(xs, integrator)
    bad = np.flatnonzero(~st)
    return float(xs[bad[0] - 1]) if bad.size else float(xs[-1])


_STAB = {}


def _stab(integrator):
    if integrator not in _STAB:
        _STAB[integrator] = 2.0 if integrator == "verlet" else stability_limit(integrator)
    return _STAB[integrator]


def check_step(dt, omega_max, integrator="verlet"):
    """Raise ValueError if ω_max dt is beyond the stability limit of ``integrator``."""
    dt = np.atleast_1d(np.asarray(dt, float))
    lim = _stab(integrator)
    if np.any(dt * omega_max >= lim) or np.any(~np.isfinite(dt)) or np.any(dt <= 0):
        worst = float(np.max(dt))
        raise ValueError(
            f"time step dt = {worst:.4g} is beyond the stability limit of {integrator}: "
            f"need ω_max dt < {lim:.4g}, i.e. dt < {lim / omega_max:.4g} for ω_max = "
            f"{omega_max:.4g}; set a smaller perturb.dt, or perturb.dt: 0 for the automatic "
            f"step")


def _trapezoid_cos(alpha, M):
    """Σ_{m=0}^{M} w_m cos(α m), trapezoid weights (½ at both ends), in closed form."""
    a = math.remainder(alpha, 2.0 * math.pi)
    h = math.sin(0.5 * a)
    if abs(h) < 1e-9:  # α ≡ 0 (mod 2π): every term is 1
        return float(M)
    full = math.sin(0.5 * (M + 1) * a) * math.cos(0.5 * M * a) / h
    return full - 0.5 * (1.0 + math.cos(M * a))


def harmonic_A(spp, n_periods, integrator="verlet"):
    """A_k^k (paper Eq. 4, as the kernel sums it) of an exactly harmonic mode integrated at
    ``spp`` steps per period for ``n_periods`` periods, from the integrator's one-step map.

    A symmetric splitting keeps M₁₁ = M₂₂, so from rest at δ the orbit is q_m = δ cos(θ m)
    exactly, cos θ = tr M/2; with c_m = cos(x m), x = 2π/spp, every sum of Eq. 4 is a
    trapezoid sum of cosines: A = |S(θ − x) + S(θ + x)| / (S(0) + S(2x)) (Σ w c = 0 over
    whole periods). Holds the run-length-independent first-order term −φ_T/4π of the phase
    error per period φ_T, which dominates short runs, and the −Φ²/6 of the total Φ.
    """
    M = harmonic_propagator(2.0 * np.pi / spp, integrator)
    tr = 0.5 * (M[0, 0] + M[1, 1])
    if not abs(tr) < 1.0:
        return math.nan
    theta, x, m = math.acos(tr), 2.0 * math.pi / spp, int(n_periods * spp)
    num = _trapezoid_cos(theta - x, m) + _trapezoid_cos(theta + x, m)
    return abs(num) / (_trapezoid_cos(0.0, m) + _trapezoid_cos(2.0 * x, m))


def steps_per_period(omega_k, omega_max, n_periods, integrator="verlet", phase_tol=0.05,
                     energy_tol=1e-2):
    """(K,) int: smallest even number of steps per period T_k = 2π/ω_k meeting the targets.

    With dt = T_k/spp, exact for harmonic modes (``harmonic_errors``):
    (1) the excited mode's phase error over the whole run, n·spp·|θ(ω_k dt) − ω_k dt|, is at
        most ``phase_tol`` rad (A_k^k − 1 ≈ −Φ²/6, so 0.05 rad costs ≲ 4e-4); for Verlet
        θ − x ≈ x³/24, i.e. Φ ≈ 2π n (ω_k dt)²/24, which grows as n (ω dt)²;
    (2) the relative energy fluctuation of the fastest mode, ω_max dt, is ≤ ``energy_tol``
        (Verlet ≈ (ω dt)²/4: 1e-3 ⇒ ω_max dt ≈ 0.063, the default 1e-2 (bisection) ⇒ 0.2);
        for linear dynamics this bounds the energy error however the energy is spread over
        the modes, and keeps dt well inside 2/ω_max. ``run_batch`` passes its
        ``energy_tol`` and checks the measured error (contact changes are not linear).
    (3) the harmonic A_k^k of the excited mode (``harmonic_A``) is within phase_tol²/6 of 1,
        the cost (1) promises; on short runs the phase error per period, not the total,
        sets it.
    spp is even so that half periods (the −δ turning point) fall on the grid.
    """
    om = np.atleast_1d(np.asarray(omega_k, float))
    a_tol = phase_tol * phase_tol / 6.0
    out = np.empty(om.shape, dtype=np.int64)
    for idx, w in enumerate(om):
        def ok(spp, w=w):
            x = 2.0 * np.pi / spp
            ph, en, st = harmonic_errors(np.array([x, x * omega_max / w]), integrator)
            return bool(st[1] and n_periods * spp * abs(ph[0]) <= phase_tol
                        and en[1] <= energy_tol
                        and abs(harmonic_A(spp, n_periods, integrator) - 1.0) <= a_tol)
        hi = 2
        while not ok(hi):
            hi *= 2
            if hi > 2**40:
                raise ValueError("no step meets the error targets")
        lo = hi // 2
        while hi - lo > 1:  # ok(lo) false (or lo = 1), ok(hi) true; criteria monotone
            mid = (lo + hi) // 2
            if ok(mid):
                hi = mid
            else:
                lo = mid
        out[idx] = hi + (hi % 2)
    return out


# --------------------------------------------------------------------------------------------
# the backbone system
# --------------------------------------------------------------------------------------------

class System:
    """Backbone of a packing prepared for ``run_batch``.

    Attributes: ``keep`` (N,) bool backbone mask; ``n`` = N′; ``nc0`` backbone contacts at R⁰;
    contact pair arrays ``ci, cj`` (Pc,) int64 and ``cg`` (Pc, 8) float64 =
    (r⁰x, r⁰y, |r⁰|, |r⁰|², s − |r⁰|, c5 = V″(r⁰) − g⁰, g⁰ = V′(r⁰)/r⁰, s) of the packing's
    potential (spring: c5 = 1/(s|r⁰|)); near pairs ``ni, nj`` and
    ``ng`` (Pn, 8) = (r⁰x, r⁰y, |r⁰|, |r⁰|², |r⁰|² − s², 1/s², s, 0) (empty for two-sided);
    ``skin`` [σ]. Backbone coordinates are ordered as ``hessian_csr(..., keep)``:
    (x, y) of kept disks in increasing original index.
    """

    def __init__(self, R0, diam, L, pot, contact, skin=0.1):
        R0 = np.ascontiguousarray(R0, float)
        diam = np.ascontiguousarray(diam, float)
        law = CONTACTS[contact] if isinstance(contact, str) else int(contact)
        self.pot, self.law, self.skin, self.L = int(pot), law, float(skin), float(L)
        self.R0, self.diam = R0, diam
        n = R0.shape[0]
        pairs = build_pairs(R0, diam, L, self.skin if law == ONE_SIDED else 0.0)
        touch = contact_mask(R0, L, diam, pairs)
        rattler, nc = find_rattlers(n, pairs, touch)
        self.keep = ~rattler
        self.n = int(self.keep.sum())
        new = -np.ones(n, dtype=np.int64)
        new[self.keep] = np.arange(self.n)
        both = self.keep[pairs[:, 0]] & self.keep[pairs[:, 1]]
        pairs, touch = pairs[both], touch[both]
        i, j = pairs[:, 0], pairs[:, 1]
        r0 = R0[j] - R0[i] + pairs[:, 2:4] * L
        s = 0.5 * (diam[i] + diam[j])
        r0n = np.sqrt(r0[:, 0] ** 2 + r0[:, 1] ** 2)
        c = touch
        self.nc0 = int(c.sum())
        assert self.nc0 == nc
        self.ci, self.cj = new[i[c]], new[j[c]]
        terms = np.array([pair_terms(self.pot, r, ss)
                          for r, ss in zip(r0n[c], s[c], strict=True)]).reshape(-1, 3)
        g0 = terms[:, 1] / r0n[c]
        # c5 = V″(r⁰) − g⁰: the bond law's g − g⁰ = (dr/r) c5; for the spring 1/(s r⁰) exactly
        c5 = 1.0 / (s[c] * r0n[c]) if self.pot == SPRING else terms[:, 2] - g0
        self.cg = np.ascontiguousarray(np.column_stack([
            r0[c, 0], r0[c, 1], r0n[c], r0n[c] ** 2, s[c] - r0n[c], c5, g0, s[c]]))
        if law == ONE_SIDED:
            f = ~c
            self.ni, self.nj = new[i[f]], new[j[f]]
            self.ng = np.ascontiguousarray(np.column_stack([
                r0[f, 0], r0[f, 1], r0n[f], r0n[f] ** 2, r0n[f] ** 2 - s[f] ** 2,
                1.0 / s[f] ** 2, s[f], np.zeros(f.sum())]))
        else:
            self.ni = np.zeros(0, np.int64)
            self.nj = np.zeros(0, np.int64)
            self.ng = np.zeros((0, 8))
        if law == TWO_SIDED:
            self.kernel = _K_TWO
        elif self.pot == SPRING:
            self.kernel = _K_SPRING1
        else:
            self.kernel = _K_GENERIC

    def modes_layout(self, modes):
        """(B, 2N′) or (B, N′, 2) mode vectors → unit-normalised (B, N′, 2) float64."""
        m = np.asarray(modes, float).reshape(len(modes), self.n, 2)
        return m / np.sqrt((m * m).sum(axis=(1, 2)))[:, None, None]


# --------------------------------------------------------------------------------------------
# kernels (no I/O). Arrays of lanes are (N′, 2, B) C-contiguous; the innermost loop is over B.
# --------------------------------------------------------------------------------------------

@njit(cache=True, nogil=True, error_model="numpy")
def _forces(kernel, pot, u, f, ci, cj, cg, ni, nj, ng, brk, frm, small):
    """f = F(R⁰+u) − F(R⁰) [ε/σ] for all lanes; brk/frm += contacts broken/formed per lane.

    ``small``: every |u_i| < U_SMALL, so the spring kernels may use the series path.
    """
    B = u.shape[2]
    one = kernel == _K_SPRING1
    f[:] = 0.0
    for p in range(ci.shape[0]):
        i = ci[p]
        j = cj[p]
        x0 = cg[p, 0]
        y0 = cg[p, 1]
        r0 = cg[p, 2]
        r02 = cg[p, 3]
        ov0 = cg[p, 4]
        isr0 = cg[p, 5]  # c5 = V″⁰ − g⁰ (1/(s r⁰) for the spring)
        g0 = cg[p, 6]
        s = cg[p, 7]
        if small and kernel != _K_GENERIC:
            # |x| = |t|/r⁰² < 1e-3: dr/r⁰ = √(1+x) − 1 and r⁰/r = 1/√(1+x) by their Taylor
            # series to x⁵ (truncation < 1e-16 relative); no sqrt or division
            ir02 = 1.0 / r02
            for b in range(B):
                dux = u[j, 0, b] - u[i, 0, b]
                duy = u[j, 1, b] - u[i, 1, b]
                x = (2.0 * (x0 * dux + y0 * duy) + (dux * dux + duy * duy)) * ir02
                dr = r0 * x * (0.5 + x * (-0.125 + x * (0.0625 + x * (-0.0390625
                                                                        + x * 0.02734375))))
                q = 1.0 + x * (-0.5 + x * (0.375 + x * (-0.3125 + x * (0.2734375
                                                                       - x * 0.24609375))))
                ov = ov0 - dr
                dg = dr * isr0 * q / r0
                if one:
                    dg = dg if ov > 0.0 else -g0
                    brk[b] += 1.0 if ov <= 0.0 else 0.0
                g = g0 + dg
                fx = dg * x0 + g * dux
                fy = dg * y0 + g * duy
                f[i, 0, b] += fx
                f[i, 1, b] += fy
                f[j, 0, b] -= fx
                f[j, 1, b] -= fy
        elif kernel == _K_SPRING1:
            for b in range(B):
                dux = u[j, 0, b] - u[i, 0, b]
                duy = u[j, 1, b] - u[i, 1, b]
                t = 2.0 * (x0 * dux + y0 * duy) + (dux * dux + duy * duy)
                r = np.sqrt(r02 + t)
                den = r + r0
                # in contact (dr = t/(r + r⁰) < ov⁰): g − g⁰ = dr / (s r r⁰); broken: g = 0
                ov = ov0 * den - t
                dg = t * isr0 / (den * r) if ov > 0.0 else -g0
                g = g0 + dg
                fx = dg * x0 + g * dux
                fy = dg * y0 + g * duy
                f[i, 0, b] += fx
                f[i, 1, b] += fy
                f[j, 0, b] -= fx
                f[j, 1, b] -= fy
                brk[b] += 1.0 if ov <= 0.0 else 0.0
        elif kernel == _K_TWO:
            for b in range(B):
                dux = u[j, 0, b] - u[i, 0, b]
                duy = u[j, 1, b] - u[i, 1, b]
                t = 2.0 * (x0 * dux + y0 * duy) + (dux * dux + duy * duy)
                r = np.sqrt(r02 + t)
                dg = t * isr0 / ((r + r0) * r)
                g = g0 + dg
                fx = dg * x0 + g * dux
                fy = dg * y0 + g * duy
                f[i, 0, b] += fx
                f[i, 1, b] += fy
                f[j, 0, b] -= fx
                f[j, 1, b] -= fy
        else:
            hertz = pot == HERTZ
            inv_ov = 1.0 / ov0
            kh = (ov0 / s) * np.sqrt(ov0 / s) / s
            for b in range(B):
                dux = u[j, 0, b] - u[i, 0, b]
                duy = u[j, 1, b] - u[i, 1, b]
                t = 2.0 * (x0 * dux + y0 * duy) + (dux * dux + duy * duy)
                r = np.sqrt(r02 + t)
                dr = t / (r + r0)
                # g − g⁰ = (ΔV′ − g⁰ dr)/r, ΔV′ = V′(r) − V′(r⁰) without cancellation
                dv = hertz_dv(dr, inv_ov, kh) if hertz else derivative_change(pot, r0, dr, s, r)
                dg = (dv - g0 * dr) / r
                g = g0 + dg
                fx = dg * x0 + g * dux
                fy = dg * y0 + g * duy
                f[i, 0, b] += fx
                f[i, 1, b] += fy
                f[j, 0, b] -= fx
                f[j, 1, b] -= fy
                brk[b] += 1.0 if dr >= ov0 else 0.0
    for p in range(ni.shape[0]):
        i = ni[p]
        j = nj[p]
        x0 = ng[p, 0]
        y0 = ng[p, 1]
        gap0 = ng[p, 4]
        hit = 0
        for b in range(B):
            dux = u[j, 0, b] - u[i, 0, b]
            duy = u[j, 1, b] - u[i, 1, b]
            gap = gap0 + 2.0 * (x0 * dux + y0 * duy) + (dux * dux + duy * duy)
            hit += 1 if gap < 0.0 else 0
        if hit == 0:
            continue
        r02 = ng[p, 3]
        is2 = ng[p, 5]
        s = ng[p, 6]
        for b in range(B):
            dux = u[j, 0, b] - u[i, 0, b]
            duy = u[j, 1, b] - u[i, 1, b]
            r = np.sqrt(r02 + 2.0 * (x0 * dux + y0 * duy) + (dux * dux + duy * duy))
            if kernel == _K_SPRING1:
                ov = s - r
                g = -ov * is2 / r if ov > 0.0 else 0.0
            else:
                _, dv, _ = pair_terms(pot, r, s)
                g = dv / r
                ov = s - r
            fx = g * (x0 + dux)
            fy = g * (y0 + duy)
            f[i, 0, b] += fx
            f[i, 1, b] += fy
            f[j, 0, b] -= fx
            f[j, 1, b] -= fy
            frm[b] += 1.0 if ov > 0.0 else 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _energy(kernel, pot, u, v, ci, cj, cg, ni, nj, ng, out):
    """out[b] = K + V_sim [ε] of each lane, V_sim = Σ_p V(r) − V(r⁰) − g⁰ r⁰·du.

    Per contact, without cancellation (the change is ~1e-16 of V(r⁰) at δ ~ 1e-12):
    V(r) − V(r⁰) − g⁰ r⁰·du = ρ(dr) − g⁰ r⁰ x, with ρ = V(r⁰+dr) − V(r⁰) − V′(r⁰) dr
    (``taylor_remainder``; ½V″(r⁰) dr² for the two-sided bond) and
    x = (r⁰·du dr − r⁰ du²)/(r⁰(r + r⁰)) = (r⁰·du)/r⁰ − dr, of second order in du.
    Near pairs that overlap add V(r) (zero at R⁰).
    """
    B = u.shape[2]
    out[:] = 0.0
    for i in range(u.shape[0]):
        for c in range(2):
            for b in range(B):
                out[b] += 0.5 * v[i, c, b] * v[i, c, b]
    for p in range(ci.shape[0]):
        i = ci[p]
        j = cj[p]
        x0 = cg[p, 0]
        y0 = cg[p, 1]
        r0 = cg[p, 2]
        r02 = cg[p, 3]
        half_k = 0.5 * (cg[p, 5] + cg[p, 6])  # ½V″(r⁰)
        g0r0 = cg[p, 6] * r0                   # V′(r⁰)
        s = cg[p, 7]
        ov0 = cg[p, 4]
        is2 = 1.0 / (s * s)
        for b in range(B):
            dux = u[j, 0, b] - u[i, 0, b]
            duy = u[j, 1, b] - u[i, 1, b]
            rdu = x0 * dux + y0 * duy
            du2 = dux * dux + duy * duy
            t = 2.0 * rdu + du2
            r = np.sqrt(r02 + t)
            dr = t / (r + r0)
            x = (rdu * dr - r0 * du2) / (r0 * (r + r0))
            if kernel == _K_TWO:
                rho = half_k * dr * dr
            elif kernel == _K_SPRING1:
                rho = spring_remainder(dr, ov0, is2)
            else:
                rho = taylor_remainder(pot, r0, dr, s)
            out[b] += rho - g0r0 * x
    for p in range(ni.shape[0]):
        i = ni[p]
        j = nj[p]
        x0 = ng[p, 0]
        y0 = ng[p, 1]
        r02 = ng[p, 3]
        s = ng[p, 6]
        for b in range(B):
            dux = u[j, 0, b] - u[i, 0, b]
            duy = u[j, 1, b] - u[i, 1, b]
            r2 = r02 + 2.0 * (x0 * dux + y0 * duy) + (dux * dux + duy * duy)
            if r2 < s * s:
                e, _, _ = pair_terms(pot, np.sqrt(r2), s)
                out[b] += e


@njit(cache=True, nogil=True, error_model="numpy")
def _integrate(kernel, pot, u, v, dt, e, ci, cj, cg, ni, nj, ng, nc0, drifts, kicks,
               n_steps, spp, cos_tab, energy_every, half_skin2, rec_stride, rec, stop_early,
               sums, first, skin_bad, emax, e0):
    """Advance all lanes n_steps from (u, v); fill running sums and flags; return steps done.

    sums (B, 6): Σw qc, Σw q, Σw c, Σw c², Σw N_c, Σw over the grid times visited.
    first / skin_bad (B,) int64: step of the first contact change / skin violation (−1: none).
    emax (B,): max_m |E_m − E₀| / E₀ over m ≡ 0 mod energy_every; e0 (B,): E₀.
    rec (n_s, N′, 2, B): u at every rec_stride-th step if rec_stride > 0. u, v are advanced
    in place.
    """
    n = u.shape[0]
    B = u.shape[2]
    S = drifts.shape[0]
    f = np.empty_like(u)
    brk = np.zeros(B)
    frm = np.zeros(B)
    en = np.empty(B)
    hk = np.empty(B)
    hd = np.empty(B)
    umax = np.zeros(B)
    small = True
    for i in range(n):
        for b in range(B):
            d = u[i, 0, b] * u[i, 0, b] + u[i, 1, b] * u[i, 1, b]
            umax[b] = d if d > umax[b] else umax[b]
            small = small and d < U_SMALL * U_SMALL
    _forces(kernel, pot, u, f, ci, cj, cg, ni, nj, ng, brk, frm, small)
    _energy(kernel, pot, u, v, ci, cj, cg, ni, nj, ng, e0)
    for b in range(B):
        first[b] = -1
        skin_bad[b] = -1
        emax[b] = 0.0
    sums[:] = 0.0
    q = np.zeros(B)
    for i in range(n):
        for k in range(2):
            for b in range(B):
                q[b] += e[i, k, b] * u[i, k, b]
    m = 0
    pending = False  # the last kick of the previous step is deferred into the next first kick
    while True:
        # ---- observe at t_m (u, q, brk, frm, umax are those of t_m) -----------------------
        w = 0.5 if (m == 0 or m == n_steps) else 1.0
        c = cos_tab[m % spp]
        for b in range(B):
            sums[b, 0] += w * q[b] * c
            sums[b, 1] += w * q[b]
            sums[b, 2] += w * c
            sums[b, 3] += w * c * c
            sums[b, 4] += w * (nc0 - brk[b] + frm[b])
            sums[b, 5] += w
            if first[b] < 0 and brk[b] + frm[b] > 0.0:
                first[b] = m
            if half_skin2 > 0.0 and skin_bad[b] < 0 and umax[b] > half_skin2:
                skin_bad[b] = m
        if m > 0 and m % energy_every == 0:
            _energy(kernel, pot, u, v, ci, cj, cg, ni, nj, ng, en)
            for b in range(B):
                d = abs(en[b] - e0[b])
                emax[b] = d if d > emax[b] else emax[b]
        if rec_stride > 0 and m % rec_stride == 0:
            rec[m // rec_stride] = u
        if m == n_steps:
            break
        if stop_early:
            done = True
            for b in range(B):
                if first[b] < 0:
                    done = False
            if done:
                break
        # ---- one step: K₀ D₀ K₁ … D_{S−1} K_S --------------------------------------------
        # series path if |u| < U_SMALL/2 at t_m: within one step |u| grows far less than 2×
        small = True
        for b in range(B):
            if umax[b] >= 0.25 * U_SMALL * U_SMALL:
                small = False
        for s in range(S):
            kc = kicks[s] + (kicks[S] if (s == 0 and pending) else 0.0)
            for b in range(B):
                hk[b] = kc * dt[b]
                hd[b] = drifts[s] * dt[b]
            for i in range(n):
                for k in range(2):
                    vv = v[i, k]
                    uu = u[i, k]
                    ff = f[i, k]
                    for b in range(B):
                        vv[b] += hk[b] * ff[b]
                        uu[b] += hd[b] * vv[b]
            brk[:] = 0.0
            frm[:] = 0.0
            _forces(kernel, pot, u, f, ci, cj, cg, ni, nj, ng, brk, frm, small)
        q[:] = 0.0
        umax[:] = 0.0
        for i in range(n):
            for k in range(2):
                for b in range(B):
                    q[b] += e[i, k, b] * u[i, k, b]
            for b in range(B):
                d = u[i, 0, b] * u[i, 0, b] + u[i, 1, b] * u[i, 1, b]
                umax[b] = d if d > umax[b] else umax[b]
        m += 1
        # synchronise v only where it is observed (energy) or returned (end, early stop)
        pending = not (m % energy_every == 0 or m == n_steps or stop_early)
        if not pending:
            for b in range(B):
                hk[b] = kicks[S] * dt[b]
            for i in range(n):
                for k in range(2):
                    vv = v[i, k]
                    ff = f[i, k]
                    for b in range(B):
                        vv[b] += hk[b] * ff[b]
    for b in range(B):  # E₀ ≤ 0 (the start is not above R⁰): no scale, reported as inf
        emax[b] = emax[b] / e0[b] if e0[b] > 0.0 else np.inf
    return m


# --------------------------------------------------------------------------------------------
# Python driver
# --------------------------------------------------------------------------------------------

def record_stride(omega_max, dt, oversample=2.0):
    """Steps between recorded samples: sampling rate ≥ ``oversample`` × Nyquist for ω_max.

    Nyquist needs Δt_s < π/ω_max; stride = max(1, floor(π / (oversample ω_max dt))).
    """
    return max(1, int(math.floor(np.pi / (oversample * omega_max * float(np.max(dt))))))


def energy_stride(spp, x_max):
    """Steps between energy samples: ≥ 32 per period of the excited mode (spp steps) and
    ≥ 8 per period 2π/ω_max of the fastest (x_max = ω_max dt), whose energy exchange is what
    a contact change excites: stride = max(1, min(spp // 32, floor(2π / (8 x_max))))."""
    return max(1, min(spp // 32, int(math.floor(2.0 * np.pi / (8.0 * x_max)))))


def _run_group(sysm, modes, omega, delta, n_periods, integrator, spp, omega_max, record,
               stop_early, energy_every, oversample):
    nb = len(omega)
    pad = (-nb) % PAD
    if pad:  # the compiled lane loop is SIMD in blocks of 16; pad with copies of lane 0
        idx = np.concatenate([np.arange(nb), np.zeros(pad, np.int64)])
        out = _run_group(sysm, modes[idx], omega[idx], delta[idx], n_periods, integrator, spp,
                         omega_max, record, stop_early, energy_every, oversample)
        return {k: (v[:nb] if isinstance(v, np.ndarray) and v.shape[:1] == (nb + pad,) else v)
                for k, v in out.items()}
    B = nb
    drifts, kicks = (np.asarray(c, float) for c in INTEGRATORS[integrator])
    T = 2.0 * np.pi / omega
    dt = np.ascontiguousarray(T / spp)
    e = np.ascontiguousarray(np.transpose(modes, (1, 2, 0)))  # (N′, 2, B)
    u = np.ascontiguousarray(e * delta[None, None, :])
    v = np.zeros_like(u)
    n_steps = int(n_periods * spp)
    cos_tab = np.cos(2.0 * np.pi * np.arange(spp) / spp)
    if energy_every is None:
        energy_every = energy_stride(spp, float(np.max(dt)) * omega_max)
    if record:
        stride = record_stride(omega_max, dt, oversample)
        rec = np.zeros((n_steps // stride + 1, sysm.n, 2, B))
    else:
        stride = 0
        rec = np.zeros((1, 1, 1, 1))
    sums = np.zeros((B, 6))
    first = np.empty(B, np.int64)
    skin_bad = np.empty(B, np.int64)
    emax = np.empty(B)
    e0 = np.empty(B)
    done = _integrate(sysm.kernel, sysm.pot, u, v, dt, e, sysm.ci, sysm.cj, sysm.cg,
                      sysm.ni, sysm.nj, sysm.ng, float(sysm.nc0), drifts, kicks, n_steps,
                      int(spp), cos_tab, int(energy_every),
                      (0.5 * sysm.skin) ** 2 if sysm.law == ONE_SIDED else 0.0, stride, rec,
                      bool(stop_early), sums, first, skin_bad, emax, e0)
    W = sums[:, 5]
    full = done == n_steps
    A = np.abs(sums[:, 0] - sums[:, 1] * sums[:, 2] / W) / (delta * sums[:, 3])
    out = dict(
        A=A if full else np.full(B, np.nan),
        nc_mean=sums[:, 4] / W if full else np.full(B, np.nan),
        changed=first >= 0,
        t_change=np.where(first >= 0, first / spp, np.nan),
        energy_error=emax, energy_start=e0,
        skin_bad=skin_bad >= 0,
        dt=dt, steps_per_period=np.full(B, spp), steps=np.full(B, done),
    )
    if record:
        out["samples"] = np.ascontiguousarray(np.transpose(rec, (3, 0, 1, 2)))
        out["sample_dt"] = dt * stride
    return out


#: times the automatic step of a run missing energy_tol is halved (spp doubled) and rerun.
REFINE = 3
#: ``flag_reason`` codes of a run (``flag_reasons``); 0 = not flagged.
FLAG_REASONS = {
    0: "ok",
    1: "fixed step: energy error above energy_tol at the user's perturb.dt",
    2: "unresolved: energy error still above energy_tol after the automatic step was halved "
       f"{REFINE} times",
    3: "escaped: the displacements left the box's half (the perturbation melted the packing)",
    4: "no energy scale: E₀ ≤ 0 (the start is not above R⁰ in energy)",
}


def flag_reasons(energy_error, energy_tol, fixed_step, escaped=None):
    """(…) int8 reason codes (``FLAG_REASONS``) from energy errors, the tolerance, whether the
    user fixed the step, and an optional ``escaped`` mask. inf = E₀ ≤ 0; NaN counts as a miss."""
    err = np.asarray(energy_error, float)
    out = np.where(err <= energy_tol, 0, 1 if fixed_step else 2).astype(np.int8)
    out[np.isposinf(err)] = 4
    if escaped is not None:
        out[np.asarray(escaped, bool)] = 3
    return out


def run_batch(R0, diam, L, pot, contact, modes, omega_k, delta, n_periods, omega_max,
              integrator="verlet", dt=None, steps_per_period=None, record=False, lanes=32,
              workers=1, stop_early=False, energy_every=None, skin=None, oversample=2.0,
              system=None, phase_tol=0.05, energy_tol=None, refine=REFINE):
    """Run B perturbation trajectories R(0) = R⁰ + δ_b ê_b, v(0) = 0, for n periods T_b.

    R0 (N, 2) [σ], diam (N,) [σ], L [σ], pot id, contact ``"one-sided"``/``"two-sided"``;
    modes (B, 2N′) or (B, N′, 2) backbone eigenvectors (ordering of ``System``), omega_k (B,)
    their frequencies, delta (B,) amplitudes [σ]; omega_max the largest backbone frequency
    (sets the step bound and the sampling rate). Step: ``steps_per_period`` (int or (B,)), or
    ``dt`` (each lane takes spp = ceil(T_b/dt), dt_b = T_b/spp ≤ dt), or by default
    automatic: first ``steps_per_period(...)`` with ``phase_tol`` and ``energy_tol`` (the
    harmonic bound), then every lane whose measured energy error misses ``energy_tol``
    (contact changes are not harmonic) is rerun at twice its spp, up to ``refine`` times.
    Raises ValueError if any lane's ω_max dt_b is beyond the integrator's stability limit.

    Lanes are grouped ``lanes`` at a time by descending spp (each group takes the largest spp of
    its members) and groups run on ``workers`` threads. ``stop_early`` ends a group once every
    lane has seen a contact change (A, nc_mean are then NaN). Lanes whose motion exceeds skin/2
    are rerun with twice the skin (default skin max(0.1σ, 4 max δ)).

    Returns dict of (B,) arrays in input order: ``A`` (Eq. 4), ``nc_mean`` ⟨N_c⟩_t, ``changed``
    bool, ``t_change`` [periods] (NaN if unchanged), ``energy_error`` max_t|E − E₀|/E₀ with
    E₀ > 0 the energy put in (relative to R⁰; inf if E₀ ≤ 0), sampled every ``energy_every``
    steps (default ``energy_stride``), ``energy_start`` E₀ [ε], ``dt``, ``steps_per_period``,
    ``steps``, ``refinements`` (halvings of the step), ``flag_reason`` int8 (``FLAG_REASONS``;
    all 0 when ``energy_tol`` is None); plus ``nc0``, ``n_backbone``; with ``record`` also
    ``samples`` list of (n_s, N′, 2) displacement samples u(t) = R − R⁰ (subtract the time
    mean for ΔR) and ``sample_dt`` (B,).
    """
    delta = np.atleast_1d(np.asarray(delta, float))
    omega_k = np.atleast_1d(np.asarray(omega_k, float))
    B = len(omega_k)
    delta = np.broadcast_to(delta, (B,)).copy()
    if skin is None:
        skin = max(0.1, 4.0 * float(np.max(delta)))
    sysm = system if system is not None else System(R0, diam, L, pot, contact, skin)
    modes = sysm.modes_layout(modes)
    if len(modes) != B:
        raise ValueError(f"{len(modes)} modes but {B} frequencies")
    T = 2.0 * np.pi / omega_k
    auto = steps_per_period is None and dt is None
    if steps_per_period is not None:
        spp = np.broadcast_to(np.asarray(steps_per_period, np.int64), (B,)).copy()
    elif dt is not None:
        check_step(dt, omega_max, integrator)
        spp = np.ceil(T / dt * (1 - 1e-12)).astype(np.int64)
    else:
        spp = globals()["steps_per_period"](
            omega_k, omega_max, n_periods, integrator, phase_tol,
            1e-2 if energy_tol is None else energy_tol)
    check_step(T / spp, omega_max, integrator)
    args = (n_periods, omega_max, integrator, record, lanes, workers, stop_early,
            energy_every, oversample)
    out = _run_lanes(sysm, modes, omega_k, delta, spp, *args)
    out["refinements"] = np.zeros(B, np.int64)
    if energy_tol is None:
        out["flag_reason"] = np.zeros(B, np.int8)
    else:
        for _ in range(refine if auto else 0):
            bad = np.flatnonzero(~(out["energy_error"] <= energy_tol)
                                 & ~np.isposinf(out["energy_error"]))
            if bad.size == 0:
                break
            again = _run_lanes(sysm, modes[bad], omega_k[bad], delta[bad], 2 * spp[bad], *args)
            spp[bad] *= 2
            out["refinements"][bad] += 1
            for key, val in again.items():
                if key == "samples":
                    for a, b in enumerate(bad):
                        out[key][b] = val[a]
                elif isinstance(val, np.ndarray):
                    out[key][bad] = val
        out["flag_reason"] = flag_reasons(out["energy_error"], energy_tol, not auto)
    return out


def _run_lanes(sysm, modes, omega_k, delta, spp, n_periods, omega_max, integrator, record,
               lanes, workers, stop_early, energy_every, oversample):
    """``run_batch`` at given (B,) spp: group the lanes, run, gather, rerun skin violators."""
    B = len(omega_k)
    order = np.argsort(-spp, kind="stable")
    groups = [order[a:a + lanes] for a in range(0, B, lanes)]

    def job(g):
        return _run_group(sysm, modes[g], omega_k[g], delta[g], n_periods, integrator,
                          int(spp[g].max()), omega_max, record, stop_early, energy_every,
                          oversample)

    if workers > 1 and len(groups) > 1:
        with ThreadPoolExecutor(workers) as ex:
            results = list(ex.map(job, groups))
    else:
        results = [job(g) for g in groups]
    out = {}
    for key in results[0]:
        if key == "samples":
            out[key] = [None] * B
            for g, r in zip(groups, results, strict=True):
                for a, b in enumerate(g):
                    out[key][b] = r[key][a]
            continue
        arr = np.empty((B,) + np.shape(results[0][key])[1:], dtype=results[0][key].dtype)
        for g, r in zip(groups, results, strict=True):
            arr[g] = r[key]
        out[key] = arr
    bad = np.flatnonzero(out["skin_bad"])
    if bad.size and sysm.law == ONE_SIDED:
        if sysm.skin > 0.5 * sysm.L:
            raise LeftBasin("displacements exceed half the box; the perturbation is too large")
        wide = System(sysm.R0, sysm.diam, sysm.L, sysm.pot, sysm.law, 2.0 * sysm.skin)
        again = _run_lanes(wide, modes[bad], omega_k[bad], delta[bad], spp[bad], n_periods,
                           omega_max, integrator, record, lanes, workers, stop_early,
                           energy_every, oversample)
        for key in out:
            if key == "samples":
                for a, b in enumerate(bad):
                    out[key][b] = again[key][a]
            elif key in again and isinstance(again[key], np.ndarray):
                out[key][bad] = again[key]
    del out["skin_bad"]
    out["nc0"] = sysm.nc0
    out["n_backbone"] = sysm.n
    return out


def linear_delta_c(system, modes):
    """(K,) first-order estimate min_p ov⁰_p / |n⁰_p · (e_j − e_i)| [σ] over contacts of R⁰.

    Only a starting guess for ``bisect_delta_c`` (the exact δ_c is paper Eq. 5).
    """
    m = system.modes_layout(modes)
    de = m[:, system.cj] - m[:, system.ci]                      # (K, Pc, 2)
    n0 = system.cg[:, 0:2] / system.cg[:, 2:3]
    proj = np.abs((de * n0[None]).sum(-1))
    with np.errstate(divide="ignore"):
        est = np.where(proj > 0, system.cg[None, :, 4] / proj, np.inf)
    return est.min(axis=1)


def bisect_delta_c(R0, diam, L, pot, modes, omega_k, omega_max, n_b=2, rtol=1e-4,
                   guess=None, integrator="verlet", steps_per_period=None, lanes=32,
                   workers=1, system=None, max_rounds=100):
    """Measured δ_c^a(k) [σ]: smallest δ whose one-sided run changes the contact network
    within the first ``n_b`` periods, by geometric bisection to hi/lo − 1 ≤ ``rtol``.

    All modes are bisected together: each round is one ``run_batch`` (with ``stop_early``)
    over the modes still open, so lanes of similar ω share a SIMD batch. The bracket starts
    at [guess/2, 2 guess] (``guess`` default ``linear_delta_c``) and widens by 4× until
    valid. Returns dict of (K,) arrays ``delta_ca`` (= hi, a δ that changed), ``lo`` (a δ that
    did not), and ``runs`` (trajectories per mode), plus ``rounds``.
    """
    omega_k = np.atleast_1d(np.asarray(omega_k, float))
    K = len(omega_k)
    sysm = system if system is not None else System(R0, diam, L, pot, ONE_SIDED)
    modes = sysm.modes_layout(modes)
    g = linear_delta_c(sysm, modes) if guess is None else np.broadcast_to(guess, (K,))
    if steps_per_period is None:
        steps_per_period = globals()["steps_per_period"](omega_k, omega_max, n_b, integrator)
    spp = np.broadcast_to(np.asarray(steps_per_period, np.int64), (K,))
    runs = np.zeros(K, np.int64)

    def changes(idx, d):
        runs[idx] += 1
        r = run_batch(None, None, None, pot, ONE_SIDED, modes[idx], omega_k[idx], d, n_b,
                      omega_max, integrator, steps_per_period=spp[idx], lanes=lanes,
                      workers=workers, stop_early=True, system=sysm, energy_every=1 << 62)
        return r["changed"]

    lo = 0.5 * np.asarray(g, float)
    hi = 2.0 * np.asarray(g, float)
    for _ in range(max_rounds):  # widen until lo does not change and hi does
        idx = np.arange(K)
        both = np.concatenate([idx, idx])
        c = changes(both, np.concatenate([lo, hi]))
        lo_bad, hi_bad = c[:K], ~c[K:]
        if not (lo_bad.any() or hi_bad.any()):
            break
        hi = np.where(lo_bad, lo, hi)
        lo = np.where(lo_bad, lo / 4.0, lo)
        lo = np.where(hi_bad, hi, lo)
        hi = np.where(hi_bad, hi * 4.0, hi)
    rounds = 0
    while rounds < max_rounds:
        open_ = np.flatnonzero(hi / lo - 1.0 > rtol)
        if open_.size == 0:
            break
        mid = np.sqrt(lo[open_] * hi[open_])
        c = changes(open_, mid)
        hi[open_] = np.where(c, mid, hi[open_])
        lo[open_] = np.where(c, lo[open_], mid)
        rounds += 1
    return dict(delta_ca=hi, lo=lo, runs=runs, rounds=rounds)
