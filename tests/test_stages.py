"""modes → deltac → perturb through the CLI: stores, cross-checks against the physics modules,
errors for wrong inputs, interruption and resume."""

import signal
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from jamcli.cli import main
from jamcli.physics.harmonic.delta_c import critical_amplitudes
from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.store.io import open_store


def cli(*args):
    r = CliRunner().invoke(main, list(map(str, args)))
    return r


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    d = tmp_path_factory.mktemp("chain")
    p, m, dc = d / "pack.zarr", d / "modes.zarr", d / "deltac.zarr"
    assert (
        cli("pack", "--set", "pack.N=12", "--set", "pack.packings=2", "-q", "-o", p).exit_code == 0
    )
    r = cli("modes", p, "-q", "-o", m)
    assert r.exit_code == 0, r.output
    assert "eigen-residual" in r.output and "orthonormality" in r.output
    r = cli("deltac", m, "-q", "-o", dc)
    assert r.exit_code == 0, r.output
    return d, p, m, dc


def test_modes_store_matches_physics(chain):
    _, p, m, _ = chain
    gp, _ = open_store(p, "pack")
    g, meta = open_store(m, "modes")
    assert meta["inputs"][0]["stage"] == "pack"
    for i in range(2):
        ref = normal_modes(gp["positions"][i], gp["box"][i], gp["diameters"][i], 0)
        k = ref["mode"].size
        assert k == 2 * g["n_backbone"][i] - 2
        np.testing.assert_allclose(g["omega"][i, :k], ref["omega"], rtol=1e-12)
        v = g["vectors"][i, :k]
        assert np.all(v[:, g["rattler"][i]] == 0)
        gram = np.einsum("kna,lna->kl", v, v)
        assert np.abs(gram - np.eye(k)).max() < 1e-12
    assert g["ok"][:].all() and meta["metrics"]["eigen_residual"] < 1e-10


def test_modes_subset_equals_full(chain):
    d, p, m, _ = chain
    sub = d / "sub.zarr"
    r = cli("modes", p, "--set", "modes.select=[1,3,7]", "-q", "-o", sub)
    assert r.exit_code == 0, r.output
    gs, _ = open_store(sub)
    gf, _ = open_store(m)
    assert list(gs["mode"][:]) == [1, 3, 7] and gs["vectors"].shape[1] == 3
    np.testing.assert_allclose(gs["omega"][:], gf["omega"][:, [0, 2, 6]], rtol=1e-10)


def test_deltac_store_matches_physics(chain):
    _, _, m, dc = chain
    g, _ = open_store(m)
    gd, meta = open_store(dc, "deltac")
    ref = critical_amplitudes(
        g["positions"][0],
        g["box"][0],
        g["diameters"][0],
        g["vectors"][0],
        omega=g["omega"][0],
        rattler=g["rattler"][0],
    )
    k = int(np.isfinite(g["omega"][0]).sum())
    np.testing.assert_array_equal(gd["delta_c"][0, :k], ref["delta_c"][:k])
    np.testing.assert_allclose(
        gd["energy_c"][0, :k], 0.5 * g["omega"][0, :k] ** 2 * ref["delta_c"][:k] ** 2
    )
    assert meta["metrics"]["root_residual"] < 1e-6
    assert np.isfinite(meta["metrics"]["mean_delta_c"])


def test_wrong_input_stage(chain):
    _, p, m, dc = chain
    r = cli("deltac", p, "-o", chain[0] / "x.zarr")
    assert r.exit_code == 2 and "`pack` store, `modes` needed" in r.output
    r = cli("perturb", dc, "-o", chain[0] / "x.zarr")
    assert r.exit_code == 2 and "`deltac` store, `modes` needed" in r.output
    r = cli("perturb", m, "--set", "perturb.delta={ratio: [1.0]}", "-o", chain[0] / "x.zarr")
    assert r.exit_code == 2 and "--deltac" in r.output
    r = cli("perturb", m, "--set", "perturb.modes=[99]", "-o", chain[0] / "x.zarr")
    assert r.exit_code == 2 and "not in" in r.output
    # issue 9, bug 6: a selection beyond every packing's modes "computed 1000 modes"
    r = cli("modes", p, "--set", "modes.select=1-1000", "-o", chain[0] / "x.zarr")
    assert r.exit_code == 2 and "mode 1000" in r.output and "20 to 22 modes" in r.output
    assert not (chain[0] / "x.zarr").exists()


def test_perturb_tiny_delta_is_harmonic(chain):
    d, _, m, dc = chain
    out = d / "pert.zarr"
    r = cli(
        "perturb",
        m,
        "--deltac",
        dc,
        "--set",
        "perturb.modes=[1,6,20]",
        "--set",
        "perturb.delta=[1e-12, 1e-9]",
        "--set",
        "perturb.packings=[0]",
        "--set",
        "perturb.oscillations=20",
        "-q",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.output
    g, meta = open_store(out, "perturb")
    assert g["A"].shape == (1, 3, 2)
    np.testing.assert_allclose(g["A"][:], 1.0, atol=1e-3)
    assert not g["changed"][:].any() and np.all(g["delta_nc"][:] == 0)
    assert "trajectories" not in list(g.group_keys())  # nothing recorded unless asked
    assert meta["metrics"]["energy_error"] < 1e-3
    # the cost: every run ran n periods at its group's spp (none refined here)
    assert not g["refinements"][:].any()
    assert meta["metrics"]["lane_steps"] == 20 * int(g["steps_per_period"][:].sum())


def test_perturb_too_large_step_refused(chain):
    _, _, m, _ = chain
    r = cli("perturb", m, "--set", "perturb.dt=3.0", "-o", chain[0] / "x.zarr")
    assert r.exit_code == 2 and "stability limit" in r.output


def test_perturb_ratio_grid_and_bisection(chain):
    d, _, m, dc = chain
    out = d / "bis.zarr"
    r = cli(
        "perturb",
        m,
        "--deltac",
        dc,
        "--set",
        "perturb.delta={ratio: [0.999, 1.001]}",
        "--set",
        "perturb.bisect=true",
        "--set",
        "perturb.packings=[0]",
        "-q",
        "-o",
        out,
    )
    assert r.exit_code == 0, r.output
    g, meta = open_store(out)
    gd, _ = open_store(dc)
    delta_c = gd["delta_c"][0]
    # Along the straight path R⁰ + δ ê_k nothing breaks below δ_c. The dynamics leaves that
    # path at second order in δ, so modes with a large δ_c (the softest, δ_c ≫ median) can
    # break a contact at 0.999 δ_c after tens of periods; never within the bisection window.
    typical = delta_c < 5 * np.median(delta_c)
    assert not g["changed"][0, typical, 0].any()
    assert np.all(g["t_change"][0, ~typical, 0][g["changed"][0, ~typical, 0]] > 2)
    assert g["changed"][0, :, 1].all() and np.nanmax(g["t_change"][0, :, 1]) <= 2
    assert np.nanmax(np.abs(g["delta_ca_error"][:])) < 1e-3
    assert meta["metrics"]["delta_ca_error_max"] < 1e-3


#: ``python -c`` running the CLI (argv) that SIGKILLs itself right after its second task is
#: checkpointed: a kill mid-run at a known point, whatever the machine's speed
KILLED_AFTER_TWO = """
import os, signal, sys
from jamcli.store.io import Checkpoint
save, saved = Checkpoint.save, []
def save_then_die(self, name, result):
    save(self, name, result)
    saved.append(name)
    if len(saved) == 2:
        os.kill(os.getpid(), signal.SIGKILL)
Checkpoint.save = save_then_die
from jamcli.cli import main
main(sys.argv[1:])
"""


@pytest.mark.slow
def test_perturb_killed_and_resumed_is_identical(tmp_path):
    """SIGKILL mid-run, rerun the same command: only missing tasks run, result identical."""
    p, m = tmp_path / "p.zarr", tmp_path / "m.zarr"
    assert cli("pack", "--set", "pack.N=58", "-q", "-o", p).exit_code == 0
    assert cli("modes", p, "-q", "-o", m).exit_code == 0
    args = [
        "perturb",
        str(m),
        "-q",
        "--set",
        "perturb.delta=[1e-9, 1e-7]",
        "--set",
        "perturb.oscillations=200",
        "--set",
        "perturb.workers=1",
    ]
    jamcli = [sys.executable, "-m", "jamcli.cli", *args, "-o"]
    ref = tmp_path / "ref.zarr"
    subprocess.run([*jamcli, str(ref)], check=True, capture_output=True)
    out = tmp_path / "out.zarr"
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_AFTER_TWO, *args, "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert not out.exists()  # no half-written store
    partial = tmp_path / "out.zarr.partial"
    assert len(list(partial.glob("[!.]*.npz"))) == 2
    subprocess.run([*jamcli, str(out)], check=True, capture_output=True)
    assert not partial.exists()
    ga, ma = open_store(ref)
    gb, mb = open_store(out)
    assert ma["runtime"]["tasks"] > 2 and mb["runtime"]["resumed"] == 2  # only the rest ran
    for name in ("A", "nc_mean", "changed", "t_change", "energy_error", "dt"):
        np.testing.assert_array_equal(ga[name][:], gb[name][:], err_msg=name)


def test_a_task_whose_every_run_leaves_the_basin_is_flagged_not_a_crash(tmp_path):
    """δ = 0.9σ along mode 1 of an N = 12 packing (below the L/4 refusal, far above any
    basin): the one run escapes; the stage finishes with it NaN, escaped and flagged."""
    from click.testing import CliRunner

    from jamcli.cli import main
    from jamcli.store.io import open_store

    def cli(*args):
        r = CliRunner().invoke(main, [str(a) for a in args])
        assert r.exit_code == 0 and r.exception is None, r.output
        return r.output

    p, m, t = (tmp_path / f"{s}.zarr" for s in ("p", "m", "t"))
    cli("pack", "-q", "-o", p)
    cli("modes", p, "-q", "-o", m)
    out = cli(
        "perturb",
        m,
        "--set",
        "perturb.delta=[0.9]",
        "--set",
        "perturb.modes=[1]",
        "--set",
        "perturb.oscillations=5",
        "--set",
        "perturb.workers=1",
        "-q",
        "-o",
        t,
    )
    assert "1 FLAGGED" in out and "escaped" in out and "nan" not in out
    g, meta = open_store(t)
    assert g["escaped"][...].all() and g["flag"][...].all() and np.isnan(g["A"][...]).all()
    assert g["nc0"][0] > 0 and meta["metrics"]["escaped"] == 1


def _cube(x):
    """Toy task of the runner test: x³ and a count of the calls in this process."""
    _cube.calls = getattr(_cube, "calls", 0) + 1
    return {"y": float(x) ** 3}


def test_runner_skeleton_writes_resumes_and_keys_on_results(tmp_path, monkeypatch):
    """The stage runner: a stage gives tasks, a task function, a reduction and a summary; the
    runner writes the store (config as given, metrics), resumes an interrupted reduction
    from the checkpoint without rerunning a task, and keys the checkpoint on the config
    minus ``fixed`` (another worker count resumes, another N does not)."""
    from jamcli import config
    from jamcli.stages.runner import Stage, Task

    monkeypatch.setenv("JAMCLI_IN_PROCESS", "1")  # _cube.calls counts calls in this process

    class Cubes(Stage):
        name = "pack"
        task = staticmethod(_cube)
        fail = False

        def prepare(self):
            return [Task(f"x-{x}", (x,), i) for i, x in enumerate((2, 3, 5))]

        def reduce(self, w, results):
            if self.fail:
                raise RuntimeError("interrupted (test)")
            y = np.zeros(len(results))
            for t, r in results:
                y[t.slot] = r["y"]
            w.array("y", y, ("task",))
            return {"sum": float(y.sum()), "N": self.c.N}

        def summary(self, m, wall):
            return f"cubes: Σ = {m['sum']:g}; wall {wall:.2f} s → {self.out}"

    out = tmp_path / "c.zarr"
    cfg = config.load(None, ["pack.workers=1"])
    job = Cubes(cfg, out)
    job.fail = True
    with pytest.raises(RuntimeError):
        job.run()
    assert not out.exists() and len(list((tmp_path / "c.zarr.partial").glob("*.npz"))) == 3
    _cube.calls = 0
    cfg = config.load(None, ["pack.workers=2"])
    line = Cubes(cfg, out).run()  # resumed: no task reruns
    assert _cube.calls == 0 and line.startswith("cubes: Σ = 160;")
    g, meta = open_store(out)
    assert g["y"][...].tolist() == [8.0, 27.0, 125.0] and meta["metrics"] == {"sum": 160.0, "N": 12}
    assert meta["config"] == {"pack": dict(cfg.pack.raw)} and meta["runtime"]["resumed"] == 3
    assert not (tmp_path / "c.zarr.partial").exists()
    job = Cubes(config.load(None, ["pack.N=16", "pack.workers=1"]), tmp_path / "d.zarr")
    job.fail = True
    with pytest.raises(RuntimeError):
        job.run()
    Cubes(config.load(None, ["pack.N=20", "pack.workers=1"]), tmp_path / "d.zarr").run()
    assert _cube.calls == 6  # another N: the checkpoint was discarded, every task ran again


def test_deltac_second_order_only_when_asked(chain, tmp_path):
    """``deltac.second_order`` stores δ_c^(2) equal to the physics function; without it no
    array; refused (exit 2, one line) for a mode selection and for a non-spring potential."""
    from jamcli.physics.harmonic.delta_c import second_order_delta_c

    _, p, m, dc = chain
    assert "delta_c2" not in open_store(dc, "deltac")[0]
    r = cli("deltac", m, "--set", "deltac.second_order=true", "-o", tmp_path / "d2.zarr")
    assert r.exit_code == 0, r.output
    assert "|δ_c^(2)/δ_c − 1| median" in r.output
    g, _ = open_store(m)
    gd, meta = open_store(tmp_path / "d2.zarr", "deltac")
    np.testing.assert_array_equal(gd["delta_c"][...], open_store(dc)[0]["delta_c"][...])
    k = int(g["n_modes"][0])
    vec, om = g["vectors"][0][:k], g["omega"][0][:k]
    for j in (0, k // 2, k - 1):
        ref = second_order_delta_c(
            g["positions"][0], float(g["box"][0]), g["diameters"][0], vec, om, j
        )["delta_c2"]
        assert gd["delta_c2"][0, j] == ref
    rel = np.abs(gd["delta_c2"][0, :k] / gd["delta_c"][0, :k] - 1)
    assert meta["metrics"]["delta_c2_shift_max"] == pytest.approx(rel.max())
    r = cli("modes", p, "--set", "modes.select=1-3", "-o", tmp_path / "m3.zarr")
    assert r.exit_code == 0, r.output
    r = cli(
        "deltac",
        tmp_path / "m3.zarr",
        "--set",
        "deltac.second_order=true",
        "-o",
        tmp_path / "x.zarr",
    )
    assert r.exit_code == 2 and "needs all modes" in r.output
    assert not (tmp_path / "x.zarr").exists()
    r = cli("pack", "--set", "pack.N=8", "--set", "pack.potential=hertz", "-o", tmp_path / "h.zarr")
    assert r.exit_code == 0, r.output
    assert cli("modes", tmp_path / "h.zarr", "-o", tmp_path / "hm.zarr").exit_code == 0
    r = cli(
        "deltac",
        tmp_path / "hm.zarr",
        "--set",
        "deltac.second_order=true",
        "-o",
        tmp_path / "x.zarr",
    )
    assert r.exit_code == 2 and "springs only" in r.output


@given(
    st.lists(st.floats(0.0, 1e6), min_size=0, max_size=300), st.integers(1, 20), st.integers(1, 40)
)
def test_split_by_cost_covers_in_order_within_caps(costs, min_tasks, most):
    """perturb's task split: consecutive runs covering every mode once, in order, at most
    ``most`` modes each, each within the cost cap unless it is one mode alone."""
    from jamcli.stages.perturb import split_by_cost

    items = np.arange(len(costs))
    runs = split_by_cost(items, costs, min_tasks, most)
    assert np.array_equal(np.concatenate(runs) if runs else items, items)
    cap = sum(costs) / max(min_tasks, -(-len(costs) // most))
    for r in runs:
        assert 1 <= len(r) <= most
        assert len(r) == 1 or sum(costs[i] for i in r) <= cap * (1 + 1e-9) + 1e-9
