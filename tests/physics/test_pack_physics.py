"""Physics of the `pack` stage (issue 2), checked against the brute-force reference.

Every quantity asserted here is recomputed from the stored positions by tests/reference.py
(plain numpy, all pairs over all periodic images, extended precision), never taken from the
kernels under test.
"""

import os
import subprocess
import sys

import numpy as np
import pytest
import reference as ref

SPRING, HERTZ, RLJ = ref.SPRING, ref.HERTZ, ref.RLJ
DPHIS = [1e-8, 1e-6, 1e-4, 1e-2, 1e-1]
FTOL = 1e-13  # ε/σ


def dphi_tol(dphi):
    """Allowed |Δφ/target − 1|: 1%, 5% at 1e-8 (issue 2)."""
    return 0.05 if dphi < 5e-8 else 0.01


def grid():
    cases = []
    for n in (12, 58, 240):
        for d in DPHIS:
            marks = [pytest.mark.slow] if n >= 240 else []
            cases.append(pytest.param(n, d, marks=marks, id=f"N{n}-{d:g}"))
    # the largest system at both ends of the Δφ range and at the benchmark's 1e-7
    for d in (1e-8, 1e-7, 1e-1):
        cases.append(pytest.param(1920, d, marks=pytest.mark.slow, id=f"N1920-{d:g}"))
    return cases


_REF = {}


def checked(packings, n, dphi, pot=SPRING, seed=0):
    """(packing, reference state, (backbone mask, N′, N_c)) for one packing, cached."""
    pk = packings.get(n, dphi, pot, seed)
    key = (n, dphi, pot, seed)
    if key not in _REF:
        st = ref.evaluate(pk["positions"], pk["diameters"], pk["box"], pot)
        _REF[key] = (st, ref.remove_rattlers(n, st["contacts"]))
    return (pk, *_REF[key])


# --- spring grid --------------------------------------------------------------------------


@pytest.mark.parametrize("n, dphi", grid())
def test_packing_is_valid(packings, n, dphi):
    """Flagged as good, positions in [0, L), bidisperse N/3 large, stored φ = reference φ."""
    pk = packings.get(n, dphi)
    assert "reason" not in pk, pk["reason"]
    pos, diam, L = pk["positions"], pk["diameters"], pk["box"]
    assert pos.shape == (n, 2) and np.all(pos >= 0) and np.all(pos < L)
    assert np.sum(diam == 1.4) == round(n / 3) and np.sum(diam == 1.0) == n - round(n / 3)
    assert pk["phi"] == pytest.approx(ref.packing_fraction(diam, L), rel=1e-14)


@pytest.mark.parametrize("n, dphi", grid())
def test_force_balance(packings, n, dphi):
    """Largest net force, recomputed by brute force, ≤ 1e-13 ε/σ."""
    pk, st, _ = checked(packings, n, dphi)
    print(
        f"N={n} Δφ={dphi:g}: reference max|F| = {st['max_force']:.2e}, stored {pk['max_force']:.2e}"
    )
    assert st["max_force"] <= FTOL


@pytest.mark.parametrize("n, dphi", grid())
def test_energy_and_pressure_match_reference(packings, n, dphi):
    pk, st, _ = checked(packings, n, dphi)
    assert pk["energy"] == pytest.approx(st["energy"], rel=1e-9)
    assert pk["pressure"] == pytest.approx(st["pressure"], rel=1e-9)


@pytest.mark.parametrize("n, dphi", grid())
def test_isostatic_after_rattler_removal(packings, n, dphi):
    """Reference contacts, iterative rattler removal (< 3 contacts): N_c ≥ 2N′ − 1."""
    pk, st, (_, nb, nc) = checked(packings, n, dphi)
    print(
        f"N={n} Δφ={dphi:g}: N′={nb} N_c={nc} (2N′−1={2 * nb - 1}); "
        f"stored N′={pk['n_backbone']} N_c={pk['n_contacts']}"
    )
    assert nb > 0
    assert nc >= 2 * nb - 1


@pytest.mark.parametrize("n, dphi", grid())
def test_stored_contact_counts_match_reference(packings, n, dphi):
    pk, _, (_, nb, nc) = checked(packings, n, dphi)
    assert (pk["n_backbone"], pk["n_contacts"]) == (nb, nc)


@pytest.mark.parametrize("n, dphi", grid())
def test_dphi_on_target(packings, n, dphi):
    """Achieved Δφ = φ − φ_J within 1% of the target (5% at 1e-8)."""
    pk = packings.get(n, dphi)
    err = abs((pk["phi"] - pk["phi_J"]) / dphi - 1)
    print(f"N={n} Δφ={dphi:g}: |Δφ/target − 1| = {err:.2e}")
    assert err <= dphi_tol(dphi)


@pytest.mark.parametrize("n, dphi", [c for c in grid() if c.values[1] <= 1e-4])
def test_phi_J_independent_estimate(packings, n, dphi):
    """Reference V and p give Δφ_est = 2Vφ/(pL²) (exact for quadratic V(φ) on a fixed
    network): it must match the target, which checks the stored φ_J independently."""
    pk, st, _ = checked(packings, n, dphi)
    est = 2 * st["energy"] * pk["phi"] / (st["pressure"] * pk["box"] ** 2)
    err = abs(est / dphi - 1)
    print(
        f"N={n} Δφ={dphi:g}: Δφ_est/target − 1 = {est / dphi - 1:+.2e}; "
        f"(φ−φ_J)/target − 1 = {(pk['phi'] - pk['phi_J']) / dphi - 1:+.2e}"
    )
    assert err <= dphi_tol(dphi)


# --- scaling: V/N ∝ Δφ², p ∝ Δφ ------------------------------------------------------------

SCALING_DPHIS = [1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2]
SCALING_SEEDS = range(5)


def fit(packings, dphis, n=240):
    """Log-log slopes of reference V/N and p against the achieved Δφ over all packings."""
    x, v, p = [], [], []
    for d in dphis:
        for s in SCALING_SEEDS:
            pk, st, _ = checked(packings, n, d, SPRING, s)
            x.append(pk["phi"] - pk["phi_J"])
            v.append(st["energy"] / n)
            p.append(st["pressure"])
    x, v, p = map(np.array, (x, v, p))
    k = len(SCALING_SEEDS)
    for m, d in enumerate(dphis):
        sl = slice(m * k, (m + 1) * k)
        print(
            f"  Δφ={d:g}: V/(NΔφ²) = {np.array2string(v[sl] / x[sl] ** 2, precision=4)}, "
            f"p/Δφ = {np.array2string(p[sl] / x[sl], precision=4)}"
        )
    lx = np.log(x)
    return np.polyfit(lx, np.log(v), 1)[0], np.polyfit(lx, np.log(p), 1)[0]


@pytest.mark.slow
def test_energy_and_pressure_scaling(packings):
    """N = 240, 5 packings per decade 1e-7 … 1e-2: slopes 2.00 ± 0.05 (V/N), 1.00 ± 0.05 (p)."""
    sv, sp = fit(packings, SCALING_DPHIS)
    print(f"\nΔφ 1e-7…1e-2: slope V/N = {sv:.4f}, slope p = {sp:.4f}")
    try:
        sv1, sp1 = fit(packings, SCALING_DPHIS + [1e-1])
        print(f"Δφ 1e-7…1e-1: slope V/N = {sv1:.4f}, slope p = {sp1:.4f} (not asserted)")
    except Exception as exc:  # informational only
        print(f"Δφ = 1e-1 not available: {exc}")
    assert sv == pytest.approx(2.0, abs=0.05)
    assert sp == pytest.approx(1.0, abs=0.05)


# --- other potentials --------------------------------------------------------------------


@pytest.mark.parametrize("pot", [HERTZ, RLJ], ids=["hertz", "rlj"])
@pytest.mark.parametrize("n", [12, 58])
@pytest.mark.parametrize("dphi", [1e-6, 1e-2])
def test_other_potentials_force_balance(packings, pot, n, dphi):
    pk, st, (_, nb, nc) = checked(packings, n, dphi, pot)
    print(
        f"pot={pot} N={n} Δφ={dphi:g}: reference max|F| = {st['max_force']:.2e}, "
        f"Δφ/target − 1 = {(pk['phi'] - pk['phi_J']) / dphi - 1:+.1e}, N_c−(2N′−1) = "
        f"{nc - 2 * nb + 1}"
    )
    assert "reason" not in pk, pk["reason"]
    assert st["max_force"] <= FTOL


# --- determinism -------------------------------------------------------------------------


def test_same_seed_same_packing_in_process():
    from jamcli.physics.packing.protocol import make_packing

    a = make_packing(58, 1e-4, SPRING, 3)
    b = make_packing(58, 1e-4, SPRING, 3)
    np.testing.assert_allclose(a["positions"], b["positions"], rtol=0, atol=1e-12)
    assert a["box"] == pytest.approx(b["box"], rel=1e-12)
    assert a["phi_J"] == pytest.approx(b["phi_J"], rel=1e-12)
    c = make_packing(58, 1e-4, SPRING, 4)
    assert np.abs(c["positions"] - a["positions"]).max() > 1e-3  # the seed matters


def test_same_seed_same_packing_across_processes(tmp_path, packings):
    """The CLI run twice in separate processes writes the same packings, equal to make_packing."""
    import zarr

    jam = os.path.join(os.path.dirname(sys.executable), "jamcli")
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}.zarr"
        subprocess.run(
            [
                jam,
                "pack",
                "-q",
                "--set",
                "pack.N=12",
                "--set",
                "pack.dphi=1e-4",
                "--set",
                "pack.packings=2",
                "--set",
                "pack.seed=5",
                "-o",
                str(out),
            ],
            check=True,
            capture_output=True,
        )
        outs.append(zarr.open_group(str(out), mode="r", zarr_format=3))
    a, b = outs
    assert a["ok"][:].all() and b["ok"][:].all()
    for name in ("positions", "box", "phi", "phi_J", "energy", "pressure"):
        np.testing.assert_allclose(a[name][:], b[name][:], rtol=1e-12, atol=1e-12, err_msg=name)
    for m, seed in enumerate((5, 6)):
        pk = packings.get(12, 1e-4, SPRING, seed)
        np.testing.assert_allclose(a["positions"][m], pk["positions"], rtol=0, atol=1e-12)
