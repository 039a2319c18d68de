"""HOOMD-blue GSD files (``gsd.hoomd``, the optional ``formats`` extra: ``gsd>=3``).

Read: every frame (or a chosen one) — ``configuration.box`` [Lx, Ly, Lz, xy, xz, yz] (HOOMD's
box is periodic and centred on 0, so the origin is (−Lx/2, −Ly/2)), ``particles.position``,
``particles.diameter`` (absent chunks take the schema's defaults: position 0, diameter 1;
per-type diameters given by the caller replace them),
``particles.typeid``, and per-particle vectors logged as ``log/particles/NAME`` (N, 2 or 3
with zero z; other logged arrays are left out).
HOOMD stores positions and diameters as float32; files jamcli writes also carry float64
copies (``log/jamcli/position``, ``log/jamcli/diameter``, ``log/jamcli/box``), used when they
agree with the float32 data, so a jamcli round trip is exact. Lengths are HOOMD's (unitless).

Refused (one line each): a file gsd cannot open (not GSD, truncated, damaged), a tilted box,
z that differ (3D data), a side ≤ 0, NaN/inf, a particle count the file is too small to
hold, a type without a given diameter, two particles at one position.
"""

import os

import numpy as np

from . import common


def _gsd(path):
    try:
        import gsd.hoomd
    except ImportError:
        common.fail(
            path,
            "needs the gsd package to be read or written",
            "install it: pip install 'jamcli[formats]'",
        )
    return gsd.hoomd


def _frame(path, f, i, type_diameters):
    where = f"frame {i}"
    b = np.asarray(f.configuration.box, dtype=np.float64)
    if b[3:].any():
        common.fail(
            path,
            f"has a tilted box, xy xz yz = {tuple(b[3:].tolist())} ({where})",
            "jamcli takes orthogonal periodic boxes only",
        )
    pos = np.asarray(f.particles.position, dtype=np.float64)
    n = int(f.particles.N)
    if pos.shape != (n, 3):
        common.fail(path, f"has positions of shape {pos.shape} for N = {n} ({where})")
    common.check_z(path, pos[:, 2], where)
    types = np.asarray(f.particles.typeid, dtype=np.int64)
    names = list(f.particles.types or [])
    if (
        names
        and all(t.lstrip("-").isdigit() for t in names)
        and types.size
        and types.max() < len(names)
    ):  # jamcli writes type ids as the names
        types = np.array([int(t) for t in names], dtype=np.int64)[types]
    d = np.asarray(f.particles.diameter, dtype=np.float64)  # the schema's default: 1
    log = f.log or {}
    vectors = {
        k.split("/", 1)[1]: common.vector2(v, n)
        for k, v in log.items()
        if k.startswith("particles/")
    }
    vectors = {k: v for k, v in vectors.items() if v is not None}
    origin, box = (-b[0] / 2, -b[1] / 2), (b[0], b[1])
    x = pos[:, :2]
    ex = [log.get(f"jamcli/{k}") for k in ("position", "diameter", "box")]
    if all(e is not None for e in ex):
        ex = [np.asarray(e, dtype=np.float64) for e in ex]
        if (
            ex[0].shape == (n, 2)
            and ex[1].shape == (n,)
            and ex[2].shape == (4,)
            and np.allclose(ex[2][:2], b[:2], rtol=1e-6, atol=0)
            and _near(_hoomd_xy(ex[0], ex[2][:2]), x, ex[2][:2])
            and np.allclose(ex[1], d, rtol=1e-6, atol=0)
        ):
            x, d, box, origin = ex[0], ex[1], tuple(ex[2][:2]), tuple(ex[2][2:])
    if type_diameters:
        d = common.diameters_of_types(path, types, type_diameters)
    fr = common.Frame(
        np.ascontiguousarray(x),
        d,
        tuple(map(float, box)),
        tuple(map(float, origin)),
        vectors,
        types,
        int(f.configuration.step),
    )
    common.check_frame(path, fr, where)
    return fr


def _hoomd_xy(x, box):
    """Positions wrapped into HOOMD's box [−L/2, L/2) centred on 0 (the same points, up to
    periodic images)."""
    half = np.asarray(box, dtype=np.float64) / 2
    return common.wrapped(x, -half, box) - half


def _near(a, b, box):
    """Whether positions ``a`` and ``b`` agree to float32 precision, up to periodic images."""
    L = np.asarray(box, dtype=np.float64)
    d = a - b
    d -= L * np.round(d / L)
    return bool((np.abs(d) <= 1e-6 * (L + np.abs(a))).all())


def read(path, frame=None, type_diameters=None):
    """The frames of a GSD file (all, or the one numbered ``frame``)."""
    hoomd = _gsd(path)
    size = os.path.getsize(path) if os.path.exists(path) else 0
    try:
        with hoomd.open(path, "r") as traj:
            m = len(traj)
            if m == 0:
                common.fail(path, "holds no frames")
            frames = []
            for i in common.pick(path, list(range(m)), frame):
                # N before the frame: a missing position chunk would be allocated as N zeros
                has = traj.file.chunk_exists(i, "particles/N")
                n = int(traj.file.read_chunk(i if has else 0, "particles/N")[0])
                common.check_count(path, n, size, 12, "particles")
                frames.append(_frame(path, traj[i], i, type_diameters))
    except (OSError, RuntimeError, ValueError, KeyError) as exc:
        common.fail(
            path,
            f"cannot be read as GSD ({' '.join(str(exc).split())[:120]})",
            "the file is damaged, truncated or not a GSD file",
        )
    return common.Packings(frames, str(path), common.sha256_of(path), "gsd")


def write(path, rec):
    """Write the frames of ``rec`` as a HOOMD GSD trajectory (one GSD frame per packing)."""
    hoomd = _gsd(path)
    with hoomd.open(path, "w") as traj:
        for k, fr in enumerate(rec.frames):
            f = hoomd.Frame()
            Lx, Ly = map(float, fr.box)
            f.configuration.box = [Lx, Ly, 0.0, 0.0, 0.0, 0.0]
            f.configuration.dimensions = 2
            f.configuration.step = fr.step if fr.step is not None else k
            types = (
                np.zeros(fr.n, dtype=np.int64)
                if fr.types is None
                else np.asarray(fr.types, dtype=np.int64)
            )
            lo = int(types.min())
            f.particles.N = fr.n
            f.particles.types = [str(t) for t in range(lo, int(types.max()) + 1)]
            f.particles.typeid = (types - lo).astype(np.uint32)
            x32 = _hoomd_xy(fr.positions, fr.box).astype(np.float32)
            half = np.array([Lx, Ly], dtype=np.float32) / 2
            x32 = np.where(x32 >= half, x32 - 2 * half, x32)  # rounding up onto +L/2
            f.particles.position = np.column_stack([x32, np.zeros(fr.n, np.float32)])
            f.particles.diameter = fr.diameters.astype(np.float32)
            f.log = {
                "jamcli/position": np.ascontiguousarray(fr.positions, np.float64),
                "jamcli/diameter": np.ascontiguousarray(fr.diameters, np.float64),
                "jamcli/box": np.array([Lx, Ly, *map(float, fr.origin)], np.float64),
            }
            for name, v in fr.vectors.items():
                f.log[f"particles/{name}"] = np.column_stack(
                    [np.asarray(v, np.float64), np.zeros(fr.n)]
                )
            traj.append(f)
