"""Contact laws, energy conditioning and the automatic step of ``physics.dynamics.nve`` for every
potential, against independent truth: 60-digit ``decimal`` arithmetic of the pair energies,
central finite differences of the energy, the dense-Hessian modes (A_k^k = 1 in the harmonic
limit) and brute-force δ_c (tests/physics/test_nve.py)."""

from decimal import Decimal, localcontext

import numpy as np
import pytest
from click.testing import CliRunner
from test_nve import brute_delta_c

from jamcli.cli import main
from jamcli.physics.dynamics import nve
from jamcli.physics.interactions.hessian import hessian_csr
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import (
    HERTZ,
    RLJ,
    SPRING,
    derivative_change,
    pair_terms,
    taylor_remainder,
)
from jamcli.store.io import open_store

POTS = {"spring": SPRING, "hertz": HERTZ, "rlj": RLJ}
_CACHE = {}


def system(packings, name, law, n=12, dphi=1e-5):
    """(System, ω (K,), modes (K, 2N′), δ_c (K,), ω_max) of an MS packing of potential name."""
    key = (name, law, n, dphi)
    if key not in _CACHE:
        pot = POTS[name]
        p = packings.ms(n, dphi, pot, seeds=(2, 3, 4, 5))
        R0, d, L = p["positions"], p["diameters"], p["box"]
        sysm = nve.System(R0, L, d, pot, law)
        H, _ = hessian_csr(R0, L, d, build_pairs(R0, L, d, 0.0), pot, sysm.keep)
        w2, V = np.linalg.eigh(H.toarray())
        w, V = np.sqrt(w2[2:]), np.ascontiguousarray(V[:, 2:].T)
        one = sysm if law == "one-sided" else nve.System(R0, L, d, pot, "one-sided")
        _CACHE[key] = (sysm, w, V, brute_delta_c(one, V), float(w[-1]))
    return _CACHE[key]


def run(sysm, modes, w, delta, n, wmax, **kw):
    return nve.run_batch(sysm, modes, w, delta, nve.RunOptions(n, wmax, **kw))


# ---- exact references ---------------------------------------------------------------------


def _v(pot, r, s, d=0):
    """V, V′ or V″ (d = 0, 1, 2) of a one-sided potential in Decimal arithmetic."""
    u = (s - r) / s
    if u <= 0:
        return Decimal(0)
    if pot == SPRING:
        return (u * u / 2, -u / s, 1 / (s * s))[d]
    if pot == HERTZ:
        return (
            Decimal(2) / 5 * u ** Decimal("2.5"),
            -u * u.sqrt() / s,
            Decimal("1.5") * u.sqrt() / (s * s),
        )[d]
    q = (s / r) ** 6 - 1
    return (q * q, -12 * (1 + q) * q / r, (1 + q) * (72 + 156 * q) / (r * r))[d]


def energy_ref(sysm, u):
    """V_sim(u) [ε] of ``lane_energy``'s definition, exactly: per contact V(r) − V(r⁰) − V′(r⁰)dr
    (two-sided: ½V″(r⁰)dr²) + g⁰(r⁰ dr − r⁰·du) with the stored g⁰ (the simulated force at R⁰
    is subtracted with it), plus V(r) of overlapping near pairs."""
    D = Decimal
    with localcontext() as ctx:
        ctx.prec = 60
        tot = D(0)
        for p in range(len(sysm.ci)):
            x0, y0, r0, _, _, _, g0, s = (D(float(c)) for c in sysm.cg[p])
            du = u[sysm.cj[p]] - u[sysm.ci[p]]
            dx, dy = D(float(du[0])), D(float(du[1]))
            rdu = x0 * dx + y0 * dy
            r = (r0 * r0 + 2 * rdu + dx * dx + dy * dy).sqrt()
            dr = r - r0
            if sysm.law == nve.TWO_SIDED:
                rho = _v(sysm.pot, r0, s, 2) * dr * dr / 2
            else:
                rho = _v(sysm.pot, r, s) - _v(sysm.pot, r0, s) - _v(sysm.pot, r0, s, 1) * dr
            tot += rho + g0 * (r0 * dr - rdu)
        for p in range(len(sysm.ni)):
            x0, y0, s = D(float(sysm.ng[p, 0])), D(float(sysm.ng[p, 1])), D(float(sysm.ng[p, 6]))
            du = u[sysm.nj[p]] - u[sysm.ni[p]]
            rx, ry = x0 + D(float(du[0])), y0 + D(float(du[1]))
            tot += _v(sysm.pot, (rx * rx + ry * ry).sqrt(), s)
        return tot


def kernel_energy(sysm, u):
    uu = np.ascontiguousarray(u[:, :, None])
    out = np.zeros(1)
    nve.lane_energy(sysm.tables, uu, np.zeros_like(uu), out)
    return out[0]


def kernel_force(sysm, u):
    uu = np.ascontiguousarray(u[:, :, None])
    f = np.zeros_like(uu)
    nve.lane_forces(sysm.tables, uu, f, np.zeros(1), np.zeros(1))
    return f[:, :, 0]


# ---- pair helpers ---------------------------------------------------------------------------


@pytest.mark.parametrize("pot", [SPRING, HERTZ, RLJ])
def test_pair_remainder_and_derivative_change_exact(pot):
    worst = 0.0
    with localcontext() as ctx:
        ctx.prec = 60
        for s in (1.0, 1.2, 1.4):
            for ov in (1e-9, 1e-6, 1e-3, 0.05):
                r0 = s - ov
                for dr in (
                    1e-16,
                    -1e-16,
                    1e-12,
                    -1e-9,
                    3e-4,
                    -2e-3,
                    0.5 * ov,
                    -0.7 * ov,
                    0.999 * ov,
                    ov,
                    1.5 * ov,
                    1e-2,
                    -1e-2,
                ):
                    R0, Dr, S = Decimal(r0), Decimal(dr), Decimal(s)
                    ref = _v(pot, R0 + Dr, S) - _v(pot, R0, S) - _v(pot, R0, S, 1) * Dr
                    got = taylor_remainder(pot, r0, dr, s)
                    worst = max(worst, float(abs(Decimal(got) - ref) / abs(ref)))
                    ref = _v(pot, R0 + Dr, S, 1) - _v(pot, R0, S, 1)
                    got = derivative_change(pot, r0, dr, s, float(R0 + Dr))
                    worst = max(worst, float(abs(Decimal(got) - ref) / abs(ref)))
    assert worst < 1e-14, worst


# ---- energy and force of the simulated system ----------------------------------------------


@pytest.mark.parametrize("law", ["one-sided", "two-sided"])
@pytest.mark.parametrize("name", ["spring", "hertz", "rlj"])
def test_energy_accurate_from_tiny_to_large_delta(packings, name, law):
    # bug 3: V(r⁰+dr) − V(r⁰) cancelled to −10…90 "energy errors" at δ = 1e-12
    sysm, w, V, dc, _ = system(packings, name, law)
    m = sysm.modes_layout(V[[0, len(w) // 2, len(w) - 1]])
    for e in m:
        for delta in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2):
            ref = energy_ref(sysm, delta * e)
            got = kernel_energy(sysm, delta * e)
            assert ref > 0
            assert abs(Decimal(got) - ref) / ref < 1e-12, (delta, got, float(ref))


@pytest.mark.parametrize("law", ["one-sided", "two-sided"])
@pytest.mark.parametrize("name", ["spring", "hertz", "rlj"])
def test_force_is_minus_gradient_of_energy(packings, name, law):
    # the force kernels against central differences
    # of the energy kernel, along random directions
    sysm, w, V, dc, _ = system(packings, name, law)
    rng = np.random.default_rng(1)
    for scale in (1e-7, 3e-5, 1e-3 if law == "two-sided" else 0.3 * dc.min()):
        u = scale * rng.normal(size=(sysm.n, 2))
        f = kernel_force(sysm, u)
        for _ in range(3):
            d = rng.normal(size=u.shape)
            h = 1e-3 * scale
            fd = -(kernel_energy(sysm, u + h * d) - kernel_energy(sysm, u - h * d)) / (2 * h)
            assert abs(fd - (f * d).sum()) <= 1e-6 * abs(fd), (scale, fd, (f * d).sum())


def test_two_sided_bond_reproduces_the_packing_hessian(packings):
    # at R⁰ the two-sided law has the packing's own V′ and V″: for hertz and rlj its stored
    # c5 + g⁰ is V″(r⁰) and g⁰ is V′(r⁰)/r⁰ of the real potential (bug 2: they were spring's)
    for name in ("hertz", "rlj"):
        sysm, *_ = system(packings, name, "two-sided")
        for row in sysm.cg:
            _, dv, d2v = pair_terms(sysm.pot, row[2], row[7])
            assert abs(row[6] - dv / row[2]) <= 1e-15 * abs(dv / row[2])
            assert abs(row[5] + row[6] - d2v) <= 1e-14 * d2v


# ---- dynamics: harmonic limit and δ_c/2 for every potential × law × integrator -------------


@pytest.mark.parametrize("integrator", ["verlet", "bm4", "fr4"])
@pytest.mark.parametrize("law", ["one-sided", "two-sided"])
@pytest.mark.parametrize("name", ["spring", "hertz", "rlj"])
def test_harmonic_limit_and_half_delta_c(packings, name, law, integrator):
    # δ = 1e-12: A = 1 for every law (bug 2: two-sided hertz gave NaN, rlj 0.0015). δ = δ_c/2:
    # A = 1 ± 1e-3 except one-sided hertz, whose law is anharmonic at first order in dr/ov
    # (V‴/V″ = −1/(2 ov)): there A is physics, checked converged in dt and → 1 below
    sysm, w, V, dc, wmax = system(packings, name, law)
    K = len(w)
    for delta in (np.full(K, 1e-12), 0.5 * dc):
        r = run(sysm, V, w, delta, 30, wmax, integrator=integrator, energy_tol=1e-3)
        for key in ("A", "nc_mean", "energy_error", "dt"):
            assert np.all(np.isfinite(r[key])), key
        assert np.all(r["energy_error"] <= 1e-3) and not r["flag_reason"].any()
        assert not r["changed"].any()
        if name == "hertz" and law == "one-sided" and delta[0] > 1e-12:
            fine = run(
                sysm, V, w, delta, 30, wmax, integrator=integrator, spp=2 * r["steps_per_period"]
            )
            assert np.abs(r["A"] - fine["A"]).max() < 1e-3
            assert np.abs(r["A"] - 1.0).max() > 1e-2  # the anharmonicity is real and large
        else:
            assert np.all(np.abs(r["A"] - 1.0) < 1e-3), (delta[0], np.abs(r["A"] - 1).max())


def test_hertz_one_sided_anharmonicity_vanishes_with_delta(packings):
    # max_k |A − 1| measured (N = 12, n = 30): 0.34, 3.2e-2, 7.8e-3, 2.0e-3, 7.7e-4, 3.8e-4 at
    # δ/δ_c = 0.5, 0.2, 0.1, 0.05, 0.02, 0.01: a property of the Hertz law, not of the step
    sysm, w, V, dc, wmax = system(packings, "hertz", "one-sided")
    dev = [np.abs(run(sysm, V, w, q * dc, 30, wmax)["A"] - 1.0).max() for q in (0.5, 0.1, 0.02)]
    assert dev[0] > 3 * dev[1] > 9 * dev[2] and dev[2] < 1e-3, dev


@pytest.mark.slow
@pytest.mark.parametrize("law", ["one-sided", "two-sided"])
@pytest.mark.parametrize("name", ["spring", "hertz", "rlj"])
def test_harmonic_limit_larger_packing(packings, name, law):
    sysm, w, V, dc, wmax = system(packings, name, law, n=40)
    k = np.linspace(0, len(w) - 1, 8).astype(int)
    r = run(sysm, V[k], w[k], 1e-12, 50, wmax, energy_tol=1e-3)
    assert np.all(np.abs(r["A"] - 1.0) < 1e-3), np.abs(r["A"] - 1).max()
    assert np.all(r["energy_error"] <= 1e-3)


@pytest.mark.parametrize("name", ["spring", "hertz", "rlj"])
def test_no_false_flags_at_tiny_delta(packings, name):
    # bug 3: 8 of 12 runs were flagged at δ = 1e-12 … 1e-8 while A = 1 ± 6e-4
    sysm, w, V, dc, wmax = system(packings, name, "one-sided")
    K = len(w)
    deltas = np.array([1e-12, 1e-11, 1e-10, 1e-9, 1e-8])
    modes = np.repeat(V, len(deltas), axis=0)
    r = run(sysm, modes, np.repeat(w, len(deltas)), np.tile(deltas, K), 100, wmax, energy_tol=1e-3)
    assert not r["flag_reason"].any(), r["energy_error"].max()
    assert np.all(np.abs(r["A"] - 1.0) < 1e-3)
    # the energy error is the integrator's harmonic fluctuation of the excited mode at its
    # step, at every δ (not rounding noise that grows as δ shrinks)
    _, bound, _ = nve.harmonic_errors(np.repeat(w, len(deltas)) * r["dt"])
    assert np.all(r["energy_error"] <= 1.01 * bound) and np.all(r["energy_error"] > 0.5 * bound)


# ---- the automatic step meets energy_tol ---------------------------------------------------


@pytest.mark.parametrize("name", ["spring", "hertz", "rlj"])
def test_automatic_step_meets_energy_tol_across_delta_c(packings, name):
    # bug 4: contact changes spread energy into the fast modes; refinement must catch it
    sysm, w, V, dc, wmax = system(packings, name, "one-sided")
    ratios = np.array([2.0, 5.0])
    modes = np.repeat(V, 2, axis=0)
    r = run(
        sysm, modes, np.repeat(w, 2), (dc[:, None] * ratios).ravel(), 100, wmax, energy_tol=1e-3
    )
    assert r["changed"].mean() > 0.5
    assert np.all(r["energy_error"] <= 1e-3), r["energy_error"].max()
    assert not r["flag_reason"].any()


def test_refinement_meets_energy_tol_from_a_coarse_guess(packings, monkeypatch):
    # the promise rests on the measured error, not on the harmonic first guess: start from a
    # guess 10× too loose in energy (ω_max dt ≈ 0.6) and the refinement must still deliver
    sysm, w, V, dc, wmax = system(packings, "spring", "one-sided")
    guess = nve.steps_per_period
    monkeypatch.setattr(
        nve, "steps_per_period", lambda om, wm, integ, tol: guess(om, wm, integ, 1e-1)
    )
    ratios = np.array([0.5, 2.0, 5.0])
    K = len(w)
    r = run(
        sysm,
        np.repeat(V, 3, axis=0),
        np.repeat(w, 3),
        (dc[:, None] * ratios).ravel(),
        50,
        wmax,
        energy_tol=1e-3,
    )
    assert r["refinements"].any() and r["refinements"].max() <= nve.REFINE
    ok = r["flag_reason"] == 0
    assert np.all(r["energy_error"][ok] <= 1e-3)
    assert np.all(r["flag_reason"][~ok] == 2) and np.all(r["refinements"][~ok] == nve.REFINE)
    assert ok.mean() > 0.95, (ok.sum(), 3 * K)


def test_fixed_step_is_flagged_not_refined(packings):
    sysm, w, V, dc, wmax = system(packings, "spring", "one-sided")
    dt = 1.9 / wmax  # ω_max dt = 1.9: stable but coarse
    r = run(sysm, V[-1:], w[-1:], 1e-9, 10, wmax, dt=dt, energy_tol=1e-3)
    assert np.all(r["dt"] <= dt) and not r["refinements"].any()
    assert r["energy_error"][0] > 1e-3 and r["flag_reason"][0] == 1
    assert np.isfinite(r["A"][0])


def test_user_step_near_and_beyond_stability_limit(tmp_path):
    cli = CliRunner()
    d = tmp_path
    assert cli.invoke(main, ["pack", "-q", "-o", str(d / "p.zarr")]).exit_code == 0
    assert (
        cli.invoke(main, ["modes", "-q", str(d / "p.zarr"), "-o", str(d / "m.zarr")]).exit_code == 0
    )
    g, _ = open_store(d / "m.zarr", "modes")
    wmax = float(np.sqrt(g["lambda_max"][0]))
    K = int(g["mode"][-1])
    base = [
        "perturb",
        str(d / "m.zarr"),
        "--set",
        f"perturb.modes=[{K}]",
        "--set",
        "perturb.oscillations=5",
    ]
    r = cli.invoke(main, base + ["--set", f"perturb.dt={1.95 / wmax}", "-o", str(d / "a.zarr")])
    assert r.exit_code == 0, r.output
    g, meta = open_store(d / "a.zarr", "perturb")
    reason = g["flag_reason"][...]
    assert np.all(g["flag"][...] == (reason != 0))
    # the fastest mode at ω dt ≈ 1.95 runs (finite A) but its energy error is flagged, unrefined
    assert reason[0, 0, 0] == 1 and np.isfinite(g["A"][0, 0, 0])
    assert g["dt"][0, 0, 0] * wmax > 1.7  # spp = 3: matched ω dt = 2 sin(π/3) ≤ 1.95
    assert g["refinements"][...].max() == 0 and "1 fixed step" in r.output
    assert "fixed step" in g["flag_reason"].attrs["legend"]["1"]
    assert meta["metrics"]["flagged"] == int((reason == 1).sum())
    r = cli.invoke(main, base + ["--set", f"perturb.dt={2.05 / wmax}", "-o", str(d / "b.zarr")])
    assert r.exit_code == 2 and "perturb.dt: 0 for the automatic step" in r.output
    assert "steps per period" not in r.output and not (d / "b.zarr").exists()
