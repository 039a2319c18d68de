"""Tasks on a Dask cluster: connect to a running scheduler, submit, stream results back.

Only imported when a scheduler is named (``--scheduler``, ``--scheduler-file``,
``JAMCLI_SCHEDULER``); jamcli never starts a scheduler. Tasks are today's tasks (``fn`` of the
stage, ``taskcall.call`` around it for thread limits and timing). A worker that dies mid-task is
handled by Dask itself: the scheduler reruns its tasks elsewhere (up to
``distributed.scheduler.allowed-failures`` times); a task that raises is not retried (our
tasks are deterministic). Results stream into the checkpoint as futures finish. When the
workers see the checkpoint directory (a shared filesystem, found by a probe file), they write
their result there themselves and only a receipt travels back, so large results (the modes
vectors) never pass through the client. Inputs that a task reads from a store
(``store.slices.StoreSlice``) are read by the worker where it sees the store; a worker that
does not answers so, and from then on the client reads each task's inputs just before it
submits it (at most two tasks per worker thread in flight), never the ensemble's at once.
"""

import logging
import os
import sys
import time
import uuid
from concurrent.futures import CancelledError
from contextlib import contextmanager
from pathlib import Path

from distributed import Client, KilledWorker, as_completed, get_worker
from distributed.comm.core import CommClosedError

from ..errors import RunError, UsageError
from ..store.slices import NotVisible, resolve
from .taskcall import call

#: Seconds to wait for the scheduler before giving up (exit 2).
CONNECT_TIMEOUT = 5
#: Arguments larger than this (bytes) go to the workers by ``scatter``, not in the task graph.
SCATTER_BYTES = 1 << 20
#: Let workers that see the checkpoint directory save their results there (False: every
#: result travels back to the client, which saves it; benchmarks/cluster.py compares both).
WORKERS_WRITE = True
#: What a client call raises when the scheduler is gone (killed, its machine lost): a lost
#: connection, or a reconnect that timed out.
_LOST = (CommClosedError, OSError, TimeoutError)
#: Keys a ``--security`` file may set (``distributed.Security`` keyword arguments).
SECURITY_KEYS = (
    "tls_ca_file",
    "tls_client_cert",
    "tls_client_key",
    "require_encryption",
    "tls_min_version",
)


def read_security(path):
    """``distributed.Security`` from a YAML file of its keyword arguments (certificate paths
    relative to the file)."""
    import yaml
    from distributed import Security

    p = Path(path)
    try:
        kw = yaml.safe_load(p.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise UsageError(f"--security {p}: cannot read it ({exc})") from None
    if not isinstance(kw, dict) or set(kw) - set(SECURITY_KEYS):
        raise UsageError(f"--security {p}: a mapping of {', '.join(SECURITY_KEYS)} expected")
    for k, v in kw.items():
        if k.endswith(("_file", "_cert", "_key")):
            f = (p.parent / str(v)).resolve()
            if not f.is_file():
                raise UsageError(f"--security {p}: {k} {f} does not exist")
            kw[k] = str(f)
    return Security(**kw)


@contextmanager
def _quiet_logs():
    """Silence distributed's log lines in this process (connection retries, the traceback of
    a failed reconnect to a lost scheduler): jamcli's error says what happened in one line."""
    names = [
        n
        for n in logging.Logger.manager.loggerDict
        if n == "distributed" or n.startswith("distributed.")
    ]
    logs = [logging.getLogger(n) for n in ["distributed", *names]]  # dask sets child levels
    levels = [log.level for log in logs]
    for log in logs:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(logs, levels):
            log.setLevel(level)


def _remote(fn, name, args, checkpoint, probe):
    """Worker side of a task: run it; if the checkpoint directory is visible here (``probe``
    exists), save the result into it and return only a receipt. An input store this worker
    does not see gives the marker ``(NotVisible, reason, where)``: the client sends the
    inputs."""
    where = get_worker().address
    try:
        res, wall = call(fn, args, 1)
    except NotVisible as exc:
        return NotVisible, str(exc), where
    if probe is not None and os.path.exists(probe):
        checkpoint.save(name, res)
        return None, wall, where
    return res, wall, where


def _address(scheduler, scheduler_file):
    """The scheduler's address: ``scheduler``, or the ``address`` of ``scheduler_file`` (the
    JSON that `dask scheduler --scheduler-file` writes); UsageError for a file that is none
    and for a protocol Dask does not speak (before a Client exists: a failed one hangs on
    closing)."""
    import json

    from distributed.comm import parse_address
    from distributed.comm.registry import backends

    if scheduler_file:
        try:
            scheduler = json.loads(Path(scheduler_file).read_text())["address"]
        except FileNotFoundError:
            raise UsageError(f"scheduler file {scheduler_file} does not exist") from None
        except (OSError, ValueError, TypeError, KeyError) as exc:
            raise UsageError(
                f"scheduler file {scheduler_file} is not one that `dask "
                f"scheduler --scheduler-file` writes (JSON with an address): "
                f"{type(exc).__name__}"
            ) from None
    scheme = parse_address(str(scheduler))[0]
    if scheme not in backends:
        raise UsageError(
            f"the Dask scheduler address {scheduler} has protocol {scheme}://, "
            "which Dask does not speak (use tcp:// or tls://; an http:// "
            "address is a dashboard's)"
        )
    return scheduler


class DaskCluster:
    """A client connection to a running Dask scheduler (use ``DaskCluster.connect``)."""

    def __init__(self, client, address):
        self.client, self.address = client, address

    @classmethod
    @contextmanager
    def connect(cls, scheduler=None, scheduler_file=None, security=None):
        """Connect within ``CONNECT_TIMEOUT`` s or raise UsageError naming the address."""
        if scheduler and scheduler_file:
            raise UsageError("give --scheduler or --scheduler-file, not both")
        if not (scheduler or scheduler_file):  # Client() would start a LocalCluster: never
            raise UsageError("no scheduler given")
        sec = read_security(security) if security else None
        where = scheduler or f"the scheduler file {scheduler_file}"
        address = _address(scheduler, scheduler_file)
        kw = {"security": sec} if sec is not None else {}
        with _quiet_logs():  # for the whole connection: a lost scheduler is our one line
            try:
                client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False, **kw)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise UsageError(
                    f"cannot reach the Dask scheduler at {where} within "
                    f"{CONNECT_TIMEOUT} s: {reason}"
                ) from None
            try:
                yield cls(client, client.scheduler.address)
            finally:
                client.close()

    def n_workers(self):
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def _scatter(self, args):
        """``args`` with large numpy arrays replaced by futures of data scattered to workers."""
        import numpy as np

        return tuple(
            self.client.scatter(a, hash=False)
            if isinstance(a, np.ndarray) and a.nbytes > SCATTER_BYTES
            else a
            for a in args
        )

    def run(self, fn, todo, checkpoint, bar, log, desc):
        """Run ``todo`` on the cluster, saving results to ``checkpoint``; runtime dict.

        At most two tasks per worker thread are in flight (the rest wait on the client), so the
        scheduler never holds the arguments of a whole ensemble and workers that join later
        get work.
        """
        client = self.client
        nw0 = self.n_workers()
        if nw0 == 0 and todo:
            bar.write(
                f"{desc}: no workers on {self.address} yet; waiting for them", file=sys.stderr
            )
        probe = checkpoint.dir / f".probe-{uuid.uuid4().hex}"
        if WORKERS_WRITE:
            probe.touch()
        run_id = uuid.uuid4().hex[:8]
        queue = list(reversed(todo))
        with client.as_current():
            pending = as_completed()
        names, sent = {}, {}
        shared, inline_inputs = 0, False

        def lost(name):
            return RunError(
                f"{desc} task {name} was cancelled: lost the scheduler at "
                f"{self.address}? Rerun the command to resume from the "
                "checkpoint"
            )

        def submit_more(last):
            try:
                nthreads = sum(client.nthreads().values()) if queue else 0
                while queue and pending.count() < 2 * max(nthreads, 1):
                    name, args = queue.pop()
                    if inline_inputs:  # read here, one task at a time (large: scattered)
                        args = resolve(args)
                    fut = client.submit(
                        _remote,
                        fn,
                        name,
                        self._scatter(args),
                        checkpoint,
                        str(probe),
                        key=f"jamcli-{desc}-{name}-{run_id}",
                        pure=False,
                        retries=0,
                    )
                    names[fut.key] = name
                    sent[name] = args
                    pending.add(fut)
            except _LOST as exc:
                raise lost(last) from exc

        try:
            submit_more(todo[0][0] if todo else None)
            for fut in pending:  # as futures finish
                name = names.pop(fut.key)
                try:
                    res, wall, where = fut.result()
                except KilledWorker as exc:
                    raise RunError(
                        f"{desc} task {name}: {exc}; the workers keep dying "
                        "(memory? see the worker logs)"
                    ) from None
                except (CancelledError, *_LOST):
                    raise lost(name) from None
                args = sent.pop(name)
                if res is NotVisible:  # the worker does not see an input store
                    inline_inputs = True
                    queue.append((name, args))
                    fut.release()
                    submit_more(name)
                    continue
                if res is None:
                    shared += 1
                    _wait_visible(checkpoint, name)
                else:
                    checkpoint.save(name, res)
                log[name] = [where, round(wall, 6)]
                fut.release()
                bar.update()
                submit_more(name)
        finally:
            probe.unlink(missing_ok=True)
            for fut in list(pending.futures):
                fut.cancel()
        used = sorted({w for w, _ in log.values()})
        return {
            "executor": "dask",
            "scheduler": self.address,
            "workers": max(nw0, len(used)),
            "workers_used": len(used),
            "written_by_workers": shared,
        }


def _wait_visible(checkpoint, name, timeout=30.0):
    """A result a worker wrote on the shared filesystem must be visible here (NFS caches)."""
    t_end = time.monotonic() + timeout
    while not checkpoint.has(name):
        if time.monotonic() > t_end:
            raise RunError(
                f"task {name}: a worker wrote its result in {checkpoint.dir} but "
                f"it is not visible here after {timeout:g} s"
            )
        time.sleep(0.2)
