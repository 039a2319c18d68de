"""Stores: atomic creation, provenance, checked opening, checkpoints, merging."""

import json

import numpy as np
import pytest
import zarr

from jamcli import __version__
from jamcli.errors import StoreError, UsageError
from jamcli.store import SCHEMA, Checkpoint, StoreWriter, describe, jsonable, open_store


def make(path, stage="pack", **kw):
    with StoreWriter(path, stage, {"pack": {"N": 4}}, **kw) as w:
        w.array("x", np.arange(6.0).reshape(2, 3), ("packing", "mode"))
        w.finish({"err": np.float64(1e-3), "bad": float("nan")}, 0.5)
    return path


def test_roundtrip_and_provenance(tmp_path):
    p = make(tmp_path / "a.zarr")
    g, meta = open_store(p, "pack")
    assert meta["stage"] == "pack" and meta["schema"] == SCHEMA["pack"]
    assert meta["version"] == __version__ and meta["metrics"]["bad"] == "nan"
    assert g["x"].metadata.dimension_names == ("packing", "mode")
    d = describe(p)
    assert d["arrays"]["x"]["shape"] == [2, 3]
    json.dumps(d)


def test_failed_write_leaves_nothing(tmp_path):
    out = tmp_path / "a.zarr"
    with pytest.raises(RuntimeError):
        with StoreWriter(out, "pack", {}) as w:
            w.array("x", np.zeros(3), ("packing",))
            raise RuntimeError("interrupted")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_existing_output_refused_unless_force(tmp_path):
    p = make(tmp_path / "a.zarr")
    with pytest.raises(UsageError, match="--force"):
        make(p)
    make(p, force=True)
    assert open_store(p)[1]["stage"] == "pack"


def test_wrong_stage_foreign_missing_and_old_schema(tmp_path):
    p = make(tmp_path / "a.zarr")
    with pytest.raises(StoreError, match="is a `pack` store, `modes` needed"):
        open_store(p, "modes")
    with pytest.raises(StoreError, match="does not exist"):
        open_store(tmp_path / "nope.zarr")
    zarr.open_group(str(tmp_path / "foreign.zarr"), mode="w", zarr_format=3)
    with pytest.raises(StoreError, match="not one written by jamcli"):
        open_store(tmp_path / "foreign.zarr")
    (tmp_path / "file.zarr").write_text("hello")
    with pytest.raises(StoreError):
        open_store(tmp_path / "file.zarr")
    g = zarr.open_group(str(p), mode="a", zarr_format=3)
    meta = dict(g.attrs["jamcli"])
    meta.update(schema=SCHEMA["pack"] + 1, version="9.9")
    g.attrs["jamcli"] = meta
    with pytest.raises(StoreError, match=r"schema \d+ written by jamcli 9.9, this is jamcli"):
        open_store(p)


def test_checkpoint_resume_and_key_change(tmp_path):
    out = tmp_path / "a.zarr"
    c = Checkpoint(out, "k1")
    c.save("t1", {"a": np.arange(3), "b": 2.5})
    c2 = Checkpoint(out, "k1")
    assert c2.done() == {"t1"}
    r = c2.load("t1")
    assert r["b"] == 2.5 and list(r["a"]) == [0, 1, 2]
    c3 = Checkpoint(out, "k2")  # a different command: old results are not reused
    assert c3.done() == set()
    c3.clear()
    assert not (tmp_path / "a.zarr.partial").exists()


def test_jsonable():
    assert jsonable({"a": np.int64(3), "b": np.array([1.0, np.inf])}) == {"a": 3, "b": [1.0, "inf"]}
