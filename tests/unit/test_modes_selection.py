"""``modes.select`` {lowest: K} / {window} and ``modes.solver``: the dense and the sparse solver
give the same modes (numbers, ω, vectors, degenerate flags) through the physics entry point and
through the stage, δ_c of the two agree, auto's choice, config parsing and refusals."""

import numpy as np
import pytest

from jamcli import config
from jamcli.errors import ConfigError
from jamcli.physics.harmonic.choice import AUTO_SPARSE_MODES, Selection, choose_solver
from jamcli.physics.harmonic.delta_c import critical_amplitudes
from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.physics.harmonic.selection import packing_modes
from jamcli.physics.interactions.potentials import HERTZ, SPRING


def _args(p, pot):
    return p["positions"], p["box"], p["diameters"], pot


def _lattice(m=6):
    """m × m square lattice (diameter 1.5 spacings): plane waves, degenerate clusters."""
    g = np.arange(m) + 0.5
    return np.array([(x, y) for x in g for y in g]), float(m), np.full(m * m, 1.5), SPRING


def _same(d, s):
    """Dense ``d`` and sparse ``s`` results of one selection: the same mode numbers and
    flags, ω to 1e-10 relative, |⟨v_d, v_s⟩| ≥ 1 − 1e-10 (principal angles in a cluster)."""
    np.testing.assert_array_equal(d["mode"], s["mode"])
    np.testing.assert_array_equal(d["degenerate"], s["degenerate"])
    np.testing.assert_allclose(s["omega"], d["omega"], rtol=1e-10, atol=0)
    vd, vs = (r["vectors"].reshape(r["mode"].size, -1) for r in (d, s))
    lam = d["eigenvalues"]
    start = np.concatenate([[True], np.diff(lam) > 1e-8 * d["lambda_max"]])
    for c in np.split(np.arange(lam.size), np.flatnonzero(start)[1:]):
        cos = np.linalg.svd(vd[c] @ vs[c].T, compute_uv=False)
        assert cos.min() >= 1 - 1e-10
    assert d["method"] == "dense" and s["method"] == "sparse"


@pytest.mark.parametrize("n, dphi, pot", [(58, 1e-3, SPRING), (58, 1e-8, HERTZ)])
def test_lowest_and_window_dense_equal_sparse(packings, n, dphi, pot):
    a = _args(packings.ms(n, dphi, pot), pot)
    full = normal_modes(*a)
    om = full["omega"]
    for sel in (
        Selection("lowest", lowest=7),
        Selection("window", window=(0.5 * (om[9] + om[10]), 0.5 * (om[40] + om[41]))),
        Selection("window", window=(0.0, 0.5 * (om[2] + om[3]))),  # from the zero modes
    ):
        d = packing_modes(*a, sel, solver="dense")
        s = packing_modes(*a, sel, solver="sparse")
        _same(d, s)
        idx = d["mode"] - 1  # the numbers within the full spectrum
        np.testing.assert_allclose(d["omega"], om[idx], rtol=1e-12)
        want = (
            np.arange(1, 8)
            if sel.kind == "lowest"
            else np.flatnonzero((om >= sel.window[0]) & (om <= sel.window[1])) + 1
        )
        np.testing.assert_array_equal(d["mode"], want)  # no cluster here: exactly these
        # δ_c of the two solvers' vectors (non-degenerate modes) to 1e-9
        nd = ~d["degenerate"]
        dc = [
            critical_amplitudes(a[0], a[1], a[2], r["vectors"][nd], rattler=r["rattler"])["delta_c"]
            for r in (d, s)
        ]
        np.testing.assert_allclose(dc[1], dc[0], rtol=1e-9)


def test_a_selection_edge_inside_a_cluster_takes_the_whole_cluster():
    a = _lattice()
    full = normal_modes(*a)
    lam = full["eigenvalues"]
    same = np.isclose(lam[1:], lam[:-1], rtol=0, atol=1e-8 * full["lambda_max"])
    k = int(np.flatnonzero(same)[0]) + 1  # modes k, k + 1 are one cluster: cut after k
    for solver in ("dense", "sparse"):
        r = packing_modes(*a, Selection("lowest", lowest=k), solver=solver)
        end = r["mode"][-1]
        assert end > k and r["degenerate"][k - 1]
        assert np.isclose(lam[end - 1], lam[k - 1], atol=1e-8 * full["lambda_max"])
        assert end == full["n_modes"] or lam[end] - lam[end - 1] > 1e-8 * full["lambda_max"]
    d = packing_modes(*a, Selection("lowest", lowest=k), solver="dense")
    s = packing_modes(*a, Selection("lowest", lowest=k), solver="sparse")
    _same(d, s)


def test_an_empty_window_gives_no_modes(packings):
    a = _args(packings.ms(58, 1e-3, SPRING), SPRING)
    om = normal_modes(*a)["omega"]
    sel = Selection(
        "window", window=(om[4] + 0.25 * (om[5] - om[4]), om[4] + 0.5 * (om[5] - om[4]))
    )
    for solver in ("dense", "sparse"):
        r = packing_modes(*a, sel, solver=solver)
        assert r["mode"].size == 0 and r["vectors"].shape[0] == 0 and r["ok"]


def test_auto_picks_sparse_only_for_large_partial_selections():
    big, small = AUTO_SPARSE_MODES, AUTO_SPARSE_MODES - 1
    assert choose_solver("auto", Selection("lowest", lowest=10), big) == "sparse"
    assert choose_solver("auto", Selection("lowest", lowest=10), small) == "dense"
    assert choose_solver("auto", Selection("lowest", lowest=big // 2), big) == "dense"
    assert choose_solver("auto", Selection("window", window=(0.1, 0.2)), big) == "sparse"
    assert choose_solver("auto", Selection("all"), 10**6) == "dense"
    assert choose_solver("dense", Selection("window", window=(0.1, 0.2)), 10**6) == "dense"
    with pytest.raises(ValueError, match="sparse solver computes"):
        choose_solver("sparse", Selection("list", (1, 2)), 10)


def test_config_parses_and_refuses_selections():
    sel = config.load(sets=["modes.select={lowest: 5}"]).modes.select
    assert sel == Selection("lowest", lowest=5)
    sel = config.load(sets=["modes.select={window: [0.1, 2]}"]).modes.select
    assert sel == Selection("window", window=(0.1, 2.0))
    assert config.load().modes.select == Selection("all")
    assert config.load(sets=["modes.select=2-4"]).modes.select.numbers().tolist() == [2, 3, 4]
    for bad, msg in [
        ("{lowest: 0}", "K an integer ≥ 1"),
        ("{lowest: 2.5}", "K an integer ≥ 1"),
        ("{window: [2, 1]}", "0 ≤ ω_lo < ω_hi"),
        ("{window: [-1, 1]}", "0 ≤ ω_lo < ω_hi"),
        ("{window: [0, .inf]}", "0 ≤ ω_lo < ω_hi"),
        ("{window: 3}", "0 ≤ ω_lo < ω_hi"),
        ("{lowes: 3}", "did you mean 'lowest'"),
    ]:
        with pytest.raises(ConfigError, match=msg):
            config.load(sets=[f"modes.select={bad}"])
    with pytest.raises(ConfigError, match="modes.solver: sparse computes"):
        config.load(sets=["modes.solver=sparse"])
    with pytest.raises(ConfigError, match="modes.solver"):
        config.load(sets=["modes.solver=lapack"])
