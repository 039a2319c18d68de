"""Thresholds δ_c of the contact network along normal modes: measured and checked.

Units: σ for amplitudes, ε and unit masses otherwise. ``bisect_delta_c`` measures δ_c^a(k), the
smallest amplitude whose one-sided constant-energy run along mode k changes the contact network
within n_b periods (the dynamic counterpart of paper Eq. 5), by geometric bisection over
``nve.run_batch`` rounds, reported as the geometric centre √(lo·hi) of the final bracket;
``linear_delta_c`` is its first-order starting guess. ``root_residual`` checks an analytic δ_c
(``harmonic.delta_c.critical_amplitudes``) by the pair gap at the root.
"""

import numpy as np

from .integrators import steps_per_period
from .nve import RunOptions, run_batch


def linear_delta_c(system, modes):
    """(K,) first-order estimate min_p ov⁰_p / |n⁰_p · (e_j − e_i)| [σ] over contacts of R⁰.

    Only a starting guess for ``bisect_delta_c`` (the exact δ_c is paper Eq. 5).
    """
    m = system.modes_layout(modes)
    de = m[:, system.cj] - m[:, system.ci]  # (K, Pc, 2)
    n0 = system.cg[:, 0:2] / system.cg[:, 2:3]
    proj = np.abs((de * n0[None]).sum(-1))
    with np.errstate(divide="ignore"):
        est = np.where(proj > 0, system.cg[None, :, 4] / proj, np.inf)
    return est.min(axis=1)


def bisect_delta_c(
    system,
    modes,
    omega_k,
    omega_max,
    n_b=2,
    rtol=1e-4,
    guess=None,
    integrator="verlet",
    spp=None,
    lanes=32,
    max_rounds=100,
):
    """Measured δ_c^a(k) [σ]: smallest δ whose one-sided run changes the contact network
    within the first ``n_b`` periods, by geometric bisection to hi/lo − 1 ≤ ``rtol``.

    system a one-sided ``System`` (the stage's: skin 0.1σ); modes (K, 2N′) or (K, N′, 2)
    backbone modes, omega_k (K,) their frequencies, omega_max [1/time] the largest. All modes
    are bisected together: each round is one ``run_batch`` (with ``stop_early``) over the modes
    still open, so lanes of similar ω share a SIMD batch. The bracket starts at
    [guess/2, 2 guess] (``guess`` default ``linear_delta_c``) and widens by 4× until valid.
    Returns dict of (K,) arrays ``delta_ca`` = √(lo·hi), the geometric centre of the final
    bracket (within rtol/2 of either end), ``hi`` (a δ that changed the network), ``lo`` (one
    that did not) and ``runs`` (trajectories per mode), plus ``rounds``.
    """
    omega_k = np.atleast_1d(np.asarray(omega_k, float))
    K = len(omega_k)
    modes = system.modes_layout(modes)
    g = linear_delta_c(system, modes) if guess is None else np.broadcast_to(guess, (K,))
    if spp is None:
        spp = steps_per_period(omega_k, omega_max, integrator)
    spp = np.broadcast_to(np.asarray(spp, np.int64), (K,))
    runs = np.zeros(K, np.int64)

    def changes(idx, d):
        runs[idx] += 1
        opts = RunOptions(
            n_b,
            omega_max,
            integrator,
            spp=spp[idx],
            lanes=lanes,
            stop_early=True,
            energy_every=1 << 62,
        )
        return run_batch(system, modes[idx], omega_k[idx], d, opts)["changed"]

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
    return dict(delta_ca=np.sqrt(lo * hi), hi=hi, lo=lo, runs=runs, rounds=rounds)


def root_residual(pos, L, diam, vectors, res):
    """Largest relative error of δ_c implied by the first event's geometry (float64).

    pos (N, 2) [σ], L [σ], diam (N,) [σ], vectors (K, N, 2) unit modes, res the dict of
    ``delta_c.critical_amplitudes`` (``pair`` (K, 2), ``delta_c`` (K,) [σ], ``sign`` (K,)).
    Returns max_k of the pair's gap | |R⁰ + δ_c e| − σ_ij | at the root divided by the distance
    δ_c |e_j − e_i| it moved (0 if no mode has a finite event): an exact root gives ~1e-16.
    """
    worst_r = 0.0
    imgs = np.array([[a, b] for a in (-1, 0, 1) for b in (-1, 0, 1)], float)
    for k in range(vectors.shape[0]):
        i, j = res["pair"][k]
        d = res["delta_c"][k]
        if i < 0 or not np.isfinite(d):
            continue
        e = vectors[k, j] - vectors[k, i]
        s = 0.5 * (diam[i] + diam[j])
        R = pos[j] - pos[i] - np.round((pos[j] - pos[i]) / L) * L + imgs * L
        gap = np.abs(np.hypot(*(R + res["sign"][k] * d * e).T) - s)
        worst_r = max(worst_r, float(gap.min() / (d * np.hypot(*e))))
    return worst_r
