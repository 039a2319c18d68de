"""Plain tables: CSV (one particle per row) and NumPy ``.npz`` (arrays).

CSV — read: a header row naming the columns (``#`` lines are skipped): ``x``, ``y``, the
diameter from ``diameter`` or ``radius`` (× 2), optional ``z`` (must be constant: a 2D slab),
``type`` (integer), ``frame`` (rows of each frame number form one packing, in order) and
vectors from ``NAME_x, NAME_y`` column pairs. A CSV carries no box: the caller gives it,
(Lx, Ly) or one side, with the origin (default 0, 0).

NPZ — read: ``positions`` (N, 2) or (M, N, 2) and ``diameters`` (N,) or (M, N), or ``x``,
``y`` and ``diameter`` (or ``radius``) of shape (N,) or (M, N); ``box`` (scalar, (2,) or
(M, 2); else given by the caller), ``origin`` ((2,) or (M, 2)), ``types``, vectors
``vector_NAME`` (N, 2) or (M, N, 2). Pickled objects are never loaded.

Refused (one line each): a missing box, missing or unknown columns / arrays, rows of the wrong
length, text that is not a number, NaN/inf, a side ≤ 0, a non-constant z (3D data), arrays
of mismatched shapes, a member that unpacks to far more than the file holds, two particles at
one position; writing an ``.npz`` of frames of different N (its arrays are rectangular).

Write: CSV with ``x,y,diameter`` (+ ``type``, ``frame``, vectors) and every float as ``repr``;
NPZ with ``positions``, ``diameters``, ``box`` (M, 2), ``origin`` (M, 2), ``types``,
``vector_NAME`` (float64 arrays: exact).
"""

import csv
import io
import os
import zipfile

import numpy as np

from . import common


def _given_box(path, box, origin):
    if box is None:
        common.fail(path, "carries no box", "give the box sides (Lx, Ly) of the periodic box")
    b = np.atleast_1d(np.asarray(box, dtype=np.float64))
    if b.size == 1:
        b = np.repeat(b, 2)
    if b.shape != (2,):
        common.fail(path, f"the given box {box!r} is not one side or two sides (Lx, Ly)")
    o = np.asarray(origin, dtype=np.float64)
    if o.shape != (2,):
        common.fail(path, f"the given origin {origin!r} is not two numbers (x0, y0)")
    return (float(b[0]), float(b[1])), (float(o[0]), float(o[1]))


def _diameters(path, get, has):
    if has("diameter"):
        return get("diameter")
    if has("radius"):
        return 2 * get("radius")
    common.fail(path, "has no diameter (or radius) column", "name the columns x, y, diameter")


def read_csv(path, box=None, origin=(0.0, 0.0), frame=None):
    """The packings of a CSV table (the box given by the caller)."""
    text, digest = common.read_text(path)
    lines = [s for s in text.splitlines() if s.strip() and not s.lstrip().startswith("#")]
    if not lines:
        common.fail(path, "holds no table", "a header row x,y,diameter and one row per particle")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    head = [h.strip().lstrip("\ufeff").lower() for h in rows[0]]
    if len(set(head)) != len(head):
        common.fail(path, f"has repeated column names in its header {','.join(head)}")
    for c in ("x", "y"):
        if c not in head:
            common.fail(
                path,
                f"has no {c!r} column in its header {','.join(head)[:80]!r}",
                "name the columns x, y, diameter",
            )
    body = rows[1:]
    if not body:
        common.fail(path, "has a header but no particle rows", "the file is truncated")
    for i, r in enumerate(body):
        if len(r) != len(head):
            common.fail(
                path,
                f"row {i + 2} has {len(r)} values for {len(head)} columns",
                "the file is truncated or damaged",
            )
    a = common.floats(path, [[v.strip() for v in r] for r in body], "table")
    col = {h: a[:, i] for i, h in enumerate(head)}
    b, o = _given_box(path, box, origin)
    d = _diameters(path, col.__getitem__, col.__contains__)
    if "z" in col:
        common.check_z(path, col["z"])
    fno = col["frame"] if "frame" in col else np.zeros(len(a))
    keys = list(dict.fromkeys(fno.tolist()))
    vec = [h[:-2] for h in head if h.endswith("_x") and h[:-2] + "_y" in col]
    frames = []
    for k in common.pick(path, keys, frame):
        s = fno == k
        fr = common.Frame(
            np.column_stack([col["x"][s], col["y"][s]]),
            np.ascontiguousarray(d[s]),
            b,
            o,
            {v: np.column_stack([col[v + "_x"][s], col[v + "_y"][s]]) for v in vec},
            col["type"][s].astype(np.int64) if "type" in col else None,
        )
        common.check_frame(path, fr, f"frame {k:g}" if "frame" in col else "")
        frames.append(fr)
    return common.Packings(frames, str(path), digest, "csv")


def write_csv(path, rec):
    """Write the frames of ``rec`` as one CSV table (a ``frame`` column when several)."""
    many = len(rec.frames) > 1
    types = any(fr.types is not None for fr in rec.frames)
    vec = list(rec.frames[0].vectors)
    head = (
        (["frame"] if many else [])
        + ["x", "y", "diameter"]
        + (["type"] if types else [])
        + [f"{v}_{c}" for v in vec for c in "xy"]
    )
    out = [",".join(head)]
    for k, fr in enumerate(rec.frames):
        t = np.ones(fr.n, np.int64) if fr.types is None else np.asarray(fr.types)
        vs = [np.asarray(fr.vectors[v]).tolist() for v in vec]
        for i, ((x, y), d) in enumerate(zip(fr.positions.tolist(), fr.diameters.tolist())):
            row = (
                ([str(k)] if many else [])
                + [common.fmt(x), common.fmt(y), common.fmt(d)]
                + ([str(int(t[i]))] if types else [])
                + [common.fmt(c) for v in vs for c in v[i]]
            )
            out.append(",".join(row))
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")


def _npz_arrays(path):
    """{name: array} of an ``.npz``, refusing pickles, damage and members that unpack to
    far more bytes than they take in the file (checked before unpacking)."""
    size = os.path.getsize(path)
    try:
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                if info.file_size > 64 * info.compress_size + (
                    1 << 20
                ) or info.file_size > 16 * size + (1 << 20):
                    common.fail(
                        path,
                        f"member {info.filename} unpacks to {info.file_size} bytes from "
                        f"{info.compress_size}",
                        "the file is damaged or hostile",
                    )
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        common.fail(
            path,
            f"cannot be read as .npz ({' '.join(str(exc).split())[:100]})",
            "the file is damaged, truncated or not an .npz",
        )


def read_npz(path, box=None, origin=(0.0, 0.0), frame=None):
    """The packings of an ``.npz`` (box from the file, else given by the caller)."""
    z = _npz_arrays(path)
    if "positions" in z:
        x = np.asarray(z["positions"])
        if x.ndim not in (2, 3) or x.shape[-1] != 2:
            common.fail(path, f"positions has shape {x.shape}, not (N, 2) or (M, N, 2)")
        x = x[None] if x.ndim == 2 else x
        dk = "diameters" if "diameters" in z else ("diameter" if "diameter" in z else None)
        d = z[dk] if dk else (2 * z["radius"] if "radius" in z else None)
    elif "x" in z and "y" in z:
        if np.shape(z["x"]) != np.shape(z["y"]) or np.ndim(z["x"]) not in (1, 2):
            common.fail(
                path,
                f"x and y have shapes {np.shape(z['x'])} and {np.shape(z['y'])}, "
                "not one (N,) or (M, N)",
            )
        x = np.stack([z["x"], z["y"]], axis=-1)
        x = x[None] if x.ndim == 2 else x
        d = z.get("diameter", z.get("diameters"))
        d = 2 * z["radius"] if d is None and "radius" in z else d
    else:
        common.fail(
            path,
            f"has neither positions nor x, y (arrays: {', '.join(sorted(z)) or 'none'})",
            "save positions (N, 2) and diameters (N,), or x, y, diameter",
        )
    if d is None:
        common.fail(path, "has no diameters (or diameter / radius) array")
    if x.dtype.kind not in "iuf" or np.asarray(d).dtype.kind not in "iuf":
        common.fail(path, "has positions or diameters that are not numbers")
    M, N = x.shape[:2]
    d = np.asarray(d, dtype=np.float64)
    d = d[None] if d.ndim == 1 else d
    if d.shape != (M, N):
        common.fail(path, f"has diameters of shape {d.shape} for positions of shape {x.shape}")

    def per_frame(name, a, shape):
        a = np.asarray(a, dtype=np.float64) if np.asarray(a).dtype.kind in "iuf" else None
        if a is not None and a.shape == shape[1:]:
            a = np.broadcast_to(a, shape)
        if a is None or a.shape != shape:
            common.fail(path, f"{name} has shape {np.shape(z[name])}, not {shape[1:]} or {shape}")
        return a

    if "box" in z:
        b = np.asarray(z["box"], dtype=np.float64)
        boxes = per_frame("box", np.repeat(b, 2) if b.ndim == 0 else b, (M, 2))
    else:
        boxes = np.broadcast_to(_given_box(path, box, origin)[0], (M, 2))
    origins = (
        per_frame("origin", z["origin"], (M, 2))
        if "origin" in z
        else np.broadcast_to(_given_box(path, (1.0, 1.0), origin)[1], (M, 2))
    )
    types = per_frame("types", z["types"], (M, N)).astype(np.int64) if "types" in z else None
    vec = {k[7:]: per_frame(k, z[k], (M, N, 2)) for k in z if k.startswith("vector_")}
    frames = []
    for m in common.pick(path, list(range(M)), frame):
        fr = common.Frame(
            np.ascontiguousarray(x[m], dtype=np.float64),
            np.ascontiguousarray(d[m]),
            tuple(map(float, boxes[m])),
            tuple(map(float, origins[m])),
            {k: np.ascontiguousarray(v[m]) for k, v in vec.items()},
            None if types is None else types[m],
        )
        common.check_frame(path, fr, f"packing {m}" if M > 1 else "")
        frames.append(fr)
    return common.Packings(frames, str(path), common.sha256_of(path), "npz")


def write_npz(path, rec):
    """Write the frames of ``rec`` (all of one N) as an ``.npz`` of float64 arrays."""
    ns = sorted({fr.n for fr in rec.frames})
    if len(ns) > 1:
        common.fail(
            path,
            f"cannot hold frames of {', '.join(map(str, ns))} particles (its arrays "
            "are rectangular)",
            "write one .npz per packing, or use CSV, GSD or XYZ",
        )
    fs = rec.frames
    a = {
        "positions": np.stack([fr.positions for fr in fs]),
        "diameters": np.stack([fr.diameters for fr in fs]),
        "box": np.array([fr.box for fr in fs], np.float64),
        "origin": np.array([fr.origin for fr in fs], np.float64),
    }
    if all(fr.types is not None for fr in fs):
        a["types"] = np.stack([np.asarray(fr.types, np.int64) for fr in fs])
    for k in fs[0].vectors:
        a[f"vector_{k}"] = np.stack([np.asarray(fr.vectors[k], np.float64) for fr in fs])
    with open(path, "wb") as f:
        np.savez(f, **a)
