"""What a packing file holds, and the checks and unit mapping every format shares.

A reader returns a :class:`Packings`: its frames (each a :class:`Frame` — positions (N, 2),
diameters (N,), the sides (Lx, Ly) of a 2D periodic rectangle and its origin (x0, y0), optional
per-particle vectors and type ids) in the file's own length unit, with the file's path and
sha256. :func:`in_sigma` maps them to jamcli's unit (σ: by default the smallest diameter) and
into [0, L); :func:`ensemble` stacks frames of one size into arrays. Writers take frames as
they are and write every float with ``repr`` (the shortest string that reads back to the same
float64), so ``read(write(x)) == x`` bit for bit.

Every refusal is a ``UsageError`` of one line naming the file, what is wrong and what to do.
"""

import hashlib
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import UsageError

#: Largest file a reader takes into memory whole (text formats), in bytes.
MAX_BYTES = 2**32


@dataclass
class Frame:
    """One packing: positions (N, 2) and diameters (N,) float64, ``box`` (Lx, Ly) of a 2D
    periodic rectangle whose lower corner is ``origin``; ``vectors`` {name: (N, 2)} (e.g. a
    mode ê_k); ``types`` (N,) int or None; ``step`` the file's time step, if any."""

    positions: np.ndarray
    diameters: np.ndarray
    box: tuple
    origin: tuple = (0.0, 0.0)
    vectors: dict = field(default_factory=dict)
    types: np.ndarray | None = None
    step: int | None = None

    @property
    def n(self):
        return len(self.diameters)


@dataclass
class Packings:
    """What a file held: ``frames`` (one or several packings) in the file's length unit, the
    ``source`` path and its ``sha256``, the ``format`` name, and the unit mapping: one σ is
    ``scale`` file length units, chosen as ``unit`` ('file' until :func:`in_sigma` maps it;
    then 'smallest diameter' or 'given')."""

    frames: list
    source: str = ""
    sha256: str = ""
    format: str = ""
    scale: float = 1.0
    unit: str = "file"

    def mapping(self):
        """The provenance a store records: source, checksum, format and unit mapping."""
        return {
            "source": self.source,
            "sha256": self.sha256,
            "format": self.format,
            "length_unit": {"sigma_in_file_units": self.scale, "chosen_as": self.unit},
        }


def fail(path, what, todo=""):
    """Raise the one-line ``UsageError`` '<path>: <what>[; <todo>]'."""
    msg = f"{path}: {what}" + (f"; {todo}" if todo else "")
    raise UsageError(" ".join(msg.split()))


def sha256_of(path):
    """Hex sha256 of the file at ``path`` (read in blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_text(path):
    """(text, sha256) of a text file, refusing a missing, huge or binary one."""
    p = Path(path)
    try:
        size = os.path.getsize(p)
        if size > MAX_BYTES:
            fail(
                p,
                f"is {size} bytes, more than the {MAX_BYTES} a text packing file may be",
                "split it into smaller files",
            )
        data = p.read_bytes()
    except OSError as exc:
        fail(p, f"cannot be read ({exc.strerror or exc})")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        fail(p, "is not a text file (not UTF-8)", "check the format or the file")
    return text, hashlib.sha256(data).hexdigest()


def check_count(path, n, size, min_bytes, what="atoms"):
    """Refuse a declared count ``n`` that is not a positive integer or that the file's
    ``size`` bytes cannot hold at ``min_bytes`` per item (checked before allocating)."""
    if n <= 0:
        fail(path, f"declares {n} {what}", "a packing needs at least one particle")
    if n * min_bytes > size:
        fail(
            path,
            f"declares {n} {what} but is only {size} bytes (each needs ≥ {min_bytes})",
            "the header is damaged or the file truncated",
        )


def floats(path, rows, what):
    """Rows of number strings as a float64 array, refusing text that is not a number."""
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        for i, r in enumerate(rows):
            try:
                np.array(r, dtype=np.float64)
            except ValueError:
                fail(path, f"{what} row {i + 1} is not numbers: {' '.join(map(str, r))[:80]!r}")
        fail(path, f"{what} rows are not a table of numbers (rows of different lengths)")


def check_frame(path, fr, where=""):
    """Refuse a frame that is not a 2D periodic packing jamcli can use: non-finite values, a
    box of size ≤ 0, diameters ≤ 0, or two particles at the same position."""
    at = f" ({where})" if where else ""
    box = np.asarray(fr.box, dtype=float)
    if box.shape != (2,) or not np.isfinite(box).all() or (box <= 0).any():
        fail(
            path,
            f"has a box of sides {tuple(box.tolist())}{at}",
            "a periodic box needs two finite sides > 0",
        )
    if not np.isfinite(np.asarray(fr.origin, dtype=float)).all():
        fail(path, f"has a non-finite box origin{at}")
    x, d = fr.positions, fr.diameters
    if x.shape != (fr.n, 2):
        fail(path, f"has positions of shape {x.shape} for {fr.n} diameters{at}")
    for name, a in (("positions", x), ("diameters", d)) + tuple(
        (f"vector {k!r}", v) for k, v in fr.vectors.items()
    ):
        if not np.isfinite(a).all():
            fail(path, f"has NaN or infinite {name}{at}", "fix or drop those particles")
    if (d <= 0).any():
        fail(path, f"has a diameter ≤ 0 (particle {int(np.argmax(d <= 0)) + 1}){at}")
    w = wrapped(x, fr.origin, fr.box)
    _, first, count = np.unique(w, axis=0, return_index=True, return_counts=True)
    if (count > 1).any():
        i = int(first[np.argmax(count > 1)])
        j = int(np.flatnonzero((w == w[i]).all(axis=1))[1])
        fail(
            path,
            f"has particles {i + 1} and {j + 1} at the same position {tuple(x[i].tolist())}{at}",
            "remove the duplicates",
        )


def wrapped(x, origin, box):
    """Positions relative to the origin, wrapped into [0, L) (unchanged, bit for bit, when
    they are already there and the origin is 0)."""
    L = np.asarray(box, dtype=float)
    y = x - np.asarray(origin, dtype=float)
    y = np.mod(y, L)
    return np.where(y >= L, 0.0, y)  # mod may round up to L itself


def check_z(path, z, where=""):
    """Refuse z coordinates that vary (3D data); equal z is a 2D slab and is dropped."""
    z = np.asarray(z, dtype=float)
    if z.size and not np.isfinite(z).all():
        fail(path, f"has NaN or infinite z coordinates{f' ({where})' if where else ''}")
    if z.size and (z != z[0]).any():
        fail(
            path,
            f"holds 3D data (z from {z.min():g} to {z.max():g}{f', {where}' if where else ''})",
            "jamcli takes 2D packings only",
        )


def in_sigma(rec, scale=None):
    """``rec`` in σ: lengths divided by ``scale`` (file units per σ; default the smallest
    diameter of all frames), positions relative to the origin and wrapped into [0, L)."""
    if scale is None:
        scale, unit = float(min(fr.diameters.min() for fr in rec.frames)), "smallest diameter"
    else:
        scale, unit = float(scale), "given"
        if not (math.isfinite(scale) and scale > 0):
            raise UsageError(f"length unit {scale!r}: give a finite length > 0 (file units per σ)")
    frames = []
    for fr in rec.frames:
        box = tuple(float(b) / scale for b in fr.box)
        x = wrapped(fr.positions, fr.origin, fr.box) / scale
        frames.append(
            replace(
                fr,
                positions=wrapped(x, (0.0, 0.0), box),
                diameters=fr.diameters / scale,
                box=box,
                origin=(0.0, 0.0),
            )
        )
    return replace(rec, frames=frames, scale=scale, unit=unit)


def ensemble(rec):
    """(positions (M, N, 2), diameters (M, N), box (M, 2)) of the frames, which must all hold
    the same number of particles."""
    ns = sorted({fr.n for fr in rec.frames})
    if len(ns) > 1:
        fail(
            rec.source,
            f"holds frames of {', '.join(map(str, ns))} particles",
            "an ensemble needs the same N in every packing: import the frames separately",
        )
    return (
        np.stack([fr.positions for fr in rec.frames]),
        np.stack([fr.diameters for fr in rec.frames]),
        np.array([fr.box for fr in rec.frames], dtype=float),
    )


def frames_from_arrays(positions, diameters, box, vectors=None, types=None):
    """Frames of arrays as a store holds them: positions (M, N, 2), diameters (M, N), box
    (M,) square sides or (M, 2); ``vectors`` {name: (M, N, 2)}, ``types`` (M, N) or (N,)."""
    positions, diameters = np.asarray(positions, float), np.asarray(diameters, float)
    box = np.asarray(box, dtype=float)
    box = np.stack([box, box], axis=-1) if box.ndim == 1 else box
    out = []
    for m in range(len(positions)):
        t = None if types is None else np.asarray(types)
        out.append(
            Frame(
                positions[m],
                diameters[m],
                (float(box[m, 0]), float(box[m, 1])),
                vectors={k: np.asarray(v, float)[m] for k, v in (vectors or {}).items()},
                types=None if t is None else (t[m] if t.ndim == 2 else t),
            )
        )
    return out


def pick(path, frames, frame):
    """All ``frames`` (``frame`` None) or the one numbered ``frame`` (negative: from the end)."""
    if frame is None:
        return frames
    if not -len(frames) <= frame < len(frames):
        fail(
            path,
            f"has {len(frames)} frame(s), no frame {frame}",
            f"choose a frame in 0 … {len(frames) - 1} (or −1 for the last)",
        )
    return [frames[frame]]


def diameters_of_types(path, types, table):
    """Diameters of particles of ``types`` from the caller's {type: diameter}."""
    if not table:
        fail(path, "carries no diameters", "give a diameter per atom type")
    missing = sorted(set(np.unique(types).tolist()) - set(table))
    if missing:
        fail(
            path,
            f"has atom type(s) {', '.join(map(str, missing))} without a given diameter",
            f"give diameters for types {', '.join(map(str, sorted(np.unique(types).tolist())))}",
        )
    return np.array([float(table[t]) for t in types.tolist()], dtype=np.float64)


def fmt(v):
    """A float as the shortest text that reads back to the same float64."""
    return repr(float(v))


def vector2(v, n):
    """A per-particle vector (N, 2) from an (N, 2) array or an (N, 3) one with zero z; None for
    anything else (a tensor, a torque along z: kept out of the frame, not refused)."""
    v = np.asarray(v)
    if v.dtype.kind not in "iuf" or v.ndim != 2 or v.shape[0] != n or v.shape[1] not in (2, 3):
        return None
    v = v.astype(np.float64)
    if v.shape[1] == 3 and (v[:, 2] != 0).any():
        return None
    return np.ascontiguousarray(v[:, :2])
