"""zarr v3 stores: atomic creation, provenance, checked opening, checkpoints and merging.

Every stage writes one zarr v3 group whose root attribute ``jamcli`` holds
``{stage, schema, version, id, created, wall_seconds, config, inputs: [{path, id}], metrics}``.
Stores are built in a hidden temporary sibling and renamed onto the output path only when the
stage succeeded, so an interrupted run never leaves a half-written store where Make looks.
Finished tasks of long stages are checkpointed in ``OUT.partial/`` and reused by a rerun of
the same command.
"""

import datetime as _dt
import hashlib
import json
import math
import os
import shutil
import uuid
from pathlib import Path

import numpy as np
import zarr

from . import __version__
from .errors import StoreError, UsageError

#: Store layout version of each stage; bump when arrays or their meaning change.
SCHEMA = {"pack": 1, "modes": 1, "deltac": 1, "scaling": 1, "perturb": 1, "spectrum": 1}


def jsonable(obj):
    """Convert numpy scalars/arrays and non-finite floats into plain JSON values."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def fingerprint(obj):
    """Short stable hash of a JSON-able object (used to match checkpoints to a command)."""
    return hashlib.sha256(json.dumps(jsonable(obj), sort_keys=True).encode()).hexdigest()[:16]


class StoreWriter:
    """Build a stage store atomically: ``with StoreWriter(...) as w: w.array(...); w.finish(...)``.

    out: output path; an existing one is refused unless ``force``.
    """

    def __init__(self, out, stage, config, inputs=(), force=False):
        self.out = Path(out)
        if self.out.exists() and not force:
            raise UsageError(f"{self.out} exists; pass --force to overwrite it")
        if not self.out.parent.is_dir():
            raise UsageError(f"output directory {self.out.parent} does not exist")
        self.stage, self.config, self.inputs = stage, config, list(inputs)
        self.tmp = self.out.parent / f".{self.out.name}.tmp-{os.getpid()}"
        self.group = None
        self.finished = False

    def __enter__(self):
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        self.group = zarr.open_group(str(self.tmp), mode="w", zarr_format=3)
        return self

    def array(self, name, data, dims, chunks=None, fill_value=None):
        """Write ``data`` as array ``name`` with dimension names ``dims``."""
        data = np.ascontiguousarray(data)
        if chunks is None:
            chunks = (1,) + data.shape[1:] if data.ndim > 1 else data.shape or (1,)
        chunks = tuple(max(1, min(c, s)) for c, s in zip(chunks, data.shape))
        a = self.group.create_array(name, shape=data.shape, dtype=data.dtype,
                                    chunks=chunks or None, dimension_names=list(dims),
                                    fill_value=fill_value)
        a[...] = data
        return a

    def create(self, name, shape, dtype, dims, chunks, fill_value=None):
        """An empty array to be filled piece by piece (e.g. one packing at a time)."""
        chunks = tuple(max(1, min(c, s)) for c, s in zip(chunks, shape))
        return self.group.create_array(name, shape=tuple(shape), dtype=dtype, chunks=chunks,
                                       dimension_names=list(dims), fill_value=fill_value)

    def finish(self, metrics, wall_seconds, runtime=None):
        """Write provenance and move the store into place. ``runtime``: where the tasks ran
        (``Checkpoint.runtime``: executor, scheduler, workers, per-task [worker, wall s])."""
        self.group.attrs["jamcli"] = jsonable({
            "stage": self.stage, "schema": SCHEMA[self.stage], "version": __version__,
            "id": uuid.uuid4().hex,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "wall_seconds": wall_seconds, "config": self.config, "inputs": self.inputs,
            "metrics": metrics, **({"runtime": runtime} if runtime is not None else {})})
        if self.out.exists():
            trash = self.out.parent / f".{self.out.name}.old-{os.getpid()}"
            os.replace(self.out, trash)
            os.replace(self.tmp, self.out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(self.tmp, self.out)
        self.finished = True

    def __exit__(self, *exc):
        if not self.finished and self.tmp.exists():
            shutil.rmtree(self.tmp, ignore_errors=True)
        return False


def open_store(path, stage=None):
    """Open a jamcli store read-only; check it is one, of ``stage`` (str or tuple), and current.

    Returns (group, meta) with meta the ``jamcli`` attribute dict.
    """
    p = Path(path)
    if not p.exists():
        raise StoreError(f"{p} does not exist")
    try:
        g = zarr.open_group(str(p), mode="r", zarr_format=3)
        meta = g.attrs.get("jamcli")
    except Exception:  # noqa: BLE001 - any failure here means "not a zarr v3 group"
        raise StoreError(f"{p} is not a zarr v3 store") from None
    if not isinstance(meta, dict) or "stage" not in meta:
        raise StoreError(f"{p} is a zarr store but not one written by jamcli")
    wanted = (stage,) if isinstance(stage, str) else stage
    if wanted and meta["stage"] not in wanted:
        raise StoreError(f"{p} is a `{meta['stage']}` store, "
                         f"`{'` or `'.join(wanted)}` needed")
    have = SCHEMA.get(meta["stage"])
    if meta.get("schema") != have:
        raise StoreError(f"{p}: schema {meta.get('schema')} written by jamcli "
                         f"{meta.get('version')}, this is jamcli {__version__} "
                         f"(reads schema {have}); rerun the stage that made it")
    return g, meta


def input_ref(path, meta):
    """Provenance entry of an upstream store."""
    return {"path": str(Path(path).resolve()), "id": meta["id"], "stage": meta["stage"]}


class Checkpoint:
    """Finished tasks of a run, kept in ``OUT.partial/`` until the store is complete.

    ``key`` identifies the command (config minus what does not change task results); a
    checkpoint made under a different key is discarded. Tasks are saved as ``<name>.npz``
    (by the client, or by cluster workers that share the filesystem: it is picklable).
    ``runtime`` is where ``tasks.run_tasks`` last left its tasks' provenance.
    """

    runtime = None

    def __init__(self, out, key):
        self.dir = Path(str(out) + ".partial")
        self.key = key
        stamp = self.dir / "key.json"
        if self.dir.exists():
            try:
                old = json.loads(stamp.read_text())
            except (OSError, ValueError):
                old = None
            if old != key:
                shutil.rmtree(self.dir)
        self.dir.mkdir(exist_ok=True)
        stamp.write_text(json.dumps(key))

    def _path(self, name):
        return self.dir / f"{name}.npz"

    def done(self):
        """Names of the tasks already finished."""
        return {p.stem for p in self.dir.glob("*.npz")}

    def has(self, name):
        return self._path(name).exists()

    def save(self, name, result):
        tmp = self.dir / f".{name}.{uuid.uuid4().hex[:12]}.tmp.npz"  # writers never collide
        np.savez(tmp, **{k: np.asarray(v) for k, v in result.items()})
        os.replace(tmp, self._path(name))

    def load(self, name):
        with np.load(self._path(name), allow_pickle=False) as z:
            return {k: (z[k].item() if z[k].ndim == 0 else z[k]) for k in z.files}

    def clear(self):
        shutil.rmtree(self.dir, ignore_errors=True)


def describe(path):
    """Dict for ``jamcli info``: provenance attribute plus array shapes and dimension names."""
    g, meta = open_store(path)
    arrays = {}
    for name, a in sorted(g.arrays()):
        arrays[name] = {"shape": list(a.shape), "dtype": str(a.dtype),
                        "dims": list(a.metadata.dimension_names or [])}
    return {**meta, "path": str(Path(path).resolve()), "arrays": arrays,
            "ran": runtime_summary(meta.get("runtime"))}


def runtime_summary(rt):
    """One line on where a store's tasks ran (from its ``runtime`` provenance), or None."""
    if not rt:
        return None
    walls = np.array([w for _, w in rt.get("task_log", {}).values()], float)
    where = (f"Dask scheduler {rt['scheduler']}, {rt['workers']} workers "
             f"({rt['workers_used']} used)" if rt["executor"] == "dask"
             else f"this machine, {rt['workers']} worker process(es)")
    text = f"{where}; {rt['tasks']} tasks ({rt['resumed']} from a checkpoint)"
    if walls.size:
        text += (f", task wall median {np.median(walls):.3g} s, max {walls.max():.3g} s, "
                 f"sum {walls.sum():.3g} s in {rt['wall_seconds']:.3g} s")
    return text
