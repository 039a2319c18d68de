"""LAMMPS dump files (``dump custom``, text) of 2D disk packings: one frame per snapshot.

Read: every snapshot (or a chosen one) — ``ITEM: TIMESTEP``, ``NUMBER OF ATOMS``, ``BOX
BOUNDS`` (its boundary flags must be ``pp`` in x and y) and ``ATOMS`` with custom columns:
coordinates ``x y`` (wrapped), ``xu yu`` (unwrapped), ``xs ys`` or ``xsu ysu`` (scaled:
x = xlo + xs·Lx, which may differ from the exact value by an ulp), optional ``z``; the diameter
from ``diameter`` or ``radius`` (× 2), else per type (``type`` column, diameters given by the
caller); vectors from ``NAME[1] NAME[2]`` column pairs (also ``vx vy`` → ``v``, ``fx fy`` →
``f``; one with a nonzero ``NAME[3]`` is left out). Image flags (``ix iy iz``) are read
past: the positions are the ones in the file. Atoms are ordered by ``id`` when it is there.
Lengths are in the file's units.

Refused (one line each): open or shrink-wrapped boundaries in x or y, a tilted box, z that
differ (3D data), a side ≤ 0, NaN/inf, a count the file cannot hold, a truncated snapshot,
missing or unknown coordinate / diameter columns, rows of the wrong length, duplicate ids,
two atoms at one position, other ITEMs out of place.

Write: ``ITEM: ATOMS id type x y z diameter`` (or ``xs ys zs`` with ``scaled``), vectors as
``NAME[1] NAME[2] NAME[3]`` (z = 0), every float as ``repr``. OVITO (3.17) reads those as three
scalar properties; to draw a mode as arrows map them to one vector property in its column
mapping, or export extended XYZ or GSD, whose vectors OVITO reads as 3-vectors.
"""

import os

import numpy as np

from . import common

_COORDS = (
    ("x", "y", "z", False),
    ("xu", "yu", "zu", False),
    ("xs", "ys", "zs", True),
    ("xsu", "ysu", "zsu", True),
)
_NAMED = {"v": ("vx", "vy", "vz"), "f": ("fx", "fy", "fz")}


class _Lines:
    def __init__(self, path, text):
        self.path, self.lines, self.i = path, text.splitlines(), 0

    def next(self, what):
        while self.i < len(self.lines):
            s = self.lines[self.i].strip()
            self.i += 1
            if s:
                return s
        common.fail(self.path, f"ends before {what} (line {self.i})", "the file is truncated")

    def more(self):
        """Whether a non-blank line is left (skipping blank ones)."""
        while self.i < len(self.lines) and not self.lines[self.i].strip():
            self.i += 1
        return self.i < len(self.lines)

    def item(self, name, what):
        s = self.next(what)
        if not s.startswith(f"ITEM: {name}"):
            common.fail(
                self.path,
                f"line {self.i}: expected 'ITEM: {name}', found {s[:60]!r}",
                "is it a LAMMPS text dump (dump custom)?",
            )
        return s[len(f"ITEM: {name}") :].split()


def _number(lines, what, kind=float):
    s = lines.next(what)
    try:
        return [kind(v) for v in s.split()]
    except ValueError:
        common.fail(lines.path, f"line {lines.i}: {what} is not a number: {s[:60]!r}")


def _snapshot(lines, size, parse):
    """One snapshot from the lines: (step, n, bounds, columns, rows or None)."""
    step = _number(lines, "the time step", int)[0]
    while True:  # LAMMPS may add ITEM: UNITS / TIME before the atom count
        s = lines.next("'ITEM: NUMBER OF ATOMS'")
        if s.startswith("ITEM: NUMBER OF ATOMS"):
            break
        if not s.startswith("ITEM: ") or s.startswith(("ITEM: ATOMS", "ITEM: BOX")):
            common.fail(
                lines.path, f"line {lines.i}: expected 'ITEM: NUMBER OF ATOMS', found {s[:60]!r}"
            )
        lines.next(s)
    n = _number(lines, "the number of atoms", int)[0]
    common.check_count(lines.path, n, size, 4)
    flags = lines.item("BOX BOUNDS", "the box")
    tilted = flags[:3] == ["xy", "xz", "yz"]
    flags = flags[3:] if tilted else flags
    if len(flags) < 2 or flags[0] != "pp" or flags[1] != "pp":
        common.fail(
            lines.path,
            f"has boundaries {' '.join(flags) or '(none given)'} in its snapshot at step {step}",
            "jamcli takes boxes periodic in x and y (pp pp)",
        )
    bounds = [_number(lines, "the box bounds") for _ in range(3)]
    if tilted and any(b[2] != 0 for b in bounds if len(b) > 2):
        common.fail(
            lines.path,
            f"has a tilted (triclinic) box at step {step}",
            "jamcli takes orthogonal periodic boxes only",
        )
    cols = lines.item("ATOMS", "the atom columns")
    if not parse:
        lines.i += n
        if lines.i > len(lines.lines):
            common.fail(
                lines.path, f"ends inside the snapshot at step {step}", "the file is truncated"
            )
        return step, n, bounds, cols, None
    rows = []
    for _ in range(n):
        if lines.i >= len(lines.lines):
            common.fail(
                lines.path,
                f"ends after {len(rows)} of the {n} atoms of step {step}",
                "the file is truncated",
            )
        r = lines.lines[lines.i].split()
        lines.i += 1
        if len(r) != len(cols):
            common.fail(
                lines.path,
                f"line {lines.i} has {len(r)} values for {len(cols)} columns ({' '.join(cols)})",
                "the file is truncated or damaged",
            )
        rows.append(r)
    return step, n, bounds, cols, common.floats(lines.path, rows, f"ATOMS (step {step})")


def _frame(path, step, bounds, cols, a, type_diameters):
    at = f"step {step}"
    c = {k: a[:, i] for i, k in enumerate(cols)}
    if len(c) != len(cols):
        common.fail(path, f"has repeated columns in 'ITEM: ATOMS {' '.join(cols)}'")
    if "id" in c:
        ids = c["id"].astype(np.int64)
        if np.unique(ids).size != ids.size:
            common.fail(path, f"has duplicate atom ids ({at})")
        order = np.argsort(ids, kind="stable")
        c = {k: v[order] for k, v in c.items()}
    (xlo, xhi), (ylo, yhi) = (b[:2] for b in bounds[:2])
    L = (xhi - xlo, yhi - ylo)
    for cx, cy, cz, scaled in _COORDS:
        if cx in c and cy in c:
            x, y = c[cx], c[cy]
            if scaled:
                x, y = xlo + x * L[0], ylo + y * L[1]
            if cz in c:
                common.check_z(path, c[cz], at)
            break
    else:
        common.fail(
            path,
            f"has no coordinate columns (x y, xu yu, xs ys or xsu ysu) in "
            f"'ITEM: ATOMS {' '.join(cols)}'",
            "dump x y (and diameter or type)",
        )
    types = c["type"].astype(np.int64) if "type" in c else None
    if "diameter" in c:
        d = c["diameter"]
    elif "radius" in c:
        d = 2 * c["radius"]
    elif types is not None:
        d = common.diameters_of_types(path, types, type_diameters)
    else:
        common.fail(
            path,
            f"has neither a diameter, radius nor type column in 'ITEM: ATOMS {' '.join(cols)}'",
            "dump diameter (or type, with diameters)",
        )
    vectors = {}
    for k in cols:
        if k.endswith("[1]") and k[:-3] + "[2]" in c:
            vectors[k[:-3]] = (k, k[:-3] + "[2]", k[:-3] + "[3]")
    vectors.update({name: cs for name, cs in _NAMED.items() if cs[0] in c and cs[1] in c})
    vec = {
        name: np.column_stack([c[a1], c[a2]])
        for name, (a1, a2, a3) in vectors.items()
        if a3 not in c or not c[a3].any()
    }
    fr = common.Frame(
        np.column_stack([x, y]), np.ascontiguousarray(d), L, (xlo, ylo), vec, types, step
    )
    common.check_frame(path, fr, at)
    return fr


def read(path, frame=None, type_diameters=None):
    """The snapshots of a LAMMPS text dump (all, or the one numbered ``frame``)."""
    text, digest = common.read_text(path)
    size = os.path.getsize(path)
    lines = _Lines(path, text)
    heads, frames = [], []
    while lines.more():
        lines.item("TIMESTEP", "a snapshot")
        heads.append(lines.i)
        _snapshot(lines, size, parse=False)
    if not heads:
        common.fail(path, "holds no snapshot ('ITEM: TIMESTEP')", "is it a LAMMPS text dump?")
    for start in common.pick(path, heads, frame):
        lines.i = start
        step, _, bounds, cols, a = _snapshot(lines, size, parse=True)
        frames.append(_frame(path, step, bounds, cols, a, type_diameters))
    return common.Packings(frames, str(path), digest, "lammps-dump")


def write(path, rec, scaled=False):
    """Write the frames of ``rec`` as a LAMMPS text dump, one snapshot per frame."""
    out = []
    for k, fr in enumerate(rec.frames):
        (x0, y0), (Lx, Ly) = fr.origin, fr.box
        types = np.ones(fr.n, np.int64) if fr.types is None else np.asarray(fr.types)
        xyz = "xs ys zs" if scaled else "x y z"
        vcols = "".join(f" {v}[1] {v}[2] {v}[3]" for v in fr.vectors)
        out += [
            "ITEM: TIMESTEP",
            str(fr.step if fr.step is not None else k),
            "ITEM: NUMBER OF ATOMS",
            str(fr.n),
            "ITEM: BOX BOUNDS pp pp pp",
            f"{common.fmt(x0)} {common.fmt(x0 + Lx)}",
            f"{common.fmt(y0)} {common.fmt(y0 + Ly)}",
            "-0.5 0.5",
            f"ITEM: ATOMS id type {xyz} diameter{vcols}",
        ]
        x = fr.positions
        if scaled:
            x = (x - np.asarray(fr.origin)) / np.asarray(fr.box, dtype=float)
        vs = [np.asarray(v).tolist() for v in fr.vectors.values()]
        for i, ((a, b), d, t) in enumerate(zip(x.tolist(), fr.diameters.tolist(), types.tolist())):
            extra = "".join(f" {common.fmt(v[i][0])} {common.fmt(v[i][1])} 0.0" for v in vs)
            out.append(f"{i + 1} {t} {common.fmt(a)} {common.fmt(b)} 0.0 {common.fmt(d)}{extra}")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")
