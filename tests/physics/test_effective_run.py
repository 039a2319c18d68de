"""Thermal runs on the backbone → effective modes (jamcli.physics.dynamics.thermal) against truth.

Truth: the harmonic modes of ``normal_modes``; for exactly harmonic dynamics (two-sided springs
at small energy) the integrator's own invariant ellipse (``discrete_frequency``), and the 1/n law
of the averaging error; E* = min_k ½ ω_k² δ_c,k² from ``critical_amplitudes``.
"""

import numpy as np
import pytest

from jamcli.physics import api
from jamcli.physics.dynamics.thermal import discrete_frequency, effective_run, min_periods
from jamcli.physics.harmonic.delta_c import critical_amplitudes
from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.physics.interactions.potentials import SPRING

_CACHE = {}


def _setup(packings, law, n=20, dphi=1e-2):
    """(System, backbone modes (K, 2N′), ω (K,), E* [ε]) of an MS spring packing."""
    key = (law, n, dphi)
    if key not in _CACHE:
        p = packings.ms(n, dphi, SPRING)
        R0, d, L = p["positions"], p["diameters"], p["box"]
        nm = normal_modes(R0, L, d, SPRING)
        sysm = api.System(R0, L, d, SPRING, law)
        V = nm["vectors"][:, sysm.keep].reshape(len(nm["omega"]), -1)
        e_star = float(
            np.nanmin(critical_amplitudes(R0, L, d, nm["vectors"], nm["omega"])["energy_c"])
        )
        _CACHE[key] = (sysm, V, nm["omega"], e_star)
    return _CACHE[key]


def _error(r, omega):
    """(K,) |ω_eff/ω_pred − 1|, ω_pred the integrator's exact frequency of each harmonic mode."""
    return np.abs(r["omega_eff"] / discrete_frequency(omega, r["dt"]) - 1.0)


def test_discrete_frequency_is_verlet_invariant_ellipse():
    x = np.array([0.01, 0.1, 0.5, 1.5])
    np.testing.assert_allclose(discrete_frequency(x, 1.0), x * np.sqrt(1 - x * x / 4), rtol=1e-14)
    assert np.isnan(discrete_frequency(2.5, 1.0))


@pytest.mark.slow
def test_two_sided_modes_are_harmonic_and_error_falls_like_one_over_n(packings):
    sysm, V, om, e_star = _setup(packings, "two-sided")
    ns = np.array([100, 200, 400])
    err = []
    for n in ns:
        runs = [effective_run(sysm, V, om, 1e-4 * e_star / sysm.n, int(n), s) for s in range(3)]
        err.append(np.mean([_error(r, om) for r in runs]))
        assert all(r["energy_error"] < 1e-3 and not r["changed"] for r in runs)
        assert all(np.median(r["overlap"]) > 0.999 for r in runs)
    slope = np.polyfit(np.log(ns), np.log(err), 1)[0]
    assert -1.3 < slope < -0.7, (slope, err)  # measured −0.98 (N′ = 20, 3 seeds)
    assert err[-1] < 1e-4
    # the integrator floor, −(ω dt)²/8 for Verlet, is what the fastest modes show
    raw = np.abs(runs[0]["omega_eff"] / om - 1.0)[-5:]
    floor = 1.0 - discrete_frequency(om, runs[0]["dt"])[-5:] / om[-5:]
    assert np.all(np.abs(raw - floor) < 0.2 * floor), (raw, floor)


@pytest.mark.slow
def test_one_sided_far_below_e_star_is_two_sided_and_far_above_departs(packings):
    one = _setup(packings, "one-sided")
    two = _setup(packings, "two-sided")
    e_star, nb = one[3], one[0].n
    lo = [effective_run(*s[:3], 1e-4 * e_star / nb, 100, 0) for s in (one, two)]
    assert not lo[0]["changed"]
    np.testing.assert_allclose(lo[0]["omega_eff"], lo[1]["omega_eff"], rtol=1e-9)
    np.testing.assert_allclose(lo[0]["overlap"], lo[1]["overlap"], atol=1e-9)
    dev = {}
    for name, s in (("one", one), ("two", two)):
        dev[name] = np.array(
            [
                np.median(_error(effective_run(*s[:3], 1e2 * e_star / nb, 100, seed), s[2]))
                for seed in range(3)
            ]
        )
    # one-sided at 100 E*: contacts break, a departure far beyond the seed-to-seed spread
    assert dev["one"].mean() > 5.0 * dev["one"].std(ddof=1), dev
    assert dev["one"].mean() > 10.0 * dev["two"].mean(), dev


def test_segments_rounding_only_and_seed_reproducible(packings):
    sysm, V, om, e_star = _setup(packings, "one-sided")
    args = (sysm, V, om, 1e-4 * e_star / sysm.n, 6)
    a = effective_run(*args, 7)
    b = effective_run(*args, 7)
    c = effective_run(*args, 7, segment_samples=37)
    for key in (
        "omega_eff",
        "overlap",
        "participation",
        "mean_shift",
        "energy_error",
        "samples",
        "steps",
    ):
        assert np.array_equal(a[key], b[key]), key
    # same trajectory (segment boundaries on recorded steps), sums added in other blocks
    assert c["samples"] == a["samples"] and c["energy_error"] == a["energy_error"]
    np.testing.assert_allclose(c["omega_eff"], a["omega_eff"], rtol=1e-10)
    assert a["energy_error"] < 1e-3
    d = effective_run(*args, 8)
    assert not np.array_equal(d["omega_eff"], a["omega_eff"])


def test_refuses_a_partial_mode_set(packings):
    sysm, V, om, e_star = _setup(packings, "two-sided")
    with pytest.raises(ValueError, match="all"):
        effective_run(sysm, V[:-1], om[:-1], 1e-6, 5, 0)
    # shorter than the time-bandwidth count π K/Δω: C is singular, and the error says why
    assert 0.3 < min_periods(om) < 1.0
    with pytest.raises(ValueError, match="independent directions"):
        effective_run(sysm, V, om, 1e-4 * e_star / sysm.n, 0.3 * min_periods(om), 0)


def test_group_from_a_given_state_with_synchronous_velocities(packings):
    """integrate_batch(start=(δê, 0)) is the default path bit for bit; the recorded (u, v) of
    a two-sided mode at tiny δ follow the exact Verlet orbit X_m = ωδ cos mθ,
    p_m = −δ ω √(−M₁₀/M₀₁) sin mθ, cos θ = M₀₀ (M the one-step map at x = ω dt)."""
    sysm, V, om, _ = _setup(packings, "two-sided")
    ks = [0, 5, len(om) - 1]
    delta = 1e-8
    spp = 32 * int(np.pi * om.max() / om.min() / 0.8)  # ω_max dt ≤ 0.05 in every lane
    args = (sysm, V[ks], om[ks], delta, 2, spp, float(om.max()))
    ref = api.integrate_batch(*args, record=True)
    e = sysm.modes_layout(V[ks])
    same = api.integrate_batch(*args, record=True, start=(delta * e, np.zeros_like(e)))
    for key in ("samples", "u", "v", "A", "energy_error"):
        assert np.array_equal(ref[key], same[key]), key
    stride = spp // 32
    r = api.integrate_batch(*args, record=True, record_v=True, rec_stride=stride)
    assert np.array_equal(r["velocities"][:, -1], r["v"])  # the end is a recorded step
    from jamcli.physics.dynamics.integrators import harmonic_propagator

    for b in range(len(ks)):
        M = harmonic_propagator(om[ks[b]] * r["dt"][b])
        m = stride * np.arange(r["samples"].shape[1])
        theta = np.arccos(M[0, 0])
        q = np.einsum("sij,ij->s", r["samples"][b], e[b])
        p = np.einsum("sij,ij->s", r["velocities"][b], e[b])
        np.testing.assert_allclose(q, delta * np.cos(m * theta), atol=1e-7 * delta)
        np.testing.assert_allclose(
            p,
            -delta * discrete_frequency(om[ks[b]], r["dt"][b]) * np.sin(m * theta),
            atol=1e-7 * delta * om[ks[b]],
        )
