"""Sparse path (``physics.harmonic.sparse_eigen``) against the dense ``normal_modes``: ω, vectors
and degenerate subspaces, window selections, the exact count by inertia, errors, the MS verdict."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.physics.harmonic.sparse_eigen import (
    DEGEN_TOL,
    AmbiguousCount,
    _clusters,
    backbone_hessian,
    count_below,
    modes_below,
    sparse_modes,
)
from jamcli.physics.interactions.forces import contact_mask
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import HERTZ, RLJ, SPRING

# (N, Δφ, potential): all three laws, both Δφ; (240, 1e-8, spring) has 9 rattlers, (58, 1e-8,
# Hertz) 2
CASES = [
    (12, 1e-1, SPRING),
    (58, 1e-8, HERTZ),
    (58, 1e-1, RLJ),
    pytest.param(240, 1e-8, SPRING, marks=pytest.mark.slow),
    pytest.param(240, 1e-1, HERTZ, marks=pytest.mark.slow),
]
_DENSE = {}


def _args(p, pot):
    return p["positions"], p["box"], p["diameters"], pot


def _dense(packings, n, dphi, pot):
    key = (n, dphi, pot)
    if key not in _DENSE:
        p = packings.ms(n, dphi, pot)
        _DENSE[key] = p, normal_modes(*_args(p, pot))
    return _DENSE[key]


def _lattice(pot, m=6):
    """m × m square lattice of equal disks (diameter 1.5 spacings: 8 contacts each) in a
    periodic box: plane-wave modes, so exactly degenerate clusters of 2, 4 and 8."""
    g = np.arange(m) + 0.5
    pos = np.array([(x, y) for x in g for y in g])
    return pos, float(m), np.full(m * m, 1.5), pot


def _compare(s, d):
    """The sparse modes ``s`` equal the dense ``d`` at the same mode numbers: ω to 1e-10
    relative, each cluster's subspace (principal angles; one vector: |⟨v_d, v_s⟩|) to 1e-10."""
    idx = s["mode"] - 1
    np.testing.assert_allclose(s["omega"], d["omega"][idx], rtol=1e-10, atol=0)
    assert s["lambda_max"] == pytest.approx(d["lambda_max"], rel=1e-12)
    assert s["ok"] == d["ok"] and s["reason"] == ""
    assert s["lambda_min"] == pytest.approx(d["lambda_min"], rel=1e-10)
    dcl = _clusters(d["eigenvalues"], d["lambda_max"])[idx]
    np.testing.assert_array_equal(s["cluster"] - s["cluster"][0], dcl - dcl[0])
    vs = s["vectors"].reshape(len(idx), -1)
    vd = d["vectors"][idx].reshape(len(idx), -1)
    for c in np.unique(s["cluster"]):
        k = s["cluster"] == c
        assert s["degenerate"][k].all() == (k.sum() > 1)
        cos = np.linalg.svd(vd[k] @ vs[k].T, compute_uv=False)
        assert cos.min() >= 1 - 1e-10, (c, cos)
    # layout and conventions of the dense path
    assert np.all(s["vectors"][:, s["rattler"]] == 0.0)
    np.testing.assert_array_equal(s["rattler"], d["rattler"])
    assert np.abs(s["vectors"].sum(axis=1)).max() < 1e-12  # orthogonal to the translations
    assert s["orthonormality"] < 1e-12 and s["residual"] < 1e-12
    big = np.abs(vs).argmax(axis=1)
    assert np.all(vs[np.arange(len(idx)), big] > 0)


@pytest.mark.parametrize("n,dphi,pot", CASES)
def test_lowest_and_window_equal_dense(packings, n, dphi, pot):
    p, d = _dense(packings, n, dphi, pot)
    lam, nm = d["eigenvalues"], d["n_modes"]
    s = sparse_modes(*_args(p, pot), lowest=10)
    assert s["mode"][0] == 1 and s["mode"].size >= 10
    _compare(s, d)
    # a window in the middle of the spectrum, edges between modes
    a, b = nm // 3, nm // 2
    w = (np.sqrt(lam[a - 1 : a + 1].mean()), np.sqrt(lam[b - 1 : b + 1].mean()))
    s = sparse_modes(*_args(p, pot), window=w)
    np.testing.assert_array_equal(s["mode"], np.arange(a + 1, b + 1))
    _compare(s, d)
    if n == 240 and dphi == 1e-8:
        assert s["rattler"].sum() > 0  # the rattler case is exercised


def test_window_from_zero_and_to_above_the_spectrum(packings):
    p, d = _dense(packings, 58, 1e-1, RLJ)
    s = sparse_modes(*_args(p, RLJ), window=(0.0, 2 * d["omega"][-1]))
    np.testing.assert_array_equal(s["mode"], np.arange(1, d["n_modes"] + 1))
    _compare(s, d)


@pytest.mark.parametrize("pot", [SPRING, HERTZ])
def test_degenerate_clusters_are_returned_whole(pot):
    a = _lattice(pot)
    d = normal_modes(*a)
    assert d["ok"]
    lam = d["eigenvalues"]
    dcl = _clusters(lam, d["lambda_max"])
    sizes = np.bincount(dcl)
    assert sizes.max() >= 4  # the lattice is degenerate
    assert np.all(np.diff(lam)[np.diff(dcl) == 0] <= DEGEN_TOL * d["lambda_max"])
    # lowest 2 cuts the first cluster (of 4): extended to its end
    s = sparse_modes(*a, lowest=2)
    np.testing.assert_array_equal(s["mode"], np.arange(1, sizes[0] + 1))
    assert s["degenerate"].all()
    _compare(s, d)
    # a window whose edges fall inside two clusters (just above the 2nd cluster's first mode,
    # just below the 5th cluster's last): both edge clusters come whole
    first = np.searchsorted(dcl, np.arange(dcl[-1] + 1))
    lo = lam[first[1]] * (1 + 1e-14)
    hi = lam[first[5] - 1] * (1 - 1e-14)
    s = sparse_modes(*a, window=(np.sqrt(lo) * (1 + 1e-15), np.sqrt(hi)))
    np.testing.assert_array_equal(s["mode"], np.arange(first[1] + 1, first[5] + 1))
    _compare(s, d)


def test_count_equals_dense_at_many_sigma(packings):
    for n, dphi, pot in [(12, 1e-1, SPRING), (240, 1e-8, SPRING)]:
        p, d = _dense(packings, n, dphi, pot)
        lam = d["eigenvalues"]
        H = backbone_hessian(*_args(p, pot))["H"]
        mids = 0.5 * (lam[:-1] + lam[1:])
        rng = np.random.default_rng(0)
        sig = np.concatenate(
            [
                mids if n == 12 else rng.choice(mids, 30, replace=False),
                [-1.0, -1e-6 * lam[-1], 1.5 * lam[-1]],
            ]
        )
        for s in sig:
            assert count_below(H, s, d["lambda_max"]) == (lam < s).sum(), s
    # ω form: modes below a frequency
    assert modes_below(*_args(p, pot), np.sqrt(mids[99])) == 100


def test_count_refuses_an_ambiguous_sigma(packings):
    p, d = _dense(packings, 58, 1e-8, HERTZ)
    H = backbone_hessian(*_args(p, HERTZ))["H"]
    with pytest.raises(AmbiguousCount):
        count_below(H, d["eigenvalues"][20], d["lambda_max"])  # σ on an eigenvalue
    with pytest.raises(AmbiguousCount):
        count_below(H, 1e-16 * d["lambda_max"], d["lambda_max"])  # σ at the translations
    with pytest.raises(ValueError, match="positive"):
        modes_below(*_args(p, HERTZ), 0.0)


def test_bad_selections_are_clear_errors(packings):
    p, d = _dense(packings, 12, 1e-1, SPRING)
    a = _args(p, SPRING)
    nm, om = d["n_modes"], d["omega"]
    with pytest.raises(
        ValueError, match=f"lowest = {nm + 1} modes asked for, but the backbone has {nm}"
    ):
        sparse_modes(*a, lowest=nm + 1)
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="positive integer"):
            sparse_modes(*a, lowest=bad)
    for w in [(1.0, 1.0), (1.0, 0.5), (-0.1, 1.0), (0.0, np.inf), (np.nan, 1.0)]:
        with pytest.raises(ValueError, match="0 <= omega_lo < omega_hi"):
            sparse_modes(*a, window=w)
    with pytest.raises(ValueError, match="holds no modes"):  # between modes 3 and 4
        sparse_modes(*a, window=(om[2] + 0.25 * (om[3] - om[2]), om[2] + 0.75 * (om[3] - om[2])))
    with pytest.raises(ValueError, match="holds no modes"):  # above the spectrum
        sparse_modes(*a, window=(2 * om[-1], 3 * om[-1]))
    with pytest.raises(ValueError, match="exactly one"):
        sparse_modes(*a)
    with pytest.raises(ValueError, match="exactly one"):
        sparse_modes(*a, lowest=2, window=(0.1, 1.0))


def test_not_ms_same_verdict_as_dense(packings):
    # a compressed rlj square lattice: 10 negative modes (the lowest K start at the most
    # negative one)
    a = _lattice(RLJ)
    d = normal_modes(*a)
    s = sparse_modes(*a, lowest=12)
    assert not d["ok"] and not s["ok"] and s["reason"] == d["reason"]
    assert "10 negative" in s["reason"]
    np.testing.assert_allclose(s["eigenvalues"], d["eigenvalues"][s["mode"] - 1], rtol=1e-10)
    # a packing with two contacts fewer than needed: a floppy (zero or negative) mode
    p = packings.ms(58, 1e-8)
    pos, L, diam = p["positions"], p["box"], p["diameters"]
    pairs = build_pairs(pos, L, diam, 0.0)
    pairs = pairs[contact_mask(pos, L, diam, pairs)]
    full = normal_modes(pos, L, diam, SPRING, pairs=pairs)
    z = np.bincount(pairs[:, :2].ravel(), minlength=len(pos))
    bb = ~full["rattler"]
    excess = full["n_contacts"] - (2 * full["n_backbone"] - 3)
    drop = []
    for q, (i, j) in enumerate(pairs[:, :2]):
        if len(drop) == excess:
            break
        if i != j and bb[i] and bb[j] and z[i] > 3 and z[j] > 3:
            drop.append(q)
            z[i] -= 1
            z[j] -= 1
    cut = np.delete(pairs, drop, axis=0)
    d = normal_modes(pos, L, diam, SPRING, pairs=cut)
    for sel in (dict(lowest=3), dict(window=(d["omega"][5], d["omega"][9]))):
        s = sparse_modes(pos, L, diam, SPRING, pairs=cut, **sel)
        assert not d["ok"] and not s["ok"] and s["reason"] == d["reason"], (
            s["reason"],
            d["reason"],
        )
        assert s["lambda_min"] == pytest.approx(d["lambda_min"], rel=1e-6, abs=1e-13)


@settings(max_examples=10)
@given(f=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2, unique=True))
def test_random_windows_equal_dense(packings, f):
    """Any window (edges not on a mode) returns exactly the dense modes inside it."""
    p, d = _dense(packings, 58, 1e-1, RLJ)
    om = d["omega"]
    lo, hi = sorted(om[0] * 0.5 + (om[-1] * 1.01 - om[0] * 0.5) * np.asarray(f))
    inside = np.flatnonzero((om >= lo) & (om <= hi)) + 1
    if inside.size == 0:
        with pytest.raises(ValueError, match="holds no modes"):
            sparse_modes(*_args(p, RLJ), window=(lo, hi))
        return
    s = sparse_modes(*_args(p, RLJ), window=(lo, hi))
    np.testing.assert_array_equal(s["mode"], inside)
    _compare(s, d)
