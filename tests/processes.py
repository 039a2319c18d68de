"""The processes a test starts: wait for an event they produce, and stop them whatever happened.

No wall-clock bound here: a wait that never ends is pytest-timeout's to report (the per-test
``timeout`` in pyproject.toml), by the test's name; a slow process is never a failure.
"""

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

#: seconds a process may take to exit after SIGTERM before it is SIGKILLed (a test's teardown)
GRACE = 30


def wait_for(cond, *procs, poll=0.05):
    """Return once ``cond()`` is true; fail at once if one of ``procs`` (Popen) has exited
    first, with its exit code and output, since then the event can no longer come."""
    while not cond():
        for p in procs:
            if p.poll() is not None:
                out, err = p.communicate()
                raise AssertionError(
                    f"{p.args!r} exited with {p.returncode} before the "
                    f"awaited event:\n{out or ''}{err or ''}"
                )
        time.sleep(poll)


def _leads_group(p):
    """Whether ``p`` leads its own process group (started with ``start_new_session``)."""
    try:
        return os.getpgid(p.pid) == p.pid
    except ProcessLookupError:
        return False


def _signal(p, sig, group):
    with contextlib.suppress(ProcessLookupError):
        if group:
            os.killpg(p.pid, sig)
        else:
            p.send_signal(sig)


def stop(*procs, grace=GRACE):
    """Stop and reap ``procs`` (Popen): SIGTERM to all, wait up to ``grace`` s, SIGKILL any
    still running, wait for them. Never raises for a slow exit; already-exited ones are just
    reaped. A process leading its own group is signalled with its group, and whatever of the
    group outlives it (its workers) is SIGKILLed at the end."""
    live = [(p, _leads_group(p)) for p in procs if p.poll() is None]
    for p, group in live:
        _signal(p, signal.SIGTERM, group)
    deadline = time.monotonic() + grace
    for p, _ in live:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.communicate(timeout=max(0.0, deadline - time.monotonic()))
    for p, group in live:
        if p.poll() is None:
            _signal(p, signal.SIGKILL, group)
        p.communicate()
        if group:
            _signal(p, signal.SIGKILL, True)


@contextlib.contextmanager
def running(args, **kw):
    """``subprocess.Popen(args, **kw)`` that is stopped (``stop``) when the block ends."""
    p = subprocess.Popen(args, **kw)
    try:
        yield p
    finally:
        stop(p)


def proc_stat(pid):
    """(parent pid, state, utime + stime in clock ticks) of ``pid`` from /proc, or None if it
    is gone."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(f[1]), f[0], int(f[11]) + int(f[12])


def alive(pid):
    """Whether ``pid`` is a live process (not gone, not a zombie)."""
    st = proc_stat(pid)
    return st is not None and st[1] != "Z"


def tree(pid):
    """``pid`` and every live descendant of it (from /proc)."""
    kids = {}
    for d in Path("/proc").iterdir():
        st = proc_stat(d.name) if d.name.isdigit() else None
        if st is not None:
            kids.setdefault(st[0], []).append(int(d.name))
    out, todo = [pid], [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out
