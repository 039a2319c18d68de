"""Extended XYZ files (ASE, OVITO, QUIP): one frame per block of ``N`` / comment / N lines.

Read: every frame (or a chosen one). The comment line's ``Lattice="ax ay az bx by bz cx cy cz"``
is the box (a along x, b along y; c along z is the slab, its length ignored), ``pbc`` must be
true in x and y (default true, as in ASE), ``Origin="x0 y0 z0"`` (OVITO's key) the box corner,
``Properties=name:type:ncols:…`` names the columns (default ``species:S:1:pos:R:3``): ``pos``
(2 or 3 columns), the diameter from ``diameter`` or ``radius`` (× 2), types from ``type_id``
(or ``type``), and every other real column of 2 components, or 3 with zero z, as a
per-particle vector (e.g. a mode, drawn as arrows by OVITO's vector display). Lengths are in
the file's units.

Refused (one line each): no Lattice, a tilted lattice, a non-periodic x or y, z that differ
(3D data), a side ≤ 0, NaN/inf, a count the file cannot hold, a truncated frame, a row of the
wrong length, missing ``pos`` or diameter columns, an unparsable comment line, two particles
at one position.

Write: ``species`` ``X`` (ASE's dummy atom), ``pos:R:3`` (z = 0), ``radius:R:1`` (d / 2,
exact), ``type_id:I:1``, vectors as ``NAME:R:3`` (z = 0), ``pbc="T T F"``, every float as
``repr``.
"""

import os
import shlex

import numpy as np

from . import common

_TRUE, _FALSE = {"t", "true", "1"}, {"f", "false", "0"}


def _info(path, line, k):
    """{key (lower case): value} of frame ``k``'s comment line."""
    try:
        toks = shlex.split(line)
    except ValueError as exc:
        common.fail(path, f"frame {k}: comment line cannot be parsed ({exc})")
    out = {}
    for t in toks:
        key, _, val = t.partition("=")
        out[key.lower()] = val
    return out


def _properties(path, spec, k):
    """[(name, type, ncols)] of a ``Properties`` value."""
    p = spec.split(":")
    if len(p) % 3:
        common.fail(path, f"frame {k}: Properties={spec!r} is not name:type:ncols triples")
    try:
        props = [(p[i], p[i + 1].upper(), int(p[i + 2])) for i in range(0, len(p), 3)]
    except ValueError:
        common.fail(path, f"frame {k}: Properties={spec!r} has a column count that is not a number")
    if any(t not in "SRIL" or len(t) != 1 or c < 1 for _, t, c in props):
        common.fail(path, f"frame {k}: Properties={spec!r} has a type other than S, R, I, L")
    return props


def _box(path, info, k):
    if "lattice" not in info:
        common.fail(
            path,
            f"frame {k} has no Lattice (the periodic box)",
            'add Lattice="Lx 0 0 0 Ly 0 0 0 1"',
        )
    try:
        a = np.array(info["lattice"].split(), dtype=np.float64)
    except ValueError:
        common.fail(path, f"frame {k}: Lattice={info['lattice']!r} is not numbers")
    if a.size != 9:
        common.fail(path, f"frame {k}: Lattice has {a.size} numbers, not 9")
    a = a.reshape(3, 3)
    if a[0, 1] or a[0, 2] or a[1, 0] or a[1, 2] or a[2, 0] or a[2, 1]:
        common.fail(
            path,
            f"frame {k} has a tilted lattice {a.ravel().tolist()}",
            "jamcli takes orthogonal periodic boxes only (a along x, b along y)",
        )
    pbc = info.get("pbc", "T T T").lower().split()
    if len(pbc) != 3 or any(v not in _TRUE | _FALSE for v in pbc):
        common.fail(path, f"frame {k}: pbc={info.get('pbc')!r} is not three booleans")
    if pbc[0] in _FALSE or pbc[1] in _FALSE:
        common.fail(
            path,
            f"frame {k} has open boundaries (pbc={info.get('pbc')!r})",
            "jamcli takes boxes periodic in x and y",
        )
    try:
        origin = np.array(info.get("origin", "0 0 0").split(), dtype=np.float64)
    except ValueError:
        origin = np.zeros(0)
    if origin.size != 3:
        common.fail(path, f"frame {k}: Origin={info.get('origin')!r} is not three numbers")
    return (a[0, 0], a[1, 1]), (origin[0], origin[1])


def _frame(path, n, comment, rows, k):
    info = _info(path, comment, k)
    box, origin = _box(path, info, k)
    props = _properties(path, info.get("properties", "species:S:1:pos:R:3"), k)
    width = sum(c for _, _, c in props)
    cols, at = {}, 0
    for name, t, c in props:
        cols[name] = (t, slice(at, at + c))
        at += c
    for i, r in enumerate(rows):
        if len(r) != width:
            common.fail(
                path,
                f"frame {k}, particle {i + 1}: {len(r)} columns, Properties has {width}",
                "the file is truncated or damaged",
            )
    if "pos" not in cols or cols["pos"][1].stop - cols["pos"][1].start not in (2, 3):
        common.fail(path, f"frame {k} has no pos column of 2 or 3 components", "add pos:R:3")

    def real(name):
        t, s = cols[name]
        return common.floats(path, [r[s] for r in rows], f"frame {k} column {name!r}")

    pos = real("pos")
    if pos.shape[1] == 3:
        common.check_z(path, pos[:, 2], f"frame {k}")
    if "diameter" in cols:
        d = real("diameter")[:, 0]
    elif "radius" in cols:
        d = 2 * real("radius")[:, 0]
    else:
        common.fail(path, f"frame {k} has no diameter or radius column", "add radius:R:1")
    tcol = (
        "type_id"
        if "type_id" in cols
        else ("type" if "type" in cols and cols["type"][0] == "I" else None)
    )
    types = real(tcol)[:, 0].astype(np.int64) if tcol else None
    vectors = {
        name: common.vector2(real(name), n)
        for name, (t, s) in cols.items()
        if t == "R" and name != "pos" and s.stop - s.start in (2, 3)
    }
    vectors = {k: v for k, v in vectors.items() if v is not None}
    fr = common.Frame(
        np.ascontiguousarray(pos[:, :2]), np.ascontiguousarray(d), box, origin, vectors, types
    )
    common.check_frame(path, fr, f"frame {k}")
    return fr


def read(path, frame=None):
    """The frames of an extended XYZ file (all, or the one numbered ``frame``)."""
    text, digest = common.read_text(path)
    size = os.path.getsize(path)
    lines = text.splitlines()
    heads, i = [], 0
    while i < len(lines) and lines[i].strip():
        try:
            n = int(lines[i].strip())
        except ValueError:
            common.fail(
                path,
                f"line {i + 1} should be a frame's particle count, not {lines[i].strip()[:60]!r}",
                "is it an (extended) XYZ file?",
            )
        common.check_count(path, n, size, 4, "particles")
        if i + 2 + n > len(lines):
            common.fail(
                path,
                f"frame {len(heads)} declares {n} particles but the file ends after "
                f"{max(len(lines) - i - 2, 0)}",
                "the file is truncated",
            )
        heads.append((i, n))
        i += 2 + n
    if not heads:
        common.fail(path, "holds no frame", "is it an (extended) XYZ file?")
    if any(s.strip() for s in lines[i:]):
        common.fail(
            path, f"line {i + 1} follows a blank line inside the file", "remove blank lines"
        )
    idx = list(range(len(heads)))
    frames = [
        _frame(
            path,
            heads[k][1],
            lines[heads[k][0] + 1],
            [s.split() for s in lines[heads[k][0] + 2 : heads[k][0] + 2 + heads[k][1]]],
            k,
        )
        for k in common.pick(path, idx, frame)
    ]
    return common.Packings(frames, str(path), digest, "extxyz")


def write(path, rec):
    """Write the frames of ``rec`` as extended XYZ (readable by ASE and OVITO)."""
    out = []
    for fr in rec.frames:
        (Lx, Ly), (x0, y0) = fr.box, fr.origin
        Lz = float(fr.diameters.max())
        props = "species:S:1:pos:R:3:radius:R:1:type_id:I:1" + "".join(
            f":{name}:R:3" for name in fr.vectors
        )
        out += [
            str(fr.n),
            f'Lattice="{common.fmt(Lx)} 0.0 0.0 0.0 {common.fmt(Ly)} 0.0 0.0 0.0 {common.fmt(Lz)}" '
            f'Origin="{common.fmt(x0)} {common.fmt(y0)} 0.0" Properties={props} pbc="T T F"',
        ]
        types = np.ones(fr.n, np.int64) if fr.types is None else np.asarray(fr.types)
        vs = [np.asarray(v).tolist() for v in fr.vectors.values()]
        for i, ((x, y), d, t) in enumerate(
            zip(fr.positions.tolist(), fr.diameters.tolist(), types.tolist())
        ):
            extra = "".join(f" {common.fmt(v[i][0])} {common.fmt(v[i][1])} 0.0" for v in vs)
            out.append(f"X {common.fmt(x)} {common.fmt(y)} 0.0 {common.fmt(d / 2)} {t}{extra}")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")
