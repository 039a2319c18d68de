"""FIRE's force kernel and loop (issue 11) against independent truth.

* ``table_energy_forces`` over the structure-of-arrays pair table equals the pre-issue-11 loop
  over the (P, 4) neighbour list (``list_energy_forces`` below) to a few ulp (same contact
  count; it divides once per contact, ``force_terms``, where that loop divided four times) and
  the brute-force extended-precision reference (tests/reference.py) to 1e-12, for every
  potential, with a pair exactly at contact (ov = 0), a box small enough for a disk to meet
  two images of one neighbour, and an empty list; its forces are −∇V by central differences
  of its own energy; ``force_terms`` is ``pair_terms`` to a few ulp.
* ``fire`` follows the textbook FIRE 2.0 loop (``textbook_fire`` below: v += dt F, Σv², ΣF²,
  mixing, drift, forces over the full list, one pass each) bit for bit: same positions, step
  count, V, W and max |F|, for every potential, all or only some particles mobile, with
  neighbour-list rebuilds on the way.
"""

import numpy as np
import pytest
import reference as ref
from numba import njit

from jamcli.physics.interactions.forces import (
    energy_forces,
    pair_geometry,
    pair_table,
    table_buffers,
    table_energy_forces,
)
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import HERTZ, RLJ, SPRING, force_terms, pair_terms
from jamcli.physics.packing.fire import _ALPHA_FLUSH, _decayed, fire

POTS = [
    pytest.param(SPRING, id="spring"),
    pytest.param(HERTZ, id="hertz"),
    pytest.param(RLJ, id="rlj"),
]


def random_disks(n, phi, seed):
    """(pos, diam, L): N bidisperse disks (1 and 1.4σ) uniform in a box at packing fraction
    φ; overlaps of all sizes."""
    rng = np.random.default_rng(seed)
    diam = np.where(np.arange(n) < n // 2, 1.0, 1.4)
    L = np.sqrt(np.pi * np.sum(diam**2) / 4 / phi)
    return rng.uniform(0, L, (n, 2)), diam, L


def relaxed(pos, diam, L, ftol):
    """Spring FIRE down to max |F| < ftol: overlaps of order ftol, none near r = 0 (where rlj
    diverges), as in ``pack``'s soft start."""
    pos = pos.copy()
    fire(pos, L, diam, SPRING, np.ones(len(pos), np.bool_), ftol, 0.0, 100_000, 0.5, 0.3)
    return pos


def table_state(pos, diam, L, pot, skin=0.3):
    """(V, W, contacts, forces) from ``table_energy_forces`` on a fresh pair table."""
    pairs = build_pairs(pos, L, diam, skin)
    table = table_buffers(pairs.shape[0])
    m = pair_table(L, diam, pairs, *table)
    f = np.full_like(pos, np.nan)
    e, w, nc = table_energy_forces(pos, m, *table, pot, f)
    return e, w, nc, f


@njit
def list_energy_forces(pos, L, diam, pairs, pot, forces):
    """The force loop as it was before issue 11: geometry re-derived from the (P, 4) list."""
    forces[:] = 0.0
    e = 0.0
    w = 0.0
    nc = 0
    for p in range(pairs.shape[0]):
        i, j, dx, dy, s, r2 = pair_geometry(pos, L, diam, pairs, p)
        if r2 >= s * s:
            continue
        r = np.sqrt(r2)
        v, dv, _ = pair_terms(pot, r, s)
        e += v
        w -= dv * r
        nc += 1
        fx = dv * dx / r
        fy = dv * dy / r
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[j, 0] -= fx
        forces[j, 1] -= fy
    return e, w, nc


def list_state(pos, diam, L, pot, skin=0.3):
    pairs = build_pairs(pos, L, diam, skin)
    f = np.full_like(pos, np.nan)
    e, w, nc = list_energy_forces(pos, L, diam, pairs, pot, f)
    return e, w, nc, f


def with_touching_pair(pos, diam, L):
    """Put disks 0 and 1 (σ = 1) at exactly r = σ_01 = 1 (ov = 0: not a contact)."""
    pos = pos.copy()
    pos[0] = (0.5 * L, 0.5 * L)
    pos[1] = (0.5 * L + 1.0, 0.5 * L)
    assert diam[0] == diam[1] == 1.0 and pos[1, 0] - pos[0, 0] == 1.0
    return pos


@pytest.mark.parametrize("pot", POTS)
@pytest.mark.parametrize("n, phi", [(40, 0.9), (6, 0.8), (40, 0.5)])
def test_table_kernel_agrees_with_list_kernel(pot, n, phi):
    """The same contacts as the pre-issue-11 loop, V, W and forces to a few ulp (one division
    per contact instead of four: ``force_terms``), and bit for bit ``energy_forces``; V, p
    and F agree with the brute-force reference to 1e-12."""
    for seed in range(3):
        pos, diam, L = random_disks(n, phi, seed)
        if n > 6:
            pos = with_touching_pair(pos, diam, L)
        if pot == RLJ:  # rlj diverges as r → 0: moderate overlaps
            pos = relaxed(pos, diam, L, 1e-2)
        a = list_state(pos, diam, L, pot)
        b = table_state(pos, diam, L, pot)
        assert a[2] == b[2]
        assert abs(a[0] - b[0]) <= 1e-15 * a[0] and abs(a[1] - b[1]) <= 1e-15 * a[1]
        np.testing.assert_allclose(b[3], a[3], rtol=0, atol=2e-15 * np.abs(a[3]).max())
        f = np.empty_like(pos)
        assert energy_forces(pos, L, diam, build_pairs(pos, L, diam, 0.3), pot, f) == b[:3]
        assert np.array_equal(f, b[3])
        assert b[2] > 0  # the configuration has contacts
        st = ref.evaluate(pos, diam, L, pot)
        assert b[2] == len(st["contacts"])
        assert abs(b[0] - st["energy"]) <= 1e-12 * st["energy"]
        assert abs(b[1] / (2 * L * L) - st["pressure"]) <= 1e-12 * st["pressure"]
        np.testing.assert_allclose(
            b[3], st["forces"], rtol=0, atol=1e-12 * np.abs(st["forces"]).max()
        )


@pytest.mark.parametrize("pot", POTS)
def test_force_terms_are_pair_terms_to_a_few_ulp(pot):
    """(V, V′/r) of ``force_terms`` (1/σ given, one division) against ``pair_terms`` over
    overlaps from 1e-12 to 0.5 of σ_ij for both disk sizes, both exactly 0 at and past
    contact."""
    for s in (1.0, 1.2, 1.4):
        for u in np.concatenate([np.geomspace(1e-12, 0.5, 400), [0.0, -1e-9, -0.3]]):
            r = s * (1.0 - u)
            v, dv, _ = pair_terms(pot, r, s)
            fv, g = force_terms(pot, r, s, 1.0 / s)
            if u <= 0.0:
                assert fv == g == v == dv == 0.0
                continue
            # ≤ 1 ulp more in u = (s − r)/s, times the condition number of V and V′ in u
            # (≈ 2 for spring and Hertz, 2 + 12u/(1 − u) for rlj)
            tol = 1e-15 * (1.0 + (12.0 * u / (1.0 - u) if pot == RLJ else 0.0))
            assert abs(fv - v) <= tol * v, (s, u)
            assert abs(g - dv / r) <= tol * abs(dv / r), (s, u)


def test_touching_pair_adds_nothing():
    """A pair at exactly r = σ_ij is out of contact: no force, no energy."""
    diam = np.array([1.0, 1.0])
    pos = np.array([[1.0, 1.0], [2.0, 1.0]])
    for pot in (SPRING, HERTZ, RLJ):
        e, w, nc, f = table_state(pos, diam, 10.0, pot)
        assert (e, w, nc) == (0.0, 0.0, 0) and not f.any()


def test_empty_pair_table():
    """No entry: zero forces (the buffer is overwritten), V = W = 0."""
    pos = np.array([[1.0, 1.0], [5.0, 5.0]])
    diam = np.ones(2)
    pairs = build_pairs(pos, 10.0, diam, 0.3)
    assert pairs.shape[0] == 0
    table = table_buffers(0)
    assert pair_table(10.0, diam, pairs, *table) == 0
    f = np.full_like(pos, np.nan)
    assert table_energy_forces(pos, 0, *table, SPRING, f) == (0.0, 0.0, 0)
    assert not f.any()


def test_pair_table_columns():
    """The table holds each list entry's particles, image shift · L, σ_ij, σ_ij² and 1/σ_ij, in
    list order (entries past m are never read: a larger buffer works the same)."""
    pos, diam, L = random_disks(60, 0.85, 7)
    pairs = build_pairs(pos, L, diam, 0.3)
    table = table_buffers(pairs.shape[0] + 5)
    m = pair_table(L, diam, pairs, *table)
    s = 0.5 * (diam[pairs[:, 0]] + diam[pairs[:, 1]])
    assert m == pairs.shape[0] > 0
    for col, want in zip(
        table,
        (pairs[:, 0], pairs[:, 1], pairs[:, 2] * L, pairs[:, 3] * L, s, s * s, 1.0 / s),
        strict=True,
    ):
        assert np.array_equal(col[:m], want)


@pytest.mark.parametrize("pot", POTS)
def test_table_forces_are_minus_energy_gradient(pot):
    """F = −∂V/∂x by central differences of the kernel's own V (step 1e-6σ, list fixed)."""
    pos, diam, L = random_disks(30, 0.88, 3)
    pos = with_touching_pair(relaxed(pos, diam, L, 1e-2), diam, L)
    pairs = build_pairs(pos, L, diam, 0.3)
    table = table_buffers(pairs.shape[0])
    m = pair_table(L, diam, pairs, *table)
    f = np.empty_like(pos)
    table_energy_forces(pos, m, *table, pot, f)
    h = 1e-6
    g = np.empty_like(pos)
    scratch = np.empty_like(pos)
    for i in range(len(pos)):
        for a in range(2):
            q = pos.copy()
            q[i, a] += h
            ep = table_energy_forces(q, m, *table, pot, scratch)[0]
            q[i, a] -= 2 * h
            em = table_energy_forces(q, m, *table, pot, scratch)[0]
            g[i, a] = -(ep - em) / (2 * h)
    scale = np.abs(f).max()
    assert scale > 0
    np.testing.assert_allclose(f, g, rtol=0, atol=1e-6 * scale)


@njit
def textbook_fire(
    pos, L, diam, pot, mobile, ftol, etol, max_steps, dt_max, skin, frel, fcoef, fpow
):
    """FIRE 2.0 as written before issue 11: one pass per operation, forces over the whole
    neighbour list (pairs with a mobile particle), v += dt F then Σv² and ΣF²."""
    n = pos.shape[0]
    idx = np.nonzero(mobile)[0]

    def neighbours():
        pairs = build_pairs(pos, L, diam, skin)
        keep = np.zeros(pairs.shape[0], dtype=np.bool_)
        for p in range(pairs.shape[0]):
            keep[p] = mobile[pairs[p, 0]] or mobile[pairs[p, 1]]
        return pairs[keep]

    pairs = neighbours()
    ref = pos.copy()
    f = np.empty((n, 2))
    v = np.zeros((n, 2))
    e, w, _ = energy_forces(pos, L, diam, pairs, pot, f)
    dt = 0.1 * dt_max
    alpha = 0.25
    npos = 0
    for step in range(max_steps):
        fm = 0.0
        pw = 0.0
        for i in idx:
            fm = max(fm, f[i, 0] ** 2 + f[i, 1] ** 2)
            pw += f[i, 0] * v[i, 0] + f[i, 1] * v[i, 1]
        fm = np.sqrt(fm)
        scale = e if fpow == 1.0 else e**fpow
        if fm < ftol or (frel > 0.0 and fm * fm < frel * frel * fcoef * scale / n**fpow):
            return 0, step, e, w, fm
        if e < etol * n:
            return 1, step, e, w, fm
        if pw > 0.0:
            npos += 1
            if npos > 20:
                dt = min(dt * 1.1, dt_max)
                alpha *= 0.99
        else:
            npos = 0
            if dt * 0.5 >= 0.02 * dt_max:
                dt *= 0.5
            alpha = 0.25
            for i in idx:
                pos[i, 0] -= 0.5 * dt * v[i, 0]
                pos[i, 1] -= 0.5 * dt * v[i, 1]
                v[i, 0] = 0.0
                v[i, 1] = 0.0
        for i in idx:
            v[i, 0] += dt * f[i, 0]
            v[i, 1] += dt * f[i, 1]
        vv = 0.0
        ff = 0.0
        for i in idx:
            vv += v[i, 0] ** 2 + v[i, 1] ** 2
            ff += f[i, 0] ** 2 + f[i, 1] ** 2
        c = alpha * np.sqrt(vv / ff) if pw > 0.0 and ff > 0.0 else 0.0
        if pw > 0.0 and ff > 0.0:
            for i in idx:
                v[i, 0] = (1.0 - alpha) * v[i, 0] + c * f[i, 0]
                v[i, 1] = (1.0 - alpha) * v[i, 1] + c * f[i, 1]
        for i in idx:
            pos[i, 0] += dt * v[i, 0]
            pos[i, 1] += dt * v[i, 1]
        disp2 = 0.0
        for i in idx:
            disp2 = max(disp2, (pos[i, 0] - ref[i, 0]) ** 2 + (pos[i, 1] - ref[i, 1]) ** 2)
        if disp2 > 0.25 * skin * skin:
            pairs = neighbours()
            ref[:] = pos
        e, w, _ = energy_forces(pos, L, diam, pairs, pot, f)
    fm = 0.0
    for i in idx:
        fm = max(fm, f[i, 0] ** 2 + f[i, 1] ** 2)
    return 2, max_steps, e, w, np.sqrt(fm)


@pytest.mark.parametrize("pot", POTS)
@pytest.mark.parametrize("case", ["all", "some", "coarse", "etol", "budget"])
def test_fire_follows_textbook_loop_bitwise(pot, case):
    """Same positions, status, steps, V, W, max |F| as the textbook loop, bit for bit."""
    pos, diam, L = random_disks(48, 0.86, 11)
    mobile = np.ones(len(pos), np.bool_)
    if case == "some":
        mobile[::3] = False
    ftol, etol, frel, steps = 1e-12, 0.0, 0.0, 200_000
    if case == "coarse":
        frel = 1e-3
    if case == "etol":
        pos, diam, L = random_disks(48, 0.6, 11)  # unjammed: V → 0
        etol = 1e-14
    if case == "budget":
        steps = 777
    if pot == RLJ:
        pos = relaxed(pos, diam, L, 1e-2)
    dt_max = 0.1 if pot == RLJ else 0.5
    skin = 0.12  # small: neighbour rebuilds happen on the way
    a, b = pos.copy(), pos.copy()
    ra = textbook_fire(a, L, diam, pot, mobile, ftol, etol, steps, dt_max, skin, frel, 2.0, 1.0)
    rb = fire(b, L, diam, pot, mobile, ftol, etol, steps, dt_max, skin, frel, 2.0, 1.0)
    assert ra == rb
    assert np.array_equal(a, b)
    assert rb[1] > 50 and np.any(a != pos)
    if case == "some":
        assert np.array_equal(b[~mobile], pos[~mobile])


def test_mixing_weight_is_never_subnormal():
    """α = 0.25·0.99ⁿ over a long run of positive power goes to exactly 0 without passing
    through the subnormal range (where every mixing product costs a microcode assist: a
    1.1-million-step pack FIRE ran 4× slower per step); while α is normal it decays as before,
    and the term it stops adding, α|v|F̂, is ≥ 1e184 below |v|."""
    alpha, seen = 0.25, []
    for _ in range(100_000):
        seen.append(alpha)
        alpha = _decayed(alpha)
    seen = np.array(seen)
    assert seen[-1] == 0.0
    assert np.all((seen == 0.0) | (seen >= np.finfo(float).tiny))
    normal = seen[seen > _ALPHA_FLUSH]
    np.testing.assert_array_equal(normal[1:], normal[:-1] * 0.99)
    assert 0.0 < normal[-1] * 0.99 <= _ALPHA_FLUSH <= 1e-184
