"""Symplectic splitting integrators: coefficients, exact harmonic error analysis, step choice.

Units: ε, σ, unit masses m; time √(m/ε)σ, frequencies ω in its inverse.

Integrators are symmetric kick-drift-kick splittings (coefficients ``INTEGRATORS``):
``verlet`` (velocity Verlet, order 2, 1 force/step), ``bm4`` (Blanes & Moan 2002, J. Comput.
Appl. Math. 142, 313, Table 3 SRKN₆ᵇ: order 4, 6 forces/step, error constant ~1e-3 of
Yoshida's), ``fr4`` (Forest–Ruth / Yoshida triple jump, order 4, 3 forces/step, for comparison).
On a normal mode of the linearised dynamics each is a 2×2 linear map of z = (ω q, p), exact in
x = ω dt (``harmonic_propagator``): its phase and energy errors (``harmonic_errors``), its
stability limit and the A_k^k a perfectly harmonic mode would show (``harmonic_A``) follow in
closed form, and ``steps_per_period`` picks the step from them. ``record_stride`` and
``energy_stride`` choose the sampling of a run.
"""

import math

import numpy as np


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
