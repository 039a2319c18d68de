"""`pack.sizes` (issue 24): packings of any size distribution through every stage.

Bidisperse (the default) must give the store made before sizes existed, bit for bit (arrays of
a `jamcli pack` run on commit 11cee9f, tests/data/pack_bidisperse_11cee9f.npz); a polydisperse
ensemble is checked stage by stage against independent numpy with the per-particle diameters:
force balance (brute-force forces), the modes (finite differences of those forces), δ_c (the
event pair touches exactly at σ_ij = (d_i + d_j)/2) and perturb runs."""

import numpy as np
import pytest
import reference as ref
import zarr
from click.testing import CliRunner

from jamcli import config
from jamcli.cli import main
from jamcli.errors import ConfigError
from jamcli.physics.packing.protocol import bidisperse_diameters, packing_diameters

LOGNORMAL = "pack.sizes={dist: lognormal, width: 0.2}"


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


def ok(r):
    assert r.exit_code == 0, r.output + repr(r.exception)
    return r.output


def arrays(path):
    g = zarr.open_group(str(path), mode="r")
    return {k: g[k][...] for k in g.array_keys()}, dict(g.attrs["jamcli"])


def test_sizes_parse_and_refuse(tmp_path):
    assert config.load().pack.sizes.kind == "bidisperse"
    s = config.load(None, [LOGNORMAL]).pack.sizes
    assert (s.kind, s.width) == ("lognormal", 0.2)
    f = tmp_path / "d.txt"
    f.write_text("# diameters\n1.0\n1.2\n1.4\n1.1\n")
    s = config.load(None, [f"pack.sizes={{file: {f}}}", "pack.N=12"]).pack.sizes
    assert s.kind == "list" and s.values.tolist() == [1.0, 1.2, 1.4, 1.1]
    for bad, what in (
        ("pack.sizes=tridisperse", "is not a size distribution"),
        ("pack.sizes=[1, 0]", "diameters > 0"),
        ("pack.sizes={dist: gauss, width: 0.1}", "dist must be one of"),
        ("pack.sizes={dist: uniform, width: 0}", "width must be"),
        ("pack.sizes={dist: lognormal, width: 2}", "(0, 1]"),
        ("pack.sizes=[1, 1.2, 1.4, 1.6, 1.8]", "equal shares"),
        (f"pack.sizes={{file: {tmp_path / 'none.txt'}}}", "cannot be read"),
    ):
        with pytest.raises(ConfigError, match=None) as e:
            config.load(None, [bad])
        assert what in str(e.value), (bad, str(e.value))


def test_packing_diameters():
    assert np.array_equal(packing_diameters("bidisperse", 12, 5), bidisperse_diameters(12))
    assert packing_diameters("list", 6, 0, [1.0, 1.4]).tolist() == [1.0] * 3 + [1.4] * 3
    a = packing_diameters("uniform", 1000, 3, width=0.5)
    assert 1.0 <= a.min() and a.max() < 1.5 and abs(a.mean() - 1.25) < 0.02
    b = packing_diameters("lognormal", 4000, 3, width=0.2)
    assert abs(np.median(np.log(b))) < 0.02 and abs(np.log(b).std() - 0.2) < 0.01
    # a pure function of the seed; other seeds draw other sizes
    assert np.array_equal(b, packing_diameters("lognormal", 4000, 3, width=0.2))
    assert not np.array_equal(b, packing_diameters("lognormal", 4000, 4, width=0.2))


@pytest.mark.slow
def test_bidisperse_pack_is_bit_identical_to_the_start_commit(tmp_path, monkeypatch):
    monkeypatch.setenv("JAMCLI_IN_PROCESS", "1")
    ok(
        cli(
            "pack",
            *("--set", "pack.N=16", "--set", "pack.packings=2", "--set", "pack.dphi=1e-4"),
            *("-q", "-o", tmp_path / "p.zarr"),
        )
    )
    a, _ = arrays(tmp_path / "p.zarr")
    old = np.load(
        __import__("pathlib").Path(__file__).resolve().parents[1]
        / "data/pack_bidisperse_11cee9f.npz"
    )
    assert sorted(a) == sorted(old.files)
    for k in old.files:
        np.testing.assert_array_equal(a[k], old[k], err_msg=k)
        assert a[k].dtype == old[k].dtype


def _fd_dynamical_matrix(pos, diam, L, backbone, h=1e-7):
    """−∂F/∂x by central differences of the brute-force spring forces, on the backbone."""
    idx = np.flatnonzero(backbone)
    n = idx.size
    D = np.zeros((2 * n, 2 * n))
    for a, i in enumerate(idx):
        for c in range(2):
            p, m = pos.copy(), pos.copy()
            p[i, c] += h
            m[i, c] -= h
            df = (ref.forces(p, diam, L, 0) - ref.forces(m, diam, L, 0))[idx] / (2 * h)
            D[:, 2 * a + c] = -df.ravel()
    return 0.5 * (D + D.T)


@pytest.mark.slow
def test_polydisperse_ensemble_through_pack_modes_deltac_perturb(tmp_path, monkeypatch):
    monkeypatch.setenv("JAMCLI_IN_PROCESS", "1")
    out = ok(
        cli(
            "pack",
            *("--set", "pack.N=16", "--set", "pack.packings=2", "--set", "pack.dphi=1e-4"),
            *("--set", LOGNORMAL, "--set", "pack.seed=3", "-q", "-o", tmp_path / "p.zarr"),
        )
    )
    assert "lognormal width 0.2" in out
    p, _ = arrays(tmp_path / "p.zarr")
    assert p["ok"].all()
    for m, seed in enumerate(p["seed"]):
        d = packing_diameters("lognormal", 16, int(seed), width=0.2)
        np.testing.assert_array_equal(p["diameters"][m], d)
        f = ref.forces(p["positions"][m], d, float(p["box"][m]), 0)
        assert np.sqrt((f**2).sum(1)).max() < 1e-12
        assert ref.packing_fraction(d, float(p["box"][m])) == pytest.approx(p["phi"][m], rel=1e-14)
    # out and back in: the same packings bit for bit (σ kept: the smallest diameter is not 1)
    ok(cli("export", tmp_path / "p.zarr", "-o", tmp_path / "p.gsd"))
    ok(cli("import", tmp_path / "p.gsd", "--unit", "1", "-o", tmp_path / "back.zarr", "-q"))
    back, _ = arrays(tmp_path / "back.zarr")
    for k in ("positions", "diameters", "box", "phi", "energy", "max_force"):
        np.testing.assert_array_equal(back[k], p[k], err_msg=k)
    assert back["ok"].all()
    ok(cli("modes", tmp_path / "p.zarr", "-o", tmp_path / "m.zarr", "-q"))
    mo, _ = arrays(tmp_path / "m.zarr")
    for m in range(2):
        pos, d, L = p["positions"][m], p["diameters"][m], float(p["box"][m])
        lam = np.linalg.eigvalsh(_fd_dynamical_matrix(pos, d, L, ~mo["rattler"][m]))[2:]
        have = mo["present"][m]
        np.testing.assert_allclose(mo["eigenvalue"][m][have], lam[: have.sum()], atol=1e-6)
    ok(cli("deltac", tmp_path / "m.zarr", "-o", tmp_path / "d.zarr", "-q"))
    dc, _ = arrays(tmp_path / "d.zarr")
    for m in range(2):
        pos, d, L = p["positions"][m], p["diameters"][m], float(p["box"][m])
        for k in np.flatnonzero(mo["present"][m])[:6]:
            i, j = dc["pair"][m, k]
            x = pos + dc["sign"][m, k] * dc["delta_c"][m, k] * mo["vectors"][m, k]
            r = x[j] - x[i]
            r -= np.round(r / L) * L
            assert np.hypot(*r) == pytest.approx(0.5 * (d[i] + d[j]), rel=1e-9)
    ok(
        cli(
            "perturb",
            tmp_path / "m.zarr",
            "--deltac",
            tmp_path / "d.zarr",
            *("--set", "perturb.modes=[1, 2]", "--set", "perturb.delta={ratio: [0.1]}"),
            *("--set", "perturb.oscillations=5", "--set", "perturb.record=true"),
            *("-q", "-o", tmp_path / "r.zarr"),
        )
    )
    r, _ = arrays(tmp_path / "r.zarr")
    assert not r["flag"].any() and not r["changed"].any()
    np.testing.assert_allclose(r["A"], 1.0, atol=1e-2)  # harmonic far below δ_c
    # a recorded run exported as frames R⁰ + u(t) (rattlers at R⁰), ê_k attached
    out = ok(cli("export", tmp_path / "r.zarr", "--run", "p1_k2_d0", "-o", tmp_path / "run.xyz"))
    assert "run p1_k2_d0" in out
    from jamcli import formats

    frames = formats.read(tmp_path / "run.xyz").frames
    u = zarr.open_group(str(tmp_path / "r.zarr"), mode="r")["trajectories/p1_k2_d0"][...]
    assert len(frames) == u.shape[0]
    bb = ~mo["rattler"][1]
    L = float(p["box"][1])
    for s in (0, len(frames) - 1):
        x = frames[s].positions
        dx = x[bb] - (p["positions"][1][bb] + u[s])
        dx -= np.round(dx / L) * L
        assert np.abs(dx).max() < 1e-12 and np.array_equal(x[~bb], p["positions"][1][~bb])
    k2 = mo["mode"].tolist().index(2)
    np.testing.assert_array_equal(frames[0].vectors["mode_2"], mo["vectors"][1, k2])
