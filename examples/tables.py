"""The tables of docs/data/: one writer, a `jamcli_version` column on every row.

A table is written by one make target (examples/Makefile) from stores. Each row carries the
jamcli version that made its stores (``store_version``: every store of a row must agree). A
target that has stores for only some of a table's rows replaces those rows and keeps the others
as they are, with the version that made them (``write_table(..., key=…)``), so a table can hold
rows of an older version, marked as such; `make -C examples check-data` recomputes the cheapest
row of each table with the current version (check_data.py).
"""

import csv
import os

import click

from jamcli import __version__
from jamcli.store.io import open_store

VERSION_COLUMN = "jamcli_version"


def store_version(paths, stage=None):
    """The one jamcli version recorded by the stores at ``paths`` (click error if they differ)."""
    versions = set()
    for p in paths:
        _, meta = open_store(p, stage)
        versions.add(str(meta.get("version")))
    if len(versions) != 1:
        raise click.ClickException(
            f"stores of one row were made by jamcli {' and '.join(sorted(versions))}: "
            "remake them with one version"
        )
    return versions.pop()


def read_table(path):
    """(columns, rows as dicts of strings) of a CSV table; ([], []) if it does not exist."""
    if not os.path.exists(path):
        return [], []
    with open(path, newline="") as fh:
        r = csv.DictReader(fh)
        return list(r.fieldnames or []), list(r)


def _key(row, key):
    return tuple(_norm(row[k]) for k in key)


def _norm(v):
    """A key value compared as a number where it is one ('1e-02' equals '0.01')."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


def write_table(path, columns, rows, key=None, echo=True):
    """Write ``rows`` (dicts over ``columns``, ``VERSION_COLUMN`` among them) to the CSV at
    ``path``. With ``key`` (column names) rows already in the file whose key is not among the
    new rows are kept (their own version column, sorted with the new ones by key); without
    it the file is replaced."""
    if VERSION_COLUMN not in columns:
        raise ValueError(f"a docs/data table needs a {VERSION_COLUMN} column")
    kept = []
    if key is not None:
        old_cols, old = read_table(path)
        if old and old_cols != list(columns):
            raise click.ClickException(
                f"{path} has columns {old_cols}, this writer {list(columns)}: "
                "regenerate the whole table (every row's stores) instead"
            )
        new = {_key(r, key) for r in rows}
        kept = [r for r in old if _key(r, key) not in new]
    out = kept + [{c: r[c] for c in columns} for r in rows]
    if key is not None:
        out.sort(key=lambda r: tuple((isinstance(x, str), x) for x in _key(r, key)))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), lineterminator="\n")
        w.writeheader()
        w.writerows(out)
    if echo:
        click.echo(
            f"{len(rows)} rows (jamcli {__version__}) → {path}"
            + (f", {len(kept)} older rows kept" if kept else ""),
            err=True,
        )
