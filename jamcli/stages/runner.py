"""The skeleton every stage shares: open inputs, fingerprint the config, open the store writer
and the checkpoint, run the tasks (``tasks.run_tasks``: local processes or a Dask cluster),
reload their results, write arrays and metrics, finish the store, build the summary line.

A stage is a ``Stage`` subclass that supplies what is its own:

* ``name``: the stage, its store's ``stage`` and its config section;
* ``prepare(*paths)``: read and check its inputs (``self.open``), return its ``Task`` list
  (or None: a stage without tasks, such as ``spectrum``) — everything that can be refused is
  refused here, before a task runs;
* ``task``: the per-task function (a module-level function: physics only, picklable
  arguments, returns a dict);
* ``reduce(w, results)``: write its arrays with ``w`` (``store.StoreWriter``) from the tasks'
  results and return the metrics (each stage reports its numerical error there);
* ``summary(metrics, wall)``: the one-line report (wall time and error).

``fixed`` names the config keys that do not change a task's result (left out of the checkpoint
key, so a rerun with another worker count resumes). Wall time runs from the stage's start.
"""

import time
from dataclasses import dataclass

from ..errors import RunError
from ..execution.tasks import run_tasks
from ..store.io import Checkpoint, StoreWriter, fingerprint, input_ref, open_store


@dataclass(frozen=True)
class Task:
    """One independent unit of work: ``name`` (its checkpoint entry), ``args`` (the picklable
    arguments of the stage's task function) and ``slot``, where its result goes in the
    stage's arrays (e.g. (packing row, mode columns); stays on the driver)."""

    name: str
    args: tuple
    slot: object = None


class Results:
    """The finished tasks' results, loaded from the checkpoint one at a time."""

    def __init__(self, checkpoint, tasks):
        self.checkpoint, self.tasks = checkpoint, tasks or []

    def __iter__(self):
        """(task, result dict) in task order."""
        for t in self.tasks:
            try:
                res = self.checkpoint.load(t.name)
            except FileNotFoundError:
                raise RunError(f"the result of task {t.name} vanished from "
                               f"{self.checkpoint.dir} (another run of the same command "
                               "finished and removed it?); nothing written") from None
            yield t, res

    def __len__(self):
        return len(self.tasks)

    def discard(self):
        """Drop the checkpoint (a result that no rerun could change, e.g. every task failed)."""
        if self.checkpoint is not None:
            self.checkpoint.clear()


class Stage:
    """Base of a stage (see the module docstring); ``run(*paths)`` runs it."""

    name = None
    task = None
    fixed = ("workers",)
    #: upstream config sections the store records (None: all of its first input's).
    carries = None

    def __init__(self, cfg, out, force=False, quiet=False):
        self.t0 = time.perf_counter()
        self.c = getattr(cfg, self.name) if cfg is not None else None
        self.out, self.force, self.quiet = out, force, quiet
        self.inputs, self.upstream = [], {}

    def open(self, path, stage):
        """Open the input store at ``path`` (must be a ``stage`` store); record it as an input
        (the first one's config is carried into this store's config)."""
        g, meta = open_store(path, stage)
        if not self.inputs:
            self.upstream = {s: v for s, v in meta["config"].items()
                             if self.carries is None or s in self.carries}
        self.inputs.append(input_ref(path, meta))
        return g, meta

    def config(self):
        """The config the store records: the upstream sections and this stage's, as given."""
        return {**self.upstream, self.name: dict(self.c.raw)}

    def key(self):
        """What identifies the tasks' results: stage, input ids, config minus ``fixed``."""
        key = {"stage": self.name}
        if self.inputs:
            key["inputs"] = [i["id"] for i in self.inputs]
        key["config"] = {k: v for k, v in self.c.raw.items() if k not in self.fixed}
        return key

    def prepare(self, *paths):
        raise NotImplementedError

    def reduce(self, w, results):
        raise NotImplementedError

    def summary(self, metrics, wall):
        raise NotImplementedError

    def run(self, *paths):
        """Run the stage on its input ``paths``; return the summary line. An exception leaving
        it carries ``checkpoint`` (the Checkpoint or None) and ``out``, for the CLI's message
        of where the finished tasks are kept."""
        ckpt = None
        try:
            tasks = self.prepare(*paths)
            with StoreWriter(self.out, self.name, self.config(), self.inputs,
                             force=self.force) as w:
                if tasks is not None:
                    ckpt = Checkpoint(self.out, fingerprint(self.key()))
                    run_tasks(self.task, [(t.name, t.args) for t in tasks], ckpt,
                              self.c.workers, self.quiet, desc=self.name)
                metrics = self.reduce(w, Results(ckpt, tasks))
                wall = time.perf_counter() - self.t0
                w.finish(metrics, wall, runtime=ckpt.runtime if ckpt is not None else None)
                if ckpt is not None:
                    ckpt.clear()
        except BaseException as exc:
            exc.checkpoint, exc.out = ckpt, self.out
            raise
        return self.summary(metrics, wall)
