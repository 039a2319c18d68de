"""`perturb` with ``initial: thermal`` and the `effective` stage, end to end.

Truth: for exactly harmonic dynamics (two-sided springs) the effective frequencies are the
integrator's own ``discrete_frequency`` of the harmonic ones (Verlet ω√(1 − (ω dt)²/4)) to the
1/n averaging error of the run, and the effective modes are the harmonic modes (best overlap
→ 1); one-sided springs far below E* change no contact and give the same modes. The ensemble
(different rattler counts, a failed packing) must give, for packing j, the bits of the packing
made alone with seed + j; the store holds the sums and nothing else (no trajectories).
"""

import numpy as np
import pytest
from test_ensembles import cli, ok, refused

import jamcli.stages.pack as pack_stage
from jamcli import config
from jamcli.errors import ConfigError
from jamcli.physics.analysis.effective_modes import Moments, effective_modes
from jamcli.physics.dynamics.thermal import discrete_frequency
from jamcli.physics.packing.protocol import PackingFailed
from jamcli.store.io import open_store

N, SEED, M, FAILED = 16, 6, 4, 7  # as tests/test_ensembles.py: seeds 6, 8, 9 have 1, 2, 0
RATTLERS = {6: 1, 8: 2, 9: 0}  # rattlers; seed 7 fails
RATIO = (1e-4, 1e2)
THERMAL = (
    "--set",
    "perturb.initial=thermal",
    "--set",
    f"perturb.energy={{ratio: {list(RATIO)}}}",
    "--set",
    "perturb.repeats=2",
    "--set",
    "perturb.oscillations=100",
    "--set",
    "perturb.workers=1",
)


def chain(d, seed, packings, contact, fail=None):
    """pack → modes → deltac → perturb (thermal) → effective in ``d``."""
    real = pack_stage.make_packing

    def make(n, dphi, pot, s, proto):
        if s == fail:
            raise PackingFailed("injected failure (test)")
        return real(n, dphi, pot, s, proto)

    s = {k: d / f"{k}.zarr" for k in ("pack", "modes", "deltac", "perturb", "effective")}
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
                s["pack"],
            )
        )
    ok(cli("modes", s["pack"], "--set", "modes.workers=1", "-q", "-o", s["modes"]))
    ok(cli("deltac", s["modes"], "--set", "deltac.workers=1", "-q", "-o", s["deltac"]))
    s["perturb_line"] = ok(
        cli(
            "perturb",
            s["modes"],
            "--deltac",
            s["deltac"],
            *THERMAL,
            "--set",
            f"perturb.contact={contact}",
            "-q",
            "-o",
            s["perturb"],
        )
    )
    s["line"] = ok(
        cli("effective", s["perturb"], "--set", "effective.workers=1", "-q", "-o", s["effective"])
    )
    return s


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    return chain(tmp_path_factory.mktemp("two"), SEED, M, "two-sided", fail=FAILED)


@pytest.fixture(scope="module")
def one(tmp_path_factory):
    return chain(tmp_path_factory.mktemp("one"), SEED, M, "one-sided", fail=FAILED)


def G(path):
    return open_store(path)[0]


# ------------------------------------------------------------------------------- config


def test_config_thermal_keys_and_refusals():
    cfg = config.validate(
        {"perturb": {"initial": "thermal", "energy": {"ratio": [0.1, 10]}, "repeats": 3}}
    )
    assert cfg.perturb.energy.kind == "ratio" and list(cfg.perturb.energy.values) == [0.1, 10]
    cfg = config.validate(
        {"perturb": {"initial": "thermal", "energy": {"from": 1e-6, "to": 1e-2, "num": 5}}}
    )
    np.testing.assert_allclose(cfg.perturb.energy.values, np.geomspace(1e-6, 1e-2, 5))
    assert config.validate({}).perturb.initial == "mode"
    bad = [
        (
            {"initial": "thermal", "delta": [1e-3]},
            "perturb.delta: [0.001] is not read by a thermal start",
        ),
        ({"initial": "thermal", "bisect": True}, "perturb.bisect"),
        ({"initial": "thermal", "record": True}, "perturb.record"),
        ({"initial": "thermal", "modes": [1, 2]}, "perturb.modes"),
        ({"energy": [1e-6]}, "perturb.energy: [1e-06] is not read by a mode start"),
        ({"repeats": 2}, "perturb.repeats"),
        ({"initial": "thermal", "energy": {"offset": [1.0]}}, "unknown keys"),
        ({"initial": "thermal", "energy": [-1.0]}, "positive energies per particle [ε]"),
        ({"initial": "thermal", "energy": {"ratio": [0]}}, "E/E*"),
        ({"initial": "thermal", "repeats": 0}, "perturb.repeats: 0 is out of range"),
        ({"initial": "hot"}, "perturb.initial: 'hot' is not allowed"),
    ]
    for body, words in bad:
        with pytest.raises(ConfigError) as e:
            config.validate({"perturb": body})
        assert len(e.value.problems) == 1 and words in e.value.problems[0], (body, e.value)


# ------------------------------------------------------------------------------- physics


def _discrete_error(ge, gp):
    """|ω_eff / discrete_frequency(ω_k, dt) − 1| (P, R, K) and present mask."""
    om, dt = ge["omega"][...], gp["dt"][...]
    pred = discrete_frequency(om[:, None, :], dt[:, :, None])
    return np.abs(ge["omega_eff"][...] / pred - 1.0), np.broadcast_to(
        ge["present"][...][:, None, :], pred.shape
    )


def test_two_sided_effective_modes_are_the_integrators_harmonic_modes(two):
    ge, gp = G(two["effective"]), G(two["perturb"])
    err, have = _discrete_error(ge, gp)
    assert not ge["flag"][...].any() and not gp["flag"][...].any()
    # harmonic dynamics at every energy (two-sided springs: exactly linear forces)
    assert np.isfinite(err[have]).all() and np.isnan(ge["omega_eff"][...][~have]).all()
    # measured (N = 16, n = 100): median 8.7e-5, 90 % 2.9e-4, max 7.9e-4; the raw
    # |ω_eff/ω_k − 1| has median 2.1e-4 (the Verlet shift (ω dt)²/8 on top)
    assert np.median(err[have]) < 3e-4 and np.quantile(err[have], 0.9) < 1e-3, (
        np.median(err[have]),
        np.quantile(err[have], [0.9, 1.0]),
    )
    ov = ge["overlap"][...][have]
    assert np.median(ov) > 0.999 and np.quantile(ov, 0.1) > 0.98, np.quantile(ov, [0, 0.1])
    # the error is the run's averaging error, not the energy: both levels alike
    lv = ge["run_level"][...]
    e0, e1 = (np.median(err[:, lv == i][have[:, lv == i]]) for i in (0, 1))
    assert 0.3 < e0 / e1 < 3.0, (e0, e1)
    _, meta = open_store(two["effective"])
    m = meta["metrics"]
    assert m["eigen_residual"] < 1e-12 and m["energy_error"] < 1e-3
    assert "eigen-residual ≤" in two["line"] and "energy error ≤" in two["line"]


def test_stage_equals_the_physics_of_its_stored_sums(two):
    """ω_eff of one run recomputed from its stored sums with numpy's own covariances."""
    ge, gp = G(two["effective"]), G(two["perturb"])
    a, r = 1, 2
    d = 2 * int(gp["n_backbone"][a])
    su, suu, svv = (gp[n][a, r][..., :d] for n in ("sum_u", "sum_uu", "sum_vv"))
    suu, svv = suu[:d], svv[:d]
    assert np.all(np.triu(suu, 1) == 0)  # lower triangles are stored
    n = gp["samples"][a, r]
    full = lambda x: np.tril(x) + np.tril(x, -1).T  # noqa: E731
    ubar = su / n
    C = full(suu) / n - np.outer(ubar, ubar)
    w, _ = effective_modes(C, full(svv) / n)
    have = ge["present"][a]
    np.testing.assert_allclose(ge["omega_eff"][a, r][have], w, rtol=1e-12)
    np.testing.assert_allclose(
        ge["mean_shift"][a, r], np.sqrt((ubar.reshape(-1, 2) ** 2).sum(1)).max(), rtol=1e-12
    )
    mom = Moments.from_sums(n, su, suu, svv)
    np.testing.assert_allclose(mom.covariances()[1], C, rtol=0, atol=1e-30)
    # harmonic motion about R⁰: the average packing does not move (ū → 0 like 1/n), far
    # below the rms displacement of a disk
    rms = np.sqrt(np.trace(C) / (d // 2))
    assert ge["mean_shift"][a, r] < 0.05 * rms, (ge["mean_shift"][a, r], rms)


def test_energies_from_e_star_and_seeds_per_run(two):
    gp, gd, gm = G(two["perturb"]), G(two["deltac"]), G(two["modes"])
    packs = gp["packing"][...]
    e = gm["omega"][...][packs] ** 2 * gd["delta_c"][...][packs] ** 2
    e_star = np.nanmean(np.where(np.isfinite(e), e, np.nan), axis=1)
    np.testing.assert_allclose(gp["E_star"][...], e_star, rtol=1e-14)
    nb = gp["n_backbone"][...]
    want = np.repeat(np.array(RATIO)[None, :] * (e_star / nb)[:, None], 2, axis=1)
    np.testing.assert_allclose(gp["energy"][...], want, rtol=1e-15)
    # the simulated start energy is the harmonic one far below E*
    lo = gp["run_level"][...] == 0
    np.testing.assert_allclose(gp["energy_start"][...][:, lo], want[:, lo], rtol=1e-3)
    np.testing.assert_allclose(
        G(two["effective"])["energy_ratio"][...],
        np.array(RATIO)[gp["run_level"][...]][None, :].repeat(3, 0),
        rtol=1e-12,
    )
    # repeats differ (own phases), and every run has its own seed
    assert not np.array_equal(gp["sum_uu"][0, 0], gp["sum_uu"][0, 1])


def test_one_sided_far_below_e_star_is_two_sided_and_far_above_departs(one, two):
    g1, g2 = G(one["effective"]), G(two["effective"])
    lv = g1["run_level"][...]
    have = g1["present"][...]
    assert not G(one["perturb"])["changed"][...][:, lv == 0].any()
    np.testing.assert_allclose(
        g1["omega_eff"][...][:, lv == 0], g2["omega_eff"][...][:, lv == 0], rtol=1e-9
    )
    ov1 = np.where(have[:, None, :], g1["overlap"][...], np.nan)
    assert np.nanmedian(ov1[:, lv == 0]) > 0.999
    # 100 E*: contacts break; the one-sided overlaps drop far beyond the repeats' spread
    hi = ov1[:, lv == 1]
    ok1 = ~G(one["effective"])["flag"][...][:, lv == 1]
    per_run = np.nanmedian(hi, axis=2)[ok1]
    assert per_run.size >= 3 and per_run.max() < 0.9, per_run
    assert G(one["perturb"])["changed"][...][:, lv == 1].all()


def test_ensemble_has_the_packings_alone_bit_for_bit(two, tmp_path_factory):
    gp = G(two["perturb"])
    assert list(gp["seed"][...]) == [6, 8, 9] and list(gp["packing"][...]) == [0, 2, 3]
    assert list(gp["n_backbone"][...]) == [N - RATTLERS[s] for s in (6, 8, 9)]
    ge = G(two["effective"])
    for s in (8, 9):
        single = chain(tmp_path_factory.mktemp(f"seed{s}"), s, 1, "two-sided")
        a = list(gp["seed"][...]).index(s)
        ps, es = G(single["perturb"]), G(single["effective"])
        d = 2 * int(ps["n_backbone"][0])
        K = d - 2
        for n in ("samples", "energy_start", "energy_error", "dt", "steps", "energy"):
            assert ps[n][0].tobytes() == gp[n][a].tobytes(), n
        assert ps["sum_uu"][0].tobytes() == gp["sum_uu"][a][:, :d, :d].tobytes()
        assert np.all(gp["sum_uu"][a][:, d:, :] == 0)  # zero padding beyond 2N′
        for n in ("omega_eff", "overlap", "participation", "frequency_error"):
            assert es[n][0].tobytes() == ge[n][a][:, :K].tobytes(), n
        assert es["mean_shift"][0].tobytes() == ge["mean_shift"][a].tobytes()


def test_store_holds_the_sums_and_nothing_else(two):
    g, meta = open_store(two["perturb"])
    assert list(g.group_keys()) == []  # no trajectories
    assert set(g.array_keys()) == {
        "sum_u",
        "sum_uu",
        "sum_vv",
        "samples",
        "energy",
        "energy_start",
        "energy_error",
        "dt",
        "steps",
        "sample_stride",
        "refinements",
        "changed",
        "escaped",
        "wall",
        "flag",
        "flag_reason",
        "packing",
        "seed",
        "run",
        "run_level",
        "run_repeat",
        "level",
        "mode",
        "present",
        "omega",
        "vectors",
        "rattler",
        "n_backbone",
        "omega_max",
        "E_star",
    }
    P, R = g["energy"].shape
    D = 2 * int(g["n_backbone"][...].max())
    assert g["sum_uu"].shape == (P, R, D, D) and g["sum_uu"].chunks == (1, 1, D, D)
    assert meta["metrics"]["runs"] == 3 * 2 * 2 and "12 thermal runs" in two["perturb_line"]


# ------------------------------------------------------------------------------- resume


def test_thermal_perturb_interrupted_and_resumed_is_identical(two, tmp_path, monkeypatch):
    from jamcli.store import io as store

    args = (
        "perturb",
        two["modes"],
        "--deltac",
        two["deltac"],
        *THERMAL,
        "--set",
        "perturb.contact=two-sided",
        "-q",
        "-o",
    )
    out = tmp_path / "p.zarr"
    save, calls = store.Checkpoint.save, []

    def dies(self, name, res):  # the driver saves the tasks its workers finished
        if len(calls) == 4:
            raise KeyboardInterrupt
        calls.append(1)
        save(self, name, res)

    monkeypatch.setattr(store.Checkpoint, "save", dies)
    assert cli(*args, out).exit_code == 130 and not out.exists()
    assert len(list((tmp_path / "p.zarr.partial").glob("*.npz"))) == 4
    monkeypatch.setattr(store.Checkpoint, "save", save)
    ok(cli(*args, out))
    rt = open_store(out)[1]["runtime"]
    assert rt["resumed"] == 4 and len(rt["task_log"]) == rt["tasks"] - 4
    ga, gb = G(two["perturb"]), G(out)
    for n in ("sum_u", "sum_uu", "sum_vv", "samples", "energy_error", "dt"):
        assert ga[n][...].tobytes() == gb[n][...].tobytes(), n


# ------------------------------------------------------------------------------- refusals


def test_a_store_whose_every_run_escaped_is_flagged_not_a_crash(two, tmp_path):
    """ε_p = 10 ε per particle melts the one-sided packing: every run escapes; perturb and
    effective finish, flag every run (reason 3) and report n/a, never a NaN error."""
    p, e = tmp_path / "p.zarr", tmp_path / "e.zarr"
    line = ok(
        cli(
            "perturb",
            two["modes"],
            "--set",
            "perturb.initial=thermal",
            "--set",
            "perturb.energy=[10.0]",
            "--set",
            "perturb.packings=[0]",
            "--set",
            "perturb.oscillations=5",
            "--set",
            "perturb.workers=1",
            "-q",
            "-o",
            p,
        )
    )
    assert "1 FLAGGED: 1 escaped" in line and "nan" not in line
    line = ok(cli("effective", p, "-q", "-o", e))
    assert "1 escaped" in line and "n/a" in line and "nan" not in line
    assert G(e)["flag_reason"][...].tolist() == [[3]] and np.isnan(G(e)["omega_eff"][...]).all()


def test_bad_inputs_are_refused_in_one_line(two, tmp_path):
    mode_store = tmp_path / "mode.zarr"
    ok(
        cli(
            "perturb",
            two["modes"],
            "--set",
            "perturb.modes=[1]",
            "--set",
            "perturb.oscillations=2",
            "-q",
            "-o",
            mode_store,
        )
    )
    refused(cli("effective", mode_store, "-o", tmp_path / "e.zarr"), "perturb.initial", "thermal")
    refused(
        cli("effective", two["modes"], "-o", tmp_path / "e.zarr"),
        "`modes` store",
        "`perturb` needed",
    )
    refused(cli("perturb", two["modes"], *THERMAL, "-o", tmp_path / "t.zarr"), "--deltac")
    sub = tmp_path / "sub.zarr"
    ok(cli("modes", two["pack"], "--set", "modes.select=[1,2,3]", "-q", "-o", sub))
    refused(
        cli("perturb", sub, "--set", "perturb.initial=thermal", "-o", tmp_path / "t.zarr"),
        "modes.select: all",
    )
    refused(cli("spectrum", two["perturb"], "-o", tmp_path / "s.zarr"), "no trajectories")
    refused(cli("plot", two["perturb"], "-o", tmp_path / "f.png"), "jamcli effective")
    refused(
        cli(
            "perturb",
            two["modes"],
            "--set",
            "perturb.initial=thermal",
            "--set",
            "perturb.delta=[1e-3]",
            "-o",
            tmp_path / "t.zarr",
        ),
        "perturb.delta",
    )
    assert not any(tmp_path.glob("[est].zarr"))


def test_run_chain_refusals(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("pack: {N: 12}\nmodes: {}\nperturb: {}\neffective: {}\n")
    refused(cli("run", scene, "-d", tmp_path / "o"), "`effective` needs thermal runs")
    scene.write_text(
        "pack: {N: 12}\nmodes: {}\nperturb: {initial: thermal, energy: "
        "{ratio: [1]}}\neffective: {}\n"
    )
    refused(cli("run", scene, "-d", tmp_path / "o"), "E* from `deltac`")
    assert not (tmp_path / "o").exists()


def test_figure_of_an_effective_store(one, tmp_path):
    png = tmp_path / "e.png"
    assert "figure: effective" in ok(cli("plot", one["effective"], "-o", png, "--packing", 1))
    assert png.stat().st_size > 20_000
    refused(cli("plot", one["effective"], "-o", png, "--packing", 7), "out of range")


@pytest.mark.slow
def test_effective_scene_runs_end_to_end(tmp_path):
    """configs/effective.yaml with `jamcli run`: every stage, the figure, E/E* from 1e-3 to
    1e3; one-sided modes match the harmonic ones far below E* and depart above it."""
    from pathlib import Path

    scene = Path(__file__).parent.parent / "configs" / "effective.yaml"
    out = ok(cli("run", scene, "-d", tmp_path / "o", "-q"))
    assert "effective.png" in out
    _, meta = open_store(tmp_path / "o" / "effective.zarr")
    m = meta["metrics"]
    assert m["level"][0] == 1e-3 and m["level"][-1] == 1e3
    assert m["median_overlap"][0] > 0.999 and m["median_frequency_error"][0] < 2e-3
    assert m["median_overlap"][-2] < 0.6


def _same(a, b, names):
    ga, gb = G(a), G(b)
    for n in names:
        x, y = ga[n][...], gb[n][...]
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), n


EFFECTIVE = (
    "omega_eff",
    "overlap",
    "participation",
    "frequency_error",
    "mean_shift",
    "eigen_residual",
    "flag_reason",
)


def test_effective_on_worker_processes_is_identical(two, tmp_path):
    """Two local workers: each task's sums are read on the driver when it is pickled
    (``RunSums.__reduce__``); the store equals the one-process run bit for bit."""
    out = tmp_path / "e.zarr"
    ok(cli("effective", two["perturb"], "--set", "effective.workers=2", "-q", "-o", out))
    _same(two["effective"], out, EFFECTIVE)
    assert open_store(out)[1]["runtime"]["workers"] == 2


@pytest.mark.slow
def test_thermal_chain_on_a_dask_cluster_is_identical(two, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from jamcli.execution import dask as executor

    monkeypatch.setattr(executor, "SCATTER_BYTES", 1000)  # the eigenvectors go by scatter
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    ) as c:
        addr = c.scheduler_address
        p, e = tmp_path / "p.zarr", tmp_path / "e.zarr"
        ok(
            cli(
                "perturb",
                two["modes"],
                "--deltac",
                two["deltac"],
                *THERMAL,
                "--set",
                "perturb.contact=two-sided",
                "--scheduler",
                addr,
                "-q",
                "-o",
                p,
            )
        )
        ok(cli("effective", p, "--scheduler", addr, "-q", "-o", e))
    _same(two["perturb"], p, ("sum_u", "sum_uu", "sum_vv", "samples", "energy_error", "dt"))
    _same(two["effective"], e, EFFECTIVE)
    for s in (p, e):
        assert open_store(s)[1]["runtime"]["executor"] == "dask"


def test_tiny_energy_runs_report_their_residual(two, tmp_path):
    """ε_p = 1e-300: effective leaked a RuntimeWarning (0/0 in the residual) and printed the
    medians beside "eigen-residual n/a (no run solved)" (issue 21): the runs did solve, and
    the line now says so with a finite residual and no warning."""
    import warnings

    p, e = tmp_path / "p.zarr", tmp_path / "e.zarr"
    ok(
        cli(
            "perturb",
            two["modes"],
            "--set",
            "perturb.initial=thermal",
            "--set",
            "perturb.energy=[1e-300]",
            "--set",
            "perturb.packings=[0]",
            "--set",
            "perturb.oscillations=5",
            "--set",
            "perturb.workers=1",
            "-q",
            "-o",
            p,
        )
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        line = ok(cli("effective", p, "--set", "effective.workers=1", "-q", "-o", e))
    assert "n/a" not in line and "no run solved" not in line and "nan" not in line
    assert "median best overlap" in line
    assert np.isfinite(G(e)["eigen_residual"][...]).all()
