"""Stores: atomic creation, provenance, checked opening, checkpoints, merging."""

import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest
import zarr

from jamcli import __version__
from jamcli.errors import StoreError, UsageError
from jamcli.store.check import check_store, describe
from jamcli.store.io import (
    SCHEMA,
    Checkpoint,
    StoreWriter,
    _chunk_coords,
    check_disjoint_seeds,
    check_output,
    jsonable,
    open_store,
    seeds_of,
)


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


# --- outputs: --force replaces only a jamcli store that is no input -----------------------


def test_force_replaces_a_store_and_leaves_no_trash(tmp_path):
    p = make(tmp_path / "a.zarr")
    first = open_store(p)[1]["id"]
    make(p, force=True)
    assert open_store(p)[1]["id"] != first
    assert sorted(f.name for f in tmp_path.iterdir()) == ["a.zarr"]


@pytest.mark.parametrize("kind", ["file", "user dir", "empty dir", "foreign zarr", "no zarr.json"])
def test_force_never_replaces_what_is_not_a_store(tmp_path, kind):
    out = tmp_path / "x.zarr"
    if kind == "file":
        out.write_text("data")
    elif kind == "user dir":
        out.mkdir()
        (out / "notes.txt").write_text("mine")
    elif kind == "empty dir":
        out.mkdir()
    elif kind == "foreign zarr":
        zarr.open_group(str(out), mode="w", zarr_format=3).attrs["x"] = 1
    else:
        make(out)
        (out / "zarr.json").unlink()
    before = sorted(str(f) for f in tmp_path.rglob("*"))
    with pytest.raises(UsageError, match="not a jamcli store"):
        make(out, force=True)
    assert sorted(str(f) for f in tmp_path.rglob("*")) == before


def test_output_may_not_be_or_contain_an_input(tmp_path):
    p = make(tmp_path / "a.zarr")
    inp = [{"path": str(p), "id": "x", "stage": "pack"}]
    with pytest.raises(UsageError, match="an input of this command"):
        make(tmp_path / "." / "a.zarr", inputs=inp, force=True)
    (tmp_path / "link.zarr").symlink_to(p)
    with pytest.raises(UsageError, match="an input of this command"):
        make(tmp_path / "link.zarr", inputs=inp, force=True)
    with pytest.raises(UsageError, match="inside the zarr store"):
        make(p / "b.zarr", inputs=inp)
    with pytest.raises(UsageError, match="an input of this command"):
        check_output(tmp_path, [p], force=True)


def test_usage_error_mid_write_removes_the_checkpoint_other_failures_keep_it(tmp_path):
    out = tmp_path / "a.zarr"
    for exc, kept in (
        (UsageError("bad δ"), False),
        (RuntimeError("crash"), True),
        (KeyboardInterrupt(), True),
    ):
        with pytest.raises(type(exc)):
            with StoreWriter(out, "pack", {}):
                Checkpoint(out, "k").save("t", {"a": 1})
                raise exc
        assert (tmp_path / "a.zarr.partial").exists() == kept
        assert not list(tmp_path.glob(".a.zarr.tmp-*")) and not out.exists()


def test_stale_writers_are_cleaned(tmp_path):
    q = subprocess.Popen(["true"])
    q.wait()
    dead = q.pid
    out = make(tmp_path / "a.zarr")
    for name in (
        f".a.zarr.tmp-{dead}",
        f".a.zarr.tmp-{os.getppid()}",
        f".b.zarr.tmp-{dead}",
        f".a.zarr.tmp-{dead}.bak",
        f".a.zarr.old-{dead}",
    ):
        (tmp_path / name).mkdir()
    make(out, force=True)
    left = sorted(f.name for f in tmp_path.iterdir())
    assert left == sorted(
        ["a.zarr", f".a.zarr.tmp-{os.getppid()}", f".b.zarr.tmp-{dead}", f".a.zarr.tmp-{dead}.bak"]
    )


# --- damage: every chunk written and checksummed; reads and check_store report it --------


def damaged_store(tmp_path, what):
    p = tmp_path / "a.zarr"
    with StoreWriter(p, "modes", {}) as w:
        w.array("omega", np.arange(12.0).reshape(3, 4), ("packing", "mode"))
        v = w.create("vectors", (3, 4, 2), "f8", ("packing", "mode", "xy"), chunks=(1, 1, 2))
        v[0, :2] = 1.0  # filled piece by piece: the other chunks are never written
        w.finish({}, 0.0)
    if what == "chunk":
        (p / "omega" / "c" / "1" / "0").unlink()
    elif what == "bitflip":
        f = p / "omega" / "c" / "2" / "0"
        b = bytearray(f.read_bytes())
        b[len(b) // 2] ^= 0x01
        f.write_bytes(bytes(b))
    elif what == "array":
        shutil.rmtree(p / "omega")
    return p


def test_every_chunk_is_written(tmp_path):
    p = damaged_store(tmp_path, None)
    assert len(list((p / "vectors" / "c").rglob("*"))) >= 12  # 3 × 4 chunks + dirs
    g, _ = open_store(p)
    assert g["vectors"][2, 3].tolist() == [0.0, 0.0]
    meta, problems = check_store(p)
    assert problems == [] and meta["chunks_read"] == 3 + 12


@pytest.mark.parametrize(
    "what, text",
    [
        ("chunk", "chunk 1/0 of array `omega` is missing"),
        ("bitflip", "`omega` has an unreadable chunk"),
        ("array", "`omega` is missing"),
    ],
)
def test_damage_is_a_store_error_naming_it(tmp_path, what, text):
    p = damaged_store(tmp_path, what)
    g, _ = open_store(p)
    with pytest.raises(StoreError, match=re.escape(text)) as ei:
        g["omega"][...]
    assert "rerun `jamcli modes`" in str(ei.value) and ei.value.exit_code == 2
    assert g["vectors"][0, 0].tolist() == [1.0, 1.0]  # the sound parts still read
    _, problems = check_store(p)
    assert len(problems) == 1 and "omega" in problems[0]
    assert describe(p)["damage"] == (["array `omega` is missing"] if what == "array" else [])


def test_chunk_coords_of_a_selection():
    coords = lambda sel: sorted(_chunk_coords(sel, (5, 4), (2, 3)))  # noqa: E731
    assert coords(...) == [(i, j) for i in range(3) for j in range(2)]
    assert coords((1, 3)) == [(0, 1)]
    assert coords((-1,)) == [(2, 0), (2, 1)]
    assert coords((slice(1, 3), slice(None, 2))) == [(0, 0), (1, 0)]
    assert coords((slice(0, 5, 4), ...)) == [(0, 0), (0, 1), (2, 0), (2, 1)]
    assert coords(slice(3, 3)) == []
    assert coords(([0, 4], 0)) == [(0, 0), (1, 0), (2, 0)]  # fancy: every chunk of the axis


def test_missing_root_metadata(tmp_path):
    p = make(tmp_path / "a.zarr")
    (p / "zarr.json").unlink()
    with pytest.raises(StoreError, match="root zarr.json is missing"):
        open_store(p)
    (tmp_path / "empty").mkdir()
    with pytest.raises(StoreError, match="not a zarr v3 store"):
        open_store(tmp_path / "empty")


def test_seeds_of_merged_and_plain_stores(tmp_path):
    p = tmp_path / "d.zarr"
    with StoreWriter(p, "deltac", {"pack": {"seed": 7, "packings": 3}}) as w:
        w.array("ok", np.ones(3, bool), ("packing",))
        w.finish({}, 0.0)
    g, meta = open_store(p)
    assert seeds_of(g, meta).tolist() == [7, 8, 9]
    assert seeds_of(g, {**meta, "metrics": {"seeds": [1, 5, 9]}}).tolist() == [1, 5, 9]
    with pytest.raises(UsageError, match=r"seed\(s\) 8 \(in a and b\)"):
        check_disjoint_seeds(["a", "b"], [np.array([7, 8]), np.array([8, 9])])


def test_output_that_appears_during_the_run_is_not_replaced(tmp_path):
    from jamcli.errors import RunError

    out = tmp_path / "a.zarr"
    with pytest.raises(RunError, match="appeared while the stage ran"):
        with StoreWriter(out, "pack", {}) as w:
            Checkpoint(out, "k").save("t", {"a": 1})
            out.mkdir()
            (out / "theirs.txt").write_text("x")
            w.array("x", np.zeros(3), ("packing",))
            w.finish({}, 0.0)
    assert (out / "theirs.txt").read_text() == "x"  # left alone, and the work kept:
    assert (tmp_path / "a.zarr.partial" / "t.npz").exists()
    assert not list(tmp_path.glob(".a.zarr.tmp-*"))
