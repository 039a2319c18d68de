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

``two_sided`` variants (the paper's comparison) keep the spring branch for u < 0 too:
V = ε/2 u² for all r (a spring that also pulls).
"""

import numpy as np
from numba import njit

SPRING, HERTZ, RLJ = 0, 1, 2
POTENTIALS = {"spring": SPRING, "hertz": HERTZ, "rlj": RLJ}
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


@njit(cache=True)
def pair_terms_two_sided(r, s):
    """Two-sided spring: V = ε/2 (1 − r/s)² for every r (it also pulls when stretched)."""
    u = (s - r) / s
    return 0.5 * u * u, -u / s, 1.0 / (s * s)
