"""Sanity checks of the brute-force reference itself (tests/reference.py)."""

import numpy as np
import pytest
import reference as ref

POTS = [ref.SPRING, ref.HERTZ, ref.RLJ]


def analytic(pot, r, s):
    """(V, V′) straight from the textbook formulas, in float64."""
    u = 1 - r / s
    if pot == ref.SPRING:
        return 0.5 * u**2, -u / s
    if pot == ref.HERTZ:
        return 0.4 * u**2.5, -(u**1.5) / s
    x = s / r
    return x**12 - 2 * x**6 + 1, 12 / r * (x**6 - x**12)


@pytest.mark.parametrize("pot", POTS)
def test_two_disks_analytic(pot):
    """Two disks in a big box: energy, force along the axis, pressure, and one contact."""
    L, s, r = 10.0, 1.2, 1.1  # σ = 1 and 1.4 → σ_ij = 1.2
    pos = np.array([[2.0, 3.0], [2.0 + r * 0.6, 3.0 + r * 0.8]])
    st = ref.evaluate(pos, np.array([1.0, 1.4]), L, pot)
    v, dv = analytic(pot, r, s)
    assert st["energy"] == pytest.approx(v, rel=1e-12)
    e = np.array([0.6, 0.8])
    np.testing.assert_allclose(st["forces"][0], dv * e, rtol=1e-12)  # pushed away from 1
    np.testing.assert_allclose(st["forces"][1], -dv * e, rtol=1e-12)
    assert st["pressure"] == pytest.approx(-r * dv / (2 * L**2), rel=1e-12)
    assert st["contacts"].tolist() == [[0, 1]]


@pytest.mark.parametrize("pot", POTS)
def test_no_contact_at_or_beyond_contact_distance(pot):
    pos = np.array([[1.0, 1.0], [2.2, 1.0]])  # r = σ_ij exactly (in float64)
    st = ref.evaluate(pos, np.array([1.0, 1.4]), 10.0, pot)
    assert st["energy"] == 0.0 and st["max_force"] == 0.0 and len(st["contacts"]) == 0


def test_contact_through_two_images():
    """Box barely larger than σ_ij: the pair touches through several images along x."""
    L = 1.5
    pos = np.array([[0.1, 0.2], [0.85, 0.2]])  # Δx = 0.75: images at 0.75 and −0.75
    diam = np.array([1.0, 1.0])
    st = ref.evaluate(pos, diam, L, ref.SPRING)
    # pair contacts: +0.75 and −0.75 along x (|dy| ≥ 1.5 otherwise); self-images at distance 1.5 > 1
    assert len(st["contacts"]) == 2
    u = 1 - 0.75
    assert st["energy"] == pytest.approx(2 * 0.5 * u**2, rel=1e-12)
    np.testing.assert_allclose(st["forces"], 0, atol=1e-15)  # symmetric: forces cancel


def test_self_image_counted_once():
    L = 0.9  # a disk of diameter 1 overlaps its own images ±x, ±y (and not the diagonal ones)
    st = ref.evaluate(np.array([[0.3, 0.4]]), np.array([1.0]), L, ref.SPRING)
    u = 1 - 0.9
    assert st["energy"] == pytest.approx(2 * 0.5 * u**2, rel=1e-12)  # ±x pair + ±y pair
    assert st["pressure"] == pytest.approx(2 * 0.9 * u / (2 * L**2), rel=1e-12)
    np.testing.assert_allclose(st["forces"], 0, atol=1e-15)


def random_overlapping(n, seed, phi=0.9):
    rng = np.random.default_rng(seed)
    diam = np.where(np.arange(n) < n - round(n / 3), 1.0, 1.4)
    L = np.sqrt(np.pi * np.sum(diam**2) / 4 / phi)
    return rng.uniform(0, L, (n, 2)), diam, L


@pytest.mark.parametrize("pot", POTS)
@pytest.mark.parametrize("n", [5, 12])
def test_forces_are_minus_energy_gradient(pot, n):
    """Central finite differences of the reference energy reproduce the reference forces."""
    pos, diam, L = random_overlapping(n, seed=n + 10 * pot)
    f = ref.forces(pos, diam, L, pot)
    h = 1e-6
    fd = np.zeros_like(f)
    for a in range(n):
        for k in range(2):
            p1, p2 = pos.copy(), pos.copy()
            p1[a, k] += h
            p2[a, k] -= h
            fd[a, k] = -(ref.energy(p1, diam, L, pot) - ref.energy(p2, diam, L, pot)) / (2 * h)
    np.testing.assert_allclose(fd, f, atol=1e-7 * np.abs(f).max())
    np.testing.assert_allclose(f.sum(0), 0, atol=1e-14 * np.abs(f).max())  # Newton 3


@pytest.mark.parametrize("pot", POTS)
def test_pressure_is_minus_affine_energy_derivative(pot):
    """p = −dV/dA under an affine dilation of box and positions (A = L²)."""
    pos, diam, L = random_overlapping(12, seed=3 + pot)
    p = ref.pressure(pos, diam, L, pot)
    h = 1e-6

    def v_at(area):
        s = np.sqrt(area) / L
        return ref.energy(pos * s, diam, L * s, pot)

    A = L * L
    dvda = (v_at(A * (1 + h)) - v_at(A * (1 - h))) / (2 * h * A)
    assert p == pytest.approx(-dvda, rel=1e-6)


def test_more_images_change_nothing():
    pos, diam, L = random_overlapping(12, seed=7)  # L ≈ 3.9σ
    a = ref.evaluate(pos, diam, L, ref.SPRING)
    b = ref.evaluate(pos, diam, L, ref.SPRING, images=3)
    assert a["energy"] == b["energy"] and len(a["contacts"]) == len(b["contacts"])
    np.testing.assert_array_equal(a["forces"], b["forces"])


def test_wrapping_positions_changes_nothing():
    pos, diam, L = random_overlapping(12, seed=8)
    a = ref.evaluate(pos, diam, L, ref.HERTZ)
    b = ref.evaluate(pos + np.array([L, -2 * L]), diam, L, ref.HERTZ)
    assert b["energy"] == pytest.approx(a["energy"], rel=1e-12)
    np.testing.assert_allclose(b["forces"], a["forces"], atol=1e-12)


def test_rlj_has_no_cancellation_at_tiny_overlap():
    """V ≈ 36 u², V′ ≈ −72 u/σ for u → 0 (naive (σ/r)¹² − 2(σ/r)⁶ + 1 would return noise)."""
    s, u = 1.0, 1e-9
    v, dv = ref.pair_v_dv(ref.RLJ, np.array([s * (1 - u)]), np.array([s]))
    assert float(v[0]) == pytest.approx(36 * u**2, rel=1e-7)
    assert float(dv[0]) == pytest.approx(-72 * u, rel=1e-7)


def test_rattler_removal_is_iterative():
    """A rigid core 0-1-2-3 (all 6 bonds), disk 4 tied to 0, 1 and 5, disk 5 tied to 4 only:
    5 goes first (1 contact), then 4 (2 left), leaving N′ = 4 and N_c = 6."""
    core = [(a, b) for a in range(4) for b in range(a + 1, 4)]
    pairs = core + [(0, 4), (1, 4), (4, 5)]
    alive, nb, nc = ref.remove_rattlers(7, pairs)  # disk 6 has no contacts at all
    assert alive.tolist() == [True] * 4 + [False] * 3
    assert (nb, nc) == (4, 6)


def test_rattler_removal_counts_image_duplicates():
    """Two rows for the same pair (two images) are two contacts."""
    pairs = [(0, 1), (0, 1), (0, 2), (1, 2), (1, 2), (0, 2)]
    _, nb, nc = ref.remove_rattlers(3, pairs)
    assert (nb, nc) == (3, 6)
