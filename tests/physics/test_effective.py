"""Effective modes from covariances, checked against exactly harmonic motion.

Ground truth: a harmonic system with known modes e_k and frequencies ω_k, evolved in closed
form u(t) = Σ a_k cos(ω_k t + φ_k) e_k (no integrator in the loop), so every departure of the
effective modes from the harmonic ones is the finite-run averaging error whose law we test.
"""

import numpy as np
import pytest

from jamcli.physics.analysis.effective_modes import (
    Moments,
    effective_modes,
    mean_shift,
    overlaps,
    thermal_start,
)


def _harmonic_system(nb, rng, omega_range=(0.5, 3.0)):
    """(modes (2nb−2, 2nb) orthonormal rows ⟂ translations, omega ascending)."""
    D = 2 * nb
    T = np.zeros((D, 2))
    T[0::2, 0] = T[1::2, 1] = 1.0 / np.sqrt(nb)
    X = rng.standard_normal((D, D - 2))
    X -= T @ (T.T @ X)
    Q, _ = np.linalg.qr(X)
    omega = np.sort(rng.uniform(*omega_range, D - 2))
    return np.ascontiguousarray(Q.T), omega


def _closed_form_run(modes, omega, u0, v0, n_periods, samples_per_fastest=16, block=512):
    """Moments of the exact harmonic motion from (u0, v0) over n periods of the slowest mode."""
    a_c = modes @ u0  # amplitude of cos
    a_s = (modes @ v0) / omega  # amplitude of sin
    T = n_periods * 2.0 * np.pi / omega.min()
    dt = 2.0 * np.pi / omega.max() / samples_per_fastest
    t_all = np.arange(0.0, T, dt)
    mom = Moments(modes.shape[1])
    for i in range(0, t_all.size, block):
        t = t_all[i : i + block, None]
        c, s = np.cos(omega * t), np.sin(omega * t)
        mom.add((a_c * c + a_s * s) @ modes, (omega * (a_s * c - a_c * s)) @ modes)
    return mom


def test_moments_match_brute_force_in_any_blocking():
    rng = np.random.default_rng(1)
    U, V = rng.standard_normal((2, 300, 10))
    ref_c = np.cov(U.T, bias=True)
    ref_k = V.T @ V / 300
    for cuts in ([300], [1, 299], [7, 100, 193]):
        mom = Moments(10)
        i = 0
        for c in cuts:
            mom.add(U[i : i + c], V[i : i + c])
            i += c
        ubar, C, K = mom.covariances()
        assert mom.count == 300
        np.testing.assert_allclose(ubar, U.mean(0), atol=1e-15)
        np.testing.assert_allclose(C, ref_c, atol=1e-13)
        np.testing.assert_allclose(K, ref_k, atol=1e-13)


def test_moments_refuse_bad_shapes_and_too_few_samples():
    mom = Moments(4)
    with pytest.raises(ValueError, match="dimension"):
        mom.add(np.zeros((3, 5)), np.zeros((3, 5)))
    mom.add(np.zeros((1, 4)), np.zeros((1, 4)))
    with pytest.raises(ValueError, match="2 samples"):
        mom.covariances()


def test_thermal_start_puts_equal_energy_in_every_mode():
    rng = np.random.default_rng(2)
    modes, omega = _harmonic_system(6, rng)
    u, v = thermal_start(modes, omega, 0.3, np.random.default_rng(7))
    e_k = 0.5 * (modes @ v) ** 2 + 0.5 * (omega * (modes @ u)) ** 2
    np.testing.assert_allclose(e_k, 0.3 / omega.size, rtol=1e-12)
    # seeded: the same Generator seed gives the same start
    u2, v2 = thermal_start(modes, omega, 0.3, np.random.default_rng(7))
    assert np.array_equal(u, u2) and np.array_equal(v, v2)
    with pytest.raises(ValueError, match="positive"):
        thermal_start(modes, np.where(omega == omega[0], 0.0, omega), 0.3, rng)
    with pytest.raises(ValueError, match="energy"):
        thermal_start(modes, omega, -1.0, rng)


@pytest.mark.parametrize("energy", [1e-12, 1.0, 1e6])
def test_harmonic_run_recovers_harmonic_modes_at_any_energy(energy):
    """K e = ω² C e for every amplitude distribution: the energy only scales C and K."""
    rng = np.random.default_rng(3)
    modes, omega = _harmonic_system(5, rng)
    u0, v0 = thermal_start(modes, omega, energy, np.random.default_rng(4))
    mom = _closed_form_run(modes, omega, u0, v0, n_periods=400)
    ubar, C, K = mom.covariances()
    w, E = effective_modes(C, K)
    assert np.all(np.isfinite(w))
    np.testing.assert_allclose(w, omega, rtol=2e-3)
    best, part = overlaps(modes, E)
    assert best.min() > 0.99 and part.max() < 1.02
    assert np.allclose(E @ np.tile(np.eye(2), (5, 1)), 0.0, atol=1e-12)  # ⟂ translations
    assert mean_shift(ubar) < 1e-2 * np.sqrt(energy)


def test_averaging_error_of_a_harmonic_run_falls_like_one_over_n():
    """Deterministic quasi-periodic motion: cross terms average as sin(Δω T)/(Δω T), so the
    frequency error falls like 1/n over n periods of the slowest mode (not 1/√n)."""
    rng = np.random.default_rng(5)
    modes, omega = _harmonic_system(4, rng)
    u0, v0 = thermal_start(modes, omega, 1.0, np.random.default_rng(6))
    n = np.array([25, 100, 400, 1600])
    err = []
    for ni in n:
        w, _ = effective_modes(*_closed_form_run(modes, omega, u0, v0, ni).covariances()[1:])
        err.append(np.median(np.abs(w / omega - 1.0)))
    slope = np.polyfit(np.log(n), np.log(err), 1)[0]
    assert -1.4 < slope < -0.7, (slope, err)


def test_degenerate_pair_keeps_its_frequency():
    rng = np.random.default_rng(8)
    modes, _ = _harmonic_system(4, rng)
    # well separated except one exact pair: a near pair (Δω) mixes until T ≫ 1/Δω
    omega = np.array([0.8, 1.3, 1.7, 1.7, 2.2, 2.8])
    u0, v0 = thermal_start(modes, omega, 1.0, np.random.default_rng(9))
    w, E = effective_modes(*_closed_form_run(modes, omega, u0, v0, 400).covariances()[1:])
    np.testing.assert_allclose(w, omega, rtol=5e-3)
    # the pair spans the same plane: each harmonic mode of it lies in the effective pair's span
    coef, *_ = np.linalg.lstsq(E[2:4].T, modes[2:4].T, rcond=None)
    assert np.abs(E[2:4].T @ coef - modes[2:4].T).max() < 1e-2


def test_a_coordinate_that_never_moves_is_refused():
    U = np.zeros((50, 6))
    U[:, 0] = np.sin(np.arange(50))
    mom = Moments(6)
    mom.add(U, U)
    with pytest.raises(ValueError, match="singular"):
        effective_modes(*mom.covariances()[1:])


def test_overlaps_of_rotated_modes():
    e = np.eye(4)
    best, part = overlaps(e, e)
    np.testing.assert_allclose(best, 1.0)
    np.testing.assert_allclose(part, 1.0)
    r = np.array([[1, 1, 0, 0], [1, -1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) / np.array(
        [[np.sqrt(2)], [np.sqrt(2)], [1], [1]]
    )
    best, part = overlaps(e, r)
    np.testing.assert_allclose(best, [0.5, 0.5, 1, 1])
    np.testing.assert_allclose(part, [2, 2, 1, 1])


def test_generalised_residual_survives_tiny_energies():
    """At ε_p = 1e-300 the Frobenius norms of C and K underflowed to 0 and the residual was
    0/0 = NaN with a RuntimeWarning (issue 21): the power-of-two rescaling is exact, so the
    residual is the same bits at any scale where nothing underflows, and finite below."""
    import warnings

    from jamcli.physics.analysis.effective_modes import generalised_residual

    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(2, 12, 12))
    C, K = A @ A.T + 12 * np.eye(12), B @ B.T + 12 * np.eye(12)
    w, V = effective_modes(C, K)
    ref = generalised_residual(C, K, w, V)
    assert 0 < ref < 1e-13
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert generalised_residual(np.ldexp(C, 40), np.ldexp(K, 40), w, V) == ref
        tiny = generalised_residual(C * 1e-300, K * 1e-300, w, V)
    assert np.isfinite(tiny) and tiny < 1e-13
