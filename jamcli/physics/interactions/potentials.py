"""One-sided repulsive pair potentials, shared by every stage.

Units: energy ε, length σ (small-disk diameter). Each potential is a function of the
centre distance r and the contact distance σ_ij = (σ_i + σ_j)/2, and is exactly zero for
r ≥ σ_ij. With the dimensionless overlap u = 1 − r/σ_ij > 0:

* ``spring`` (id 0): V = ε/2 u²                         (linear repulsive spring, paper Eq. 1)
* ``hertz``  (id 1): V = (2ε/5) u^(5/2)                  (Hertzian)
* ``rlj``    (id 2): V = ε[(σ_ij/r)¹² − 2(σ_ij/r)⁶ + 1]  (purely repulsive Lennard-Jones,
  cut and shifted at its minimum, which sits at r = σ_ij, so V(σ_ij) = V′(σ_ij) = 0)

``pair_terms`` returns (V, V′, V″) with derivatives in r. All forms are written without
cancellation at tiny overlap: rlj uses q = (σ_ij/r)⁶ − 1 = expm1(−6 log1p(−u)), so
V = ε q², V′ = −12ε (1+q) q / r, V″ = ε (1+q)(72 + 156 q) / r².

``taylor_remainder`` gives V(r⁰ + dr) − V(r⁰) − V′(r⁰) dr, the part of a pair energy change
beyond first order, in closed forms that do not cancel (MD energies at δ ~ 1e-12σ, where the
change is 1e-16 of V(r⁰) itself).

The two-sided contact law of the paper's comparison runs (a bond that also pulls) is not a
pair potential here: ``backbone`` expands each contact's own potential to second order about its
R⁰ length (for the spring that is V = ε/2 u² for all r).
"""

import numpy as np
from numba import njit

from ..names import HERTZ, POTENTIALS, RLJ, SPRING  # noqa: F401 (re-exported)

#: V ∝ u^alpha near contact: used to estimate Δφ from energy and pressure.
EXPONENT = {SPRING: 2.0, HERTZ: 2.5, RLJ: 2.0}
#: V″ at the largest overlaps of interest, in ε/σ_ij²: sets stable time steps.
STIFFNESS = {SPRING: 1.0, HERTZ: 1.5, RLJ: 72.0}


def potential_id(name):
    """Integer id of a potential name (``spring``, ``hertz``, ``rlj``)."""
    return POTENTIALS[name]


@njit(cache=True)
def pair_terms(pot, r, s):
    """(V, dV/dr, d²V/dr²) of potential ``pot`` at distance r, contact distance s.

    Zero for r ≥ s (one-sided). Units ε, ε/σ, ε/σ².
    """
    u = (s - r) / s
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if pot == SPRING:
        return 0.5 * u * u, -u / s, 1.0 / (s * s)
    elif pot == HERTZ:
        su = np.sqrt(u)
        return 0.4 * u * u * su, -u * su / s, 1.5 * su / (s * s)
    else:
        q = np.expm1(-6.0 * np.log1p(-u))
        return q * q, -12.0 * (1.0 + q) * q / r, (1.0 + q) * (72.0 + 156.0 * q) / (r * r)


@njit(cache=True, inline="always")
def force_terms(pot, r, s, inv_s):
    """(V [ε], g = V′(r)/r [ε/σ²]) of ``pot`` at distance r, contact distance s, for the force
    g·r_ij on a pair: ``pair_terms`` with 1/s given (inv_s, stored per pair) and one division,
    by r, so the minimiser's force loop pays one division and one √ per contact instead of
    four divisions (the rounding differs from ``pair_terms``' by a few ulp; rlj divides once
    for 1/r). Zero for r ≥ s."""
    u = (s - r) * inv_s
    if u <= 0.0:
        return 0.0, 0.0
    if pot == SPRING:
        return 0.5 * u * u, -u * inv_s / r
    elif pot == HERTZ:
        su = np.sqrt(u)
        return 0.4 * u * u * su, -u * su * inv_s / r
    ir = 1.0 / r
    q = np.expm1(-6.0 * np.log1p(-u))
    return q * q, -12.0 * (1.0 + q) * q * ir * ir


@njit(cache=True, inline="always")
def spring_remainder(dr, ov, is2):
    """Spring ``taylor_remainder`` from per-contact ov = s − r⁰ and is2 = 1/s²: ½ dr² is2 in
    contact, −V⁰ − V′⁰ dr = ov is2 (dr − ov/2) broken (a select: the lane loop has no branch)."""
    return 0.5 * dr * dr * is2 if dr < ov else ov * is2 * (dr - 0.5 * ov)


@njit(cache=True)
def taylor_remainder(pot, r0, dr, s):
    """V(r⁰+dr) − V(r⁰) − V′(r⁰) dr [ε] of one-sided ``pot`` for a pair in contact at r⁰ < s.

    Written without cancellation for every dr (relative error a few ulp, also for
    |dr| ~ 1e-16 of the overlap). With the overlap ov = s − r⁰ > 0:
    * still overlapping (dr < ov), z = −dr/ov, a = √(1+z) − 1 = z/(1 + √(1+z)):
      spring ½(dr/s)²; hertz (2/5)(ov/s)^{5/2} a² (15/2 + 10a + 5a² + a³) (the exact
      expansion of (1+a)⁵ − 1 − (5/2)((1+a)² − 1)); rlj, with q⁰ = (s/r⁰)⁶ − 1, h = dr/r⁰,
      D = (1+q⁰) expm1(−6 log1p h): 2q⁰(1+q⁰) h² P(h)/(1+h)⁶ + D², P(h) = 21 + 70h + 105h²
      + 84h³ + 35h⁴ + 6h⁵ (so that h² P/(1+h)⁶ = (1+h)⁻⁶ − 1 + 6h exactly);
    * broken (dr ≥ ov): −V(r⁰) − V′(r⁰) dr (both terms of one sign: no cancellation).
    """
    ov = s - r0
    if pot == SPRING:
        return spring_remainder(dr, ov, 1.0 / (s * s))
    if dr >= ov:
        v0, d0, _ = pair_terms(pot, r0, s)
        return -v0 - d0 * dr
    if pot == HERTZ:
        z = -dr / ov
        a = z / (1.0 + np.sqrt(1.0 + z))
        u0 = ov / s
        return 0.4 * u0 * u0 * np.sqrt(u0) * a * a * (7.5 + a * (10.0 + a * (5.0 + a)))
    q0 = np.expm1(-6.0 * np.log1p(-ov / s))
    h = dr / r0
    d = (1.0 + q0) * np.expm1(-6.0 * np.log1p(h))
    ph = 21.0 + h * (70.0 + h * (105.0 + h * (84.0 + h * (35.0 + 6.0 * h))))
    return 2.0 * q0 * (1.0 + q0) * h * h * ph * np.exp(-6.0 * np.log1p(h)) + d * d


@njit(cache=True, inline="always")
def hertz_dv(dr, inv_ov, k):
    """Hertz V′(r⁰+dr) − V′(r⁰) from per-contact constants 1/ov and k = (ov/s)^{3/2}/s
    (``derivative_change``); z = −dr/ov clamped at −1, where a = −1 gives −V′(r⁰) exactly
    (broken contact), so the lane loop has no branch."""
    z = max(-dr * inv_ov, -1.0)
    a = z / (1.0 + np.sqrt(1.0 + z))
    return -k * (a * (3.0 + a * (3.0 + a)))


@njit(cache=True)
def derivative_change(pot, r0, dr, s, r):
    """V′(r⁰+dr) − V′(r⁰) [ε/σ] of one-sided ``pot``, contact at r⁰ < s, r = r⁰ + dr.

    Without cancellation (r⁰ + dr itself would round dr to ulp(r⁰) ~ 1e-16σ): spring dr/s²;
    hertz −(ov/s)^{3/2} a (3 + 3a + a²)/s with a = √(1+z) − 1, z = −dr/ov (from
    (1+a)³ − 1); rlj, V′ = −12 q(1+q)/r with q = q⁰ + D (``taylor_remainder``):
    −12 [D (1 + q⁰ + q)/r − q⁰(1+q⁰) dr/(r r⁰)]; broken (dr ≥ ov): −V′(r⁰).
    """
    ov = s - r0
    if pot == HERTZ:
        u0 = ov / s
        return hertz_dv(dr, 1.0 / ov, u0 * np.sqrt(u0) / s)
    if dr >= ov:
        return -pair_terms(pot, r0, s)[1]
    if pot == SPRING:
        return dr / (s * s)
    q0 = np.expm1(-6.0 * np.log1p(-ov / s))
    d = (1.0 + q0) * np.expm1(-6.0 * np.log1p(dr / r0))
    return -12.0 * (d * (1.0 + 2.0 * q0 + d) - q0 * (1.0 + q0) * dr / r0) / r
