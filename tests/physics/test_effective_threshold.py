"""examples/effective_threshold.py: the threshold logic against exact answers, and a tiny study.

Truth: crossings of curves linear in log ε (inverted by hand), geometric means of given
numbers, power laws fitted from noise-free synthetic data; the end-to-end check uses physics
(two-sided springs keep the harmonic modes at every energy, one-sided lose them far above E*).
"""

import csv
import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

_PATH = Path(__file__).resolve().parents[2] / "examples" / "effective_threshold.py"
sys.path.insert(0, str(_PATH.parent))  # the script imports examples/tables.py
_spec = importlib.util.spec_from_file_location("effective_threshold", _PATH)
et = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(et)


def test_crossing_inverts_a_curve_linear_in_log_energy():
    eps = np.geomspace(1e-12, 1e-8, 9)
    a, b = -3.0, -0.15  # y = a + b ln ε: 0.9 at ε = exp((0.9 − a)/b)
    y = a + b * np.log(eps)
    for level in (0.8, 0.9, 0.95):
        assert math.isclose(et.crossing(eps, y, level), math.exp((level - a) / b), rel_tol=1e-12)


def test_crossing_takes_the_first_fall_and_says_when_the_grid_misses():
    eps = np.array([1.0, 10.0, 100.0, 1000.0])
    # dips below at 10, recovers, falls again: the first fall, between 1 and 10 (geometric
    # interpolation: y falls 1.0 → 0.8, 0.9 is half way, at √10)
    assert math.isclose(et.crossing(eps, [1.0, 0.8, 0.95, 0.5], 0.9), math.sqrt(10.0))
    assert math.isnan(et.crossing(eps, [0.8, 0.7, 0.6, 0.5], 0.9))  # starts below
    assert math.isnan(et.crossing(eps, [1.0, 0.99, 0.98, 0.97], 0.9))  # never falls
    # a melted run (NaN) matches nothing: the crossing is the log midpoint before it
    assert math.isclose(et.crossing(eps, [1.0, 0.99, np.nan, 0.2], 0.9), math.sqrt(1000.0))
    with pytest.raises(ValueError):
        et.crossing(eps[::-1], [1.0, 0.9, 0.8, 0.7], 0.9)


def test_rising_is_the_crossing_of_a_growing_error():
    eps = np.geomspace(1.0, 1e4, 5)
    err = 1e-4 * eps  # 1e-2 at ε = 100 exactly
    assert math.isclose(et.rising(eps, err, 1e-2), 100.0, rel_tol=1e-9)
    # linear in log ε between 10 (1e-3) and 100 (1e-1): 5e-2 at 10^(1 + 0.49/0.99 · 1)
    assert math.isclose(
        et.rising(eps[:4], [1e-4, 1e-3, 1e-1, 1.0], 5e-2),
        10.0 ** (1.0 + (5e-2 - 1e-3) / (1e-1 - 1e-3)),
        rel_tol=1e-12,
    )


def test_log_mean_and_its_error():
    m, se = et.log_mean([1.0, 100.0, np.nan, -1.0])  # non-finite and non-positive dropped
    assert math.isclose(m, 10.0)
    assert math.isclose(se, 10.0 * np.std([0.0, math.log(100.0)], ddof=1) / math.sqrt(2))
    assert math.isnan(et.log_mean([3.0])[1]) and math.isnan(et.log_mean([np.nan])[0])


def test_packing_curve_is_the_median_over_repeats_melted_matching_nothing():
    runs = [
        dict(ratio=q, eps=2.0 * q, overlap_median=v, energy_error=e, melted=int(v != v))
        for q, v, e in (
            (1.0, 0.99, 1e-5),
            (1.0, 0.97, 1e-5),
            (1.0, 0.98, 1e-5),
            (10.0, np.nan, np.nan),
            (10.0, 0.5, 2e-3),
            (100.0, np.nan, np.nan),
        )
    ]
    q, eps, y = et.packing_curve(runs)
    np.testing.assert_array_equal(q, [1.0, 10.0, 100.0])
    np.testing.assert_array_equal(eps, [2.0, 20.0, 200.0])
    np.testing.assert_array_equal(y, [0.98, 0.25, 0.0])  # melted = overlap 0
    assert et.packing_curve(runs, melted=np.inf)[2][2] == np.inf
    assert et.tolerance_below(runs, 2.0, 1e-3) == (1e-5, 0)
    assert et.tolerance_below(runs, 20.0, 1e-3) == (2e-3, 1)  # melted runs left out


def test_power_fit_recovers_exponents_of_a_noise_free_law():
    N = np.repeat([16, 32, 64, 128], 3).astype(float)
    dphi = np.tile([1e-4, 1e-3, 1e-2], 4)
    y = 0.3 * dphi**2.1 * N**-1.4
    f = et.power_fit(N, dphi, y, 0.1 * y)
    assert math.isclose(f["a"], 2.1, rel_tol=1e-9) and math.isclose(f["b"], 1.4, rel_tol=1e-9)
    assert f["points"] == 12 and f["a_err"] < 1e-6
    # a group without an error (one packing) is left out, not allowed to unweight the rest
    y2, se2 = y.copy(), 0.1 * y
    y2[0], se2[0] = 5.0 * y[0], np.nan
    g = et.power_fit(N, dphi, y2, se2)
    assert g["points"] == 11 and math.isclose(g["b"], 1.4, rel_tol=1e-9)


@pytest.mark.slow
def test_tiny_study_two_sided_control_keeps_modes_one_sided_loses_them(tmp_path):
    runner = CliRunner()
    out = tmp_path / "runs"
    r = runner.invoke(
        et.main,
        [
            "run",
            "--N",
            "12",
            "--dphi",
            "1e-3",
            "--packings",
            "2",
            "--repeats",
            "1",
            "--per-decade",
            "1",
            "-o",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    table = tmp_path / "t.csv"
    r = runner.invoke(
        et.main, ["analyse", str(out / "runs_N12_dphi0.001.csv"), "--csv", str(table)]
    )
    assert r.exit_code == 0, r.output
    (row,) = list(csv.DictReader(open(table)))
    assert row["packings"] == "2"
    assert float(row["control_overlap_min"]) > 0.99  # two-sided: harmonic at every energy
    assert float(row["one_sided_floor"]) > 0.99  # one-sided at 0.01 E*: harmonic too
    assert 1e-2 < float(row["ratio"]) < 1e2  # the match is lost inside the grid
    runs = list(csv.DictReader(open(out / "runs_N12_dphi0.001.csv")))
    top = [
        float(x["overlap_median"])
        for x in runs
        if x["law"] == "one-sided" and float(x["ratio"]) == 100.0
    ]
    assert all(v < 0.9 for v in top if math.isfinite(v))
    bad = runner.invoke(et.main, ["analyse", str(table)])
    assert bad.exit_code == 2 and "not a run file" in bad.output
    f = str(out / "runs_N12_dphi0.001.csv")
    bad = runner.invoke(et.main, ["analyse", f, f])  # the same shard twice (deduplicated)
    assert bad.exit_code == 0
    twin = tmp_path / "twin.csv"
    twin.write_bytes(Path(f).read_bytes())
    bad = runner.invoke(et.main, ["analyse", f, str(twin)])
    assert bad.exit_code == 2 and "same run twice" in bad.output
