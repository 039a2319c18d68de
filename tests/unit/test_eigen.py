"""Normal modes: exactly 2N′ − 2 positive modes, tiny residuals, subsets, non-MS detection."""

import numpy as np
import pytest

from jamcli.physics.harmonic.eigen import (
    ZERO_TOL,
    _orthonormality,
    ms_check,
    normal_modes,
    reduced_matrix,
)
from jamcli.physics.interactions.forces import contact_mask
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import SPRING
from jamcli.physics.packing.protocol import bidisperse_diameters, box_side

DPHIS = [1e-8, 1e-4, 1e-1]


def _modes(p, pot=SPRING, **kw):
    return normal_modes(p["positions"], p["box"], p["diameters"], pot, **kw)


def _check_full(p, r):
    nb = r["n_backbone"]
    assert nb == p["n_backbone"] and r["n_contacts"] == p["n_contacts"]
    assert r["ok"], r["reason"]
    assert r["n_modes"] == 2 * nb - 2 == r["mode"].size
    lam = r["eigenvalues"]
    assert np.all(lam > ZERO_TOL * r["lambda_max"]) and np.all(np.diff(lam) >= 0)
    assert np.all(np.isfinite(r["omega"]))
    assert r["residual"] <= 1e-10, r["residual"]
    assert r["orthonormality"] <= 1e-12, r["orthonormality"]
    v = r["vectors"]
    assert np.all(v[:, r["rattler"]] == 0.0)
    np.testing.assert_allclose((v**2).sum(axis=(1, 2)), 1.0, rtol=0, atol=1e-13)
    assert np.abs(v.sum(axis=1)).max() < 1e-12  # no uniform translation left


@pytest.mark.parametrize("dphi", DPHIS)
@pytest.mark.parametrize("n", [12, 58, 240])
def test_ms_packings_have_2nprime_minus_2_positive_modes(packings, n, dphi):
    p = packings.ms(n, dphi)
    _check_full(p, _modes(p))


@pytest.mark.slow
def test_n1920_all_modes(packings):
    p = packings.ms(1920, 1e-7)  # shares the cached packing of test_pack_physics
    r = _modes(p)
    _check_full(p, r)
    assert r["solver"] == "evd"


@pytest.mark.parametrize("dphi", [1e-8, 1e-1])
def test_subset_equals_full_solve(packings, dphi):
    p = packings.ms(58, dphi)
    full = _modes(p)
    sel = [1, 3, 4, 17, 25]
    sub = _modes(p, select=[25, 3, 1, 17, 4, 3])  # unsorted with a duplicate
    assert sub["solver"] == "evr[1..25]"
    np.testing.assert_array_equal(sub["mode"], sel)
    idx = np.asarray(sel) - 1
    lmax = full["lambda_max"]
    np.testing.assert_allclose(
        sub["eigenvalues"], full["eigenvalues"][idx], rtol=0, atol=1e-13 * lmax
    )
    assert abs(sub["lambda_max"] - lmax) <= 1e-13 * lmax
    # eigenvectors agree up to rounding / the gap (signs are fixed by convention)
    gap = np.min(np.abs(np.diff(full["eigenvalues"]))) / lmax
    np.testing.assert_allclose(
        sub["vectors"], full["vectors"][idx], rtol=0, atol=max(1e-12, 1e-14 / gap)
    )
    assert sub["ok"] == full["ok"] and sub["residual"] <= 1e-10
    # the top mode alone needs the whole spectrum
    top = _modes(p, select=[full["n_modes"]])
    assert top["solver"] == "evd"
    assert top["eigenvalues"][0] == pytest.approx(lmax, rel=1e-14)


def test_modes_beyond_the_spectrum_are_nan(packings):
    p = packings.ms(12, 1e-4)
    r = _modes(p, select=[1, 500])
    assert np.isfinite(r["omega"][0]) and np.isnan(r["omega"][1])
    assert np.all(r["vectors"][1] == 0.0)
    with pytest.raises(ValueError):
        _modes(p, select=[0, 1])


def test_unrelaxed_random_configuration_is_not_ms():
    n = 58
    diam = bidisperse_diameters(n)
    L = box_side(diam, 0.90)
    pos = np.random.default_rng(3).uniform(0.0, L, size=(n, 2))
    r = normal_modes(pos, L, diam, SPRING)
    assert not r["ok"]
    assert r["reason"].startswith("not MS")
    assert r["lambda_min"] < 0.0


@pytest.mark.parametrize("dphi", [1e-8, 1e-2])
def test_packing_with_contacts_removed_is_not_ms(packings, dphi):
    """Dropping two contacts of a (near-)isostatic packing leaves a floppy mode, which the
    repulsive stress term −Σ|V′|/r |δr⊥|² pushes negative (by ~Δφ relative)."""
    p = packings.ms(58, dphi)
    pos, L, diam = p["positions"], p["box"], p["diameters"]
    pairs = build_pairs(pos, L, diam, 0.0)
    pairs = pairs[contact_mask(pos, L, diam, pairs)]
    full = normal_modes(pos, L, diam, SPRING, pairs=pairs)
    assert full["ok"]
    # drop contacts (greedily, keeping every backbone particle at ≥ 3) until only 2N′ − 3
    # remain: at least one floppy mode, whatever the geometry
    z = np.bincount(pairs[:, :2].ravel(), minlength=len(pos))
    bb = ~full["rattler"]
    excess = full["n_contacts"] - (2 * full["n_backbone"] - 3)
    drop = []
    for q, (a, b) in enumerate(pairs[:, :2]):
        if len(drop) == excess:
            break
        if a != b and bb[a] and bb[b] and z[a] > 3 and z[b] > 3:
            drop.append(q)
            z[a] -= 1
            z[b] -= 1
    assert len(drop) == excess
    r = normal_modes(pos, L, diam, SPRING, pairs=np.delete(pairs, drop, axis=0))
    assert r["n_backbone"] == full["n_backbone"]
    assert not r["ok"]
    assert "negative" in r["reason"] or "zero" in r["reason"], r["reason"]


def test_ms_check_classification():
    assert ms_check(1e-3, 1.0, 0, 0) == (True, "")
    ok, why = ms_check(-1e-6, 1.0, 1, 0)
    assert not ok and "negative" in why
    ok, why = ms_check(1e-14, 1.0, 0, 1)
    assert not ok and "zero" in why
    assert not ms_check(np.nan, np.nan, 0, 0)[0]


def test_empty_backbone():
    diam = bidisperse_diameters(12)
    L = box_side(diam, 0.3)
    pos = np.random.default_rng(0).uniform(0.0, L, size=(12, 2))
    r = normal_modes(pos, L, diam, SPRING)
    assert not r["ok"] and r["n_modes"] == 0 and r["vectors"].shape == (0, 12, 2)


def _translations(nb):
    t = np.zeros((2 * nb, 2))
    t[0::2, 0] = t[1::2, 1] = 1.0 / np.sqrt(nb)
    return t


def test_orthonormality_equals_brute_force_gram_of_w():
    """max|WᵀW − I| with W = [t_x, t_y, Y], built explicitly, against the syrk + tᵀY shortcut,
    for modes with a known defect: leakage ε_t into t_x and a tilt ε_o between two modes."""
    nb, k = 40, 30
    rng = np.random.default_rng(3)
    t = _translations(nb)
    q, _ = np.linalg.qr(np.hstack([t, rng.standard_normal((2 * nb, k))]))
    Y = q[:, 2:].copy()
    Y[:, 5] += 3e-9 * t[:, 0]  # leakage into the x translation
    Y[:, 7] += 2e-10 * Y[:, 8]  # non-orthogonal pair
    W = np.hstack([t, Y])
    G = W.T @ W - np.eye(k + 2)
    brute = np.abs(G).max()
    assert brute > 2.9e-9  # the leakage dominates
    assert _orthonormality(Y, nb) == pytest.approx(brute, rel=1e-6)


def test_reduced_matrix_is_explicit_reflection_product(packings):
    """D′ = (Q D Q)[2:, 2:] with Q = R_x R_y formed as dense matrices; Q e_0 = t_x, Q e_1 = t_y."""
    from jamcli.physics.interactions.hessian import hessian_csr
    from jamcli.physics.interactions.rattlers import find_rattlers

    p = packings.ms(58, 1e-4)
    pos, L, d = p["positions"], p["box"], p["diameters"]
    pairs = build_pairs(pos, L, d, 0.0)
    touch = contact_mask(pos, L, d, pairs)
    ratt, _ = find_rattlers(pos.shape[0], pairs, touch)
    keep = ~ratt
    bb = touch & keep[pairs[:, 0]] & keep[pairs[:, 1]]
    H, _ = hessian_csr(pos, L, d, pairs[bb], SPRING, keep=keep)
    nb = int(keep.sum())
    Dp, wx, wy = reduced_matrix(H, nb)
    m = 2 * nb
    Q = np.eye(m)
    for w in (wx, wy):
        Q = Q @ (np.eye(m) - 2.0 * np.outer(w, w) / (w @ w))
    np.testing.assert_allclose(Q[:, :2], _translations(nb), atol=1e-15)
    ref = (Q @ H.toarray() @ Q)[2:, 2:]
    assert np.abs(Dp - ref).max() <= 1e-13 * np.abs(ref).max()
