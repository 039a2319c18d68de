"""Symplectic splitting integrators: coefficients, exact harmonic error analysis, step choice.

Units: ε, σ, unit masses m; time √(m/ε)σ, frequencies ω in its inverse.

Integrators are symmetric kick-drift-kick splittings (coefficients ``INTEGRATORS``):
``verlet`` (velocity Verlet, order 2, 1 force/step), ``bm4`` (Blanes & Moan 2002, J. Comput.
Appl. Math. 142, 313, Table 3 SRKN₆ᵇ: order 4, 6 forces/step, error constant ~1e-3 of
Yoshida's), ``fr4`` (Forest–Ruth / Yoshida triple jump, order 4, 3 forces/step, for comparison).
On a normal mode of the linearised dynamics each is a 2×2 linear map of z = (ω q, p), exact in
x = ω dt (``harmonic_propagator``): its phase and energy errors (``harmonic_errors``) and its
stability limit follow in closed form. Runs along a mode take the *matched* step
(``matched_step``) at which the excited mode's discrete orbit has a period of exactly spp steps,
so its phase error is zero at any run length and A_k^k of a harmonic mode is 1 to rounding;
``steps_per_period`` then picks spp from the energy error of the fastest mode alone.
``record_stride`` and ``energy_stride`` choose the sampling of a run.
"""

import functools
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
            f"step"
        )


def rotation_angle(M):
    """(…) θ [rad] that a stable symmetric one-step map M (…, 2, 2) turns z by per step:
    cos θ = tr M/2, sin θ = √(−M₀₁ M₁₀) (det M = 1, M₀₀ = M₁₁), as atan2 so that θ keeps full
    relative precision at small x (arccos of tr M/2 ≈ 1 − θ²/2 would lose it)."""
    return np.arctan2(
        np.sqrt(np.maximum(-M[..., 0, 1] * M[..., 1, 0], 0.0)), 0.5 * (M[..., 0, 0] + M[..., 1, 1])
    )


_RISING = {}


def _rising(integrator):
    """Largest x up to which θ(x) increases (fr4's θ peaks at 0.98 rad, x ≈ 1.2, inside its
    stability limit): the branch a matched step is taken on."""
    if integrator not in _RISING:
        xs = np.linspace(1e-3, _stab(integrator), 20001)
        th = rotation_angle(harmonic_propagator(xs, integrator))
        down = np.flatnonzero(np.diff(th) <= 0)
        _RISING[integrator] = float(xs[down[0]]) if down.size else float(xs[-1])
    return _RISING[integrator]


def matched_x(spp, integrator="verlet"):
    """(…) x = ω dt at which ``integrator`` turns a harmonic mode by exactly 2π/spp per step.

    The one-step map of a symmetric splitting rotates z = (ω q, p) on an invariant ellipse by
    θ(x), cos θ = tr M/2 (``harmonic_propagator``); with dt = x/ω and θ(x) = 2π/spp the
    discrete orbit of that mode repeats every spp steps exactly, q_m = q₀ cos(2π m/spp): the
    integrator's phase error of the excited mode is removed, not bounded (Verlet:
    x = 2 sin(π/spp), i.e. dt smaller than T/spp by (π/spp)²/6). spp ≥ 3 (spp = 2 needs x at
    the stability limit). Other integrators: θ(x) = 2π/spp by bisection to rounding
    (``rotation_angle``).
    """
    spp = np.asarray(spp, float)
    if np.any(spp < 3):
        raise ValueError(f"a matched step needs ≥ 3 steps per period, got {spp.min():g}")
    target = 2.0 * np.pi / spp
    if integrator == "verlet":
        return 2.0 * np.sin(0.5 * target)
    lo, hi = 0.5 * target, np.minimum(2.0 * target, _rising(integrator))
    for _ in range(80):  # θ increases with x up to _rising
        mid = 0.5 * (lo + hi)
        th = rotation_angle(harmonic_propagator(mid, integrator))
        lo, hi = np.where(th < target, mid, lo), np.where(th < target, hi, mid)
    x = 0.5 * (lo + hi)
    if np.any(np.abs(rotation_angle(harmonic_propagator(x, integrator)) / target - 1) > 1e-12):
        raise ValueError(
            f"{integrator} cannot turn a mode by 2π/{spp.min():g} per step within "
            "its stability limit: too few steps per period"
        )
    return x


def matched_step(omega, spp, integrator="verlet"):
    """(…) dt [time] = ``matched_x``(spp)/ω: the step at which a harmonic mode of frequency ω
    [1/time] has a discrete period of exactly spp steps (its A_k^k is then 1 to rounding)."""
    return matched_x(spp, integrator) / np.asarray(omega, float)


def fewest_steps(omega, dt, integrator="verlet"):
    """(…) int64: the fewest steps per period (≥ 3) whose matched step (``matched_step``) is
    ≤ dt [time] for a mode of frequency ω [1/time] (a user's fixed step: no lane exceeds it)."""
    om = np.atleast_1d(np.asarray(omega, float))

    def ok(spp, w):
        x = _matched_x_int(spp, integrator)
        return x is not None and x / w <= dt

    out = np.empty(om.shape, np.int64)
    for i, w in enumerate(om):
        n = max(3, int(math.ceil(2.0 * np.pi / (w * dt) * (1 - 1e-12))))
        while n > 3 and ok(n - 1, w):  # x(spp) < 2π/spp (Verlet): a few fewer may do
            n -= 1
        while not ok(n, w):
            n += 1
        out[i] = n
    return out


def steps_per_period(omega_k, omega_max, integrator="verlet", energy_tol=1e-2):
    """(K,) int: smallest even number of steps per period of mode k whose matched step
    (``matched_step``: the excited mode's discrete period is exactly spp steps, so its phase
    error is zero at any run length) keeps the fastest mode within ``energy_tol``.

    Criterion: the relative energy fluctuation of the fastest mode at x_max = ω_max dt
    (``harmonic_errors``; Verlet ≈ (ω dt)²/4: 1e-3 ⇒ ω_max dt ≈ 0.063, the default 1e-2
    (bisection) ⇒ 0.2) is ≤ energy_tol. For linear dynamics this bounds the energy error
    however the energy is spread over the modes, and keeps dt well inside the stability
    limit; ``run_batch`` measures the error of the real (contact-changing) run and refines.
    spp is even so that half periods (the −δ turning point) fall on the grid.
    """
    om = np.atleast_1d(np.asarray(omega_k, float))
    uniq, inv = np.unique(om, return_inverse=True)  # lanes of one mode share ω

    def ok(spp, w):
        x = _matched_x_int(int(spp), integrator)
        if x is None:  # too few steps for this integrator to turn by 2π/spp at all
            return False
        _, en, st = harmonic_errors(np.array([x * omega_max / w]), integrator)
        return bool(st[0] and en[0] <= energy_tol)

    out = np.array([smallest_even(functools.partial(ok, w=w)) for w in uniq], np.int64)
    return out[inv.reshape(om.shape)]


#: refinement of a run that missed energy_tol: its step shrinks by
#: clip(REFINE_MARGIN √(err/tol), REFINE_MIN, REFINE_MAX) (``refine_factor``)
REFINE_MARGIN, REFINE_MIN, REFINE_MAX = 1.2, 1.25, 4.0


def refine_factor(err, tol):
    """(…) factor ≥ REFINE_MIN by which the step of a run whose measured relative energy error
    ``err`` missed ``tol`` is divided (spp multiplied) for its rerun: the energy error of a
    symplectic splitting scales as dt² or faster (Verlet dt²; runs with contact changes over
    10³ periods at N = 58: median dt^2.0, range 0.8–3.4), so (err/tol)^½ with a 20 % margin,
    clipped to [REFINE_MIN, REFINE_MAX]; REFINE_MAX where err is NaN or inf. One rerun
    instead of up to REFINE halvings; on Fig. 2c at n = 10⁴ it integrates 3 % more steps than
    halving did (the long runs' errors fall faster than dt², docs/benchmarks.md §1e)."""
    err = np.asarray(err, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = REFINE_MARGIN * np.sqrt(err / tol)
    return np.where(np.isfinite(f), np.clip(f, REFINE_MIN, REFINE_MAX), REFINE_MAX)


def refined_steps(spp, err, tol):
    """(…) int64: the even spp of the rerun of runs at ``spp`` that missed ``tol`` with error
    ``err`` (``refine_factor``; even like ``steps_per_period``, and more steps: the factor is
    ≥ REFINE_MIN > 1)."""
    spp = np.asarray(spp, np.int64)
    return 2 * np.ceil(0.5 * spp * refine_factor(err, tol)).astype(np.int64)


@functools.lru_cache(maxsize=4096)
def _matched_x_int(spp, integrator):
    """``matched_x`` of one integer spp, cached (the step search asks for the same ones over
    and over; fr4/bm4 bisect each), None where the integrator cannot turn by 2π/spp."""
    try:
        return float(matched_x(spp, integrator))
    except ValueError:
        return None


def smallest_even(ok, start=4):
    """Smallest even n ≥ ``start`` with ok(n) true, for a criterion monotone in n (false below
    some n, true above): doubling, then bisection. ValueError if none up to 2⁴⁰."""
    hi = start
    while not ok(hi):
        hi *= 2
        if hi > 2**40:
            raise ValueError("no step meets the error targets")
    lo = max(hi // 2, start - 1)
    while hi - lo > 1:  # ok(lo) false (or lo < start), ok(hi) true
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi + (hi % 2)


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
