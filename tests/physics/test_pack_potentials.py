"""Every contact law at every Δφ (issue 9), and deterministic restarts of failed attempts.

Physics is recomputed from the stored positions by tests/reference.py (brute force, extended
precision) and by a plain-numpy backbone Hessian written here from the potentials' closed
forms, never taken from the kernels under test.
"""

import numpy as np
import pytest
import reference as ref

from jamcli.physics.packing.protocol import (
    PackingFailed,
    Protocol,
    _Jammer,
    attempt_rng,
    force_scale_law,
    make_packing,
)

POTS = {"spring": ref.SPRING, "hertz": ref.HERTZ, "rlj": ref.RLJ}
ALPHA = {ref.SPRING: 2.0, ref.HERTZ: 2.5, ref.RLJ: 2.0}
DPHIS = [1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1]
FTOL = 1e-13  # ε/σ
EPS = np.finfo(float).eps


def cases():
    out = []
    for name in POTS:
        for n in (12, 58):
            for d in DPHIS:
                marks = [pytest.mark.slow] if n > 12 else []
                out.append(pytest.param(name, n, d, marks=marks, id=f"{name}-N{n}-{d:g}"))
        for d in (1e-8, 1e-1):  # N = 240 at both ends (the full grid is benchmarks/pack.py)
            out.append(pytest.param(name, 240, d, marks=pytest.mark.slow, id=f"{name}-N240-{d:g}"))
    return out


def d2v(pot, r, s):
    """V″(r) [ε/σ²] in extended precision from the closed forms of tests/reference.py."""
    u = (s - r) / s
    if pot == ref.SPRING:
        return 1 / s**2
    if pot == ref.HERTZ:
        return 1.5 * np.sqrt(u) / s**2
    x6 = (s / r) ** 6
    return (156 * x6 * x6 - 84 * x6) / r**2


def backbone_lowest(pk, pot):
    """(λ_min, λ_max) of the backbone Hessian with the two uniform translations projected out
    (dense, numpy): per contact K = V″ n nᵀ + (V′/r)(I − n nᵀ) between the two disks."""
    n = len(pk["positions"])
    i, j, d, s = ref.contacts(pk["positions"], pk["diameters"], pk["box"])
    alive, nb, _ = ref.remove_rattlers(n, np.stack([i, j], 1))
    keep = alive[i] & alive[j] & (i != j)
    i, j, d, s = i[keep], j[keep], d[keep], s[keep]
    r = np.sqrt((d * d).sum(1))
    _, dv = ref.pair_v_dv(pot, r, s)
    nv = d / r[:, None]
    k = d2v(pot, r, s)[:, None, None] * nv[:, :, None] * nv[:, None, :] + (dv / r)[
        :, None, None
    ] * (np.eye(2) - nv[:, :, None] * nv[:, None, :])
    k = k.astype(np.float64)
    idx = -np.ones(n, dtype=int)
    idx[alive] = np.arange(nb)
    H = np.zeros((2 * nb, 2 * nb))
    for a, b, blk in zip(idx[i], idx[j], k):
        for p, q, sign in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
            H[2 * p : 2 * p + 2, 2 * q : 2 * q + 2] += sign * blk
    T = np.zeros((2 * nb, 2))
    T[0::2, 0] = T[1::2, 1] = 1 / np.sqrt(nb)
    Q = np.linalg.qr(np.hstack([T, np.eye(2 * nb)]))[0][:, 2 : 2 * nb]
    w = np.linalg.eigvalsh(Q.T @ H @ Q)
    return w[0], w[-1]


_CACHE = {}


def checked(packings, name, n, dphi):
    pot = POTS[name]
    key = (name, n, dphi)
    pk = packings.get(n, dphi, pot, 0)
    if key not in _CACHE:
        st = ref.evaluate(pk["positions"], pk["diameters"], pk["box"], pot)
        i, j, d, s = ref.contacts(pk["positions"], pk["diameters"], pk["box"])
        r = np.sqrt((d * d).sum(1))
        kmax = float(np.max(d2v(pot, r, s)))
        fmean = float(np.mean(np.abs(ref.pair_v_dv(pot, r, s)[1])))
        _CACHE[key] = (st, ref.remove_rattlers(n, st["contacts"]), kmax, fmean)
    return (pk, *_CACHE[key])


@pytest.mark.parametrize("name, n, dphi", cases())
def test_ms_packing_every_law(packings, name, n, dphi):
    """Made (no reason), force balance ≤ 1e-13 ε/σ or the float64 floor 4 ε L V″_max,
    |Δφ/target − 1| ≤ 1e-4, N_c ≥ 2N′ − 1 after rattler removal, λ_min > 0 (a minimum)."""
    pot = POTS[name]
    pk, st, (_, nb, nc), kmax, fmean = checked(packings, name, n, dphi)
    assert not pk.get("reason"), pk["reason"]
    floor = 4 * EPS * pk["box"] * kmax
    err = abs((pk["phi"] - pk["phi_J"]) / dphi - 1)
    lmin, lmax = backbone_lowest(pk, pot)
    print(
        f"{name} N={n} Δφ={dphi:g}: max|F| = {st['max_force']:.2e} (floor {floor:.1e}, "
        f"relative to mean contact force {st['max_force'] / fmean:.1e}), |Δφ/t−1| = {err:.1e},"
        f" N_c−(2N′−1) = {nc - 2 * nb + 1}, λ_min/λ_max = {lmin / lmax:.2e}, "
        f"attempts {pk['attempts']}"
    )
    assert st["max_force"] <= max(FTOL, floor)
    # also relative: Hertz forces at 1e-8 are ~1e-12 ε/σ; the spring target 1e-14 ε/σ is
    # 2e-6 of its contact force at Δφ = 1e-8, and the Hertz target is scaled to match
    assert st["max_force"] <= 1e-5 * fmean
    assert err <= 1e-4
    assert nc >= 2 * nb - 1
    assert lmin > 1e3 * EPS * lmax


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hertz", "rlj"])
def test_energy_pressure_scaling_and_phi_J(packings, name):
    """N = 58, Δφ = 1e-7 … 1e-3: V/N ∝ Δφ^α, p ∝ Δφ^(α−1) (α = 5/2 Hertz, 2 rlj), and the
    reference V, p give back the stored φ_J through φ − φ_J = αVφ/(pL²) within 1e-4."""
    pot = POTS[name]
    a = ALPHA[pot]
    ds = [1e-7, 1e-6, 1e-5, 1e-4, 1e-3]
    x, v, p = [], [], []
    for d in ds:
        pk, st, *_ = checked(packings, name, 58, d)
        x.append(pk["phi"] - pk["phi_J"])
        v.append(st["energy"] / 58)
        p.append(st["pressure"])
        est = a * st["energy"] * pk["phi"] / (st["pressure"] * pk["box"] ** 2)
        if d <= 1e-5:  # nonlinear corrections are O(Δφ)
            assert abs(est / x[-1] - 1) <= 1e-4 + 3 * d
    sv = np.polyfit(np.log(x), np.log(v), 1)[0]
    sp = np.polyfit(np.log(x), np.log(p), 1)[0]
    print(f"{name}: slope V/N = {sv:.4f} (α = {a}), slope p = {sp:.4f}")
    assert sv == pytest.approx(a, abs=0.03)
    assert sp == pytest.approx(a - 1, abs=0.03)


def test_force_scale_law_matches_potential():
    """FIRE's coarse stop f_V² = fcoef (V/N)^fpow is the force of one contact of energy V."""
    from jamcli.physics.interactions.potentials import pair_terms

    assert force_scale_law(ref.SPRING) == (2.0, 1.0)  # the spring's stop is the old sqrt(2V/N)
    for pot in POTS.values():
        fcoef, fpow = force_scale_law(pot)
        for u in (1e-8, 1e-6, 1e-4):
            v, dv, _ = pair_terms(pot, 1.0 - u, 1.0)
            assert dv * dv == pytest.approx(fcoef * v**fpow, rel=20 * u + 1e-9)


# --- restarts -------------------------------------------------------------------------------


def test_attempt_zero_is_the_seed_and_attempts_differ():
    assert np.array_equal(
        attempt_rng(7, 0).uniform(size=5), np.random.default_rng(7).uniform(size=5)
    )
    draws = [attempt_rng(7, k).uniform(size=5) for k in range(4)]
    assert all(not np.array_equal(draws[a], draws[b]) for a in range(4) for b in range(a))
    assert np.array_equal(attempt_rng(7, 2).uniform(size=5), draws[2])  # a pure function


def test_failed_attempt_restarts_deterministically():
    """Seed 1153 (N = 12, Δφ = 1e-5): attempt 0 fails (floppy/saddle states), attempt 1 is
    the stored packing, bit for bit; without restarts the packing fails as before."""
    proto = Protocol()
    with pytest.raises(PackingFailed, match="floppy or saddles"):
        _Jammer(12, ref.SPRING, 1153, proto, 0).run(1e-5)
    pk = make_packing(12, 1e-5, ref.SPRING, 1153)
    assert pk["attempts"] == 2 and not pk.get("reason")
    assert pk["attempt_failures"] == [
        "attempt 0: no stable MS packing near dphi=1.0e-06: 13 force-balanced states were "
        "floppy or saddles"
    ]
    alone = _Jammer(12, ref.SPRING, 1153, proto, 1).run(1e-5)
    assert np.array_equal(pk["positions"], alone["positions"]) and pk["box"] == alone["box"]
    with pytest.raises(PackingFailed) as exc:
        make_packing(12, 1e-5, ref.SPRING, 1153, Protocol(max_attempts=1))
    assert exc.value.attempts == 1


def test_pack_store_records_attempts(tmp_path):
    """Ensemble seeds 1152–1154: attempts [1, 2, 1], the failed attempt's reason in the
    metrics, and packing j bit-identical to make_packing(seed + j) alone."""
    import zarr

    from jamcli import config
    from jamcli.stages import pack

    cfg = config.load(
        None, ["pack.N=12", "pack.dphi=1e-5", "pack.seed=1152", "pack.packings=3", "pack.workers=1"]
    )
    line = pack.run(cfg, tmp_path / "p.zarr", quiet=True)
    assert "3/3 packings ok" in line and "1 restarted" in line
    g = zarr.open_group(str(tmp_path / "p.zarr"), mode="r", zarr_format=3)
    assert g["attempts"][:].tolist() == [1, 2, 1]
    m = g.attrs["jamcli"]["metrics"]
    assert list(m["attempt_failures"]) == ["1153"] and m["attempts_max"] == 2
    for j in range(3):
        alone = make_packing(12, 1e-5, ref.SPRING, 1152 + j)
        assert np.array_equal(g["positions"][j], alone["positions"])
        assert g["box"][j] == alone["box"] and g["phi_J"][j] == alone["phi_J"]


@pytest.mark.slow
def test_ensemble_of_200_is_complete():
    """200 spring packings at N = 12, Δφ = 1e-5 (seeds 1000–1199) all succeed (199 did
    before restarts); every one is force balanced and isostatic by the reference."""
    attempts = []
    for seed in range(1000, 1200):
        pk = make_packing(12, 1e-5, ref.SPRING, seed)
        assert not pk.get("reason"), (seed, pk["reason"])
        st = ref.evaluate(pk["positions"], pk["diameters"], pk["box"], ref.SPRING)
        _, nb, nc = ref.remove_rattlers(12, st["contacts"])
        assert st["max_force"] <= FTOL and nc >= 2 * nb - 1, seed
        attempts.append(pk["attempts"])
    print(f"attempts: {np.bincount(attempts)} (index = attempts)")
    assert max(attempts) <= Protocol().max_attempts
