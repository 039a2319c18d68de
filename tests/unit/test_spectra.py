"""Power spectra (``jamcli.physics.analysis.spectra``) against closed forms, direct sums and a
real run."""

import numpy as np
import pytest

from jamcli.physics.analysis import spectra as sp


def cos_transform(wk, T, w):
    """Closed form of ∫₀^T cos(ω_k t) e^{iωt} dt."""

    def e(a):  # ∫₀^T e^{iat} dt
        return T if a == 0 else (np.exp(1j * a * T) - 1.0) / (1j * a)

    return 0.5 * (e(w + wk) + e(w - wk))


def direct_power(x, dt, om):
    """Naive reference: trapezoid sum with an explicit loop over frequencies."""
    x = np.asarray(x, float).reshape(len(x), -1)
    S = len(x)
    w = np.ones(S)
    w[[0, -1]] = 0.5
    x = x - (w @ x) / w.sum()
    t = dt * np.arange(S)
    return np.array([np.sum(np.abs((w * np.exp(1j * o * t) * dt) @ x) ** 2) for o in om])


def test_cosine_matches_closed_form():
    wk, n, spp = 1.3, 20, 8000  # trapezoid error ~ (ω Δt)²/12 ≲ 3e-7
    T = n * 2 * np.pi / wk
    dt = T / (n * spp)
    t = dt * np.arange(n * spp + 1)
    # away from the exact zeros at ω ± ω_k = j ω_k/n
    om = np.array([0.37, 0.9, wk - 0.5 * wk / n, wk, wk + 0.013, 1.77, 2.501])
    P = sp.power_spectrum(np.cos(wk * t), dt, om)
    ref = np.array([abs(cos_transform(wk, T, w)) ** 2 for w in om])
    np.testing.assert_allclose(P, ref, rtol=1e-6)


@pytest.mark.parametrize("window", [None, "hann"])
def test_czt_equals_direct_sum(window):
    rng = np.random.default_rng(3)
    x = rng.standard_normal((777, 5, 2))
    dt = 0.21
    om = np.linspace(0.1, 14.0, 501)  # uniform, not starting at 0, past Nyquist (π/dt ≈ 15)
    Pc = sp.power_spectrum(x, dt, om, method="czt", window=window)
    Pd = sp.power_spectrum(x, dt, om, method="direct", window=window)
    np.testing.assert_allclose(Pc, Pd, rtol=1e-9, atol=1e-12 * Pd.max())
    if window is None:
        np.testing.assert_allclose(Pd[::50], direct_power(x, dt, om[::50]), rtol=1e-10)
    # (S, N', 2) and (S, 2N') are the same signal
    np.testing.assert_allclose(
        sp.power_spectrum(x.reshape(777, 10), dt, om, window=window), Pc, rtol=1e-12
    )


def test_nonuniform_grid_uses_direct_sum():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((300, 4))
    om = np.sort(rng.uniform(0, 10, 40))
    np.testing.assert_allclose(sp.power_spectrum(x, 0.1, om), direct_power(x, 0.1, om), rtol=1e-10)
    with pytest.raises(ValueError, match="uniform"):
        sp.power_spectrum(x, 0.1, om, method="czt")


def test_time_mean_is_removed():
    t = 0.05 * np.arange(2001)
    a = sp.power_spectrum(np.cos(2.0 * t), 0.05, np.linspace(0, 4, 81))
    b = sp.power_spectrum(np.cos(2.0 * t) + 7.0, 0.05, np.linspace(0, 4, 81))
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * a.max())


def test_single_cosine_fraction_tends_to_one():
    wk, hw = 1.0, 0.1
    fr = []
    for n in (10, 100, 1000):
        T = n * 2 * np.pi / wk
        dt = (2 * np.pi / wk) / 16
        t = dt * np.arange(16 * n + 1)
        om, info = sp.frequency_grid([wk], T, 2.0)
        assert info["spacing"] <= 2 * np.pi / T / 4 + 1e-15 and om[-1] >= 2.4
        fr.append(sp.power_fraction_at(om, sp.power_spectrum(0.3 * np.cos(wk * t), dt, om), wk, hw))
    assert fr[0] < fr[1] < fr[2] and fr[2] > 0.995, fr
    # the plain spectrum leaks ≈ 2/(π T hw); the Hann taper almost nothing
    assert abs((1 - fr[1]) - 2 / (np.pi * 100 * 2 * np.pi * hw)) < 0.3 * (1 - fr[1])
    T = 100 * 2 * np.pi
    om, _ = sp.frequency_grid([wk], T, 2.0)
    t = (2 * np.pi / 16) * np.arange(1601)
    Ph = sp.power_spectrum(np.cos(t), 2 * np.pi / 16, om, window="hann")
    assert sp.power_fraction_at(om, Ph, wk, 3 * 2 * np.pi / T) > 0.9999
    # elsewhere: no power
    assert sp.power_fraction_at(om, Ph, 1.5, 0.1) < 1e-6


def test_resolution_flag():
    T = 100.0  # resolution 2π/T ≈ 0.063
    _, info = sp.frequency_grid([1.0, 1.03, 2.0], T, 2.0)
    assert not info["resolved"] and info["n_unresolved"] == 1
    assert info["closest_pair"] == [1.0, 1.03] and info["t_needed"] > T
    _, info = sp.frequency_grid([1.0, 1.1, 2.0], T, 2.0)
    assert info["resolved"] and info["n_unresolved"] == 0
    # exact degeneracies are one line, not an unresolved pair
    _, info = sp.frequency_grid([1.0, 1.0, 2.0], T, 2.0)
    assert info["resolved"] and info["min_gap"] == 1.0
    # two cosines closer than 2π/T: flagged, and their spectrum indeed shows one peak
    dt = 0.05
    t = dt * np.arange(2001)
    om, info = sp.frequency_grid([1.0, 1.03], t[-1], 2.0)
    assert not info["resolved"]
    P = sp.power_spectrum(np.cos(t) + np.cos(1.03 * t), dt, om)
    peaks = np.flatnonzero((P[1:-1] > P[:-2]) & (P[1:-1] > P[2:]) & (P[1:-1] > 0.5 * P.max()))
    assert peaks.size == 1


def test_slope_of_equipartition_lines():
    rng = np.random.default_rng(7)
    lines = np.sort(rng.uniform(0.3, 3.0, 25))
    lines = lines[np.concatenate([[True], np.diff(lines) > 0.03])]
    dt = 0.25
    t = dt * np.arange(40001)  # T = 1e4: resolution 6e-4, well below the line gaps
    x = sum(np.cos(w * t + rng.uniform(0, 2 * np.pi)) / w for w in lines)
    om, info = sp.frequency_grid(lines, t[-1], lines.max())
    assert info["resolved"]
    res = info["resolution"]
    for window in (None, "hann"):
        P = sp.power_spectrum(x, dt, om, window=window)
        s, se, n = sp.line_power_slope(om, P, lines, 2 * res, exclude=lines[3])
        assert n == lines.size - 1
        assert abs(s + 2.0) < 0.05 and se < 0.05, (window, s, se)
    # an ω⁻¹ amplitude law is not mistaken for ω⁻²
    x1 = sum(np.cos(w * t) / np.sqrt(w) for w in lines)
    s1, _, _ = sp.line_power_slope(om, sp.power_spectrum(x1, dt, om), lines, 2 * res)
    assert abs(s1 + 1.0) < 0.05


def test_contrast_and_band_merge():
    rng = np.random.default_rng(1)
    lines = np.linspace(0.5, 3.0, 11)
    dt, t = 0.25, 0.25 * np.arange(8001)
    om, info = sp.frequency_grid(lines, t[-1], 3.0)
    hw = 2 * info["resolution"]
    discrete = sp.power_spectrum(sum(np.cos(w * t) for w in lines), dt, om, window="hann")
    noise = sp.power_spectrum(rng.standard_normal(t.size), dt, om, window="hann")
    c_lines = sp.line_contrast(om, discrete, lines, hw)
    c_band = sp.line_contrast(om, noise, lines, hw)
    assert c_lines > 4 and abs(c_band) < 0.6, (c_lines, c_band)
    # a sweep: lines fade into a band; low contrast before (one line only) is not "merged"
    delta = np.logspace(-8, -2, 7)
    contrasts = np.array([0.3, 0.3, 5.0, 4.0, 2.0, 0.4, 0.2])
    assert sp.band_merge_amplitude(delta, contrasts, 1.0) == delta[5]
    assert sp.band_merge_amplitude(delta, contrasts, 1.0, after=delta[3]) == delta[5]
    assert np.isnan(sp.band_merge_amplitude(delta, np.full(7, 0.3), 1.0))
    both = sp.band_merge_amplitude(delta, np.stack([contrasts, contrasts[::-1] * 0]), 1.0)
    assert both.shape == (2,) and both[0] == delta[5] and np.isnan(both[1])


def test_onset_amplitude():
    delta = np.logspace(-9, -3, 7)
    f = np.array([0.98, 0.98, 0.97, 0.5, 0.1, 0.0, 0.0])
    assert sp.onset_amplitude(delta, f) == delta[3]
    assert sp.onset_amplitude(delta[::-1], f[::-1]) == delta[3]  # order does not matter
    assert np.isnan(sp.onset_amplitude(delta, np.full(7, 0.99)))
    assert sp.onset_amplitude(delta, f, drop=0.95) == delta[5]
    out = sp.onset_amplitude(delta, np.stack([f, np.full(7, np.nan)]))
    assert out[0] == delta[3] and np.isnan(out[1])


@pytest.mark.parametrize(
    "bad",
    [
        lambda: sp.power_spectrum(np.zeros((10, 3, 3)), 0.1, [1.0]),
        lambda: sp.power_spectrum(np.zeros((1, 4)), 0.1, [1.0]),
        lambda: sp.power_spectrum(np.zeros((10, 4)), -0.1, [1.0]),
        lambda: sp.power_spectrum(np.zeros((10, 4)), 0.1, [1.0], window="kaiser"),
        lambda: sp.frequency_grid([1.0], 0.0, 2.0),
        lambda: sp.frequency_grid([1.0], 10.0, 2.0, oversample=0.5),
        lambda: sp.power_fraction_at(np.arange(5.0), np.ones(4), 1.0, 0.5),
        lambda: sp.onset_amplitude(np.arange(3.0), np.ones(4)),
    ],
)
def test_bad_input_raises(bad):
    with pytest.raises(ValueError):
        bad()


def test_real_two_sided_run_is_one_line(packings):
    from jamcli.physics.dynamics import nve
    from jamcli.physics.harmonic.eigen import normal_modes

    p = packings.get(12, 1e-5, 0, 1)
    if p.get("reason"):
        pytest.skip(f"no packing: {p['reason']}")
    m = normal_modes(p["positions"], p["box"], p["diameters"], 0)
    k = 5  # mode 6, as in the paper's Fig. 1
    wk, wmax = m["omega"][k], float(np.nanmax(m["omega"]))
    vec = m["vectors"][k][~m["rattler"]]
    sysm = nve.System(
        p["positions"], p["box"], p["diameters"], 0, "two-sided", nve.start_skin(1e-9)
    )
    r = nve.run_batch(sysm, vec[None], [wk], [1e-9], nve.RunOptions(100, wmax, record=True))
    u, dt = r["samples"][0], float(r["sample_dt"][0])
    spp = int(r["steps_per_period"][0])  # 100 discrete periods at the matched step
    run_T = float(r["steps"][0] * r["dt"][0])
    assert r["steps"][0] == 100 * spp
    assert abs(run_T - 100 * spp * 2 * np.sin(np.pi / spp) / wk) < 1e-12 * run_T
    assert 0 < 1 - run_T / (100 * 2 * np.pi / wk) < 1.01 * (np.pi / spp) ** 2 / 6
    T = (len(u) - 1) * dt  # the samples' span (the stride need not divide the steps)
    assert run_T - dt < T <= run_T
    om, info = sp.frequency_grid(m["omega"], T, wmax)
    res = info["resolution"]
    P = sp.power_spectrum(u, dt, om)
    hw = 10 * res  # the plain spectrum's sinc² tails need ~10 resolutions
    assert sp.power_fraction_at(om, P, wk, hw) >= 0.99
    Ph = sp.power_spectrum(u, dt, om, window="hann")
    assert sp.power_fraction_at(om, Ph, wk, 3 * res) >= 0.999
    # the peak sits at ω_k, to within a grid spacing
    assert abs(om[np.argmax(P)] - wk) <= info["spacing"]
