"""Stores that explain themselves: every stage's store opens with ``xarray.open_zarr`` into a
Dataset without a warning, every array with CF ``long_name`` and ``units``, mode numbers, δ
values and seeds as coordinates, and the values jamcli's own ``open_store`` reads; the
consolidated metadata xarray reads leaves jamcli's damage checks and old stores alone."""

import json
import runpy
import shutil
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from click.testing import CliRunner

from jamcli.cli import main
from jamcli.errors import StoreError
from jamcli.store.check import check_store, describe
from jamcli.store.io import open_store, trajectory_name

N = 12
MODES = (2, 5)
RATIO = (0.5, 2.0)
STAGES = (
    "pack",
    "modes",
    "deltac",
    "perturb",
    "spectrum",
    "scaling",
    "merged",
    "thermal",
    "effective",
)
#: what units the physics gives some arrays (reduced units σ, ε, m)
UNITS = {
    ("modes", "omega"): "sqrt(epsilon/m)/sigma",
    ("modes", "positions"): "sigma",
    ("modes", "eigenvalue"): "epsilon/(m*sigma^2)",
    ("pack", "max_force"): "epsilon/sigma",
    ("deltac", "delta_c"): "sigma",
    ("deltac", "energy_c"): "epsilon",
    ("deltac", "hist_density"): "1/sigma",
    ("scaling", "E_star"): "epsilon",
    ("scaling", "mean_delta_c"): "sigma",
    ("perturb", "A"): "1",
    ("perturb", "amplitude"): "sigma",
    ("perturb", "delta"): "1",  # a δ/δ_c grid
    ("perturb", "dt"): "sigma*sqrt(m/epsilon)",
    ("spectrum", "onset"): "sigma",
    ("spectrum", "omega_grid"): "sqrt(epsilon/m)/sigma",
    ("spectrum", "delta"): "1",
    ("thermal", "sum_uu"): "sigma^2",
    ("thermal", "sum_vv"): "epsilon/m",
    ("thermal", "energy"): "epsilon",
    ("thermal", "level"): "1",  # an E/E* grid
    ("effective", "omega_eff"): "sqrt(epsilon/m)/sigma",
    ("effective", "energy"): "epsilon",
    ("effective", "mean_shift"): "sigma",
    ("effective", "overlap"): "1",
}
#: coordinates each store must have (besides those named as their dimension)
COORDS = {
    "pack": {"seed"},
    "merged": {"seed"},
    "modes": {"mode", "seed"},
    "deltac": {"mode", "seed"},
    "scaling": {"N", "dphi"},
    "perturb": {"packing", "seed", "mode", "delta", "amplitude"},
    "spectrum": {"packing", "seed", "mode", "delta", "amplitude", "omega_grid"},
    "thermal": {"packing", "seed", "mode", "run", "run_level", "run_repeat", "level"},
    "effective": {"packing", "seed", "mode", "run", "run_level", "run_repeat", "level"},
}


def cli(*args):
    r = CliRunner().invoke(main, list(map(str, args)))
    assert r.exit_code == 0, r.output
    return r.output


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """Every stage's store on a tiny ensemble: two pack shards merged, modes, deltac,
    perturb (δ/δ_c grid, recorded), spectrum, scaling over two Δφ, a thermal perturb
    (E/E* grid) and its effective store."""
    d = tmp_path_factory.mktemp("xr")
    s = {k: d / f"{k}.zarr" for k in STAGES + ("shard", "deltac2")}
    pack = ("pack", "--set", f"pack.N={N}", "--set", "pack.workers=1", "-q")
    cli(*pack, "--set", "pack.seed=1", "--set", "pack.packings=1", "-o", s["shard"])
    cli(*pack, "--set", "pack.seed=2", "--set", "pack.packings=1", "-o", s["pack"])
    cli("merge", s["shard"], s["pack"], "-o", s["merged"])
    cli("modes", s["merged"], "-q", "-o", s["modes"])
    cli("deltac", s["modes"], "-q", "-o", s["deltac"])
    cli(
        "perturb",
        s["modes"],
        "--deltac",
        s["deltac"],
        "--set",
        f"perturb.modes={list(MODES)}",
        "--set",
        f"perturb.delta={{ratio: {list(RATIO)}}}",
        "--set",
        "perturb.oscillations=10",
        "--set",
        "perturb.record=true",
        "-q",
        "-o",
        s["perturb"],
    )
    cli("spectrum", s["perturb"], "-o", s["spectrum"])
    cli(
        "perturb",
        s["modes"],
        "--deltac",
        s["deltac"],
        "--set",
        "perturb.initial=thermal",
        "--set",
        "perturb.energy={ratio: [0.01, 1.0]}",
        "--set",
        "perturb.oscillations=20",
        "-q",
        "-o",
        s["thermal"],
    )
    cli("effective", s["thermal"], "-q", "-o", s["effective"])
    p2, m2 = d / "pack2.zarr", d / "modes2.zarr"
    cli(*pack, "--set", "pack.dphi=1e-4", "--set", "pack.packings=1", "-o", p2)
    cli("modes", p2, "-q", "-o", m2)
    cli("deltac", m2, "-q", "-o", s["deltac2"])
    cli("scaling", s["deltac"], s["deltac2"], "-o", s["scaling"])
    return s


def open_quietly(path, **kw):
    """``xarray.open_zarr`` with every warning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return xr.open_zarr(path, **kw)


@pytest.mark.parametrize("stage", STAGES)
def test_store_opens_with_xarray_and_explains_itself(stores, stage):
    ds = open_quietly(stores[stage], consolidated=True)  # refuses a store not consolidated
    g, meta = open_store(stores[stage])
    assert set(ds.variables) == set(g.array_keys())
    for name, v in ds.variables.items():
        a = g[name]
        assert v.dims == tuple(a.metadata.dimension_names), name
        assert isinstance(v.attrs.get("long_name"), str) and v.attrs["long_name"], name
        assert isinstance(v.attrs.get("units"), str) and v.attrs["units"], name
        want = a[...]
        assert v.dtype == want.dtype, name
        np.testing.assert_array_equal(v.values, want, err_msg=name)
    assert COORDS[stage] <= set(ds.coords), set(ds.coords)
    kind = stage if stage in ("merged", "thermal") else meta["stage"]
    for (st, name), units in UNITS.items():
        if st == kind:
            assert ds[name].attrs["units"] == units, (name, ds[name].attrs)


def test_coordinates_carry_the_physics(stores):
    """Aligned by their coordinates, the stores agree with the physics: E_c = ½ ω² δ_c²
    (modes against deltac), δ = (δ/δ_c) δ_c (perturb's grid against its amplitudes)."""
    m, dc = open_quietly(stores["modes"]), open_quietly(stores["deltac"])
    np.testing.assert_array_equal(m.seed, dc.seed)
    assert list(dc.mode.values) == list(range(1, m.sizes["mode"] + 1))
    ec = 0.5 * m.omega**2 * dc.delta_c**2
    np.testing.assert_allclose(ec.values, dc.energy_c.values, rtol=1e-14)
    pt = open_quietly(stores["perturb"])
    assert list(pt.mode.values) == list(MODES) and list(pt.delta.values) == list(RATIO)
    assert list(pt.seed.values) == list(m.seed.values[pt.packing.values])
    sel = dc.delta_c.isel(packing=pt.packing.values).sel(mode=list(MODES))
    np.testing.assert_allclose(
        (pt.delta * sel).transpose(*pt.amplitude.dims).values, pt.amplitude.values, rtol=1e-15
    )
    a = pt.A.sel(mode=MODES[0], delta=RATIO[0]).values  # below δ_c: nearly harmonic
    assert np.all(np.abs(a - 1) < 0.05), a


def test_trajectories_are_named_by_packing_and_mode_number(stores):
    g, _ = open_store(stores["perturb"])
    traj = open_quietly(stores["perturb"], group="trajectories")
    pres = g["present"][...]
    want = {
        trajectory_name(p, k, d)
        for a, p in enumerate(g["packing"][...])
        for j, k in enumerate(g["mode"][...])
        if pres[a, j]
        for d in range(len(RATIO))
    }
    assert set(traj.data_vars) == want and len(want) == pres.sum() * len(RATIO)
    name = sorted(want)[0]
    v = traj[name]
    assert v.attrs["units"] == "sigma" and v.attrs["sample_dt"] > 0
    np.testing.assert_array_equal(v.values, g["trajectories"][name][...])
    out = CliRunner().invoke(main, ["info", str(stores["perturb"])]).output
    assert f"trajectories/  group of {len(want)} arrays" in out and name in out
    assert "[sqrt(epsilon/m)/sigma] eigenfrequency" in out
    assert describe(stores["perturb"])["consolidated"]


def _strip(path):
    """Make ``path`` look like a store written before consolidation: no consolidated metadata
    in the root zarr.json, no ``consolidated`` in the layout, no CF attributes."""
    for zj in path.rglob("zarr.json"):
        doc = json.loads(zj.read_text())
        doc.pop("consolidated_metadata", None)
        if zj.parent == path:
            doc["attributes"]["jamcli"]["layout"].pop("consolidated")
        else:
            doc["attributes"] = {}
        zj.write_text(json.dumps(doc))


def test_a_store_written_before_consolidation_still_works(stores, tmp_path):
    old = tmp_path / "old.zarr"
    shutil.copytree(stores["merged"], old)
    _strip(old)
    g, meta = open_store(old, "pack")
    np.testing.assert_array_equal(
        g["positions"][...], open_store(stores["merged"])[0]["positions"][...]
    )
    assert check_store(old)[1] == [] and describe(old)["damage"] == []
    assert not describe(old)["consolidated"]
    cli("modes", old, "-q", "-o", tmp_path / "m.zarr")  # a downstream stage reads it
    open_quietly(tmp_path / "m.zarr", consolidated=True)


def test_damage_is_still_seen_under_consolidated_metadata(stores, tmp_path):
    bad = tmp_path / "bad.zarr"
    shutil.copytree(stores["deltac"], bad)
    shutil.rmtree(bad / "delta_c")  # the consolidated metadata still lists it
    _, problems = check_store(bad)
    assert "array `delta_c` is missing" in problems
    with pytest.raises(StoreError, match="delta_c"):
        open_store(bad)[0]["delta_c"]
    lost = tmp_path / "lost.zarr"
    shutil.copytree(stores["deltac"], lost)
    doc = json.loads((lost / "zarr.json").read_text())
    del doc["consolidated_metadata"]
    (lost / "zarr.json").write_text(json.dumps(doc))
    assert any("consolidated metadata" in p for p in check_store(lost)[1])


def test_force_replaces_a_consolidated_store_and_old_schemas_are_refused(stores, tmp_path):
    out = tmp_path / "p.zarr"
    shutil.copytree(stores["shard"], out)
    cli(
        "pack",
        "--set",
        f"pack.N={N}",
        "--set",
        "pack.seed=3",
        "--set",
        "pack.packings=1",
        "-q",
        "--force",
        "-o",
        out,
    )
    assert list(open_quietly(out).seed.values) == [3]
    old = tmp_path / "perturb-v2.zarr"
    shutil.copytree(stores["perturb"], old)
    doc = json.loads((old / "zarr.json").read_text())
    doc["attributes"]["jamcli"]["schema"] = 2  # trajectories named by the mode's position
    (old / "zarr.json").write_text(json.dumps(doc))
    with pytest.raises(
        StoreError,
        match=r"schema 2 .*\(reads schema 3: trajectories are "
        "named by packing and mode number",
    ):
        open_store(old, "perturb")


def test_explore_example_reads_a_study(stores, tmp_path, monkeypatch, capsys):
    """examples/explore.py on the stores: ⟨δ_c⟩ as deltac reports it, a figure written."""
    png = tmp_path / "explore.png"
    script = Path(__file__).parent.parent / "examples" / "explore.py"
    monkeypatch.setattr(
        sys, "argv", [str(script), str(stores["deltac"]), str(stores["perturb"]), str(png)]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    mean = open_store(stores["deltac"])[1]["metrics"]["mean_delta_c"]
    assert f"⟨δ_c⟩ = {mean:.4g} sigma" in out
    assert png.stat().st_size > 10_000
