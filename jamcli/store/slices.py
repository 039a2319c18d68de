"""A task's input that stays in its store until the task runs: ``StoreSlice`` names one
packing's row of an array (store path, store id, array, row, columns), so the driver of a
stage holds no ensemble of arrays, only references.

Where it is read: ``execution.taskcall.call`` replaces every ``StoreSlice`` among a task's
arguments by its array just before the task runs, in the worker. Local workers share the
driver's filesystem, so a reference travels as a few bytes. A Dask worker may not see the
store: it then reports so (``NotVisible``) and the driver resubmits the task with its slices
read on the driver (``resolve``, one task at a time: the in-flight tasks are bounded).
``inline()`` gives a slice that carries its data (pickled with it).
A store replaced after the stage started (another id at the path) is not read: ``NotVisible``.
"""

import numpy as np

from .io import open_store


class NotVisible(Exception):
    """The store of a ``StoreSlice`` is not at its path here (another machine, or replaced)."""


class StoreSlice:
    """Row ``row`` of array ``name`` of the store at ``path`` (absolute; id ``store_id``),
    then ``cols`` (None: all; a slice or an index array over the next axis)."""

    def __init__(self, path, store_id, name, row, cols=None, data=None):
        self.path, self.store_id, self.name = str(path), str(store_id), str(name)
        self.row, self.cols, self._data = int(row), cols, data

    def load(self):
        """The array (from the store, or the inlined copy); ``NotVisible`` if the store is
        not the one named here."""
        if self._data is not None:
            return self._data
        try:
            g, meta = open_store(self.path)
        except Exception as exc:  # absent, unreadable: not this machine's store
            raise NotVisible(f"{self.path}: {exc}") from None
        if meta.get("id") != self.store_id:
            raise NotVisible(f"{self.path} is another store than the stage read (id changed)")
        arr, c = g[self.name], self.cols
        if c is None:
            return arr[self.row]
        if isinstance(c, slice):
            return arr[self.row, c]
        c = np.asarray(c, np.int64)
        if c.size == 0:
            return np.zeros((0, *arr.shape[2:]), arr.dtype)
        lo = int(c.min())  # the covering columns only, not the whole row
        return np.ascontiguousarray(arr[self.row, lo : int(c.max()) + 1][c - lo])

    def inline(self):
        """This slice with its data read now (travels with the task)."""
        return StoreSlice(self.path, self.store_id, self.name, self.row, self.cols, self.load())

    def __reduce__(self):
        return StoreSlice, (self.path, self.store_id, self.name, self.row, self.cols, self._data)

    def __repr__(self):
        return f"StoreSlice({self.path!r}, {self.name!r}, row={self.row})"


def columns(mask):
    """The columns of a boolean ``mask`` as a slice when contiguous (a cheap read), else an
    index array."""
    idx = np.flatnonzero(mask)
    if idx.size and idx[-1] - idx[0] == idx.size - 1:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def resolve(args):
    """``args`` with every ``StoreSlice`` replaced by its array."""
    return tuple(a.load() if isinstance(a, StoreSlice) else a for a in args)
