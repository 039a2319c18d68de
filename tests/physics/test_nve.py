"""Constant-energy perturbation runs (jamcli.physics.dynamics.nve) against independent ground truth.

Modes come from numpy.linalg.eigh of the dense backbone Hessian (translations projected out);
δ_c(k) from brute-force roots of |r⁰_ij + δ e_ij|² = σ_ij² over every neighbour-list pair.
"""

import numpy as np
import pytest

from jamcli.physics.dynamics import nve
from jamcli.physics.dynamics.onset import bisect_delta_c
from jamcli.physics.interactions.hessian import hessian_csr
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import RLJ, SPRING
from jamcli.physics.packing.protocol import make_packing

_CACHE = {}


def packing(n, dphi=1e-5, pot=SPRING, seed=1):
    key = (n, dphi, pot, seed)
    if key not in _CACHE:
        for sd in range(seed, seed + 5):  # the protocol occasionally fails (e.g. rlj N = 12)
            try:
                p = make_packing(n, dphi, pot, sd)
            except Exception:
                continue
            if "reason" not in p:
                break
        else:
            pytest.skip(f"protocol made no packing for N={n}, dphi={dphi}, pot={pot}")
        R0, d, L = p["positions"], p["diameters"], p["box"]
        sysm = nve.System(R0, L, d, pot, "one-sided")
        H, _ = hessian_csr(R0, L, d, build_pairs(R0, L, d, 0.0), pot, sysm.keep)
        nb = sysm.n
        T = np.zeros((2 * nb, 2))
        T[0::2, 0] = T[1::2, 1] = 1.0 / np.sqrt(nb)
        P = np.eye(2 * nb) - T @ T.T
        w2, V = np.linalg.eigh(P @ H.toarray() @ P)
        order = np.argsort(w2)[2:]  # drop the two translations
        assert w2[order[0]] > 1e-10
        p["omega_max"] = float(np.sqrt(w2[order[-1]]))
        _CACHE[key] = (p, np.sqrt(w2[order]), np.ascontiguousarray(V[:, order].T), sysm)
    return _CACHE[key]


def brute_delta_c(sysm, modes):
    """(K,) smallest |δ| at which any pair of the list changes overlap state along each mode."""
    out = []
    ij = [
        (sysm.ci, sysm.cj, sysm.cg[:, 0:2], sysm.cg[:, 7]),
        (sysm.ni, sysm.nj, sysm.ng[:, 0:2], sysm.ng[:, 6]),
    ]
    m = sysm.modes_layout(modes)
    for e in m:
        best = np.inf
        for i, j, r0, s in ij:
            for p in range(len(i)):
                de = e[j[p]] - e[i[p]]
                roots = np.roots([de @ de, 2 * r0[p] @ de, r0[p] @ r0[p] - s[p] ** 2])
                roots = roots[np.abs(roots.imag) < 1e-30 * max(1.0, np.abs(roots).max())].real
                if roots.size:
                    best = min(best, np.abs(roots).min())
        out.append(best)
    return np.array(out)


def run(p, modes, w, delta, n, contact="one-sided", pot=SPRING, omega_max=None, **kw):
    """run_batch on packing p; omega_max defaults to the packing's largest frequency."""
    if omega_max is None:
        omega_max = p["omega_max"]
    skin = kw.pop("skin", None)
    skin = nve.start_skin(delta) if skin is None else skin
    sysm = nve.System(p["positions"], p["box"], p["diameters"], pot, contact, skin)
    return nve.run_batch(sysm, modes, w, delta, nve.RunOptions(n, omega_max, **kw))


@pytest.mark.parametrize("n", [12, pytest.param(58, marks=pytest.mark.slow)])
def test_two_sided_every_mode_harmonic(n):
    p, w, V, _ = packing(n)
    K = len(w)
    for delta in (1e-12, 1e-9, 1e-6):
        r = run(p, V, w, np.full(K, delta), 100, "two-sided")
        assert np.all(np.abs(r["A"] - 1.0) < 1e-3), (delta, np.abs(r["A"] - 1).max())
        assert np.all(r["nc_mean"] == r["nc0"]) and not r["changed"].any()
        assert np.all(r["energy_error"] < 2e-2)


def test_one_sided_tiny_delta_exact_equilibrium():
    # the residual force at R⁰ is subtracted: δ = 1e-12 is as harmonic as δ = 1e-9
    p, w, V, _ = packing(12)
    r = run(p, V, w, np.full(len(w), 1e-12), 100)
    assert np.all(np.abs(r["A"] - 1.0) < 1e-3)
    assert not r["changed"].any()


def test_exact_harmonic_solution():
    # linearised dynamics: the Verlet solution of a normal mode is exactly δ ê cos(ω̃ t_m),
    # ω̃ dt = 2 arcsin(ω dt/2); at δ = 1e-10 the geometric nonlinearity is ~1e-10
    p, w, V, _ = packing(12)
    k = [0, len(w) // 2, len(w) - 1]
    spp = 40
    r = run(
        p, V[k], w[k], 1e-10, 3, "two-sided", spp=spp, record=True, oversample=1e-9, energy_every=1
    )  # oversample → stride 1: every step recorded
    for a, kk in enumerate(k):
        u = r["samples"][a].reshape(len(r["samples"][a]), -1)
        dt = r["dt"][a]
        t = np.arange(len(u)) * dt
        wt = 2.0 * np.arcsin(w[kk] * dt / 2.0) / dt
        exact = 1e-10 * np.cos(wt * t)[:, None] * V[kk][None, :]
        assert np.abs(u - exact).max() < 1e-7 * 1e-10
        # and the continuum solution to the expected phase error (ω dt)³/24 per step
        cont = 1e-10 * np.cos(w[kk] * t)[:, None] * V[kk][None, :]
        assert np.abs(u - cont).max() < 1e-10 * 3 * spp * (w[kk] * dt) ** 3 / 24 * 1.5


@pytest.mark.parametrize("integrator,order", [("verlet", 2), ("bm4", 4), ("fr4", 4)])
def test_energy_error_order(integrator, order):
    p, w, V, _ = packing(12)
    k = [len(w) - 1]
    errs = []
    for spp in (40, 80, 160):
        r = run(p, V[k], w[k], 1e-7, 5, "two-sided", integrator=integrator, spp=spp, energy_every=1)
        errs.append(r["energy_error"][0])
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.3), (errs, rates)
    # and the harmonic bound used by steps_per_period is sharp
    _, bound, _ = nve.harmonic_errors(2 * np.pi / 160, integrator)
    assert errs[-1] <= bound * 1.01 and errs[-1] > 0.5 * bound


def test_step_beyond_stability_refused():
    p, w, V, _ = packing(12)
    with pytest.raises(ValueError, match="stability limit"):
        run(p, V[:1], w[:1], 1e-9, 1, dt=2.01 / w.max())
    with pytest.raises(ValueError, match="stability limit"):
        run(p, V[:1], w[:1], 1e-9, 1, spp=3)  # ω_max dt = 2 sin(π/3) ω_max/ω_1 > 2
    assert abs(nve.stability_limit("verlet") - 2.0) < 1e-3


def test_steps_per_period_rule():
    spp = nve.steps_per_period(np.array([0.1, 1.0]), 1.0, "verlet", energy_tol=1e-2)
    assert np.all(spp % 2 == 0)
    x = 2 * np.sin(np.pi / spp)  # Verlet's matched ω_k dt
    x_max = x * np.array([10.0, 1.0])  # ω_max dt
    _, en, _ = nve.harmonic_errors(x_max, "verlet")
    assert np.all(en <= 1e-2)  # the energy target holds …
    _, en2, _ = nve.harmonic_errors(2 * np.sin(np.pi / (spp - 2)) * np.array([10.0, 1.0]), "verlet")
    assert np.all(en2 > 1e-2)  # … and is what binds
    assert np.all(np.abs(x_max - 0.2) < 0.02)  # (ω_max dt)²/4 ≈ 1e-2
    assert nve.steps_per_period(1.0, 1.0, "bm4")[0] < spp[1]


@pytest.mark.parametrize("integrator", ["verlet", "bm4", "fr4"])
def test_matched_step_closes_the_orbit(integrator):
    """θ(matched_x(spp)) = 2π/spp to rounding: the discrete orbit repeats every spp steps."""
    from jamcli.physics.dynamics.integrators import harmonic_propagator, matched_x

    for spp in (7, 32, 1000, 10**6):
        M = harmonic_propagator(float(matched_x(spp, integrator)), integrator)
        cos_t, sin_t = 0.5 * (M[0, 0] + M[1, 1]), np.sqrt(-M[0, 1] * M[1, 0])
        theta = np.arctan2(sin_t, cos_t)
        assert abs(theta * spp / (2 * np.pi) - 1) < 1e-13
        assert abs(cos_t**2 + sin_t**2 - 1) < 1e-14  # det M = 1
    with pytest.raises(ValueError, match="3 steps"):
        matched_x(2, integrator)
    if integrator == "fr4":  # θ(x) peaks at 0.98 rad < 2π/6
        with pytest.raises(ValueError, match="too few steps"):
            matched_x(6, integrator)


def test_harmonic_mode_has_A_one_at_coarse_steps():
    """A two-sided packing at δ ≪ σ is harmonic to O(δ): at 8 steps per period (Verlet phase
    error 0.11 rad per period, 5.5 rad over 50 periods with dt = T/spp) the matched step
    keeps A_k^k = 1 and the run ends where it started."""
    p, w, V, _ = packing(12)
    k = [len(w) // 2]
    r = run(p, V[k], w[k], 1e-9, 50, "two-sided", spp=8, energy_every=1)
    assert abs(r["A"][0] - 1) < 1e-6, r["A"]
    assert abs(r["dt"][0] - 2 * np.sin(np.pi / 8) / w[k][0]) < 1e-15 / w[k][0]


@pytest.mark.slow
def test_one_sided_threshold_every_mode():
    p, w, V, sysm = packing(58)
    dc = brute_delta_c(sysm, V)
    below = run(p, V, w, 0.999 * dc, 100)
    # Modes with large δ_c (≳ 1e-4σ: the breaking pair moves tangentially, the overlap closes
    # at second order in δ) feel the geometric nonlinearity at the 1e-3 level: there the exact
    # dynamics (converged in dt, both integrators) breaks the contact after several periods.
    tangential = dc > 1e-4
    assert tangential.sum() <= 2
    assert not below["changed"][~tangential].any()
    assert np.all(below["t_change"][below["changed"]] > 2.0)
    assert np.all(below["A"] >= 0.999), below["A"].min()
    above = run(p, V, w, 1.001 * dc, 2, stop_early=True)
    assert above["changed"][~tangential].all()
    assert np.all(above["t_change"][~tangential] <= 2.0)


def test_bisection_matches_brute_force():
    p, w, V, sysm = packing(12)
    dc = brute_delta_c(sysm, V)
    b = bisect_delta_c(sysm, V, w, w.max(), n_b=2, rtol=1e-5)
    assert np.all(np.abs(b["hi"] / dc - 1.0) < 1e-3), np.abs(b["hi"] / dc - 1)
    assert np.all(b["lo"] < b["hi"])
    # δ_c^a is the bracket's geometric centre, within rtol of both ends
    assert np.array_equal(b["delta_ca"], np.sqrt(b["lo"] * b["hi"]))
    assert np.all(b["hi"] / b["lo"] - 1.0 <= 1e-5)


@pytest.mark.parametrize("dphi,pot", [(1e-8, SPRING), (1e-1, SPRING), (1e-5, RLJ)])
def test_extremes_finite(dphi, pot):
    # rlj runs on the spring packing: the subtracted residual force keeps R⁰ an equilibrium
    # (the protocol does not reliably make small rlj packings); ω_max from the rlj Hessian
    p, w, V, sysm = packing(12, dphi)
    wmax = p["omega_max"]
    if pot == RLJ:
        R0, d, L = p["positions"], p["diameters"], p["box"]
        H, _ = hessian_csr(R0, L, d, build_pairs(R0, L, d, 0.0), RLJ, sysm.keep)
        w2, V = np.linalg.eigh(H.toarray())
        V, w = V[:, 2:].T.copy(), np.sqrt(np.abs(w2[2:]))
        wmax = w.max()
    k = [0, len(w) - 1]
    for delta in (1e-12, 1e-6, 1e-1):
        r = run(p, V[k], w[k], delta, 3, pot=pot, omega_max=wmax)
        for key in ("A", "nc_mean", "energy_error", "t_change"):
            vals = r[key][~np.isnan(r["t_change"])] if key == "t_change" else r[key]
            assert np.all(np.isfinite(vals)), (key, dphi, pot, delta, r[key])
        if delta == 1e-1:
            assert r["changed"].all()


def test_large_delta_skin_rerun():
    # δ = 0.1σ moves disks beyond skin/2 of the default list: rerun with a wider skin
    p, w, V, _ = packing(12)
    a = run(p, V[:2], w[:2], 0.1, 3, skin=0.05)
    b = run(p, V[:2], w[:2], 0.1, 3, skin=1.0)
    np.testing.assert_allclose(a["A"], b["A"], rtol=1e-9)
    np.testing.assert_allclose(a["nc_mean"], b["nc_mean"], rtol=1e-12)
