"""What ``jamcli info`` shows of a store: ``describe`` (provenance, arrays with their units,
subgroups, the damage its metadata shows) and ``check_store`` (``--check``: every chunk read)."""

from pathlib import Path

import numpy as np
import zarr

from .store import (
    StoreArray,
    StoreGroup,
    _chunk_grid,
    _chunk_region,
    _open_root,
    _root_attrs,
    open_store,
)


def _missing_members(g, meta):
    """Damage visible from metadata alone: arrays and subgroup arrays the layout promised."""
    lay = meta.get("layout") or {}
    have = set(g.array_keys())
    out = [f"array `{n}` is missing" for n in lay.get("arrays", []) if n not in have]
    subs = dict(g.groups())
    for name, n in lay.get("groups", {}).items():
        if name not in subs:
            out.append(f"group `{name}` ({n} arrays) is missing")
            continue
        got = sum(1 for _, a in subs[name].members(max_depth=None) if isinstance(a, zarr.Array))
        if got < n:
            out.append(f"group `{name}` holds {got} of its {n} arrays")
    return out


def _all_arrays(g, problems, recursive=True):
    """(path, zarr.Array) of every array under ``g`` (only its own if not ``recursive``);
    unreadable member metadata → ``problems``."""
    out = []
    stack = [("", g)]
    while stack:
        prefix, grp = stack.pop()
        for name in sorted(grp.keys()):
            full = prefix + name
            try:
                node = grp[name]
            except Exception as exc:  # noqa: BLE001
                problems.append(f"`{full}`: unreadable metadata ({type(exc).__name__})")
                continue
            if isinstance(node, zarr.Array):
                out.append((full, node))
            elif recursive:
                stack.append((full + "/", node))
    return out


def check_store(path):
    """Read every chunk of the store at ``path``; return (meta, problems).

    problems lists each damage found as a sentence: a missing array or subgroup array, a
    missing chunk file (stores written with every chunk), a chunk that does not decode.
    An unopenable store raises its ``StoreError`` (it names what is wrong).
    """
    g, meta = _open_root(path)
    sg = StoreGroup(g, Path(path), meta["stage"], str(Path(path).resolve()),
                    bool((meta.get("layout") or {}).get("complete_chunks")))
    problems = _missing_members(g, meta) + _unconsolidated(path, meta)
    n_chunks = 0
    for name, a in _all_arrays(g, problems):
        sa = StoreArray(a, sg)
        for coords in _chunk_grid(a):
            n_chunks += 1
            if sg.complete_chunks and sa.missing_chunk([coords]) is not None:
                problems.append(f"array `{name}`: chunk {'/'.join(map(str, coords)) or '0'} "
                                "is missing")
                continue
            try:
                a[_chunk_region(a, coords)]
            except Exception as exc:  # noqa: BLE001 - codec errors have no common type
                problems.append(f"array `{name}`: chunk {'/'.join(map(str, coords)) or '0'} "
                                f"does not decode ({type(exc).__name__})")
    meta = {**meta, "chunks_read": n_chunks}
    return meta, problems


def _unconsolidated(path, meta):
    """Damage to the consolidated metadata xarray reads: promised by the layout, not there."""
    if not (meta.get("layout") or {}).get("consolidated"):
        return []  # written before jamcli consolidated its stores: jamcli reads it alike
    if isinstance((_root_attrs(path) or {}).get("consolidated_metadata"), dict):
        return []
    return ["the consolidated metadata in its root zarr.json is missing "
            "(xarray.open_zarr would warn and list every array)"]


def _group_note(sub):
    """What a subgroup holds, in a few words: its arrays' naming and first array's units."""
    names = sorted(sub.array_keys())
    if not names:
        return ""
    try:
        a = sub[names[0]]
    except Exception:  # noqa: BLE001 - unreadable metadata is reported as damage elsewhere
        return ""
    what = f"{a.attrs.get('long_name', '')} [{a.attrs.get('units', '?')}]"
    if sub.basename == "trajectories":
        return f"p<packing>_k<mode number>_d<δ index>, e.g. {names[0]}: {what}"
    return f"e.g. {names[0]}: {what}"


def describe(path):
    """Dict for ``jamcli info``: provenance attribute plus array shapes, dimension names, units
    and long names, subgroups with their array counts (``groups``) and what they hold
    (``group_notes``), ``consolidated`` (xarray opens the store without listing it), and
    ``damage``: what the metadata shows missing."""
    g, meta = open_store(path)
    arrays, problems = {}, []
    for name, a in _all_arrays(g._g, problems, recursive=False):
        arrays[name] = {"shape": list(a.shape), "dtype": str(a.dtype),
                        "dims": list(a.metadata.dimension_names or []),
                        "units": a.attrs.get("units", ""),
                        "long_name": a.attrs.get("long_name", "")}
    subs = dict(g._g.groups())
    groups = {name: sum(1 for _, n in sub.members(max_depth=None) if isinstance(n, zarr.Array))
              for name, sub in subs.items()}
    damage = _missing_members(g._g, meta) + _unconsolidated(path, meta) + problems
    return {**meta, "path": str(Path(path).resolve()), "arrays": arrays, "groups": groups,
            "group_notes": {name: _group_note(sub) for name, sub in subs.items()},
            "consolidated": isinstance((_root_attrs(path) or {}).get("consolidated_metadata"),
                                       dict),
            "damage": damage, "ran": runtime_summary(meta.get("runtime"))}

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
