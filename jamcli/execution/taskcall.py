"""The worker side of one task, wherever it runs (a local worker process, a Dask worker
thread): its inputs read from their stores (``store.slices.StoreSlice``), thread limits for
BLAS and numba, and the task's wall time."""

import time

from ..store.slices import resolve


def call(fn, args, threads):
    """``fn(*args)`` with at most ``threads`` BLAS/OpenMP and numba threads (None: no limit).

    Returns (result, wall seconds; reading the inputs included). threadpoolctl acts on the
    libraries loaded in this process, which unpickling ``fn`` has imported; numba's count is per
    calling thread, so each thread of a Dask worker gets its own. The limits stay set (restoring
    them after every task costs a few ms; a worker process runs tasks only), as Dask's nanny
    does with OMP_NUM_THREADS=1.
    """
    if threads is not None:
        import numba
        from threadpoolctl import threadpool_limits

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        threadpool_limits(limits=threads)
    t0 = time.perf_counter()
    return fn(*resolve(args)), time.perf_counter() - t0
