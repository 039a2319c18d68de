"""What ``jamcli info`` shows of a store: ``describe`` (provenance, arrays with their units,
subgroups, the damage its metadata shows) and ``check_store`` (``--check``: every chunk read)."""

from pathlib import Path

import numpy as np
import zarr

from ..errors import UsageError
from .io import (
    StoreArray,
    StoreGroup,
    _chunk_grid,
    _chunk_region,
    _not_a_store,
    _open_root,
    _root_attrs,
    open_store,
)


def _walk(directory, g, prefix=""):
    """(nodes, unreadable) under the zarr group ``g`` stored in ``directory``: nodes lists
    (path, zarr.Array or zarr.Group) of every member, depth first, sorted; unreadable the
    (path, exception name) of each member whose ``zarr.json`` does not read. Members are
    found on disk, so one member's garbage metadata hides no other (zarr's own listing
    reads every member's metadata and fails on the first bad one)."""
    nodes, unreadable = [], []
    for d in sorted(Path(directory).iterdir()):
        if not (d / "zarr.json").is_file():
            continue
        full = prefix + d.name
        try:
            node = g[d.name]
        except Exception as exc:  # noqa: BLE001 - garbage metadata has no common error type
            unreadable.append((full, type(exc).__name__))
            continue
        nodes.append((full, node))
        if isinstance(node, zarr.Group):
            sub_nodes, sub_bad = _walk(d, node, full + "/")
            nodes += sub_nodes
            unreadable += sub_bad
    return nodes, unreadable


def _damage(nodes, unreadable, meta):
    """Damage visible from metadata alone: members whose metadata does not read, and arrays
    and subgroup arrays the layout promised that are not there."""
    out = [f"`{name}`: its zarr.json is unreadable ({why})" for name, why in unreadable]
    lay = meta.get("layout") or {}
    bad = {n for n, _ in unreadable}
    have = {n for n, _ in nodes} | bad
    out += [f"array `{n}` is missing" for n in lay.get("arrays", []) if n not in have]
    for name, n in lay.get("groups", {}).items():
        if name in bad:  # its own metadata does not read: already named
            continue
        if name not in have:
            out.append(f"group `{name}` ({n} arrays) is missing")
            continue
        got = _count_arrays(nodes, name) + sum(1 for u in bad if u.startswith(name + "/"))
        if got < n:
            out.append(f"group `{name}` holds {got} of its {n} arrays")
    return out


def _count_arrays(nodes, group):
    return sum(1 for n, a in nodes if n.startswith(group + "/") and isinstance(a, zarr.Array))


def _stores_inside(path):
    """Names of the jamcli stores directly inside ``path`` if it is a directory of stores
    (``jamcli run -d``) rather than a store, else []."""
    p = Path(path)
    if not p.is_dir() or (p / "zarr.json").exists():
        return []
    return sorted(
        d.name
        for d in p.iterdir()
        if d.is_dir() and (d / "zarr.json").is_file() and not _not_a_store(d)
    )


def _not_a_directory_of_stores(path):
    """Refuse a directory of stores (``jamcli run -d``): name them, and how to pick one."""
    inside = _stores_inside(path)
    if inside:
        raise UsageError(
            f"{path} is a directory of {len(inside)} jamcli store(s), not a "
            f"store: {', '.join(inside)}; name one, e.g. "
            f"`jamcli info {Path(path) / inside[0]}`"
        )


def check_store(path):
    """Read every chunk of the store at ``path``; return (meta, problems).

    problems lists each damage found as a sentence: a member whose metadata does not read, a
    missing array or subgroup array, a missing chunk file (stores written with every chunk),
    a chunk that does not decode. An unopenable store raises its ``StoreError`` (it names
    what is wrong), a directory of stores a ``UsageError`` naming them.
    """
    _not_a_directory_of_stores(path)
    g, meta = _open_root(path)
    sg = StoreGroup(
        g,
        Path(path),
        meta["stage"],
        str(Path(path).resolve()),
        bool((meta.get("layout") or {}).get("complete_chunks")),
    )
    nodes, unreadable = _walk(path, g)
    problems = _damage(nodes, unreadable, meta) + _unconsolidated(path, meta)
    n_chunks = 0
    for name, a in nodes:
        if not isinstance(a, zarr.Array):
            continue
        sa = StoreArray(a, sg)
        for coords in _chunk_grid(a):
            n_chunks += 1
            if sg.complete_chunks and sa.missing_chunk([coords]) is not None:
                problems.append(
                    f"array `{name}`: chunk {'/'.join(map(str, coords)) or '0'} is missing"
                )
                continue
            try:
                a[_chunk_region(a, coords)]
            except Exception as exc:  # noqa: BLE001 - codec errors have no common type
                problems.append(
                    f"array `{name}`: chunk {'/'.join(map(str, coords)) or '0'} "
                    f"does not decode ({type(exc).__name__})"
                )
    meta = {**meta, "chunks_read": n_chunks}
    return meta, problems


def _unconsolidated(path, meta):
    """Damage to the consolidated metadata xarray reads: promised by the layout, not there."""
    if not (meta.get("layout") or {}).get("consolidated"):
        return []  # written before jamcli consolidated its stores: jamcli reads it alike
    if isinstance((_root_attrs(path) or {}).get("consolidated_metadata"), dict):
        return []
    return [
        "the consolidated metadata in its root zarr.json is missing "
        "(xarray.open_zarr would warn and list every array)"
    ]


def _group_note(nodes, name):
    """What subgroup ``name`` holds, in a few words: its arrays' naming and first array's
    units (from ``_walk``'s nodes)."""
    first = next(
        ((n, a) for n, a in nodes if n.startswith(name + "/") and isinstance(a, zarr.Array)), None
    )
    if first is None:
        return ""
    n, a = first
    n = n.rsplit("/", 1)[-1]
    what = f"{a.attrs.get('long_name', '')} [{a.attrs.get('units', '?')}]"
    if name == "trajectories":
        return f"p<packing>_k<mode number>_d<δ index>, e.g. {n}: {what}"
    return f"e.g. {n}: {what}"


def describe(path):
    """Dict for ``jamcli info``: provenance attribute plus array shapes, dimension names, units
    and long names, subgroups with their array counts (``groups``) and what they hold
    (``group_notes``), ``consolidated`` (xarray opens the store without listing it), and
    ``damage``: what the metadata shows missing or unreadable (the rest is described)."""
    _not_a_directory_of_stores(path)
    g, meta = open_store(path)
    nodes, unreadable = _walk(path, g._g)
    top = [(n, a) for n, a in nodes if "/" not in n]
    arrays = {
        name: {
            "shape": list(a.shape),
            "dtype": str(a.dtype),
            "dims": list(a.metadata.dimension_names or []),
            "units": a.attrs.get("units", ""),
            "long_name": a.attrs.get("long_name", ""),
        }
        for name, a in top
        if isinstance(a, zarr.Array)
    }
    subs = [name for name, a in top if isinstance(a, zarr.Group)]
    return {
        **meta,
        "path": str(Path(path).resolve()),
        "arrays": arrays,
        "groups": {name: _count_arrays(nodes, name) for name in subs},
        "group_notes": {name: _group_note(nodes, name) for name in subs},
        "consolidated": isinstance((_root_attrs(path) or {}).get("consolidated_metadata"), dict),
        "damage": _damage(nodes, unreadable, meta) + _unconsolidated(path, meta),
        "ran": runtime_summary(meta.get("runtime")),
    }


def runtime_summary(rt):
    """One line on where a store's tasks ran (from its ``runtime`` provenance), or None."""
    if not rt:
        return None
    walls = np.array([w for _, w in rt.get("task_log", {}).values()], float)
    where = (
        f"Dask scheduler {rt['scheduler']}, {rt['workers']} workers ({rt['workers_used']} used)"
        if rt["executor"] == "dask"
        else f"this machine, {rt['workers']} worker process(es)"
    )
    text = f"{where}; {rt['tasks']} tasks ({rt['resumed']} from a checkpoint)"
    if walls.size:
        text += (
            f", task wall median {np.median(walls):.3g} s, max {walls.max():.3g} s, "
            f"sum {walls.sum():.3g} s in {rt['wall_seconds']:.3g} s"
        )
    return text
