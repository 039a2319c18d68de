"""zarr v3 stores: atomic creation, provenance, checked reading, damage checks, checkpoints.

Every stage writes one zarr v3 group whose root attribute ``jamcli`` holds
``{stage, schema, version, id, created, wall_seconds, config, inputs: [{path, id}], metrics,
layout}`` (``layout``: the arrays and subgroups written, so that a missing one is seen).
Stores are built in a hidden temporary sibling ``.OUT.tmp-PID`` and renamed onto the output
path only when the stage succeeded, so an interrupted run never leaves a half-written store
where Make looks; ``--force`` replaces only a jamcli store that is not an input of the command.
Finished tasks of long stages are checkpointed in ``OUT.partial/`` and reused by a rerun of
the same command (a usage error discovered mid-run removes them: a rerun would fail alike).

Every chunk is written (also one equal to the fill value) with a checksummed zstd codec, so a
missing chunk file or a corrupted one is damage, never silently read as the fill value:
reading through ``open_store`` raises a ``StoreError`` naming the array and what to do, and
``store.check.check_store`` (``jamcli info --check``) reads every chunk.

Stores explain themselves: every array has CF ``long_name``/``units`` (``variables``) and
``dimension_names``; coordinates (mode numbers, δ values, seeds) are named as their dimension
or listed in a ``coordinates`` attribute; the metadata is consolidated into the root
``zarr.json`` at ``finish``, so ``xarray.open_zarr(path)`` opens a Dataset without a warning or
a listing. jamcli reads the members' own metadata (``use_consolidated=False``): its damage
checks see the files as they are, and stores written before consolidation read alike.
"""

import datetime as _dt
import hashlib
import itertools
import json
import math
import os
import re
import shutil
import uuid
import warnings
from pathlib import Path

import numpy as np
import zarr
from zarr.codecs import ZstdCodec

from .. import __version__
from ..errors import RunError, StoreError, UsageError
from ..stages.registry import STAGES
from .variables import AUX_COORDS, attributes, delta_attributes, trajectory_attributes

# zarr skips chunks equal to the fill value unless told otherwise; a store with every chunk
# present lets a missing chunk file be recognised as damage
zarr.config.set({"array.write_empty_chunks": True})
#: zstd with its frame checksum: a corrupted chunk fails to decode instead of reading wrong.
COMPRESSOR = ZstdCodec(level=0, checksum=True)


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


# ----------------------------------------------------------------------------- output paths


def _root_attrs(path):
    """The root ``zarr.json`` of ``path`` as a dict, or None if it is missing or unreadable."""
    try:
        doc = json.loads((Path(path) / "zarr.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _not_a_store(path):
    """Why ``path`` (which exists) is not a jamcli store, or '' if it is one (damaged or not)."""
    p = Path(path)
    if not p.is_dir():
        return "a file"
    doc = _root_attrs(p)
    if doc is None:
        n = sum(1 for _ in itertools.islice(p.iterdir(), 1000))
        return (
            "an empty directory"
            if n == 0
            else f"a directory ({n} {'entry' if n == 1 else 'entries'}, no zarr.json)"
        )
    meta = doc.get("attributes", {}).get("jamcli") if doc.get("node_type") == "group" else None
    if not isinstance(meta, dict) or "stage" not in meta:
        return "a zarr store not written by jamcli"
    return ""


def check_output(out, inputs=(), force=False, missing_parent_ok=False):
    """Refuse an output path whose writing would lose data; return it as a ``Path``.

    out may be new, or (with ``force``) an existing jamcli store that is not one of ``inputs``
    (paths, compared resolved; an output containing an input is refused too). Anything else
    that exists there — a file, a directory, a foreign zarr store — is left intact. An
    output inside a zarr store is refused. ``missing_parent_ok``: the caller creates it.
    """
    out = Path(out)
    parent = out.parent
    if not parent.exists() and not missing_parent_ok:
        raise UsageError(f"output directory {parent} does not exist")
    if parent.exists() and not parent.is_dir():
        raise UsageError(f"{parent} is not a directory, so {out} cannot be written")
    res = out.resolve()
    for inp in inputs:
        ip = Path(inp).resolve()
        if ip == res or ip.is_relative_to(res):
            raise UsageError(
                f"{out} is (or contains) an input of this command ({inp}); "
                "write the output to another path"
            )
    for anc in res.parents:
        if (anc / "zarr.json").is_file():
            raise UsageError(f"{out} is inside the zarr store {anc}; choose a path outside it")
    if os.path.lexists(out):
        what = _not_a_store(out)
        if what:
            raise UsageError(
                f"{out} exists and is {what}, not a jamcli store: refusing to "
                "replace it (choose another output, or remove it yourself)"
            )
        if not force:
            raise UsageError(f"{out} exists; pass --force to replace it")
    return out


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def clean_stale(out):
    """Remove what killed writers of ``out`` left: ``.NAME.tmp-PID`` and ``.NAME.old-PID``
    directories whose PID is no longer alive (only that naming pattern, only for this
    output). An ``.old`` store whose replacement never arrived is put back in place."""
    out = Path(out)
    pat = re.compile(rf"^\.{re.escape(out.name)}\.(tmp|old)-(\d+)$")
    try:
        entries = list(out.parent.iterdir())
    except OSError:
        return
    for e in entries:
        m = pat.match(e.name)
        if not m or not e.is_dir() or e.is_symlink():
            continue
        pid = int(m.group(2))
        if pid == os.getpid() or _pid_alive(pid):
            continue
        if m.group(1) == "old" and not os.path.lexists(out) and not _not_a_store(e):
            os.replace(e, out)
        else:
            shutil.rmtree(e, ignore_errors=True)


class StoreWriter:
    """Build a stage store atomically: ``with StoreWriter(...) as w: w.array(...); w.finish(...)``.

    out: output path, checked by ``check_output`` against ``inputs`` (provenance dicts with a
    ``path``) and ``force``. A ``UsageError`` raised inside the ``with`` block also removes the
    ``OUT.partial/`` checkpoint; any other failure keeps it for a rerun to resume.
    """

    def __init__(self, out, stage, config, inputs=(), force=False):
        self.stage, self.config, self.inputs = stage, config, list(inputs)
        clean_stale(out)
        self.out = check_output(out, [i["path"] for i in self.inputs], force)
        self.force = force
        self.tmp = self.out.parent / f".{self.out.name}.tmp-{os.getpid()}"
        self.partial = Path(str(self.out) + ".partial")
        self.group = self._traj = None
        self.finished = False
        try:  # a read-only directory is a usage error, found before any work is done
            if self.tmp.exists():
                shutil.rmtree(self.tmp)
            self.tmp.mkdir()
            self.tmp.rmdir()
        except OSError as exc:
            raise UsageError(
                f"cannot write in {self.out.parent.resolve()}: "
                f"{exc.strerror or exc}; choose another output"
            ) from None

    def __enter__(self):
        self.group = zarr.open_group(str(self.tmp), mode="w", zarr_format=3)
        return self

    def array(self, name, data, dims, chunks=None, fill_value=None, attrs=None):
        """Write ``data`` as array ``name`` with dimension names ``dims``. ``attrs``: its own
        attributes (kept by ``finish``, which adds long_name and units from ``variables``)."""
        data = np.ascontiguousarray(data)
        if chunks is None:
            chunks = (1,) + data.shape[1:] if data.ndim > 1 else data.shape or (1,)
        chunks = tuple(max(1, min(c, s)) for c, s in zip(chunks, data.shape))
        a = self.create(name, data.shape, data.dtype, dims, chunks, fill_value, attrs)
        a[...] = data
        return a

    def create(self, name, shape, dtype, dims, chunks, fill_value=None, attrs=None, group=None):
        """An empty array to be filled piece by piece (e.g. one packing at a time)."""
        chunks = tuple(max(1, min(c, s)) for c, s in zip(chunks, shape))
        return (self.group if group is None else group).create_array(
            name,
            shape=tuple(shape),
            dtype=dtype,
            chunks=chunks or None,
            dimension_names=list(dims),
            fill_value=fill_value,
            compressors=COMPRESSOR,
            attributes=jsonable(attrs) if attrs else None,
        )

    def _trajectories(self):
        if self._traj is None:
            self._traj = self.group.require_group("trajectories")
        return self._traj

    def trajectory(self, packing, mode, d, samples, sample_dt):
        """Write one recorded run into the ``trajectories`` group, as ``trajectory_name``.

        samples (n_s, N′, 2) displacements u(t) = R(t) − R⁰ [σ] of the backbone disks, taken
        every ``sample_dt`` [σ√(m/ε)]. Its dimensions are its own (``<name>_sample``,
        ``p<packing>_backbone``, ``xy``): runs differ in length and packings in N′."""
        name = trajectory_name(packing, mode, d)
        s = np.ascontiguousarray(samples, dtype=np.float64)
        dims = (f"{name}_sample", f"p{int(packing)}_backbone", "xy")
        a = self.create(
            name,
            s.shape,
            s.dtype,
            dims,
            s.shape,
            group=self._trajectories(),
            attrs=trajectory_attributes(sample_dt),
        )
        a[...] = s
        return a

    def finish(self, metrics, wall_seconds, runtime=None):
        """Write provenance and move the store into place. ``runtime``: where the tasks ran
        (``Checkpoint.runtime``: executor, scheduler, workers, per-task [worker, wall s])."""
        _explain(self.group, self.stage, metrics)
        self.group.attrs["jamcli"] = jsonable(
            {
                "stage": self.stage,
                "schema": STAGES[self.stage].schema,
                "version": __version__,
                "id": uuid.uuid4().hex,
                "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                "wall_seconds": wall_seconds,
                "config": self.config,
                "inputs": self.inputs,
                "metrics": metrics,
                "layout": {**_layout(self.group), "consolidated": True},
                **({"runtime": runtime} if runtime is not None else {}),
            }
        )
        _fill_unwritten(self.group, self.tmp)
        _consolidate(self.tmp)
        if os.path.lexists(self.out):
            what = _not_a_store(self.out)
            if what or not self.force:  # appeared while this stage ran
                left = kept(self.partial) or "no finished task is kept"
                raise RunError(
                    f"{self.out} appeared while the stage ran ({what or 'a store'}: "
                    f"another run?); nothing written — {left}"
                )
            trash = self.out.parent / f".{self.out.name}.old-{os.getpid()}"
            os.replace(self.out, trash)
            try:
                os.replace(self.tmp, self.out)
            except BaseException:
                os.replace(trash, self.out)
                raise
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(self.tmp, self.out)
        self.finished = True

    def __exit__(self, exc_type, exc, tb):
        if not self.finished and self.tmp.exists():
            shutil.rmtree(self.tmp, ignore_errors=True)
        if exc_type is not None and issubclass(exc_type, UsageError) and self.partial.is_dir():
            shutil.rmtree(self.partial, ignore_errors=True)
        return False


def _chunk_grid(a):
    """Every chunk coordinate of zarr array ``a``."""
    return itertools.product(*(range(-(-n // c)) for n, c in zip(a.shape, a.chunks)))


def _chunk_region(a, coords):
    return tuple(slice(i * c, min((i + 1) * c, n)) for i, c, n in zip(coords, a.chunks, a.shape))


def _fill_unwritten(group, root):
    """Write the fill value into every chunk of ``group``'s arrays never written (an array
    filled piece by piece), so that the finished store holds every chunk file."""
    for _, a in group.members(max_depth=None):
        if not isinstance(a, zarr.Array):
            continue
        enc = a.metadata.chunk_key_encoding
        for coords in _chunk_grid(a):
            if not os.path.exists(os.path.join(root, a.path, enc.encode_chunk_key(coords))):
                a[_chunk_region(a, coords)] = a.fill_value


def trajectory_name(packing, mode, d):
    """Name of a recorded run in a store's ``trajectories`` group: ``p<packing>_k<k>_d<d>``
    with the packing's index (the store's ``packing`` coordinate), the mode NUMBER k (the
    ``mode`` coordinate, not its position in the selection) and the δ index d."""
    return f"p{int(packing)}_k{int(mode)}_d{int(d)}"


def _explain(group, stage, metrics):
    """Give every top-level array of ``group`` (a ``stage`` store) CF ``long_name`` and
    ``units`` (``variables``; attributes already set are kept) and ``coordinates``: the
    ``AUX_COORDS`` present whose dimensions are among its own."""
    arrays = dict(group.arrays())
    dims = {n: tuple(a.metadata.dimension_names or ()) for n, a in arrays.items()}
    aux = [c for c in AUX_COORDS if c in arrays]
    for name, a in arrays.items():
        new = attributes(stage, name)
        if name == "delta" and "delta_kind" in metrics:  # the perturb δ grid: by its kind
            new = delta_attributes(metrics["delta_kind"])
        if dims[name] != (name,) and name not in aux:
            crd = [c for c in aux if set(dims[c]) <= set(dims[name])]
            if crd:
                new["coordinates"] = " ".join(crd)
        new = {k: v for k, v in new.items() if k not in a.attrs}
        if new:
            a.attrs.update(new)


def _consolidate(root):
    """Consolidate the metadata of the store at ``root`` into its root ``zarr.json`` (what
    ``xarray.open_zarr`` reads; zarr notes that v3 has no standard for it yet)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Consolidated metadata", UserWarning)
        zarr.consolidate_metadata(str(root), zarr_format=3)


def _layout(group):
    """What a finished store holds: its top-level arrays, and the array count of each
    subgroup; ``complete_chunks`` marks that every chunk was written."""
    groups = {
        name: sum(1 for _, n in sub.members(max_depth=None) if isinstance(n, zarr.Array))
        for name, sub in group.groups()
    }
    return {"arrays": sorted(group.array_keys()), "groups": groups, "complete_chunks": True}


# ----------------------------------------------------------------------------- reading


def _damaged(path, stage, what):
    if not stage:
        return StoreError(f"{path} is damaged: {what}; remake it with the stage that made it")
    return StoreError(
        f"{path} is damaged: {what}; rerun `jamcli {stage}` to remake it "
        f"(`jamcli info --check {path}` lists all damage)"
    )


def _chunk_coords(sel, shape, chunks):
    """Chunk grid coordinates a selection ``sel`` of an array reads (all of them for any
    selection other than integers, slices and Ellipsis)."""
    sel = sel if isinstance(sel, tuple) else (sel,)
    if any(s is Ellipsis for s in sel):
        i = next(k for k, s in enumerate(sel) if s is Ellipsis)
        sel = sel[:i] + (slice(None),) * (len(shape) - len(sel) + 1) + sel[i + 1 :]
    sel = sel + (slice(None),) * (len(shape) - len(sel))
    ranges = []
    for s, n, c in zip(sel, shape, chunks):
        if isinstance(s, int | np.integer):
            ranges.append([(int(s) % n if n else 0) // c])
        elif isinstance(s, slice):
            idx = range(*s.indices(n))
            ranges.append(
                sorted({i // c for i in idx})
                if idx.step != 1
                else range(idx.start // c, (idx.stop - 1) // c + 1)
                if idx
                else []
            )
        else:
            ranges.append(range(-(-n // c)))
    return itertools.product(*ranges)


class StoreArray:
    """A zarr array of a store opened by ``open_store``: reading a missing or undecodable
    chunk raises a ``StoreError`` naming the array (everything else is the zarr array's)."""

    def __init__(self, array, store):
        self._a, self._s = array, store

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._a, name)

    def __len__(self):
        return len(self._a)

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self[...], dtype=dtype)

    def __repr__(self):
        return repr(self._a)

    def _chunk_file(self, coords):
        key = self._a.metadata.chunk_key_encoding.encode_chunk_key(tuple(coords))
        return os.path.join(self._s.root, self._a.path, key)

    def missing_chunk(self, coords):
        """Key of the first chunk among ``coords`` whose file is missing, or None."""
        for c in coords:
            if not os.path.exists(self._chunk_file(c)):
                return "/".join(map(str, c)) or "0"
        return None

    def __getitem__(self, sel):
        a, s = self._a, self._s
        if s.complete_chunks:
            gone = self.missing_chunk(_chunk_coords(sel, a.shape, a.chunks))
            if gone is not None:
                raise _damaged(s.path, s.stage, f"chunk {gone} of array `{a.path}` is missing")
        try:
            return a[sel]
        except (IndexError, TypeError):
            raise
        except Exception as exc:  # noqa: BLE001 - codec errors have no common type
            raise _damaged(
                s.path,
                s.stage,
                f"array `{a.path}` has an unreadable chunk ({type(exc).__name__}: {exc})",
            ) from None


class StoreGroup:
    """A zarr group of a store opened by ``open_store``: a missing member raises a
    ``StoreError``; arrays come back as ``StoreArray``. Attributes are the zarr group's."""

    def __init__(self, group, path, stage, root, complete_chunks):
        self._g = group
        self.path, self.stage, self.root, self.complete_chunks = path, stage, root, complete_chunks

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._g, name)

    def __contains__(self, key):
        return key in self._g

    def __iter__(self):
        return iter(self._g)

    def __len__(self):
        return len(self._g)

    def __repr__(self):
        return repr(self._g)

    def _wrap(self, node):
        if isinstance(node, zarr.Array):
            return StoreArray(node, self)
        return StoreGroup(node, self.path, self.stage, self.root, self.complete_chunks)

    def __getitem__(self, key):
        try:
            node = self._g[key]
        except KeyError:
            where = f"{self._g.path}/{key}" if self._g.path else key
            raise _damaged(self.path, self.stage, f"`{where}` is missing") from None
        except Exception as exc:  # noqa: BLE001 - unreadable member metadata
            raise _damaged(
                self.path,
                self.stage,
                f"the metadata of `{key}` is unreadable ({type(exc).__name__})",
            ) from None
        return self._wrap(node)

    def arrays(self):
        for name, a in self._g.arrays():
            yield name, StoreArray(a, self)

    def groups(self):
        for name, g in self._g.groups():
            yield name, self._wrap(g)


def _open_root(path):
    """(zarr group, jamcli attribute) of the store at ``path``; StoreError if it is none."""
    p = Path(path)
    if not p.exists():
        raise StoreError(f"{p} does not exist")
    if not p.is_dir():
        raise StoreError(f"{p} is a file, not a zarr store")
    zj = p / "zarr.json"
    if not zj.exists():
        if any(p.glob("*/zarr.json")):
            raise _damaged(p, None, "its root zarr.json is missing (the arrays are there)")
        raise StoreError(f"{p} is not a zarr v3 store (no zarr.json)")
    doc = _root_attrs(p)
    if doc is None:
        raise _damaged(p, None, "its root zarr.json is unreadable")
    try:
        g = zarr.open_group(str(p), mode="r", zarr_format=3, use_consolidated=False)
        meta = g.attrs.get("jamcli")
    except Exception:  # noqa: BLE001 - any failure here means "not a zarr v3 group"
        raise StoreError(f"{p} is not a zarr v3 store") from None
    if not isinstance(meta, dict) or "stage" not in meta:
        raise StoreError(f"{p} is a zarr store but not one written by jamcli")
    return g, meta


def open_store(path, stage=None):
    """Open a jamcli store read-only; check it is one, of ``stage`` (str or tuple), and current.

    Returns (group, meta): a ``StoreGroup`` whose reads fail with a ``StoreError`` naming any
    damage, and the ``jamcli`` attribute dict.
    """
    p = Path(path)
    g, meta = _open_root(p)
    wanted = (stage,) if isinstance(stage, str) else stage
    if wanted and meta["stage"] not in wanted:
        raise StoreError(f"{p} is a `{meta['stage']}` store, `{'` or `'.join(wanted)}` needed")
    spec = STAGES.get(meta["stage"])
    have = spec.schema if spec else None
    if meta.get("schema") != have:
        why = spec.schema_note if spec else ""
        raise StoreError(
            f"{p}: schema {meta.get('schema')} written by jamcli "
            f"{meta.get('version')}, this is jamcli {__version__} "
            f"(reads schema {have}{': ' + why if why else ''}); "
            "rerun the stage that made it"
        )
    complete = bool(meta.get("layout", {}).get("complete_chunks"))
    return StoreGroup(g, p, meta["stage"], str(p.resolve()), complete), meta


def input_ref(path, meta):
    """Provenance entry of an upstream store."""
    return {"path": str(Path(path).resolve()), "id": meta["id"], "stage": meta["stage"]}


def seeds_of(g, meta):
    """Seed of each packing (M,) int64: the ``seed`` array, else ``metrics.seeds`` (merged
    stores), else ``pack.seed`` + 0 … M−1 from the provenance."""
    if "seed" in g.array_keys():
        return np.asarray(g["seed"][...], np.int64)
    if "seeds" in meta.get("metrics", {}):
        return np.asarray(meta["metrics"]["seeds"], np.int64)
    pk = meta["config"]["pack"]
    return pk["seed"] + np.arange(int(g["ok"].shape[0]), dtype=np.int64)


def check_disjoint_seeds(paths, seeds, what="shards"):
    """Refuse a seed that appears in more than one store, naming it and the stores.

    paths: store paths; seeds: matching (M_i,) seed arrays (``seeds_of``)."""
    where = {}
    for p, ss in zip(paths, seeds):
        for s in np.asarray(ss).tolist():
            where.setdefault(s, []).append(str(p))
    dup = {s: ps for s, ps in where.items() if len(ps) > 1}
    if dup:
        shown = sorted(dup)[:8]
        more = f" and {len(dup) - len(shown)} more" if len(dup) > len(shown) else ""
        raise UsageError(
            f"{what} overlap: seed(s) "
            + ", ".join(f"{s} (in {' and '.join(dup[s])})" for s in shown)
            + more
            + "; give each packing once"
        )


def kept(partial):
    """What the checkpoint directory ``partial`` holds, for a message ("3 finished tasks are
    kept in …/p.zarr.partial (1.4 MB)"), or None if it holds no finished task (or is gone)."""
    try:
        files = [f for f in Path(partial).glob("*.npz") if not f.name.startswith(".")]
        size = sum(f.stat().st_size for f in files)
    except OSError:
        return None
    if not files:
        return None
    n = len(files)
    return (
        f"{n} finished task{'s are' if n > 1 else ' is'} kept in {Path(partial).resolve()} "
        f"({size / 1e6:.2g} MB)"
    )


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
        self._stamp()

    def _stamp(self):
        self.dir.mkdir(exist_ok=True)
        (self.dir / "key.json").write_text(json.dumps(self.key))

    def _path(self, name):
        return self.dir / f"{name}.npz"

    def done(self):
        """Names of the tasks already finished."""
        return {p.stem for p in self.dir.glob("*.npz") if not p.name.startswith(".")}

    def has(self, name):
        return self._path(name).exists()

    def save(self, name, result):
        if not self.dir.is_dir():  # a concurrent run of the same command finished and removed it
            self._stamp()
        tmp = self.dir / f".{name}.{uuid.uuid4().hex[:12]}.tmp.npz"  # writers never collide
        try:
            np.savez(tmp, **{k: np.asarray(v) for k, v in result.items()})
        except OSError as exc:  # a full disk: name the file (numpy's error does not)
            tmp.unlink(missing_ok=True)
            exc.filename = exc.filename or str(tmp)
            raise
        os.replace(tmp, self._path(name))

    def load(self, name):
        with np.load(self._path(name), allow_pickle=False) as z:
            return {k: (z[k].item() if z[k].ndim == 0 else z[k]) for k in z.files}

    def clear(self):
        shutil.rmtree(self.dir, ignore_errors=True)
