"""The table statistics of physics.analysis.statistics against scipy and closed forms:
means and intervals over packings, power-law fits with √χ²_red scaling, Welch's test."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import optimize, stats

from jamcli.physics.analysis import statistics as S

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


def _spread(v):
    """Samples whose std is not lost to rounding (hypothesis likes near-equal values)."""
    return np.ptp(v) > 1e-6 * (1.0 + np.abs(v).max())


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.integers(2, 30), elements=finite), st.floats(0.5, 0.99))
def test_sample_mean_against_scipy(v, conf):
    if not _spread(v):
        return
    m = S.sample_mean(v, confidence=conf)
    assert m["mean"] == pytest.approx(v.mean(), rel=1e-12, abs=1e-9)
    assert m["se"] == pytest.approx(stats.sem(v), rel=1e-10)
    n = v.size
    if n < S.T_BELOW:
        lo, hi = stats.t.interval(conf, n - 1, loc=v.mean(), scale=stats.sem(v))
        assert m["interval"] == "t"
    else:
        lo, hi = stats.norm.interval(conf, loc=v.mean(), scale=stats.sem(v))
        assert m["interval"] == "normal"
    assert m["lo"] == pytest.approx(lo, rel=1e-9, abs=1e-9)
    assert m["hi"] == pytest.approx(hi, rel=1e-9, abs=1e-9)


def test_sample_mean_drops_nonfinite_and_one_sample():
    m = S.sample_mean([1.0, np.nan, 3.0, np.inf])
    assert (m["n"], m["mean"], m["se"]) == (2, 2.0, 1.0)
    assert m["q"] == pytest.approx(stats.t.ppf(0.5 * (1 + S.ONE_SIGMA), 1))
    one = S.sample_mean([5.0])
    assert one["mean"] == 5.0 and math.isnan(one["se"]) and math.isnan(one["lo"])
    with pytest.raises(ValueError):
        S.sample_mean([1.0, 2.0], confidence=1.0)


def test_t_interval_covers_at_its_level():
    """Monte Carlo: for n = 4 normal samples the ±1σ-level t interval covers the true mean
    68.3 % of the time; a normal-quantile interval would cover only P(|t₃| < 1) = 60.9 %."""
    rng = np.random.default_rng(7)
    trials = 4000
    hit = 0
    for x in rng.normal(2.0, 3.0, size=(trials, 4)):
        m = S.sample_mean(x)
        hit += m["lo"] <= 2.0 <= m["hi"]
    cover = hit / trials
    assert abs(cover - S.ONE_SIGMA) < 4 * math.sqrt(S.ONE_SIGMA * (1 - S.ONE_SIGMA) / trials)


def test_packing_means_ignore_padding():
    v = np.array([[1.0, 3.0, np.nan], [np.nan, np.nan, np.nan], [2.0, 2.0, 8.0]])
    assert S.packing_means(v).tolist() == [2.0, 4.0]


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-3, 3),
    st.floats(-5, 5),
    arrays(np.float64, st.integers(3, 12), elements=st.floats(-0.5, 0.5)),
)
def test_unweighted_power_law_is_linregress_in_logs(p, logA, noise):
    x = np.geomspace(1.0, 1e3, noise.size)
    y = np.exp(logA) * x**p * np.exp(noise)
    if np.ptp(np.log(y)) < 1e-9:
        return  # constant y: linregress's stderr is 0/0
    f = S.power_law_fit(x, y)
    r = stats.linregress(np.log(x), np.log(y))
    assert f["p"] == pytest.approx(r.slope, abs=1e-9)
    assert f["log_A"] == pytest.approx(r.intercept, abs=1e-9)
    assert f["p_err"] == pytest.approx(r.stderr, rel=1e-6, abs=1e-6)  # r → 1: rounding
    assert f["log_A_err"] == pytest.approx(r.intercept_stderr, rel=1e-6, abs=1e-6)
    assert not f["weighted"]


@settings(max_examples=50, deadline=None)
@given(
    arrays(np.float64, st.integers(3, 10), elements=st.floats(-2, 2)),
    arrays(np.float64, 10, elements=st.floats(0.01, 0.3)),
)
def test_weighted_power_law_scales_only_above_one(z, rel):
    """curve_fit on log y with σ_log: absolute_sigma=True (unscaled) when χ²_red ≤ 1,
    absolute_sigma=False (scaled by χ²_red) when it is above."""
    n = z.size
    rel = rel[:n]
    x = np.geomspace(10.0, 2e3, n)
    y = 3.0 * x**-0.7 * np.exp(z * rel)  # residuals z σ: χ²_red ≈ Σz²/(n − 2)
    se = rel * y
    f = S.power_law_fit(x, y, se)

    def line(lx, c, q):
        return c + q * lx

    above = f["chi2_red"] > 1.0
    popt, pcov = optimize.curve_fit(
        line, np.log(x), np.log(y), sigma=se / y, absolute_sigma=not above, p0=[1.0, -0.7]
    )
    assert f["p"] == pytest.approx(popt[1], abs=1e-7)
    assert f["p_err"] == pytest.approx(math.sqrt(pcov[1, 1]), rel=1e-5)
    assert f["scaled"] == above
    chi2 = np.sum(((np.log(y) - line(np.log(x), *popt)) / (se / y)) ** 2)
    assert f["chi2_red"] == pytest.approx(chi2 / (n - 2), rel=1e-6, abs=1e-12)


def test_power_law_exact_and_refusals():
    x = np.array([60.0, 240.0, 960.0, 1920.0])
    f = S.power_law_fit(x, 2.5 * x**-0.46, 0.1 * 2.5 * x**-0.46)
    assert f["p"] == pytest.approx(-0.46, abs=1e-12) and f["A"] == pytest.approx(2.5, rel=1e-12)
    assert f["chi2_red"] < 1e-20 and not f["scaled"]
    # unscaled error of the slope: σ_log = 0.1 at every point, 1/√Σ(lx − mean)² · 0.1
    lx = np.log(x)
    assert f["p_err"] == pytest.approx(0.1 / math.sqrt(np.sum((lx - lx.mean()) ** 2)), rel=1e-9)
    with pytest.raises(ValueError):
        S.power_law_fit([5.0, 5.0], [1.0, 2.0])
    with pytest.raises(ValueError):
        S.weighted_lstsq(np.ones((3, 1)), np.ones(3), scale="never")


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, st.integers(2, 15), elements=finite),
    arrays(np.float64, st.integers(2, 15), elements=finite),
)
def test_welch_against_scipy(x, y):
    if not (_spread(x) and _spread(y)):
        return
    w = S.welch_test(x, y)
    r = stats.ttest_ind(x, y, equal_var=False)
    assert w["t"] == pytest.approx(r.statistic, rel=1e-8, abs=1e-10)
    assert w["p"] == pytest.approx(r.pvalue, rel=1e-6, abs=1e-12)
    assert w["dof"] == pytest.approx(r.df, rel=1e-8)
    assert w["sigma"] == pytest.approx(abs(r.statistic), rel=1e-8, abs=1e-10)


def test_difference_test_closed_forms():
    # known σ on both sides (dof inf): the normal two-sided p of |Δ|/σ
    d = S.difference_test(0.46, 0.04, math.inf, 0.20, 0.03, math.inf)
    assert d["sigma"] == pytest.approx(0.26 / 0.05)
    assert d["p"] == pytest.approx(2 * stats.norm.sf(0.26 / 0.05))
    # equal errors and dofs: ν = 2ν₁ (Welch–Satterthwaite)
    e = S.difference_test(1.0, 0.1, 3, 0.5, 0.1, 3)
    assert e["dof"] == pytest.approx(6.0)
    assert e["p"] == pytest.approx(2 * stats.t.sf(0.5 / math.sqrt(0.02), 6))
    # no error at all: no significance to state
    assert math.isnan(S.difference_test(1.0, 0.0, 3, 0.5, 0.0, 3)["p"])
