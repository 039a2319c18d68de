"""Run independent tasks over the cores, or on a Dask cluster, with a progress bar and checkpoints.

Each task is a picklable ``(name, args)``; ``fn(*args)`` returns a dict of arrays/scalars.
Finished tasks are saved to a ``store.Checkpoint`` as they complete, so an interrupted run
resumes with only the missing tasks. Where they run is chosen by the context ``executor``
that the command line sets around a stage (``--scheduler``): without one, worker processes of
this machine come from a fork server (a clean process started for the purpose: forking the
caller itself would break once numba's thread pool is running there); with one, the tasks go
to a Dask cluster (``jamcli.cluster``; ``distributed`` is imported only then). Every worker
limits its BLAS and numba threads per task with threadpoolctl / ``numba.set_num_threads``
(``call``); compiled kernels load from numba's cache.
"""

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

from tqdm import tqdm

from .errors import RunError

#: The cluster executor set by ``executor(...)``; None: local worker processes.
_CLUSTER = None


def n_workers(requested, n_tasks):
    """Worker count: ``requested`` or one per available core, never more than tasks."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(requested or cores or 1, n_tasks))


def _ignore_sigint():
    """Worker initializer: Ctrl-C (SIGINT to the whole process group) is the driver's to
    handle; it stops the workers itself (``_stop``), so no worker prints a traceback and no
    dead worker can be mistaken for a crash."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(pool):
    """Cancel the queued tasks of ``pool`` and end its worker processes now."""
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()


@contextlib.contextmanager
def executor(scheduler=None, scheduler_file=None, security=None):
    """Run the ``run_tasks`` calls inside on the Dask scheduler at ``scheduler`` (address) or
    named by ``scheduler_file``, with TLS settings from the ``security`` YAML file; without
    either, locally (and ``distributed`` is not imported)."""
    global _CLUSTER
    if not (scheduler or scheduler_file):
        if security:
            from .errors import UsageError

            raise UsageError("--security needs --scheduler or --scheduler-file")
        yield None
        return
    try:
        from .cluster import DaskCluster
    except ImportError as exc:
        from .errors import UsageError

        raise UsageError(f"a scheduler needs the `dask` extra (pip install 'jamcli[dask]'): "
                         f"{exc}") from None
    prev = _CLUSTER
    with DaskCluster.connect(scheduler, scheduler_file, security) as cl:
        _CLUSTER = cl
        try:
            yield cl
        finally:
            _CLUSTER = prev


def call(fn, args, threads):
    """``fn(*args)`` with at most ``threads`` BLAS/OpenMP and numba threads (None: no limit).

    Returns (result, wall seconds). threadpoolctl acts on the libraries loaded in this process,
    which unpickling ``fn`` has imported; numba's count is per calling thread, so each thread of
    a Dask worker gets its own. The limits stay set (restoring them after every task costs a
    few ms; a worker process runs tasks only), as Dask's nanny does with OMP_NUM_THREADS=1.
    """
    if threads is not None:
        import numba
        from threadpoolctl import threadpool_limits

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        threadpool_limits(limits=threads)
    t0 = time.perf_counter()
    return fn(*args), time.perf_counter() - t0


def _local(fn, todo, checkpoint, workers, bar, log):
    """Run ``todo`` on this machine; fill ``log`` (name → [where, wall]); runtime dict."""
    nw = n_workers(workers, len(todo))
    if nw == 1 or not todo:
        for name, args in todo:
            res, wall = call(fn, args, None)
            checkpoint.save(name, res)
            log[name] = ["local", round(wall, 6)]
            bar.update()
        return {"executor": "local", "workers": 1 if todo else 0}
    share = max(1, n_workers(0, 1 << 30) // nw)  # each worker's share of the cores
    with ProcessPoolExecutor(nw, mp_context=mp.get_context("forkserver"),
                             initializer=_ignore_sigint) as pool:
        futs = {pool.submit(call, fn, args, share): name for name, args in todo}
        try:
            for fut in as_completed(futs):
                res, wall = fut.result()
                checkpoint.save(futs[fut], res)
                log[futs[fut]] = ["local", round(wall, 6)]
                bar.update()
        except BrokenProcessPool:  # killed from outside (OOM killer, kill -9)
            _stop(pool)
            raise RunError("a worker process died (killed, or out of memory); the finished "
                           "tasks are kept: rerun the same command to resume") from None
        except BaseException:  # Ctrl-C or a failed task: queued tasks are not run
            _stop(pool)
            raise
    return {"executor": "local", "workers": nw, "threads_per_worker": share}


def run_tasks(fn, tasks, checkpoint, workers=0, quiet=False, desc="tasks"):
    """Run the ``tasks`` (list of (name, args)) not yet in ``checkpoint``; save each result there.

    Results are not kept in memory: read them back with ``checkpoint.load(name)``. Where they
    ran is left in ``checkpoint.runtime`` (executor, workers, per-task [worker, wall s]) for the
    store's provenance. ``workers`` (0: one per core) applies to local runs only.
    Returns the number of tasks computed in this call.
    """
    done = checkpoint.done()
    todo = [(name, args) for name, args in tasks if name not in done]
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc=desc, unit="task",
               file=sys.stderr, disable=True if quiet else None, dynamic_ncols=True)
    t0 = time.perf_counter()
    log = {}
    try:
        if _CLUSTER is not None:
            info = _CLUSTER.run(fn, todo, checkpoint, bar, log, desc)
        else:
            info = _local(fn, todo, checkpoint, workers, bar, log)
    finally:
        bar.close()
    checkpoint.runtime = {**info, "tasks": len(tasks), "resumed": len(tasks) - len(todo),
                          "wall_seconds": round(time.perf_counter() - t0, 3), "task_log": log}
    return len(todo)
