"""Packing files in and out: LAMMPS data and dump, HOOMD GSD, extended XYZ, CSV and NPZ.

``read(path, format=None, **options)`` returns a :class:`~.common.Packings` (frames in the
file's units, with the file's path and sha256); ``write(path, rec, format=None, **options)``
writes one. The format is named or taken from the file name's extension (:data:`EXTENSIONS`).
``common.in_sigma`` maps a record to σ, ``common.ensemble`` stacks its frames. Each module's
docstring says what it reads, in which units, and what it refuses.
"""

import inspect
import os
from pathlib import Path

from ..errors import UsageError
from . import extxyz, gsd, lammps_data, lammps_dump, table
from .common import Frame, Packings, ensemble, fail, frames_from_arrays, in_sigma

#: format name → (reader, writer)
FORMATS = {
    "lammps-data": (lammps_data.read, lammps_data.write),
    "lammps-dump": (lammps_dump.read, lammps_dump.write),
    "gsd": (gsd.read, gsd.write),
    "extxyz": (extxyz.read, extxyz.write),
    "csv": (table.read_csv, table.write_csv),
    "npz": (table.read_npz, table.write_npz),
}
#: file name ending → format name
EXTENSIONS = {
    ".data": "lammps-data",
    ".lmp": "lammps-data",
    ".dump": "lammps-dump",
    ".lammpstrj": "lammps-dump",
    ".gsd": "gsd",
    ".xyz": "extxyz",
    ".extxyz": "extxyz",
    ".csv": "csv",
    ".npz": "npz",
}

__all__ = [
    "EXTENSIONS",
    "FORMATS",
    "Frame",
    "Packings",
    "ensemble",
    "format_of",
    "frames_from_arrays",
    "in_sigma",
    "read",
    "write",
]


def format_of(path, format=None):
    """The format named, or the one of ``path``'s extension."""
    if format is not None:
        if format not in FORMATS:
            fail(path, f"format {format!r} is unknown", f"choose one of {', '.join(FORMATS)}")
        return format
    ext = Path(path).suffix.lower()
    if ext not in EXTENSIONS:
        fail(
            path,
            f"the extension {ext or '(none)'!r} names no format",
            f"name the format ({', '.join(FORMATS)})",
        )
    return EXTENSIONS[ext]


def _call(fn, path, fmt, args, options):
    """``fn(*args, **options)``, refusing options the format does not take (one line)."""
    takes = list(inspect.signature(fn).parameters)[len(args) :]
    extra = sorted(k for k in options if k not in takes)
    if extra:
        fail(
            path,
            f"the {fmt} format takes no {', '.join(extra)} option",
            f"its options: {', '.join(takes) or 'none'}",
        )
    return fn(*args, **options)


def read(path, format=None, **options):
    """The packings of the file at ``path`` (options: see each format's ``read``)."""
    fmt = format_of(path, format)
    if not Path(path).is_file():
        fail(path, "does not exist or is not a file")
    return _call(FORMATS[fmt][0], path, fmt, (path,), options)


def write(path, rec, format=None, **options):
    """Write ``rec`` (a :class:`Packings`) to ``path`` in the format named or implied: into a
    hidden sibling first, renamed onto ``path`` only when complete (a failed write leaves
    nothing; replacing an existing file is the caller's decision)."""
    path = Path(path)
    fmt = format_of(path, format)
    if not rec.frames:
        fail(path, "no packing to write")
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}{path.suffix}")
    try:
        _call(FORMATS[fmt][1], path, fmt, (tmp, rec), options)
        os.replace(tmp, path)
    except UsageError as exc:  # name the file the caller asked for
        raise UsageError(exc.message.replace(str(tmp), str(path))) from None
    finally:
        tmp.unlink(missing_ok=True)
