"""The refinement of runs that miss energy_tol: the step their measured error asks for."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jamcli.physics.dynamics import nve
from jamcli.physics.dynamics.integrators import (
    REFINE_MAX,
    REFINE_MIN,
    refine_factor,
    refined_steps,
)
from jamcli.physics.interactions.hessian import hessian_csr
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import SPRING


@given(st.floats(1e-6, 1e6), st.floats(1e-6, 1e-1), st.integers(4, 10**6))
def test_refined_steps_are_even_and_more(ratio, tol, spp):
    spp = 2 * (spp // 2)
    f = float(refine_factor(ratio * tol, tol))
    assert REFINE_MIN <= f <= REFINE_MAX
    new = int(refined_steps(spp, ratio * tol, tol))
    assert new % 2 == 0 and new > spp and new >= spp * f
    assert new <= spp * f + 2 or new == spp + 2


def test_refine_factor_grows_with_the_miss_and_caps():
    err = np.array([1.0001e-3, 2e-3, 1e-2, 1e-1, np.nan, np.inf])
    f = refine_factor(err, 1e-3)
    assert f[0] == REFINE_MIN and np.all(np.diff(f[:4]) >= 0)
    assert f[1] == pytest.approx(1.2 * np.sqrt(2.0))
    assert np.all(f[3:] == REFINE_MAX)


def test_one_rerun_suffices_where_the_error_is_dt_squared(packings, monkeypatch):
    # two-sided springs: linear dynamics, so the energy error of the fastest mode is exactly
    # the harmonic one, ∝ (ω dt)²: from a guess 10× too loose every run that misses 1e-3 meets
    # it after ONE rerun at the spp its error asks for, and its steps over both attempts add up
    p = packings.ms(12, 1e-5, SPRING, seeds=(2, 3, 4, 5))
    R0, d, L = p["positions"], p["diameters"], p["box"]
    sysm = nve.System(R0, L, d, SPRING, "two-sided")
    H, _ = hessian_csr(R0, L, d, build_pairs(R0, L, d, 0.0), SPRING, sysm.keep)
    w2, V = np.linalg.eigh(H.toarray())
    w, V = np.sqrt(w2[2:]), np.ascontiguousarray(V[:, 2:].T)
    guess = nve.steps_per_period
    monkeypatch.setattr(
        nve, "steps_per_period", lambda om, wm, integ, tol: guess(om, wm, integ, 1e-1)
    )
    n = 20
    r = nve.run_batch(sysm, V, w, 1e-3, nve.RunOptions(n, float(w[-1]), energy_tol=1e-3))
    first = guess(w, float(w[-1]), "verlet", 1e-1)
    refined = r["refinements"] > 0
    assert refined.any() and r["refinements"].max() == 1
    assert np.all(r["energy_error"] <= 1e-3) and not r["flag_reason"].any()
    # one group of lanes (K < 32) runs at its members' largest spp, the rerun group likewise
    spp, top = r["steps_per_period"], first.max()
    assert np.all(spp[~refined] == top)
    assert spp[refined].max() < 2 * first[refined].max()  # not a blind doubling
    assert np.all(r["steps_total"] == n * (top + np.where(refined, spp, 0)))
