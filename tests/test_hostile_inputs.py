"""Issue 21: hostile inputs get one honest line (config ranges, paths, stage messages), and
numbers that must agree do (scaling's α, the spectrum at ω = 0)."""

import numpy as np
import pytest
from click.testing import CliRunner

from jamcli.cli import main
from jamcli.physics.analysis import spectra
from jamcli.physics.packing.protocol import PackingFailed
from jamcli.stages import pack as pack_stage
from jamcli.store.io import open_store


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


def refused(r, *words):
    """Exit 2 with one line naming ``words``, no traceback."""
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:"), r.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.mark.parametrize(
    "sets, words",
    [
        (["pack.dphi=1e-300"], ["pack.dphi", "[1e-08, 0.1]"]),
        (["pack.seed=9223372036854775807", "pack.packings=2"], ["pack.seed", "2^63"]),
    ],
)
def test_pack_refuses_before_any_work(tmp_path, sets, words):
    """Δφ = 1e-300 and a last seed past int64 were a traceback and a `.partial`."""
    out = tmp_path / "p.zarr"
    r = cli("pack", *[a for s in sets for a in ("--set", s)], "-q", "-o", out)
    refused(r, *words)
    assert list(tmp_path.iterdir()) == []


def test_output_with_trailing_slash_is_the_store(tmp_path):
    """`-o trail.zarr/` writes trail.zarr (it was a FileNotFoundError on trail.zarr/.partial)."""
    r = cli("pack", "--set", "pack.workers=1", "-q", "-o", f"{tmp_path / 'trail.zarr'}/")
    assert r.exit_code == 0, r.output
    open_store(tmp_path / "trail.zarr", "pack")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trail.zarr"]
    refused(cli("pack", "-q", "-o", f"{tmp_path / 'trail.zarr'}//"), "exists", "--force")


def test_run_thermal_with_spectrum_names_the_real_problem(tmp_path):
    """A thermal scene with a spectrum section was blamed on perturb.record, a key the user
    never set: the refusal now says spectrum needs trajectories thermal runs do not keep."""
    scene = tmp_path / "s.yaml"
    scene.write_text("pack: {}\nmodes: {}\nperturb: {initial: thermal}\nspectrum: {}\n")
    line = refused(cli("run", scene, "-d", tmp_path / "out", "-q"), "spectrum", "thermal")
    assert "perturb.record" not in line
    assert not (tmp_path / "out").exists()


def test_modes_says_failed_packings_were_skipped(tmp_path):
    """A packing that failed in `pack` is skipped by `modes`, not "FLAGGED"."""
    real = pack_stage.make_packing

    def make(n, dphi, pot, s, proto):
        if s == 1:
            raise PackingFailed("injected failure (test)")
        return real(n, dphi, pot, s, proto)

    p, m = tmp_path / "p.zarr", tmp_path / "m.zarr"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JAMCLI_IN_PROCESS", "1")  # the patch must reach the task
        mp.setattr(pack_stage, "make_packing", make)
        r = cli("pack", "--set", "pack.packings=2", "--set", "pack.workers=1", "-q", "-o", p)
    assert r.exit_code == 0, r.output
    r = cli("modes", p, "--set", "modes.workers=1", "-q", "-o", m)
    assert r.exit_code == 0, r.output
    assert "1/2 packings MS" in r.output and "FLAGGED" not in r.output
    assert "1 packing(s) that failed in `pack` skipped" in r.output


def test_merge_names_the_keys_that_differ(tmp_path):
    a, c = tmp_path / "a.zarr", tmp_path / "c.zarr"
    assert cli("pack", "--set", "pack.workers=1", "-q", "-o", a).exit_code == 0
    assert (
        cli(
            "pack",
            "--set",
            "pack.N=13",
            "--set",
            "pack.seed=1",
            "--set",
            "pack.max_attempts=3",
            "-q",
            "-o",
            c,
        ).exit_code
        == 0
    )
    line = refused(cli("merge", a, c, "-o", tmp_path / "m.zarr"), "different config")
    assert "pack.N 12 vs 13" in line and "pack.max_attempts 4 vs 3" in line
    assert "pack.seed" not in line  # a shard key


@pytest.mark.parametrize("window", [None, "hann"])
def test_spectrum_has_no_constant_row_at_zero_frequency(window):
    """The mean removed is the mean under the transform's own weights, so R(0) = 0; with the
    Hann taper the plain trapezoid mean left |R(0)|² ~1e-6 of the peak at every δ (issue 21)."""
    dt, S = 0.05, 4001
    t = dt * np.arange(S)
    x = (
        0.3
        + np.cos(1.3 * t + 0.4)[:, None] * np.array([1.0, -0.5])
        + 0.01 * np.cos(5.1 * t)[:, None]
    )
    om = np.linspace(0.0, 8.0, 801)
    P = spectra.power_spectrum(x, dt, om, window=window)
    assert P[0] <= 1e-20 * P.max(), P[0] / P.max()


@pytest.fixture(scope="module")
def deltac_stores(tmp_path_factory):
    """deltac stores of 8 packings at N = 12 and N = 16 (Δφ = 1e-3), and a 2-packing N = 12
    shard of other seeds."""
    d = tmp_path_factory.mktemp("groups")
    out = {}
    for name, n, seed, m in (("a", 12, 0, 8), ("b", 16, 0, 8), ("a2", 12, 8, 2)):
        p, mo, dc = (d / f"{s}{name}.zarr" for s in ("p", "m", "d"))
        for args in (
            (
                "pack",
                "--set",
                f"pack.N={n}",
                "--set",
                f"pack.seed={seed}",
                "--set",
                f"pack.packings={m}",
                "--set",
                "pack.dphi=1e-3",
                "-o",
                p,
            ),
            ("modes", p, "-o", mo),
            ("deltac", mo, "-o", dc),
        ):
            r = cli(*args, "-q")
            assert r.exit_code == 0, r.output
        out[name] = dc
    return out


@pytest.mark.slow
def test_scaling_alpha_is_the_deltac_alpha(deltac_stores, tmp_path):
    """scaling's per-group tail slope is deltac's (one estimator, deltac's bins): it was
    −1.55 beside the store's own −1.62 (40 bins against 24)."""
    a, b = deltac_stores["a"], deltac_stores["b"]
    r = cli("scaling", a, b, "-o", tmp_path / "s.zarr")
    assert r.exit_code == 0, r.output
    g, _ = open_store(tmp_path / "s.zarr", "scaling")
    want = [open_store(p)[1]["metrics"]["tail_slope"] for p in (a, b)]
    assert np.isfinite(want).any()
    np.testing.assert_array_equal(g["tail_slope"][...], want)


@pytest.mark.slow
def test_deltac_shards_are_refused_by_merge(deltac_stores, tmp_path):
    """The README promised deltac shards merge; they cannot (P(δ_c), ⟨δ_c⟩ and E* are
    statistics of the whole ensemble): one line says so and what to merge instead."""
    refused(
        cli("merge", deltac_stores["a"], deltac_stores["a2"], "-o", tmp_path / "m.zarr"),
        "`deltac` store",
        "merge joins pack and modes",
        "merge the `modes` shards",
    )
    assert not (tmp_path / "m.zarr").exists()
