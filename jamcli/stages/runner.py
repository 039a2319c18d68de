"""The skeleton every stage shares: open inputs, fingerprint the config, open the store writer
and the checkpoint, run the tasks (``tasks.run_tasks``: local processes or a Dask cluster),
reload their results, write arrays and metrics, finish the store, build the summary line.

A stage is a ``Stage`` subclass that supplies what is its own:

* ``name``: the stage, its store's ``stage`` and its config section, registered in
  ``registry.STAGES`` (which also says what its store carries and its schema);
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

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from ..errors import RunError
from ..execution.tasks import run_tasks
from ..store.io import Checkpoint, StoreWriter, fingerprint, input_ref, open_store
from .registry import STAGES


@dataclass(frozen=True)
class Task:
    """One independent unit of work: ``name`` (its checkpoint entry), ``args`` (the picklable
    arguments of the stage's task function) and ``slot``, where its result goes in the
    stage's arrays (e.g. (packing row, mode columns); stays on the driver)."""

    name: str
    args: tuple[Any, ...]
    slot: Any = None


class Results:
    """The finished tasks' results, loaded from the checkpoint one at a time."""

    def __init__(self, checkpoint: Checkpoint | None, tasks: list[Task] | None) -> None:
        self.checkpoint, self.tasks = checkpoint, tasks or []

    def __iter__(self) -> Iterator[tuple[Task, dict[str, Any]]]:
        """(task, result dict) in task order."""
        ckpt = self.checkpoint
        for t in self.tasks:
            assert ckpt is not None, "tasks without a checkpoint"
            try:
                res = ckpt.load(t.name)
            except FileNotFoundError:
                raise RunError(
                    f"the result of task {t.name} vanished from "
                    f"{ckpt.dir} (another run of the same command "
                    "finished and removed it?); nothing written"
                ) from None
            yield t, res

    def __len__(self) -> int:
        return len(self.tasks)

    def discard(self) -> None:
        """Drop the checkpoint (a result that no rerun could change, e.g. every task failed)."""
        if self.checkpoint is not None:
            self.checkpoint.clear()


class Stage:
    """Base of a stage (see the module docstring); ``run(*paths)`` runs it."""

    name: str = ""
    #: the stage's task function, by its name in the stage's module: looked up when the stage
    #: runs (so a test may replace the module's function); "" for a stage without tasks
    task_function: str = ""
    fixed: tuple[str, ...] = ("workers",)

    def __init__(self, cfg: Any, out: str, force: bool = False, quiet: bool = False) -> None:
        self.t0 = time.perf_counter()
        self.c: Any = getattr(cfg, self.name) if cfg is not None else None
        self.out, self.force, self.quiet = out, force, quiet
        self.inputs: list[dict[str, Any]] = []
        self.upstream: dict[str, Any] = {}

    @property
    def carries(self) -> tuple[str, ...] | None:
        """The upstream config sections the store records (``StageSpec.carries``)."""
        return STAGES[self.name].carries

    @property
    def task(self) -> Callable[..., dict[str, Any]] | None:
        """The task function ``task_function`` of the stage's module, or None."""
        if not self.task_function:
            return None
        fn: Callable[..., dict[str, Any]] = getattr(
            sys.modules[type(self).__module__], self.task_function
        )
        return fn

    def open(self, path: str, stage: str) -> tuple[Any, dict[str, Any]]:
        """Open the input store at ``path`` (must be a ``stage`` store); record it as an input
        (the first one's config is carried into this store's config)."""
        g, meta = open_store(path, stage)
        if not self.inputs:
            self.upstream = {
                s: v for s, v in meta["config"].items() if self.carries is None or s in self.carries
            }
        self.inputs.append(input_ref(path, meta))
        return g, meta

    def config(self) -> dict[str, Any]:
        """The config the store records: the upstream sections and this stage's, as given."""
        return {**self.upstream, self.name: dict(self.c.raw)}

    def key(self) -> dict[str, Any]:
        """What identifies the tasks' results: stage, input ids, config minus ``fixed``."""
        key: dict[str, Any] = {"stage": self.name}
        if self.inputs:
            key["inputs"] = [i["id"] for i in self.inputs]
        key["config"] = {k: v for k, v in self.c.raw.items() if k not in self.fixed}
        return key

    def prepare(self, *paths: str) -> list[Task] | None:
        raise NotImplementedError

    def reduce(self, w: StoreWriter, results: Results) -> dict[str, Any]:
        raise NotImplementedError

    def summary(self, metrics: dict[str, Any], wall: float) -> str:
        raise NotImplementedError

    def run(self, *paths: str) -> str:
        """Run the stage on its input ``paths``; return the summary line. An exception leaving
        it carries ``checkpoint`` (the Checkpoint or None) and ``out``, for the CLI's message
        of where the finished tasks are kept."""
        ckpt = None
        try:
            tasks = self.prepare(*paths)
            with StoreWriter(
                self.out, self.name, self.config(), self.inputs, force=self.force
            ) as w:
                if tasks is not None:
                    ckpt = Checkpoint(self.out, fingerprint(self.key()))
                    run_tasks(
                        self.task,
                        [(t.name, t.args) for t in tasks],
                        ckpt,
                        self.c.workers,
                        self.quiet,
                        desc=self.name,
                    )
                metrics = self.reduce(w, Results(ckpt, tasks))
                wall = time.perf_counter() - self.t0
                w.finish(metrics, wall, runtime=ckpt.runtime if ckpt is not None else None)
                if ckpt is not None:
                    ckpt.clear()
        except BaseException as exc:
            setattr(exc, "checkpoint", ckpt)  # noqa: B010 - read by the CLI's message
            setattr(exc, "out", self.out)  # noqa: B010
            raise
        return self.summary(metrics, wall)
