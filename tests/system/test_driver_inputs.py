"""The driver of deltac and perturb (mode and thermal starts) holds no packing's eigenvectors:
its tasks carry ``StoreSlice`` references that the worker reads; those read back exactly the
store's vectors, a replaced or absent store is refused (``NotVisible``), an inlined slice
travels with its data, and workers save their results into the checkpoint themselves."""

import pickle

import numpy as np
import pytest
from click.testing import CliRunner

from jamcli import config
from jamcli.cli import main
from jamcli.stages.deltac import Deltac
from jamcli.stages.perturb import Perturb
from jamcli.stages.thermal import Thermal
from jamcli.store.io import open_store
from jamcli.store.slices import NotVisible, StoreSlice, resolve


def _cli(*args):
    r = CliRunner().invoke(main, list(map(str, args)))
    assert r.exit_code == 0, r.output
    return r.output


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("driver")
    p, m = d / "pack.zarr", d / "modes.zarr"
    _cli("pack", "--set", "pack.N=12", "--set", "pack.packings=3", "-q", "-o", p)
    _cli("modes", p, "--set", "modes.select=1-5", "-q", "-o", m)
    return d, m


def _arrays(args):
    """Every numpy array among a task's arguments (one level deep)."""
    return [a for a in args if isinstance(a, np.ndarray)]


def _stages(d, m):
    yield Deltac(config.load(), str(d / "x.zarr")), (m,)
    yield Perturb(config.load(sets=["perturb.delta=[1e-4]"]), str(d / "y.zarr")), (m,)
    full = d / "full.zarr"
    if not full.exists():
        _cli("modes", d / "pack.zarr", "-q", "-o", full)
    cfg = config.load(sets=["perturb.initial=thermal", "perturb.energy=[1e-8]"])
    yield Thermal(cfg, str(d / "z.zarr")), (full,)


def test_tasks_carry_references_not_vectors(stores):
    d, m = stores
    for stage, paths in _stages(d, m):
        tasks = stage.prepare(*map(str, paths))
        g, _ = open_store(paths[0], "modes")
        assert tasks
        for t in tasks:
            # no (K, N, 2) array: positions (N, 2), diameters, ω, rattlers only
            assert all(a.ndim <= 2 for a in _arrays(t.args)), (stage.name, t.name)
            refs = [a for a in t.args if isinstance(a, StoreSlice)]
            assert len(refs) == 1 and refs[0].name == "vectors"
            assert len(pickle.dumps(t.args)) < 16 * 1024  # references, not data
            vec = refs[0].load()
            row = g["vectors"][refs[0].row]
            present = g["present"][refs[0].row]
            assert vec.ndim == 3 and vec.shape[1:] == row.shape[1:]
            # exactly some of the row's present modes, bit for bit
            idx = [int(np.flatnonzero((row == v).all(axis=(1, 2)))[0]) for v in vec]
            assert all(present[idx]) and idx == sorted(idx)
            np.testing.assert_array_equal(vec, row[idx])
            assert len(resolve(t.args)) == len(t.args)


def test_a_replaced_or_absent_store_is_not_read(stores, tmp_path):
    d, m = stores
    _, meta = open_store(m, "modes")
    good = StoreSlice(str(m), meta["id"], "vectors", 0, slice(0, 2))
    assert good.load().shape[0] == 2
    with pytest.raises(NotVisible, match="another store"):
        StoreSlice(str(m), "0" * 32, "vectors", 0).load()
    with pytest.raises(NotVisible):
        StoreSlice(str(tmp_path / "nowhere.zarr"), meta["id"], "vectors", 0).load()
    moved = pickle.loads(pickle.dumps(good.inline()))  # travels with its data
    moved.path = str(tmp_path / "nowhere.zarr")
    np.testing.assert_array_equal(moved.load(), good.load())
    assert len(pickle.dumps(good)) < 1024


def test_deltac_through_references_equals_direct_physics(stores):
    from jamcli.physics.harmonic.delta_c import critical_amplitudes

    d, m = stores
    out = d / "dc.zarr"
    _cli("deltac", m, "-q", "-o", out)
    g, _ = open_store(m, "modes")
    gd, meta = open_store(out, "deltac")
    assert meta["runtime"]["executor"] == "local"
    for i in range(3):
        have = g["present"][i]
        ref = critical_amplitudes(
            g["positions"][i],
            g["box"][i],
            g["diameters"][i],
            g["vectors"][i][have],
            omega=g["omega"][i][have],
            rattler=g["rattler"][i],
        )
        np.testing.assert_array_equal(gd["delta_c"][i][have], ref["delta_c"])
