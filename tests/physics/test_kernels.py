"""The MD kernels of ``physics.dynamics.system`` / ``physics.dynamics.nve`` against each other
and exact sums:
the energy fused into the force pass (``lane_forces_energy`` + ``add_kinetic``) against the
separate pass ``lane_energy`` and a 60-digit reference, and the one-trajectory path (lane count
1) against the same trajectory as one lane of a batch, bit for bit."""

from decimal import Decimal, localcontext

import numpy as np
import pytest
from test_nve_laws import POTS, energy_ref, system

from jamcli.physics.dynamics import nve
from jamcli.physics.dynamics.system import add_kinetic, lane_forces_energy

DELTAS = (1e-12, 1e-9, 1e-6, 1e-3, 3e-2, 1e-1, 0.3)


def _system(packings, name, law, n=24, dphi=1e-3):
    p = packings.ms(n, dphi, POTS[name], seeds=(2, 3, 4, 5))
    return nve.System(p["positions"], p["box"], p["diameters"], POTS[name], law)


def _lanes(sysm, seed=0):
    """u = δ_b û_b (random unit directions, one lane per δ in DELTAS), v of the same size."""
    rng = np.random.default_rng(seed)
    B = len(DELTAS)
    d = rng.normal(size=(sysm.n, 2, B))
    d /= np.sqrt((d * d).sum(axis=(0, 1)))
    u = np.ascontiguousarray(d * np.array(DELTAS))
    v = np.ascontiguousarray(rng.normal(size=u.shape) * np.array(DELTAS))
    return u, v


def _reference(sysm, u, v):
    """K + V_sim of one lane (u, v (N′, 2)) in 60-digit Decimal arithmetic."""
    with localcontext() as ctx:
        ctx.prec = 60
        return sum((Decimal(float(x)) ** 2 for x in v.ravel()), Decimal(0)) / 2 + energy_ref(
            sysm, u
        )


@pytest.mark.parametrize("law", ["one-sided", "two-sided"])
@pytest.mark.parametrize("name", ["spring", "hertz", "rlj"])
def test_fused_energy_matches_lane_energy(packings, name, law):
    sysm = _system(packings, name, law)
    u, v = _lanes(sysm)
    B = u.shape[2]
    sep = np.zeros(B)
    nve.lane_energy(sysm.tables, u, v, sep)
    f0, brk0, frm0 = np.empty_like(u), np.zeros(B), np.zeros(B)
    nve.lane_forces(sysm.tables, u, f0, brk0, frm0)
    f, brk, frm, fused = np.empty_like(u), np.zeros(B), np.zeros(B), np.zeros(B)
    lane_forces_energy(sysm.tables, u, f, brk, frm, fused)
    add_kinetic(v, fused)
    # the forces and contact counts of the fused pass are those of lane_forces, bit for bit
    assert np.array_equal(f, f0) and np.array_equal(brk, brk0) and np.array_equal(frm, frm0)
    # one-sided: the largest δ break contacts of R⁰ and form new ones (both branches run)
    assert law == "two-sided" or (brk[-1] > 0 and frm[-1] > 0 and brk[0] == frm[0] == 0)
    ref = [_reference(sysm, u[:, :, b], v[:, :, b]) for b in range(B)]
    for b in range(B):
        e0 = abs(float(ref[b]))
        assert e0 > 0
        assert abs(fused[b] - sep[b]) <= 1e-14 * e0, (DELTAS[b], fused[b], sep[b])
        assert float(abs(Decimal(float(fused[b])) - ref[b])) <= 1e-14 * e0, DELTAS[b]
    # one trajectory (lane count 1): the same numbers as its lane in the batch
    for b in (0, B - 1):
        u1, v1 = np.ascontiguousarray(u[:, :, b : b + 1]), np.ascontiguousarray(v[:, :, b : b + 1])
        f1, e1 = np.empty_like(u1), np.zeros(1)
        brk1, frm1 = np.zeros(1), np.zeros(1)
        lane_forces_energy(sysm.tables, u1, f1, brk1, frm1, e1)
        add_kinetic(v1, e1)
        assert np.array_equal(f1[:, :, 0], f[:, :, b]) and e1[0] == fused[b]
        assert brk1[0] == brk[b] and frm1[0] == frm[b]
        # the force-only pass, whose contact loop keeps f_i in registers (``_contacts_one``)
        f2, brk2, frm2 = np.empty_like(u1), np.zeros(1), np.zeros(1)
        nve.lane_forces(sysm.tables, u1, f2, brk2, frm2)
        assert np.array_equal(f2, f1) and brk2[0] == brk[b] and frm2[0] == frm[b]


@pytest.mark.parametrize(
    "law,name", [("one-sided", "spring"), ("one-sided", "hertz"), ("two-sided", "rlj")]
)
def test_one_trajectory_is_its_lane_of_a_batch(packings, name, law):
    """integrate_batch on one mode (the scalar path) gives, bit for bit, the trajectory,
    observables and energy error of the same mode run as lane 0 of 17 (vector lanes + the
    scalar remainder) with contact changes (δ = 3e-2σ) and without (1e-9σ)."""
    sysm, w, modes, _, wmax = system(packings, name, law, n=12, dphi=1e-2)
    w, modes = w[-17:], modes[-17:]  # ω ≥ ω_max/4: ω_max dt ≤ 0.4 at 64 steps per period
    assert len(w) == 17 and w[0] >= wmax / 4
    for delta in (1e-9, 3e-2):
        kw = dict(n_periods=3, spp=64, omega_max=wmax, record=True, energy_every=3)
        one = nve.integrate_batch(sysm, modes[:1], w[:1], delta, **kw)
        many = nve.integrate_batch(sysm, modes, w, delta, **kw)
        for key in (
            "A",
            "nc_mean",
            "t_change",
            "energy_error",
            "energy_start",
            "u",
            "v",
            "samples",
        ):
            assert np.array_equal(one[key][0], many[key][0], equal_nan=True), (key, delta)
        assert one["changed"][0] == (delta > 1e-6 and law == "one-sided")
        assert 0 < one["energy_error"][0] < 1e-2


def test_lane_count_pads_only_where_the_remainder_runs_scalar():
    # r = B mod 16 left-over lanes: whole fours vectorise, r mod 4 run scalar (nve.PAD)
    padded = {B for B in range(1, 49) if nve.lane_count(B) != B}
    assert padded == {B for B in range(1, 49) if B % 16 in (9, 10, 11, 13, 14, 15)}
    assert all(nve.lane_count(B) % 16 == 0 for B in padded)


def test_padding_lanes_do_not_change_results(packings, monkeypatch):
    """10 and 13 trajectories give the same numbers padded to 16 lanes as unpadded."""
    sysm, w, modes, _, wmax = system(packings, "spring", "one-sided", n=12, dphi=1e-2)
    kw = dict(n_periods=3, spp=64, omega_max=wmax, energy_every=3)
    for nb in (10, 13):
        assert nve.lane_count(nb) == 16
        padded = nve.integrate_batch(sysm, modes[-nb:], w[-nb:], 3e-2, **kw)
        with monkeypatch.context() as m:
            m.setattr(nve, "lane_count", lambda b: b)
            bare = nve.integrate_batch(sysm, modes[-nb:], w[-nb:], 3e-2, **kw)
        for key in ("A", "nc_mean", "t_change", "energy_error", "u", "v"):
            assert np.array_equal(padded[key], bare[key], equal_nan=True), (nb, key)
        assert padded["changed"].any()
