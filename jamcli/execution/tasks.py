"""Run independent tasks over the cores, or on a Dask cluster, with a progress bar and checkpoints.

Each task is a picklable ``(name, args)``; ``fn(*args)`` returns a dict of arrays/scalars.
Finished tasks are saved to a ``store.Checkpoint`` as they complete, so an interrupted run
resumes with only the missing tasks. Where they run is chosen by the context ``executor``
that the command line sets around a stage (``--scheduler``): without one, worker processes of
this machine come from a fork server (a clean process started for the purpose: forking the
caller itself would break once numba's thread pool is running there); with one, the tasks go
to a Dask cluster (``jamcli.execution.dask``; ``distributed`` is imported only then). Every worker
limits its BLAS and numba threads per task with threadpoolctl / ``numba.set_num_threads``
(``call``); compiled kernels load from numba's cache.
"""

import contextlib
import contextvars
import multiprocessing as mp
import os
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

from tqdm import tqdm

from ..errors import RunError
from .taskcall import call

#: The cluster executor of the ``executor(...)`` block around this context; None: local worker
#: processes.
_CLUSTER = contextvars.ContextVar("jamcli_cluster", default=None)


def n_workers(requested, n_tasks):
    """Worker count: ``requested`` or one per available core, never more than tasks."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(requested or cores or 1, n_tasks))


def die_with_parent():
    """Linux: have the kernel SIGKILL this process when its parent ends (prctl
    PR_SET_PDEATHSIG), so that no worker outlives a driver killed by SIGKILL or the OOM
    killer; elsewhere nothing. Called by the fork server (``jamcli.execution._forkserver``) and by
    every worker it forks (``_worker_init``)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    parent = os.getppid()
    ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
    if os.getppid() != parent:  # it ended before the call
        os._exit(1)


def _worker_init():
    """Worker initializer: die with the fork server (which dies with the driver); ignore
    Ctrl-C (SIGINT to the whole process group), which is the driver's to handle: it stops
    the workers itself (``_stop``), so no worker prints a traceback. A worker starts no
    process; its start method "spawn" makes numba guard the start of its thread pool with
    a plain lock, not a named semaphore that a killed worker would leak (the resource
    tracker would warn of it when the driver exits)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    mp.set_start_method("spawn", force=True)


#: The local pool, kept for the next stage of this process (its workers keep the kernels
#: numba loaded): (worker count, ProcessPoolExecutor), or None.
_POOL = None


def _pool(nw, fn):
    """A pool of ``nw`` worker processes forked from a fork server, which preloads the module
    of ``fn`` (so a worker starts without importing numpy, numba and the stage)."""
    global _POOL
    if _POOL is not None and _POOL[0] == nw:
        return _POOL[1]
    if _POOL is not None:
        _POOL[1].shutdown()
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["jamcli.execution._forkserver", fn.__module__])
    _POOL = nw, ProcessPoolExecutor(nw, mp_context=ctx, initializer=_worker_init)
    return _POOL[1]


def _stop(pool):
    """Cancel the queued tasks of ``pool`` and kill its worker processes now (their running
    tasks are lost anyway); the next stage starts a new pool."""
    global _POOL
    for proc in list((pool._processes or {}).values()):
        proc.kill()
    pool.shutdown(wait=True, cancel_futures=True)  # quick: its workers are gone
    if _POOL is not None and _POOL[1] is pool:
        _POOL = None


@contextlib.contextmanager
def executor(scheduler=None, scheduler_file=None, security=None):
    """Run the ``run_tasks`` calls inside on the Dask scheduler at ``scheduler`` (address) or
    named by ``scheduler_file``, with TLS settings from the ``security`` YAML file; without
    either, locally (and ``distributed`` is not imported)."""
    if not (scheduler or scheduler_file):
        if security:
            from ..errors import UsageError

            raise UsageError("--security needs --scheduler or --scheduler-file")
        yield None
        return
    try:
        from .dask import DaskCluster
    except ImportError as exc:
        from ..errors import UsageError

        raise UsageError(
            f"a scheduler needs the `dask` extra (pip install 'jamcli[dask]'): {exc}"
        ) from None
    with DaskCluster.connect(scheduler, scheduler_file, security) as cl:
        token = _CLUSTER.set(cl)
        try:
            yield cl
        finally:
            _CLUSTER.reset(token)


#: Environment variable: ``1`` runs local tasks in the calling process, one after another —
#: for a debugger or profiler inside a task, and for tests that patch a task's code. Ctrl-C
#: then waits until the running kernel returns to Python.
IN_PROCESS = "JAMCLI_IN_PROCESS"


def _in_process(fn, todo, checkpoint, bar, log):
    """``todo`` run here, in order (``IN_PROCESS``); runtime dict."""
    for name, args in todo:
        res, wall = call(fn, args, None)
        checkpoint.save(name, res)
        log[name] = ["local", round(wall, 6)]
        bar.update()
    return {"executor": "in-process", "workers": 1}


def _local(fn, todo, checkpoint, workers, bar, log):
    """Run ``todo`` in worker processes of this machine (also a single task: the driver
    stays free to stop it at once on Ctrl-C or SIGTERM); fill ``log`` (name → [where,
    wall]); runtime dict. The tasks' arguments are references (``store.slices.StoreSlice``)
    where they are large, read by the worker; each result is saved into the checkpoint as it
    arrives and dropped (its future too), so the driver holds one task's result at a time."""
    if not todo:
        return {"executor": "local", "workers": 0}
    if os.environ.get(IN_PROCESS) == "1":
        return _in_process(fn, todo, checkpoint, bar, log)
    nw = n_workers(workers, len(todo))
    share = None if nw == 1 else max(1, n_workers(0, 1 << 30) // nw)  # a worker's cores
    # the pool has the requested size whatever this stage's task count, so that the next
    # stage of this process (``jamcli run``, a test session) finds it with its workers'
    # kernels loaded; a stage with fewer tasks leaves the other workers idle
    pool = _pool(n_workers(workers, 1 << 30), fn)
    try:
        futs = {pool.submit(call, fn, args, share): name for name, args in todo}
        for fut in as_completed(futs):
            name = futs.pop(fut)
            res, wall = fut.result()
            del fut
            checkpoint.save(name, res)
            del res
            log[name] = ["local", round(wall, 6)]
            bar.update()
    except BrokenProcessPool:  # killed from outside (OOM killer, kill -9)
        _stop(pool)
        raise RunError(
            "a worker process died (killed, or out of memory); the finished "
            f"tasks are kept in {checkpoint.dir}: rerun the same command to "
            "resume"
        ) from None
    except BaseException:  # Ctrl-C, SIGTERM or a failed task: queued tasks are not run
        _stop(pool)
        raise
    info = {"executor": "local", "workers": nw}
    return info if share is None else {**info, "threads_per_worker": share}


def run_tasks(fn, tasks, checkpoint, workers=0, quiet=False, desc="tasks"):
    """Run the ``tasks`` (list of (name, args)) not yet in ``checkpoint``; save each result there.

    Results are not kept in memory: read them back with ``checkpoint.load(name)``. Where they
    ran is left in ``checkpoint.runtime`` (executor, workers, per-task [worker, wall s]) for the
    store's provenance. ``workers`` (0: one per core) applies to local runs only.
    Returns the number of tasks computed in this call.
    """
    done = checkpoint.done()
    todo = [(name, args) for name, args in tasks if name not in done]
    bar = tqdm(
        total=len(tasks),
        initial=len(tasks) - len(todo),
        desc=desc,
        unit="task",
        file=sys.stderr,
        disable=True if quiet else None,
        dynamic_ncols=True,
    )
    t0 = time.perf_counter()
    log = {}
    try:
        cluster = _CLUSTER.get()
        if cluster is not None:
            info = cluster.run(fn, todo, checkpoint, bar, log, desc)
        else:
            info = _local(fn, todo, checkpoint, workers, bar, log)
    finally:
        bar.close()
    checkpoint.runtime = {
        **info,
        "tasks": len(tasks),
        "resumed": len(tasks) - len(todo),
        "wall_seconds": round(time.perf_counter() - t0, 3),
        "task_log": log,
    }
    return len(todo)
