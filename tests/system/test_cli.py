"""The command line as a user meets it: help, version, errors and exit codes, pack/info/merge."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from jamcli import __version__
from jamcli.cli import main
from jamcli.store.io import Checkpoint, fingerprint, open_store


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


def test_version_and_help():
    r = cli("--version")
    assert r.exit_code == 0 and __version__ in r.output
    for cmd in ("pack", "info", "merge", "run", "config"):
        r = cli(cmd, "--help")
        assert r.exit_code == 0, cmd
    assert "ε/σ" in cli("pack", "--help").output


@pytest.mark.parametrize("args", [["--help"], ["perturb", "--help"], ["modes", "--help"]])
def test_help_does_not_import_numba(args):
    """Help (also a stage's, which lists its config keys from config.SCHEMA) stays light:
    neither config nor the choices it names import numba (physics/names.py, harmonic/choice.py)."""
    code = (
        "import sys; from jamcli.cli import main\n"
        f"try:\n    main({args!r})\nexcept SystemExit:\n    pass\n"
        "assert 'numba' not in sys.modules, 'numba imported by --help'"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(
    "args, text",
    [
        (["--set", "pack.N=3"], "pack.N"),
        (["--set", "pack.dphi=0"], "pack.dphi"),
        (["--set", "pack.dphi=1"], "pack.dphi"),
        (["--set", "pack.potential=morse"], "pack.potential"),
        (["--set", "pack.Nn=12"], "did you mean 'N'"),
    ],
)
def test_pack_bad_config_exit_2(tmp_path, args, text):
    r = cli("pack", *args, "-o", tmp_path / "p.zarr")
    assert r.exit_code == 2 and text in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "p.zarr").exists()


def test_pack_bad_yaml_exit_2(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("pack: {N: 12\n")
    r = cli("pack", "-c", f, "-o", tmp_path / "p.zarr")
    assert r.exit_code == 2 and "not valid YAML" in r.output


def test_subprocess_error_has_no_traceback(tmp_path):
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "jamcli.cli",
            "pack",
            "--set",
            "pack.N=2",
            "-o",
            str(tmp_path / "p.zarr"),
        ],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "pack.N" in p.stderr and "Traceback" not in p.stderr


def test_pack_info_and_existing_output(tmp_path):
    out = tmp_path / "p.zarr"
    r = cli("pack", "--set", "pack.N=12", "--set", "pack.packings=2", "-q", "-o", out)
    assert r.exit_code == 0, r.output
    assert "2/2 packings ok" in r.output and "max|F|=" in r.output and "wall" in r.output
    g, meta = open_store(out, "pack")
    assert g["positions"].shape == (2, 12, 2) and g["ok"][:].all()
    assert meta["config"]["pack"]["N"] == 12 and meta["metrics"]["max_force"] <= 1e-13
    assert not (tmp_path / "p.zarr.partial").exists()
    r = cli("pack", "--set", "pack.N=12", "-o", out)
    assert r.exit_code == 2 and "--force" in r.output
    r = cli("info", out)
    assert r.exit_code == 0 and "`pack` store" in r.output and "positions" in r.output
    d = json.loads(cli("info", out, "--json").output)
    assert d["arrays"]["positions"]["dims"] == ["packing", "particle", "xy"]
    assert cli("info", tmp_path / "missing.zarr").exit_code == 2


def test_resume_reuses_finished_packings(tmp_path):
    """A rerun after an interruption takes finished packings from OUT.partial/."""
    out = tmp_path / "p.zarr"
    args = ["pack", "--set", "pack.N=12", "--set", "pack.packings=2", "-q", "-o", out]
    assert cli(*args).exit_code == 0
    g, _ = open_store(out)
    first = {k: g[k][0] for k in ("positions", "diameters")}
    # simulate an interrupted run: seed 0 finished and checkpointed, seed 1 not
    from jamcli import config

    section = config.load(None, ["pack.N=12", "pack.packings=2"]).pack.raw
    key = {
        "stage": "pack",
        "config": {k: v for k, v in section.items() if k not in ("packings", "seed", "workers")},
    }
    ck = Checkpoint(tmp_path / "q.zarr", fingerprint(key))
    marker = dict(
        first,
        box=g["box"][0],
        phi=g["phi"][0],
        phi_J=g["phi_J"][0],
        energy=g["energy"][0],
        pressure=g["pressure"][0],
        max_force=1.25e-16,
        n_contacts=g["n_contacts"][0],
        n_backbone=g["n_backbone"][0],
        wall=0.0,
        seed=0,
        reason="",
    )
    ck.save("seed-0", marker)
    args[-1] = tmp_path / "q.zarr"
    r = cli(*args)
    assert r.exit_code == 0, r.output
    g2, _ = open_store(tmp_path / "q.zarr")
    assert g2["max_force"][0] == 1.25e-16  # taken from the checkpoint, not recomputed
    np.testing.assert_array_equal(g2["positions"][1], g["positions"][1])
    assert not (tmp_path / "q.zarr.partial").exists()


def test_all_failed_is_exit_1(tmp_path):
    r = cli("pack", "--set", "pack.max_fire_steps=100", "-q", "-o", tmp_path / "p.zarr")
    assert r.exit_code == 1 and "no packing succeeded" in r.output
    assert not (tmp_path / "p.zarr").exists()


def test_merge_shards(tmp_path):
    a, b, m = tmp_path / "a.zarr", tmp_path / "b.zarr", tmp_path / "m.zarr"
    assert cli("pack", "--set", "pack.packings=2", "-q", "-o", a).exit_code == 0
    assert cli("pack", "--set", "pack.seed=2", "-q", "-o", b).exit_code == 0
    r = cli("merge", a, b, "-o", m)
    assert r.exit_code == 0, r.output
    g, meta = open_store(m, "pack")
    assert list(g["seed"][:]) == [0, 1, 2] and g["positions"].shape == (3, 12, 2)
    assert len(meta["inputs"]) == 2
    r = cli("merge", a, a, "-o", tmp_path / "dup.zarr")
    assert r.exit_code == 2 and "overlap" in r.output
    c = tmp_path / "c.zarr"
    assert cli("pack", "--set", "pack.N=13", "-q", "-o", c).exit_code == 0
    r = cli("merge", a, c, "-o", tmp_path / "bad.zarr")
    assert r.exit_code == 2 and "different config" in r.output


def test_run_scene(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("pack:\n  N: 12\n  dphi: 1.0e-4\n")
    r = cli("run", scene, "-d", tmp_path / "out", "-q")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "out" / "pack.zarr").exists() and "outputs:" in r.output


def test_errors_module_is_free_of_click():
    code = (
        "import sys, jamcli.errors, jamcli.store.io, jamcli.config\n"
        "assert 'click' not in sys.modules, 'click imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def test_set_of_a_key_the_command_does_not_read_warns(tmp_path):
    r = cli(
        "pack", "--set", "perturb.modes=[1]", "--set", "pack.N=12", "-q", "-o", tmp_path / "p.zarr"
    )
    assert r.exit_code == 0, r.output
    assert "warning: --set perturb.modes is not read by `jamcli pack`" in r.stderr
    assert "pack.N" not in r.stderr
    r = cli("modes", tmp_path / "p.zarr", "--set", "pack.N=58", "-q", "-o", tmp_path / "m.zarr")
    assert r.exit_code == 0 and "pack.* comes from" in r.stderr and "pack.N" in r.stderr


def test_config_lists_forms_not_infinite_ranges():
    r = cli("config")
    assert r.exit_code == 0 and "inf" not in r.output
    line = next(ln for ln in r.output.splitlines() if ln.strip().startswith("select:"))
    assert "'1-10'" in line
    assert "[1e-08, 0.1]" in next(ln for ln in r.output.splitlines() if "dphi:" in ln)


def test_help_texts():
    assert "PNG" in cli("plot", "--help").output
    assert "zarr" not in cli("plot", "--help").output.split("-o, --out")[1].split("--")[0]
    assert "-q, --quiet" in cli("spectrum", "--help").output
    for cmd in ("pack", "modes", "deltac", "perturb", "spectrum"):
        h = cli(cmd, "--help").output
        assert all(o in h for o in ("-c, --config", "--set", "-o, --out", "--force", "-q"))


def test_info_check_sound_and_damaged(tmp_path):
    out = tmp_path / "p.zarr"
    assert cli("pack", "--set", "pack.packings=2", "-q", "-o", out).exit_code == 0
    r = cli("info", "--check", out)
    assert r.exit_code == 0 and "sound" in r.output and "chunks read" in r.output
    (out / "positions" / "c" / "1" / "0" / "0").unlink()
    shutil.rmtree(out / "phi")
    r = cli("info", out)  # still described, with the damage the metadata shows
    assert r.exit_code == 0 and "DAMAGED: array `phi` is missing" in r.output
    r = cli("info", "--check", out)
    assert r.exit_code == 2
    assert "array `phi` is missing" in r.output
    assert "array `positions`: chunk 1/0/0 is missing" in r.output
    assert r.output.strip().splitlines()[-1].startswith("Error:")


def test_force_keeps_inputs_and_user_files(tmp_path):
    p = tmp_path / "p.zarr"
    assert cli("pack", "-q", "-o", p).exit_code == 0
    r = cli("modes", p, "-q", "-o", p, "--force")
    assert r.exit_code == 2 and "an input of this command" in r.output
    assert open_store(p, "pack")
    assert cli("modes", p, "-q", "-o", tmp_path / "m.zarr").exit_code == 0
    r = cli("modes", p, "-q", "-o", tmp_path / "m.zarr", "--force")
    assert r.exit_code == 0, r.output
    assert sorted(f.name for f in tmp_path.iterdir()) == ["m.zarr", "p.zarr"]


def test_run_leaves_no_empty_directory_after_a_failure(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("pack:\n  N: 12\n  max_fire_steps: 100\n")  # every packing fails
    r = cli("run", scene, "-d", tmp_path / "a" / "b", "-q")
    assert r.exit_code == 1 and "no packing succeeded" in r.output
    assert sorted(f.name for f in tmp_path.iterdir()) == ["s.yaml"]
    (tmp_path / "mine").mkdir()
    r = cli("run", scene, "-d", tmp_path / "mine", "-q")
    assert r.exit_code == 1 and (tmp_path / "mine").is_dir()  # not ours to remove


def test_merge_totals_order_and_overlap(tmp_path):
    a, b, m = tmp_path / "a.zarr", tmp_path / "b.zarr", tmp_path / "m.zarr"
    assert cli("pack", "--set", "pack.packings=2", "-q", "-o", a).exit_code == 0
    assert (
        cli("pack", "--set", "pack.seed=2", "--set", "pack.packings=2", "-q", "-o", b).exit_code
        == 0
    )
    r = cli("merge", b, a, "-o", m)  # given out of order
    assert r.exit_code == 0 and "4 packings" in r.output, r.output
    g, meta = open_store(m, "pack")
    assert g["seed"][:].tolist() == [0, 1, 2, 3]
    assert meta["config"]["pack"]["packings"] == 4 and meta["config"]["pack"]["seed"] == 0
    assert meta["metrics"]["packings"] == 4 and meta["metrics"]["seeds_contiguous"]
    one = tmp_path / "one.zarr"
    assert cli("pack", "--set", "pack.packings=4", "-q", "-o", one).exit_code == 0
    g1, _ = open_store(one)
    np.testing.assert_array_equal(g1["positions"][...], g["positions"][...])
    r = cli("merge", a, m, "-o", tmp_path / "dup.zarr")
    assert r.exit_code == 2
    assert f"seed(s) 0 (in {a} and {m}), 1 (in {a} and {m})" in r.output


@pytest.fixture(scope="module")
def deltac_groups(tmp_path_factory):
    """deltac stores at N = 12 and 16 (one Δφ), 3 packings each, the N = 12 one in 2 shards."""
    d = tmp_path_factory.mktemp("scaling")
    out = {}
    for name, n, seed, m in (("a", 12, 0, 2), ("b", 12, 2, 1), ("c", 16, 0, 3)):
        p = d / f"p{name}.zarr"
        assert (
            cli(
                "pack",
                "--set",
                f"pack.N={n}",
                "--set",
                f"pack.seed={seed}",
                "--set",
                f"pack.packings={m}",
                "-q",
                "-o",
                p,
            ).exit_code
            == 0
        )
        assert cli("modes", p, "-q", "-o", d / f"m{name}.zarr").exit_code == 0
        assert cli("deltac", d / f"m{name}.zarr", "-q", "-o", d / f"d{name}.zarr").exit_code == 0
        out[name] = d / f"d{name}.zarr"
    return d, out


def test_scaling_fits_what_the_groups_determine(deltac_groups, tmp_path):
    _, s = deltac_groups
    r = cli("scaling", s["a"], s["b"], s["c"], "-o", tmp_path / "s.zarr")
    assert r.exit_code == 0, r.output
    assert "nan" not in r.output.lower()
    assert "a not fitted: needs ≥ 2 values of Δφ, the groups all have Δφ = 1e-05" in r.output
    assert "λ = " in r.output and "exact through its points" in r.output
    g, meta = open_store(tmp_path / "s.zarr", "scaling")
    assert g["packings"][...].tolist() == [3, 3]  # shards a and b pooled
    m = meta["metrics"]
    assert m["a"] is None and "Δφ" in m["not_fitted"]["a"] and m["gamma"] is None
    assert np.isfinite(m["lambda"]) and m["lambda_err"] is None


def test_scaling_refuses_a_packing_given_twice(deltac_groups, tmp_path):
    d, s = deltac_groups
    r = cli("merge", s["a"], s["b"], "-o", tmp_path / "x.zarr")
    assert r.exit_code == 2 and "merge joins pack and modes" in r.output
    assert cli("merge", d / "ma.zarr", d / "mb.zarr", "-o", tmp_path / "m.zarr").exit_code == 0
    merged = tmp_path / "ab.zarr"
    assert cli("deltac", tmp_path / "m.zarr", "-q", "-o", merged).exit_code == 0
    r = cli("scaling", s["a"], s["b"], merged, s["c"], "-o", tmp_path / "s.zarr")
    assert r.exit_code == 2 and "overlap: seed(s) 0 (in" in r.output and "2 (in" in r.output
    r = cli("scaling", merged, s["c"], "-o", tmp_path / "s.zarr")
    assert r.exit_code == 0, r.output


def fake_deltac(path, n, dphi, seed=0, m=3, k=4):
    """A deltac store with δ_c ∝ Δφ N^-0.8 exactly (no physics: only what scaling reads)."""
    from jamcli.store.io import StoreWriter

    rng = np.random.default_rng(seed)
    dc = dphi * n**-0.8 * (1 + 0.1 * rng.standard_normal((m, k)))
    cfg = {"pack": {"N": n, "dphi": dphi, "potential": "spring", "seed": seed, "packings": m}}
    with StoreWriter(path, "deltac", cfg) as w:
        w.array("delta_c", dc, ("packing", "mode"))
        w.array("energy_c", 0.5 * dc**2, ("packing", "mode"))
        w.array("ok", np.ones(m, bool), ("packing",))
        w.finish({}, 0.0)
    return path


def test_scaling_groups_that_cannot_separate_the_exponents(tmp_path):
    a = fake_deltac(tmp_path / "a.zarr", 12, 1e-5)
    b = fake_deltac(tmp_path / "b.zarr", 16, 1e-4)
    r = cli("scaling", a, b, "-o", tmp_path / "s.zarr")
    assert r.exit_code == 2 and "cannot separate a from λ" in r.output
    assert not (tmp_path / "s.zarr").exists()
    c = fake_deltac(tmp_path / "c.zarr", 24, 1e-5)
    r = cli("scaling", a, b, c, "-o", tmp_path / "s.zarr")
    assert r.exit_code == 0 and "nan" not in r.output.lower(), r.output
    m = open_store(tmp_path / "s.zarr")[1]["metrics"]
    assert abs(m["a"] - 1) < 0.1 and abs(m["lambda"] - 0.8) < 0.1  # the law built in
    assert m["a_err"] is None and m["gamma"] is not None  # 3 points, 3 parameters: exact


def test_merged_modes_shards_equal_one_run(tmp_path):
    """Shards whose packings have different numbers of modes (rattlers) merge into exactly
    the store `modes` makes over the whole ensemble; deltac shards refuse (a histogram)."""
    for s in range(3):
        assert (
            cli("pack", "--set", f"pack.seed={s}", "-q", "-o", tmp_path / f"p{s}.zarr").exit_code
            == 0
        )
        assert (
            cli("modes", tmp_path / f"p{s}.zarr", "-q", "-o", tmp_path / f"m{s}.zarr").exit_code
            == 0
        )
    assert cli("pack", "--set", "pack.packings=3", "-q", "-o", tmp_path / "p.zarr").exit_code == 0
    assert cli("modes", tmp_path / "p.zarr", "-q", "-o", tmp_path / "m.zarr").exit_code == 0
    r = cli("merge", *(tmp_path / f"m{s}.zarr" for s in (2, 0, 1)), "-o", tmp_path / "mm.zarr")
    assert r.exit_code == 0, r.output
    one, _ = open_store(tmp_path / "m.zarr")
    merged, _ = open_store(tmp_path / "mm.zarr")
    assert len({open_store(tmp_path / f"m{s}.zarr")[0]["mode"].shape[0] for s in range(3)}) > 1
    assert sorted(one.array_keys()) == sorted(merged.array_keys())
    for name in one.array_keys():
        np.testing.assert_array_equal(one[name][...], merged[name][...], err_msg=name)
