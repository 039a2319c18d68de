"""Ensembles through every stage: packings with different rattler counts (so different numbers
of modes) and a failed packing in the middle. The padded modes of the smaller packings must be
absent everywhere (``present`` false, NaN, never run, counted or flagged), and packing j of an
ensemble must equal, bit for bit, the packing made alone with seed + j — and so must its modes,
δ_c, perturbation runs and spectra."""

import numpy as np
import pytest
from click.testing import CliRunner

import jamcli.stages.pack as pack_stage
from jamcli.cli import main
from jamcli.physics.harmonic.delta_c import critical_amplitudes
from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.physics.packing.protocol import PackingFailed
from jamcli.store.io import open_store, trajectory_name

N, SEED, M = 16, 6, 4
#: seeds 6, 8, 9 have 1, 2, 0 rattlers at N = 16, Δφ = 1e-5 (28, 26, 30 modes); seed 7 fails
FAILED = 7
OK_SEEDS = (6, 8, 9)
RATTLERS = {6: 1, 8: 2, 9: 0}
#: the perturbation scene shared by the ensemble and the single packings (record: a spectrum)
PERTURB = (
    "--set",
    "perturb.delta={ratio: [0.5, 2.0]}",
    "--set",
    "perturb.oscillations=10",
    "--set",
    "perturb.record=true",
    "--set",
    "perturb.workers=1",
)


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


def ok(r):
    assert r.exit_code == 0, r.output
    return r.output


def refused(r, *words):
    """Exit 2 with one line naming ``words``, no traceback."""
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:"), r.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def chain(d, seed, packings, fail=None):
    """pack → modes → deltac → perturb (PERTURB) → spectrum in ``d``; ``fail``: a seed whose
    packing fails (``make_packing`` raises PackingFailed, as the protocol does)."""
    real = pack_stage.make_packing

    def make(n, dphi, pot, s, proto):
        if s == fail:
            raise PackingFailed("injected failure (test)")
        return real(n, dphi, pot, s, proto)

    p, m, dc, pt, sp = (d / f"{s}.zarr" for s in ("pack", "modes", "deltac", "perturb", "spec"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JAMCLI_IN_PROCESS", "1")  # the patch must reach the task
        mp.setattr(pack_stage, "make_packing", make)
        ok(
            cli(
                "pack",
                "--set",
                f"pack.N={N}",
                "--set",
                f"pack.seed={seed}",
                "--set",
                f"pack.packings={packings}",
                "--set",
                "pack.workers=1",
                "-q",
                "-o",
                p,
            )
        )
    ok(cli("modes", p, "--set", "modes.workers=1", "-q", "-o", m))
    ok(cli("deltac", m, "--set", "deltac.workers=1", "-q", "-o", dc))
    ok(cli("perturb", m, "--deltac", dc, *PERTURB, "-q", "-o", pt))
    ok(cli("spectrum", pt, "-o", sp))
    return {"pack": p, "modes": m, "deltac": dc, "perturb": pt, "spectrum": sp}


@pytest.fixture(scope="module")
def ens(tmp_path_factory):
    return chain(tmp_path_factory.mktemp("ensemble"), SEED, M, fail=FAILED)


@pytest.fixture(scope="module")
def singles(tmp_path_factory):
    return {s: chain(tmp_path_factory.mktemp(f"seed{s}"), s, 1) for s in OK_SEEDS}


def G(path):
    return open_store(path)[0]


def assert_bits(a, b, name):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, (name, a.dtype, b.dtype, a.shape, b.shape)
    assert a.tobytes() == b.tobytes(), (name, np.nanmax(np.abs(a.astype(float) - b)))


def test_ensemble_has_different_rattler_counts_and_a_failed_packing(ens):
    g = G(ens["modes"])
    assert list(g["ok"][:]) == [True, False, True, True]
    assert list(g["seed"][:]) == [6, 7, 8, 9]
    for j, s in enumerate(g["seed"][:]):
        if s in RATTLERS:
            assert int(g["rattler"][j].sum()) == RATTLERS[s]
            assert g["n_modes"][j] == 2 * (N - RATTLERS[s]) - 2
    assert g["n_modes"][1] == -1 and not G(ens["pack"])["ok"][1]
    assert np.isnan(G(ens["pack"])["positions"][1]).all()


def test_absent_modes_are_marked_and_empty(ens):
    """present = mode ≤ n_modes (false for the failed packing); absent: NaN ω, zero vectors,
    NaN δ_c, event −1; δ_c of a present mode is a positive number or inf."""
    g = G(ens["modes"])
    mode, pres = g["mode"][:], g["present"][:]
    np.testing.assert_array_equal(pres, mode[None, :] <= g["n_modes"][:][:, None])
    assert pres.shape == (M, 30) and not pres[1].any() and pres[3].all()
    assert np.isnan(g["omega"][:][~pres]).all() and np.isfinite(g["omega"][:][pres]).all()
    assert np.all(g["vectors"][:][~pres] == 0)
    assert G(ens["pack"])["ok"][:].sum() == 3
    d = G(ens["deltac"])
    np.testing.assert_array_equal(d["present"][:], pres)
    dc = d["delta_c"][:]
    assert np.isnan(dc[~pres]).all() and np.all(dc[pres] > 0)
    assert np.all(d["event"][:][~pres] == -1) and np.all(d["event"][:][pres] >= 0)
    _, meta = open_store(ens["deltac"])
    assert meta["metrics"]["present"] == int(pres.sum()) == 28 + 26 + 30


def test_modes_match_physics_for_every_packing(ens):
    """Ensemble twin of test_stages.test_modes_store_matches_physics."""
    gp, g = G(ens["pack"]), G(ens["modes"])
    for j in np.flatnonzero(gp["ok"][:]):
        ref = normal_modes(gp["positions"][j], gp["box"][j], gp["diameters"][j], 0)
        k = ref["mode"].size
        assert k == g["n_modes"][j] == g["present"][j].sum()
        np.testing.assert_allclose(g["omega"][j, :k], ref["omega"], rtol=1e-12)
        v = g["vectors"][j, :k]
        assert np.abs(np.einsum("kna,lna->kl", v, v) - np.eye(k)).max() < 1e-12


def test_deltac_matches_physics_for_every_packing(ens):
    """Ensemble twin of test_stages.test_deltac_store_matches_physics: only present modes."""
    g, d = G(ens["modes"]), G(ens["deltac"])
    for j in np.flatnonzero(g["ok"][:]):
        have = g["present"][j]
        ref = critical_amplitudes(
            g["positions"][j],
            g["box"][j],
            g["diameters"][j],
            g["vectors"][j][have],
            omega=g["omega"][j][have],
            rattler=g["rattler"][j],
        )
        np.testing.assert_array_equal(d["delta_c"][j][have], ref["delta_c"])
        np.testing.assert_allclose(
            d["energy_c"][j][have], 0.5 * g["omega"][j][have] ** 2 * ref["delta_c"] ** 2
        )


def test_modes_subset_equals_full_ensemble(ens, tmp_path):
    """Ensemble twin of test_modes_subset_equals_full, with a mode (27) that seed 8 lacks."""
    sub = tmp_path / "sub.zarr"
    out = ok(
        cli(
            "modes",
            ens["pack"],
            "--set",
            "modes.select=[1,3,27]",
            "--set",
            "modes.workers=1",
            "-q",
            "-o",
            sub,
        )
    )
    assert "1 absent" in out  # mode 27 of seed 8 (26 modes)
    gs, gf = G(sub), G(ens["modes"])
    np.testing.assert_array_equal(gs["present"][:], gf["present"][:][:, [0, 2, 26]])
    np.testing.assert_allclose(gs["omega"][:], gf["omega"][:][:, [0, 2, 26]], rtol=1e-10)


# --------------------------------------------------------------------------------------------
# bit identity: packing j of the ensemble is the packing made alone with seed + j
# --------------------------------------------------------------------------------------------

PACK = (
    "positions",
    "diameters",
    "box",
    "phi",
    "phi_J",
    "energy",
    "pressure",
    "max_force",
    "seed",
    "ok",
    "n_contacts",
    "n_backbone",
)
MODES = ("omega", "eigenvalue", "vectors", "present")
MODES_1D = (
    "rattler",
    "n_contacts",
    "n_backbone",
    "n_modes",
    "residual",
    "orthonormality",
    "lambda_min",
    "lambda_max",
    "ok",
)
DELTAC = ("delta_break", "delta_form", "delta_c", "energy_c", "event", "sign", "pair", "present")
PERTURB_KD = (
    "A",
    "nc_mean",
    "changed",
    "t_change",
    "energy_error",
    "dt",
    "steps_per_period",
    "delta_nc",
    "amplitude",
    "escaped",
    "flag",
    "sample_dt",
)
SPECTRUM_KD = ("fraction", "line_contrast", "parseval_defect")
SPECTRUM_K = ("onset", "line_slope", "band_merge", "omega", "delta_c", "onset_over_delta_c")


def test_each_packing_equals_the_one_made_alone(ens, singles):
    ge = {k: G(v) for k, v in ens.items()}
    for s, one in singles.items():
        j = s - SEED
        a = list(ge["perturb"]["packing"][:]).index(j)  # perturb/spectrum hold ok packings
        gs = {k: G(v) for k, v in one.items()}
        K = int(gs["modes"]["n_modes"][0])
        assert gs["modes"]["mode"].shape == (K,) and ge["modes"]["present"][j, :K].all()
        assert not ge["modes"]["present"][j, K:].any()
        for n in PACK:
            assert_bits(ge["pack"][n][j], gs["pack"][n][0], f"pack.{n}")
        for n in MODES:
            assert_bits(ge["modes"][n][j, :K], gs["modes"][n][0], f"modes.{n}")
        for n in MODES_1D:
            assert_bits(ge["modes"][n][j], gs["modes"][n][0], f"modes.{n}")
        for n in DELTAC:
            assert_bits(ge["deltac"][n][j, :K], gs["deltac"][n][0], f"deltac.{n}")
        for n in PERTURB_KD:
            assert_bits(ge["perturb"][n][a, :K], gs["perturb"][n][0], f"perturb.{n}")
        for n in ("nc0", "omega_max"):
            assert_bits(ge["perturb"][n][a], gs["perturb"][n][0], f"perturb.{n}")
        te, ts = ge["perturb"]["trajectories"], gs["perturb"]["trajectories"]
        assert len(list(te.array_keys())) == 2 * int(ge["perturb"]["present"][:].sum())
        for k in range(K):
            for d in range(2):
                km = int(ge["perturb"]["mode"][k])  # runs are named by packing and mode number
                assert km == int(gs["perturb"]["mode"][k])
                assert_bits(
                    te[trajectory_name(j, km, d)][...],
                    ts[trajectory_name(0, km, d)][...],
                    "samples",
                )
        F = int(gs["spectrum"]["grid_size"][0])
        assert ge["spectrum"]["grid_size"][a] == F
        assert_bits(
            ge["spectrum"]["omega_grid"][a, :F],
            gs["spectrum"]["omega_grid"][0],
            "spectrum.omega_grid",
        )
        assert_bits(
            ge["spectrum"]["power"][a, :K, :, :F], gs["spectrum"]["power"][0], "spectrum.power"
        )
        for n in SPECTRUM_KD + SPECTRUM_K:
            assert_bits(ge["spectrum"][n][a, :K], gs["spectrum"][n][0], f"spectrum.{n}")


def test_absent_modes_never_run_nor_flagged(ens):
    """perturb and spectrum: only present modes have runs; everything absent is NaN/false and
    outside every count."""
    g, meta = open_store(ens["perturb"])
    pres = g["present"][:]
    assert list(g["packing"][:]) == [0, 2, 3] and pres.sum() == 84
    for n in ("A", "nc_mean", "energy_error", "dt", "amplitude", "sample_dt"):
        assert np.isnan(g[n][:][~pres]).all(), n
        assert np.isfinite(g[n][:][pres]).all(), n
    for n in ("changed", "escaped", "flag"):
        assert not g[n][:][~pres].any(), n
    np.testing.assert_allclose(
        g["amplitude"][:][pres], 0.5 * g["delta_c"][:][pres][:, None] * [1.0, 4.0]
    )
    assert meta["metrics"]["runs"] == 2 * 84 and meta["metrics"]["absent"] == 6
    assert meta["metrics"]["flagged"] == int(g["flag"][:].sum())
    s, smeta = open_store(ens["spectrum"])
    np.testing.assert_array_equal(s["present"][:], pres)
    assert np.isnan(s["power"][:][~pres]).all() and np.isnan(s["fraction"][:][~pres]).all()
    assert np.isfinite(s["fraction"][:][pres]).all()
    assert smeta["metrics"]["runs"] == 2 * 84 and smeta["metrics"]["parseval_defect"] < 1e-2
    for a in range(3):  # each packing's grid: its own ω_max, NaN beyond its length
        F = s["grid_size"][a]
        assert np.all(np.isnan(s["omega_grid"][a, F:]))
        assert s["omega_grid"][a, F - 1] >= 1.2 * g["omega_max"][a]


def test_perturb_defaults_on_an_ensemble(ens, tmp_path):
    """Bug 1: `perturb --set perturb.oscillations=5` with every other default crashed with
    'no step meets the error targets' (the NaN ω of the padded modes reached the step)."""
    out = tmp_path / "p.zarr"
    line = ok(cli("perturb", ens["modes"], "--set", "perturb.oscillations=5", "-q", "-o", out))
    assert "84 runs (3 packings × 30 modes × 1 δ, 6 absent" in line
    g = G(out)
    pres = g["present"][:]
    assert np.isfinite(g["A"][:][pres]).all() and np.isnan(g["A"][:][~pres]).all()
    np.testing.assert_allclose(g["A"][:][pres], 1.0, atol=1e-3)  # δ = 1e-9: harmonic
    assert not g["flag"][:][~pres].any()


def test_perturb_tiny_delta_is_harmonic_for_every_packing(ens, tmp_path):
    """Ensemble twin of test_perturb_tiny_delta_is_harmonic: A = 1 for every present mode
    (mode 28 is absent in seed 8)."""
    out = tmp_path / "p.zarr"
    ok(
        cli(
            "perturb",
            ens["modes"],
            "--set",
            "perturb.delta=[1e-12, 1e-9]",
            "--set",
            "perturb.modes=[1,6,20,28]",
            "--set",
            "perturb.oscillations=20",
            "--set",
            "perturb.workers=1",
            "-q",
            "-o",
            out,
        )
    )
    g, meta = open_store(out)
    pres = g["present"][:]
    assert pres.tolist() == [[True] * 4, [True] * 3 + [False], [True] * 4]
    np.testing.assert_allclose(g["A"][:][pres], 1.0, atol=1e-3)
    assert not g["changed"][:].any() and np.all(g["delta_nc"][:][pres] == 0)
    assert meta["metrics"]["energy_error"] < 1e-3


def test_result_does_not_depend_on_workers(ens, tmp_path):
    """modes and perturb with two worker processes give the workers=1 stores bit for bit."""
    m2, p2 = tmp_path / "m2.zarr", tmp_path / "p2.zarr"
    ok(cli("modes", ens["pack"], "--set", "modes.workers=2", "-q", "-o", m2))
    for n in MODES + MODES_1D:
        assert_bits(G(m2)[n][...], G(ens["modes"])[n][...], n)
    ok(
        cli(
            "perturb",
            ens["modes"],
            "--deltac",
            ens["deltac"],
            *PERTURB,
            "--set",
            "perturb.workers=2",
            "-q",
            "-o",
            p2,
        )
    )
    for n in PERTURB_KD:
        assert_bits(G(p2)[n][...], G(ens["perturb"])[n][...], n)


# --------------------------------------------------------------------------------------------
# selections and amplitudes that cannot be run: one line, exit 2, nothing left behind
# --------------------------------------------------------------------------------------------


def test_selection_beyond_every_packing_is_refused(ens, singles, tmp_path):
    """Bug 6: `modes.select=1-1000` computed 1000 modes (NaN ω, zero vectors)."""
    out = tmp_path / "x.zarr"
    refused(
        cli("modes", singles[9]["pack"], "--set", "modes.select=1-1000", "-o", out),
        "mode 1000",
        "has 30 modes",
        "1-30",
    )
    refused(
        cli("modes", ens["pack"], "--set", "modes.select=1-31", "-o", out),
        "mode 31",
        "the 3 packings",
        "26 to 30 modes",
        "absent",
    )
    assert not out.exists() and not list(tmp_path.iterdir())


def test_selection_within_range_for_every_packing(ens, tmp_path):
    out = tmp_path / "m.zarr"
    line = ok(
        cli(
            "modes",
            ens["pack"],
            "--set",
            "modes.select=1-26",
            "--set",
            "modes.workers=1",
            "-q",
            "-o",
            out,
        )
    )
    assert "absent" not in line
    g = G(out)
    assert g["present"][:][[0, 2, 3]].all() and not g["present"][1].any()
    assert_bits(g["omega"][...], G(ens["modes"])["omega"][:, :26], "omega")


def test_perturb_mode_no_chosen_packing_has(ens, tmp_path):
    refused(
        cli(
            "perturb",
            ens["modes"],
            "--set",
            "perturb.modes=[27, 28]",
            "--set",
            "perturb.packings=[2]",
            "-o",
            tmp_path / "x.zarr",
        ),
        "[27, 28]",
        "none of the chosen packings",
        "have 26 modes",
    )
    refused(
        cli("perturb", ens["modes"], "--set", "perturb.modes=[99]", "-o", tmp_path / "x.zarr"),
        "not in",
    )
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "delta, words",
    [
        ("[5]", ("δ = 5 σ", "quarter of its box", "use δ <")),
        ("[2.0, 1e-9]", ("δ = 2 σ", "quarter of its box")),
        ("{ratio: [1e6]}", ("quarter of its box",)),
        ("{offset: [-1.0]}", ("not positive", "packing 0, mode 1")),
    ],
)
def test_amplitudes_that_cannot_run_are_refused_before_any_task(ens, tmp_path, delta, words):
    """Bug 7: `perturb.delta=[5]` ended in a ValueError traceback and left `.partial`."""
    out = tmp_path / "x.zarr"
    refused(
        cli(
            "perturb",
            ens["modes"],
            "--deltac",
            ens["deltac"],
            "--set",
            f"perturb.delta={delta}",
            "-o",
            out,
        ),
        *words,
    )
    assert not list(tmp_path.iterdir())  # no store, no .partial, no tmp


def test_large_step_refused_on_an_ensemble(ens, tmp_path):
    refused(
        cli("perturb", ens["modes"], "--set", "perturb.dt=3.0", "-o", tmp_path / "x"),
        "stability limit",
    )


# --------------------------------------------------------------------------------------------
# downstream readers: scaling and plot
# --------------------------------------------------------------------------------------------


def test_scaling_counts_only_real_modes(ens, tmp_path):
    """The ensemble's group (N = 16) beside a second group (N = 12, same Δφ): its ⟨δ_c⟩
    is the mean over present modes of ok packings only."""
    other = {}
    for stage, args in (
        ("pack", ("--set", "pack.N=12", "--set", "pack.packings=2", "--set", "pack.workers=1")),
        ("modes", ("--set", "modes.workers=1")),
        ("deltac", ("--set", "deltac.workers=1")),
    ):
        other[stage] = tmp_path / f"{stage}.zarr"
        up = {"modes": other.get("pack"), "deltac": other.get("modes")}.get(stage)
        ok(cli(stage, *([up] if up else []), *args, "-q", "-o", other[stage]))
    out = tmp_path / "s.zarr"
    ok(cli("scaling", ens["deltac"], other["deltac"], "-o", out))
    d = G(ens["deltac"])
    dc = d["delta_c"][:][d["present"][:]]
    dc = dc[np.isfinite(dc)]
    g = G(out)
    row = int(np.flatnonzero(g["N"][:] == N)[0])
    assert g["packings"][row] == 3
    np.testing.assert_allclose(g["mean_delta_c"][row], dc.mean(), rtol=1e-12)


def test_plots_of_an_ensemble(ens, tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "f.png"
    for store, extra in (
        ("modes", ("--packing", 3, "--mode", 30)),
        ("perturb", ("--packing", 1)),
        ("deltac", ()),
        ("spectrum", ("--packing", 1, "--mode", 26)),
    ):
        ok(cli("plot", ens[store], "-o", png, *extra))
        assert png.read_bytes()[:4] == b"\x89PNG"
    refused(
        cli("plot", ens["modes"], "--packing", 2, "--mode", 30, "-o", png),
        "mode 30 is absent in packing 2",
    )
    refused(
        cli("plot", ens["spectrum"], "--packing", 1, "--mode", 27, "-o", png),
        "mode 27 is absent in packing 1",
    )


def test_interrupted_ensemble_perturb_resumes_identically(ens, tmp_path):
    """A run stopped after two tasks resumes with only the missing ones (task names follow the
    present modes of each packing) and gives the uninterrupted store bit for bit."""
    from jamcli.store import io as store

    save, calls = store.Checkpoint.save, []

    def stop_after_two(self, name, res):  # the driver saves the tasks its workers finished
        if len(calls) == 2:
            raise RuntimeError("interrupted (test)")
        calls.append(1)
        save(self, name, res)

    out = tmp_path / "p.zarr"
    args = ("perturb", ens["modes"], "--deltac", ens["deltac"], *PERTURB, "-q", "-o", out)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(store.Checkpoint, "save", stop_after_two)
        assert cli(*args).exit_code != 0
    partial = tmp_path / "p.zarr.partial"
    assert not out.exists() and len(list(partial.glob("*.npz"))) == 2
    ok(cli(*args))
    assert not partial.exists()
    for n in PERTURB_KD:
        assert_bits(G(out)[n][...], G(ens["perturb"])[n][...], n)


def test_bisection_on_an_ensemble(ens, tmp_path):
    """Ensemble twin of test_perturb_ratio_grid_and_bisection: δ_c^a = δ_c for every present
    mode of every packing; absent modes have no δ_c^a."""
    out = tmp_path / "bis.zarr"
    ok(
        cli(
            "perturb",
            ens["modes"],
            "--deltac",
            ens["deltac"],
            "--set",
            "perturb.delta={ratio: [1.001]}",
            "--set",
            "perturb.bisect=true",
            "--set",
            "perturb.workers=1",
            "-q",
            "-o",
            out,
        )
    )
    g, meta = open_store(out)
    pres = g["present"][:]
    assert g["changed"][:][pres].all() and np.nanmax(g["t_change"][:]) <= 2
    assert np.isnan(g["delta_ca"][:][~pres]).all()
    assert np.abs(g["delta_ca_error"][:][pres]).max() < 1e-3
    assert meta["metrics"]["delta_ca_error_max"] < 1e-3


def test_packing_without_any_chosen_mode(ens, tmp_path):
    """perturb.modes that one chosen packing lacks entirely: that packing has no runs (nc0 −1,
    present false), the other is run, and its spectrum is made."""
    pt, sp = tmp_path / "p.zarr", tmp_path / "s.zarr"
    ok(
        cli(
            "perturb",
            ens["modes"],
            "--deltac",
            ens["deltac"],
            *PERTURB,
            "--set",
            "perturb.modes=[27, 28]",
            "--set",
            "perturb.packings=[0, 2]",
            "-q",
            "-o",
            pt,
        )
    )
    g, meta = open_store(pt)
    assert g["present"][:].tolist() == [[True, True], [False, False]]
    assert g["nc0"][1] == -1 and g["nc0"][0] > 0 and meta["metrics"]["runs"] == 4
    assert np.isnan(g["A"][1]).all() and np.isfinite(g["A"][0]).all()
    ok(cli("spectrum", pt, "-o", sp))
    s = G(sp)
    assert s["grid_size"][1] == 0 and np.isnan(s["power"][1]).all()
    assert np.isfinite(s["fraction"][0]).all()


def test_merge_of_modes_shards_with_different_mode_counts(singles, tmp_path):
    """Shards of 28 and 26 modes merge into one store whose shorter packing has its extra
    modes absent: `present` false, NaN ω, zero vectors; the present rows are the shards'."""
    out = tmp_path / "m.zarr"
    ok(cli("merge", singles[6]["modes"], singles[8]["modes"], "-o", out))
    g, a, b = G(out), G(singles[6]["modes"]), G(singles[8]["modes"])
    ka, kb = a["mode"].shape[0], b["mode"].shape[0]
    assert (ka, kb) == (28, 26) and g["mode"][:].tolist() == list(range(1, 29))
    assert g["present"][:].tolist() == [[True] * 28, [True] * 26 + [False] * 2]
    assert np.isnan(g["omega"][1, kb:]).all() and not g["vectors"][1, kb:].any()
    for name in ("omega", "vectors", "eigenvalue"):
        assert_bits(g[name][0], a[name][0], name)
        assert_bits(g[name][1, :kb], b[name][0], name)


@pytest.mark.slow
def test_run_quickstart_scene_as_an_ensemble(tmp_path):
    """`jamcli run` of the quick-start scene with three packings (seeds 0–2: 22, 20, 22 modes)
    and a mode (21) that seed 1 lacks: every stage, then the figure."""
    from pathlib import Path

    scene = Path(__file__).resolve().parents[1] / "configs" / "quickstart.yaml"
    out = tmp_path / "run"
    ok(
        cli(
            "run",
            scene,
            "-d",
            out,
            "-q",
            "--set",
            "pack.packings=3",
            "--set",
            "pack.seed=0",
            "--set",
            "perturb.modes=[6, 21]",
            "--set",
            "perturb.delta={from: 1.0e-8, to: 1.0e-2, num: 7}",
            "--set",
            "perturb.oscillations=40",
        )
    )
    g = G(out / "spectrum.zarr")
    assert g["present"][:].tolist() == [[True, True], [True, False], [True, True]]
    assert np.isfinite(g["fraction"][:][g["present"][:]]).all()
    assert np.isnan(g["fraction"][1, 1]).all()
    assert (out / "spectrum.png").read_bytes()[:4] == b"\x89PNG"
