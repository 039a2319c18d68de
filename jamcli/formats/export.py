"""`jamcli export`: the packings of a store, their modes, or a recorded run, to a packing file.

* Any store that holds the packing arrays (``pack``, ``modes``, ``deltac``: positions [σ],
  diameters [σ], box [σ]) → one frame per packing (failed packings of `pack`, whose positions
  are NaN, are left out; the summary says how many).
* ``modes``: mode numbers k whose unit eigenvectors ê_k (N, 2) (zero on rattlers) are attached
  as per-particle vectors ``mode_<k>`` (a modes store only): OVITO draws them as arrows.
* A `perturb` store with recorded runs (``perturb.record``) → the frames R⁰ + u(t) of one run
  (``run``: its name ``p<packing>_k<mode>_d<δ index>``; the only one if there is one), the
  rattlers at R⁰, ê_k attached; R⁰, ê_k and the rattlers come from the run's modes store (its
  recorded input).

Types: disks of each distinct diameter get a type 1, 2, … in ascending diameter (at most
``MAX_TYPES`` distinct diameters; a polydisperse packing is all type 1, its diameters per disk).
Files are written through ``formats.write`` (atomic, every float exact), so importing an
exported file gives back the same positions and diameters bit for bit.
"""

from pathlib import Path

import numpy as np

from ..errors import UsageError
from . import Frame, Packings, format_of, write

#: Most distinct diameters given a type each (beyond: one type, diameters per disk).
MAX_TYPES = 16


def types_of(d):
    """(N,) int types 1, 2, … by ascending distinct diameter, or all 1 beyond MAX_TYPES."""
    u, inv = np.unique(d, return_inverse=True)
    return (inv + 1 if u.size <= MAX_TYPES else np.zeros(d.size, np.int64) + 1).astype(np.int64)


def _out_ok(out, store, force):
    p = Path(out)
    if p.resolve() == Path(store).resolve() or any(
        (a / "zarr.json").is_file() for a in [p, *p.resolve().parents]
    ):
        raise UsageError(f"{out} is a store or inside one; write the file outside it")
    if p.is_dir():
        raise UsageError(f"{out} is a directory; give the file a name")
    if p.exists() and not force:
        raise UsageError(f"{out} exists; --force replaces it")
    if not p.parent.is_dir():
        raise UsageError(f"the directory of {out} does not exist")


def _modes_columns(g, store, modes, m):
    """{'mode_<k>': ê_k (N, 2)} of packing ``m`` of the modes store ``g``."""
    if "vectors" not in g or "mode" not in g:
        raise UsageError(f"{store}: --modes needs a modes store (this one holds no ê_k)")
    have = g["mode"][...].tolist()
    out = {}
    for k in modes:
        if k not in have:
            raise UsageError(
                f"{store}: holds no mode {k} (it holds {have[0]} … {have[-1]})"
                if have
                else f"{store}: holds no modes"
            )
        if not g["present"][m, have.index(k)]:
            raise UsageError(f"{store}: mode {k} is absent from packing {m}")
        out[f"mode_{k}"] = np.asarray(g["vectors"][m, have.index(k)], np.float64)
    return out


def _packing_frames(g, store, modes, packings):
    pos, d, box = g["positions"][...], g["diameters"][...], g["box"][...]
    M = pos.shape[0]
    chosen = list(range(M)) if packings is None else list(packings)
    for m in chosen:
        if not 0 <= m < M:
            raise UsageError(f"{store}: holds {M} packing(s), no packing {m} (0 … {M - 1})")
    frames, skipped = [], 0
    for m in chosen:
        if not np.isfinite(pos[m]).all():
            if packings is not None:
                raise UsageError(f"{store}: packing {m} failed (no positions); choose another")
            skipped += 1
            continue
        vec = _modes_columns(g, store, modes, m) if modes else {}
        L = float(box[m])
        frames.append(Frame(pos[m], d[m], (L, L), vectors=vec, types=types_of(d[m]), step=m))
    if not frames:
        raise UsageError(f"{store}: no packing with positions to export")
    return frames, f"{len(frames)} packing(s)" + (
        f" ({skipped} failed, left out)" if skipped else ""
    )


def _run_frames(g, meta, store, run):
    from ..store.io import open_store

    names = sorted(g["trajectories"].array_keys()) if "trajectories" in g else []
    if not names:
        raise UsageError(
            f"{store}: holds no recorded runs; rerun perturb with perturb.record: true"
        )
    if run is None:
        if len(names) > 1:
            raise UsageError(
                f"{store}: holds {len(names)} recorded runs; choose one with --run "
                f"({', '.join(names[:4])}{', …' if len(names) > 4 else ''})"
            )
        run = names[0]
    if run not in names:
        raise UsageError(f"{store}: holds no run {run!r} (runs: {', '.join(names[:6])} …)")
    p, k, _ = (int(x[1:]) for x in run.split("_"))
    gm, _ = open_store(meta["inputs"][0]["path"], "modes")
    have = gm["mode"][...].tolist()
    pos, d, L = gm["positions"][p], gm["diameters"][p], float(gm["box"][p])
    rattler = gm["rattler"][p]
    e = np.asarray(gm["vectors"][p, have.index(k)], np.float64)
    u = g["trajectories"][run][...]
    frames = []
    for s in range(u.shape[0]):
        x = pos.copy()
        x[~rattler] += u[s]
        x -= np.floor(x / L) * L
        x[x >= L] = 0.0
        frames.append(Frame(x, d, (L, L), vectors={f"mode_{k}": e}, types=types_of(d), step=s))
    dt = g["trajectories"][run].attrs.get("sample_dt")
    return frames, f"run {run}: {len(frames)} frames, every {dt:g} σ√(m/ε)"


def export(store, out, format=None, modes=None, packings=None, run=None, force=False):
    """Write the packings (or a recorded run) of ``store`` to the file ``out``; the summary."""
    from ..store.io import open_store

    fmt = format_of(out, format)
    _out_ok(out, store, force)
    g, meta = open_store(store)
    if meta["stage"] == "perturb":
        if modes or packings is not None:
            raise UsageError(
                f"{store}: a perturb store exports a run (--run); --modes and --packings "
                "are for pack and modes stores"
            )
        frames, what = _run_frames(g, meta, store, run)
    else:
        if run is not None:
            raise UsageError(f"{store}: --run needs a perturb store with recorded runs")
        if "positions" not in g:
            raise UsageError(f"{store}: a `{meta['stage']}` store holds no packings to export")
        frames, what = _packing_frames(g, store, modes, packings)
    write(out, Packings(frames, source=str(store), format=fmt), fmt)
    vec = sorted(frames[0].vectors)
    return (
        f"export: {what} of {store} → {out} ({fmt}"
        + (f"; vectors {', '.join(vec)}" if vec else "")
        + ")"
    )
