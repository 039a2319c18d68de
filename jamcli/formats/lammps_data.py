"""LAMMPS data files (``read_data`` / ``write_data``) of 2D disk packings.

Read: the header's atom count, ``xlo xhi`` / ``ylo yhi`` (the periodic box; LAMMPS data files
do not carry the boundary style, so periodic is assumed), ``zlo zhi`` and the ``Atoms``
section in atom_style ``sphere`` (``id type diameter density x y z [ix iy iz]``, the diameter
read from the file) or ``atomic`` (``id type x y z [ix iy iz]``, diameters per type given by
the caller). The style is taken from the ``Atoms # style`` comment that ``write_data``
writes, or given. Atoms are ordered by id; image flags are read and dropped (the positions
are the wrapped ones). Lengths are in the file's units (``units lj``: σ of the file).

Refused (one line each): an unknown atom_style, a tilted box (nonzero ``xy xz yz``), z
coordinates that differ (3D data; equal z is a 2D slab), a box side ≤ 0, NaN/inf, a count
that the file is too small to hold, a truncated Atoms section, rows of the wrong length,
duplicate ids, two atoms at one position.

Write: ``Atoms # sphere`` (or ``atomic``) with every float as ``repr``, z = 0, and a thin z
slab ``-0.5 0.5 zlo zhi``; LAMMPS reads it with ``dimension 2``, ``atom_style sphere``.
"""

import os
import re

import numpy as np

from . import common

#: Columns of each supported atom style before the optional image flags.
STYLES = {
    "sphere": ("id", "type", "diameter", "density", "x", "y", "z"),
    "atomic": ("id", "type", "x", "y", "z"),
}
_SECTION = re.compile(r"^[A-Z][A-Za-z]*( [A-Z][A-Za-z]*)*\s*(#.*)?$")


def _header(path, lines):
    """(header values, index of the first section line) of a data file's lines."""
    head, tilt = {}, None
    for i, line in enumerate(lines[1:], start=1):
        s = line.split("#")[0].strip()
        if not s:
            continue
        if _SECTION.match(line.strip()):
            return head, tilt, i
        t = s.split()
        try:
            if t[-2:] in (["xlo", "xhi"], ["ylo", "yhi"], ["zlo", "zhi"]):
                head[t[-2][0]] = (float(t[0]), float(t[1]))
            elif t[-3:] == ["xy", "xz", "yz"]:
                tilt = tuple(float(v) for v in t[:3])
            elif t[1:] == ["atoms"]:
                head["atoms"] = int(t[0])
            elif t[1:] == ["atom", "types"]:
                head["types"] = int(t[0])
        except (ValueError, IndexError):
            common.fail(path, f"header line {i + 1} is not understood: {line.strip()[:80]!r}")
    return head, tilt, len(lines)


def read(path, atom_style=None, type_diameters=None):
    """The packing of a LAMMPS data file (one frame); ``atom_style`` overrides the file's
    ``Atoms # style`` comment; ``type_diameters`` {type: diameter} for ``atomic``."""
    text, digest = common.read_text(path)
    lines = text.splitlines()
    head, tilt, i = _header(path, lines)
    for k, what in (("atoms", "'N atoms' line"), ("x", "'xlo xhi' line"), ("y", "'ylo yhi' line")):
        if k not in head:
            common.fail(path, f"has no {what} in its header", "is it a LAMMPS data file?")
    if tilt is not None and any(tilt):
        common.fail(
            path,
            f"has a tilted (triclinic) box, xy xz yz = {tilt}",
            "jamcli takes orthogonal periodic boxes only",
        )
    while i < len(lines) and lines[i].split("#")[0].strip() != "Atoms":
        i += 1
    if i == len(lines):
        common.fail(path, "has no Atoms section", "the file is truncated or not a data file")
    comment = lines[i].partition("#")[2].strip()
    style = atom_style or (comment.split()[0] if comment else None)
    if style is None:
        common.fail(
            path,
            "does not name its atom_style ('Atoms # sphere')",
            "give the atom_style (sphere or atomic)",
        )
    if style not in STYLES:
        common.fail(
            path,
            f"has atom_style {style!r}, which jamcli does not read",
            f"use one of {', '.join(STYLES)} (sphere carries the diameter)",
        )
    cols = STYLES[style]
    n = head["atoms"]
    common.check_count(path, n, os.path.getsize(path), 2 * len(cols))
    rows, j = [], i + 1
    while len(rows) < n and j < len(lines):
        s = lines[j].split("#")[0].split()
        j += 1
        if not s:
            if rows:
                break
            continue
        if len(s) not in (len(cols), len(cols) + 3):
            common.fail(
                path,
                f"line {j} has {len(s)} columns, atom_style {style} has {len(cols)} "
                f"({' '.join(cols)}) or {len(cols) + 3} with image flags",
                "check the atom_style",
            )
        rows.append(s[: len(cols)])
    if len(rows) < n:
        common.fail(
            path,
            f"declares {n} atoms but its Atoms section has {len(rows)}",
            "the file is truncated",
        )
    a = common.floats(path, rows, "Atoms")
    ids = a[:, 0].astype(np.int64)
    if np.unique(ids).size != n:
        common.fail(path, "has duplicate atom ids in its Atoms section")
    a = a[np.argsort(ids, kind="stable")]
    c = {k: a[:, cols.index(k)] for k in cols}
    common.check_z(path, c["z"])
    types = c["type"].astype(np.int64)
    d = (
        c["diameter"]
        if style == "sphere"
        else common.diameters_of_types(path, types, type_diameters)
    )
    (xlo, xhi), (ylo, yhi) = head["x"], head["y"]
    fr = common.Frame(
        np.ascontiguousarray(np.stack([c["x"], c["y"]], axis=1)),
        np.ascontiguousarray(d),
        (xhi - xlo, yhi - ylo),
        (xlo, ylo),
        types=types,
    )
    common.check_frame(path, fr)
    return common.Packings([fr], str(path), digest, "lammps-data")


def write(path, rec, atom_style="sphere", density=1.0):
    """Write the one frame of ``rec`` as a LAMMPS data file (``sphere``: with its diameters;
    ``atomic``: types only, ids 1 … N in the frame's order)."""
    if len(rec.frames) != 1:
        common.fail(
            path,
            f"a LAMMPS data file holds one packing, not {len(rec.frames)}",
            "write one file per packing, or use a dump or GSD file",
        )
    if atom_style not in STYLES:
        common.fail(
            path, f"atom_style {atom_style!r} cannot be written", f"use {' or '.join(STYLES)}"
        )
    fr = rec.frames[0]
    (x0, y0), (Lx, Ly) = fr.origin, fr.box
    types = np.ones(fr.n, dtype=np.int64) if fr.types is None else np.asarray(fr.types)
    out = [
        "LAMMPS data file written by jamcli (2D periodic disk packing)",
        "",
        f"{fr.n} atoms",
        f"{int(types.max())} atom types",
        "",
        f"{common.fmt(x0)} {common.fmt(x0 + Lx)} xlo xhi",
        f"{common.fmt(y0)} {common.fmt(y0 + Ly)} ylo yhi",
        "-0.5 0.5 zlo zhi",
        "",
        f"Atoms # {atom_style}",
        "",
    ]
    for i, ((x, y), d, t) in enumerate(
        zip(fr.positions.tolist(), fr.diameters.tolist(), types.tolist())
    ):
        mid = f" {common.fmt(d)} {common.fmt(density)}" if atom_style == "sphere" else ""
        out.append(f"{i + 1} {t}{mid} {common.fmt(x)} {common.fmt(y)} 0.0")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")
