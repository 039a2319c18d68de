"""``modes`` with {lowest: K} / {window} on a pack store: the dense and the sparse solver give
the same stores (mode axis, present, degenerate, ω) and the same δ_c downstream."""

import numpy as np
import pytest
from click.testing import CliRunner

from jamcli.cli import main
from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.physics.interactions.potentials import SPRING
from jamcli.store.io import open_store


def _cli(*args):
    r = CliRunner().invoke(main, list(map(str, args)))
    assert r.exit_code == 0, r.output
    return r.output


@pytest.fixture(scope="module")
def pack_store(tmp_path_factory):
    d = tmp_path_factory.mktemp("sel")
    p = d / "pack.zarr"
    _cli(
        "pack",
        "--set",
        "pack.N=40",
        "--set",
        "pack.packings=2",
        "--set",
        "pack.dphi=1e-3",
        "-q",
        "-o",
        p,
    )
    return d, p


@pytest.mark.slow
@pytest.mark.parametrize("select", ["{lowest: 6}", "{window: [0.4, 0.7]}"])
def test_stage_dense_and_sparse_stores_agree(pack_store, select):
    d, p = pack_store
    g = {}
    for solver in ("dense", "sparse"):
        m, dc = d / f"m-{solver}.zarr", d / f"d-{solver}.zarr"
        out = _cli(
            "modes",
            p,
            "--set",
            f"modes.select={select}",
            "--set",
            f"modes.solver={solver}",
            "-q",
            "-o",
            m,
            "--force",
        )
        assert f"2 {solver})" in out.splitlines()[0]
        _cli("deltac", m, "-q", "-o", dc, "--force")
        g[solver] = open_store(m, "modes")[0], open_store(dc, "deltac")[0]
    (md, dd), (ms, ds) = g["dense"], g["sparse"]
    for k in ("mode", "present", "degenerate", "n_modes"):
        np.testing.assert_array_equal(md[k][...], ms[k][...])
    np.testing.assert_allclose(ms["omega"][...], md["omega"][...], rtol=1e-10)
    nd = md["present"][...] & ~md["degenerate"][...]
    np.testing.assert_allclose(ds["delta_c"][...][nd], dd["delta_c"][...][nd], rtol=1e-9)
    # the mode numbers are those of the full spectrum
    gp = open_store(p, "pack")[0]
    for i in range(2):
        full = normal_modes(gp["positions"][i], gp["box"][i], gp["diameters"][i], SPRING)
        have = ms["present"][i]
        k = ms["mode"][...][have] - 1
        np.testing.assert_allclose(ms["omega"][i][have], full["omega"][k], rtol=1e-10)


@pytest.mark.slow
def test_partial_spectrum_means_are_labelled_and_refused_by_scaling(pack_store):
    d, p = pack_store
    m, dc = d / "m-low.zarr", d / "d-low.zarr"
    _cli("modes", p, "--set", "modes.select={lowest: 4}", "-q", "-o", m, "--force")
    out = _cli("deltac", m, "-q", "-o", dc, "--force")
    assert "not an all-mode mean" in out.splitlines()[0]
    meta = open_store(dc, "deltac")[1]["metrics"]
    assert meta["all_modes"] is False and meta["modes_missing"] > 0
    r = CliRunner().invoke(main, ["scaling", str(dc), "-o", str(d / "s.zarr")])
    assert r.exit_code == 2 and "part of the spectrum" in r.output
    assert len(r.output.strip().splitlines()) == 1
