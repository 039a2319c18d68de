"""Run independent tasks over the cores with a progress bar and checkpointing.

Each task is a picklable ``(name, args)``; ``fn(*args)`` returns a dict of arrays/scalars.
Finished tasks are saved to a ``store.Checkpoint`` as they complete, so an interrupted run
resumes with only the missing tasks. Worker processes come from a fork server (a clean process
started for the purpose): forking the caller itself would break once numba's thread pool is
running there (the parallel kernels of ``breaking``); compiled kernels load from numba's cache.
"""

import multiprocessing as mp
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed

from tqdm import tqdm

_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS")


def n_workers(requested, n_tasks):
    """Worker count: ``requested`` or one per available core, never more than tasks."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(requested or cores or 1, n_tasks))


def _quiet_sigint():
    """Worker initializer: Ctrl-C (SIGINT to the whole process group) ends a worker at once
    and without a traceback; the driver reports the interruption (exit 130)."""
    signal.signal(signal.SIGINT, lambda *_: os._exit(130))


def run_tasks(fn, tasks, checkpoint, workers=0, quiet=False, desc="tasks"):
    """Run the ``tasks`` (list of (name, args)) not yet in ``checkpoint``; save each result there.

    Results are not kept in memory: read them back with ``checkpoint.load(name)``.
    Returns the number of tasks computed in this call.
    """
    done = checkpoint.done()
    todo = [(name, args) for name, args in tasks if name not in done]
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc=desc, unit="task",
               file=sys.stderr, disable=True if quiet else None, dynamic_ncols=True)
    try:
        nw = n_workers(workers, len(todo))
        if nw == 1:
            for name, args in todo:
                checkpoint.save(name, fn(*args))
                bar.update()
        elif todo:
            # each worker gets its share of the cores for BLAS and numba threads; the fork
            # server reads the environment when it starts, before it imports numpy
            share = str(max(1, (n_workers(0, 1 << 30)) // nw))
            saved = {k: os.environ.get(k) for k in _THREAD_VARS}
            os.environ.update({k: share for k in _THREAD_VARS})
            ctx = mp.get_context("forkserver")
            try:
                pool = ProcessPoolExecutor(nw, mp_context=ctx, initializer=_quiet_sigint)
                futs = {pool.submit(fn, *args): name for name, args in todo}
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
            with pool:
                try:
                    for fut in as_completed(futs):
                        checkpoint.save(futs[fut], fut.result())
                        bar.update()
                except BaseException:  # Ctrl-C or a failed task: queued tasks are not run
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    finally:
        bar.close()
    return len(todo)
