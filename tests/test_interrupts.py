"""Stopping a run: SIGINT and SIGTERM stop a long task at once (it runs in a worker process the
driver kills, also when it is the only task), the message names the kept checkpoint; no
process outlives a driver killed by SIGKILL; a full disk names the path and what is kept.

Real processes; every wait is for an event (a file, CPU time spent in the kernel, a process
gone) with no clock of its own (a hang is pytest-timeout's to name), and every process is
stopped at the end (``processes.stop``: terminate, bounded wait, kill) without failing the
test for a slow exit.
"""

import contextlib
import errno
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from processes import alive, proc_stat, stop, tree, wait_for

from jamcli.cli import main

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

JAMCLI = [str(Path(sys.executable).parent / "jamcli")]


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


@pytest.fixture(scope="module")
def modes(tmp_path_factory):
    """A modes store of 2 packings, N = 12."""
    d = tmp_path_factory.mktemp("interrupt-stores")
    for args in (
        ("pack", "--set", "pack.packings=2", "-q", "-o", d / "p.zarr"),
        ("modes", d / "p.zarr", "-q", "-o", d / "m.zarr"),
    ):
        r = cli(*args)
        assert r.exit_code == 0, r.output
    return d / "m.zarr"


def _cpu(pids):
    return sum((proc_stat(p) or (0, "", 0))[2] for p in pids)


def _kill_left(pids):
    """SIGKILL whichever of ``pids`` is still alive (a test's teardown)."""
    for q in pids:
        if alive(q):
            with contextlib.suppress(OSError):
                os.kill(q, signal.SIGKILL)


@pytest.fixture
def started(tmp_path):
    """start(*args, out=name): a jamcli process in tmp_path (its own session, stderr in
    OUT.err), stopped at the end with everything it started."""
    runs = []

    def start(*args, out):
        err = open(tmp_path / f"{out}.err", "w")
        p = subprocess.Popen(
            [*JAMCLI, *map(str, args), "-o", tmp_path / out],
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
        )
        err.close()
        p.errfile = tmp_path / f"{out}.err"
        runs.append((p, []))
        return p, runs[-1][1]

    yield start
    for p, pids in runs:
        stop(p)
        _kill_left(pids)


def long_perturb(modes, workers, *extra):
    """A perturb whose every task takes hours (10⁷ periods)."""
    return (
        "perturb",
        modes,
        "--set",
        "perturb.oscillations=10000000",
        "--set",
        "perturb.modes=[1, 2]" if workers > 1 else "perturb.modes=[1]",
        "--set",
        "perturb.packings=[0]",
        "--set",
        f"perturb.workers={workers}",
        *extra,
    )


def _computing(p, pids, part):
    """Wait until the run's checkpoint exists and jamcli and its workers (not its helpers:
    the fork server, the resource tracker) have spent 1 s of CPU since: a task is inside its
    kernel. ``pids`` gets every process of the run."""
    wait_for(lambda: (part / "key.json").exists(), p)

    def cpu():
        helpers = {q for q in tree(p.pid) if (proc_stat(q) or (0,))[0] == p.pid}
        return _cpu(set(tree(p.pid)) - helpers)

    cpu0 = cpu()
    wait_for(lambda: cpu() - cpu0 >= 100, p)
    pids[:] = tree(p.pid)


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig, to, workers, code",
    [
        (signal.SIGINT, "process", 1, 130),
        (signal.SIGINT, "group", 1, 130),
        (signal.SIGTERM, "process", 1, 143),
        (signal.SIGINT, "process", 2, 130),
        (signal.SIGTERM, "process", 2, 143),
    ],
)
def test_a_long_task_stops_on_signal(modes, tmp_path, started, sig, to, workers, code):
    """A task hours long (one, or one per worker) inside its kernel: SIGINT / SIGTERM (to
    jamcli, or Ctrl-C to the group) → exit 130 / 143 without waiting for it, one line that
    names the real checkpoint directory (not `OUT.partial/`), and no process left running."""
    p, pids = started(*long_perturb(modes, workers), "-q", out="osc.zarr")
    part = tmp_path / "osc.zarr.partial"
    _computing(p, pids, part)
    os.killpg(p.pid, sig) if to == "group" else p.send_signal(sig)
    # the task takes hours: an exit at all means it did not wait for it (a hang is
    # pytest-timeout's to name)
    assert p.wait() == code
    err = (tmp_path / "osc.zarr.err").read_text().splitlines()
    assert err[0].startswith("perturb: planned ") and " h on " in err[0], err
    word = "interrupted" if sig == signal.SIGINT else "terminated"
    assert err[1:] == [f"{word}: {tmp_path / 'osc.zarr'} was not written"], err
    assert part.is_dir() and not (tmp_path / "osc.zarr").exists()
    wait_for(lambda: not any(map(alive, pids[1:])))  # every worker process gone


def test_interrupt_names_the_kept_checkpoint(modes, tmp_path, monkeypatch):
    """Interrupted after two finished tasks: the line says how many, where (the real path)
    and their size; a rerun resumes with only the rest."""
    from jamcli.store import io as store

    save, n = store.Checkpoint.save, []

    def interrupt_third(self, name, res):
        if len(n) == 2:
            raise KeyboardInterrupt
        n.append(name)
        save(self, name, res)

    args = (
        "perturb",
        modes,
        "--set",
        "perturb.oscillations=3",
        "--set",
        "perturb.workers=1",
        "-q",
        "-o",
        tmp_path / "p.zarr",
    )
    monkeypatch.setattr(store.Checkpoint, "save", interrupt_third)
    r = cli(*args)
    part = (tmp_path / "p.zarr.partial").resolve()
    assert r.exit_code == 130, r.output
    assert r.output.startswith(f"interrupted: 2 finished tasks are kept in {part} (")
    assert r.output.endswith(" MB); rerun the same command to resume\n")
    monkeypatch.setattr(store.Checkpoint, "save", save)
    r = cli(*args)
    assert r.exit_code == 0, r.output
    _, meta = store.open_store(tmp_path / "p.zarr")
    assert meta["runtime"]["resumed"] == 2


def test_full_disk_names_the_path_and_the_kept_checkpoint(modes, tmp_path, monkeypatch):
    """ENOSPC while saving the third task: exit 1, one line naming the file being written,
    the checkpoint kept (its path and size) and what to do."""
    from jamcli.store import io as store

    save, n = store.Checkpoint.save, []

    def full(*args, **kwargs):
        if len(n) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        n.append(1)
        return real(*args, **kwargs)

    import numpy as np

    real = np.savez
    monkeypatch.setattr(store.np, "savez", full)
    r = cli(
        "perturb",
        modes,
        "--set",
        "perturb.oscillations=3",
        "--set",
        "perturb.workers=1",
        "-q",
        "-o",
        tmp_path / "p.zarr",
    )
    part = (tmp_path / "p.zarr.partial").resolve()
    assert r.exit_code == 1, r.output
    lines = r.output.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: no space left writing "), lines
    assert f"{tmp_path / 'p.zarr.partial'}/." in lines[0] and ".tmp.npz: No space" in lines[0]
    assert f"2 finished tasks are kept in {part} (" in lines[0]
    assert lines[0].endswith("free space and rerun the same command to resume, or remove it")
    assert not (tmp_path / "p.zarr").exists() and save is store.Checkpoint.save
    assert not list(part.glob(".*.tmp.npz"))  # the half-written file is removed


@pytest.mark.slow
def test_sigkill_of_the_driver_leaves_no_process(modes, tmp_path, started):
    """SIGKILL of jamcli while two long tasks run: the fork server, the resource tracker and
    the workers end with it (they used to run on for as long as the tasks took)."""
    p, pids = started(*long_perturb(modes, 2), "-q", out="osc.zarr")
    _computing(p, pids, tmp_path / "osc.zarr.partial")
    assert len(pids) >= 4, pids  # jamcli, resource tracker, fork server, workers
    p.kill()
    p.wait()
    # every helper and worker ends with the driver (if one never did, pytest-timeout names
    # this test; they used to run for as long as their tasks took)
    wait_for(lambda: not any(map(alive, pids[1:])))


def test_a_concurrent_identical_run_that_won_is_reported_truly(modes, tmp_path, monkeypatch):
    """Two identical runs at once: the first to finish writes OUT and removes the shared
    checkpoint; the other says so in one line (a FileNotFoundError traceback before) and
    claims no checkpoint that is gone."""
    import shutil

    from jamcli.store import io as store

    out, save = tmp_path / "p.zarr", store.Checkpoint.save
    first = tmp_path / "first.zarr"
    r = cli("pack", "--set", "pack.packings=2", "-q", "-o", first)
    assert r.exit_code == 0, r.output

    def the_other_run_wins(self, name, res):
        save(self, name, res)
        if not out.exists():  # the other run finishes now: its store, its checkpoint gone
            shutil.copytree(first, out)
            self.clear()

    monkeypatch.setattr(store.Checkpoint, "save", the_other_run_wins)
    r = cli("pack", "--set", "pack.packings=2", "--set", "pack.workers=1", "-q", "-o", out)
    assert r.exit_code == 1 and isinstance(r.exception, SystemExit), repr(r.exception)
    lines = r.output.splitlines()
    assert lines == [
        f"Error: the result of task seed-0 vanished from {out}.partial (another "
        "run of the same command finished and removed it?); nothing written"
    ]
