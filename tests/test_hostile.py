"""Hostile input: every bad input of issue 9, as a table.

Each case must give its exit code, exactly one line of output (stdout and stderr together)
with no traceback, and leave the directory exactly as it was: no output store, no
``.OUT.tmp-*``, no ``OUT.partial/``, every user file byte for byte unchanged.
Real processes check what the terminal shows, SIGINT/SIGKILL and a read-only directory.
"""

import hashlib
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from processes import alive, stop, tree, wait_for

from jamcli.cli import main


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


def snapshot(root):
    """{relative path: content hash (files) or 'dir'} of everything under ``root``."""
    out = {}
    for dirpath, dirs, files in os.walk(root):
        for d in dirs:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = "dir"
        for f in files:
            p = os.path.join(dirpath, f)
            out[os.path.relpath(p, root)] = hashlib.sha1(Path(p).read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """Small real stores (3 packings, N = 12) made by the stages, to copy and damage."""
    d = tmp_path_factory.mktemp("hostile-stores")
    steps = [
        ("pack", "--set", "pack.packings=3", "-q", "-o", d / "p.zarr"),
        ("modes", d / "p.zarr", "-q", "-o", d / "m.zarr"),
        ("deltac", d / "m.zarr", "-q", "-o", d / "d.zarr"),
        ("pack", "--set", "pack.seed=3", "-q", "-o", d / "p3.zarr"),
    ]
    for args in steps:
        r = cli(*args)
        assert r.exit_code == 0, r.output
    return d


# --- the table: name → (setup(tmp, stores) → command args, exit code, text in the line) ---


def _copy(stores, tmp, name):
    shutil.copytree(stores / name, tmp / name)
    return tmp / name


def _text(tmp, name, content):
    p = tmp / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return p


def _damaged(what):
    def setup(tmp, stores):
        m = _copy(stores, tmp, "m.zarr")
        if what == "chunk":
            (m / "omega" / "c" / "1" / "0").unlink()
        elif what == "truncated":
            f = m / "positions" / "c" / "0" / "0" / "0"
            f.write_bytes(f.read_bytes()[:20])
        elif what == "corrupt":
            f = m / "omega" / "c" / "2" / "0"
            b = bytearray(f.read_bytes())
            b[len(b) // 2] ^= 0xFF
            f.write_bytes(bytes(b))
        elif what == "array":
            shutil.rmtree(m / "rattler")
        elif what == "zarr.json":
            (m / "zarr.json").unlink()
        return ["deltac", m, "-q", "-o", tmp / "out.zarr"]

    return setup


def _user_dir(tmp, stores):
    (tmp / "results").mkdir()
    (tmp / "results" / "thesis.tex").write_text("years of work")
    return ["pack", "-q", "-o", tmp / "results", "--force"]


def _foreign_zarr(tmp, stores):
    import zarr

    g = zarr.open_group(str(tmp / "theirs.zarr"), mode="w", zarr_format=3)
    g.create_array("x", shape=(3,), dtype="f8")[...] = 1.0
    return ["pack", "-q", "-o", tmp / "theirs.zarr", "--force"]


def _scene(text, *extra):
    def setup(tmp, stores):
        return ["run", _text(tmp, "scene.yaml", text), "-d", tmp / "out", "-q", *extra]

    return setup


def _run_over_user_dir(tmp, stores):
    (tmp / "out" / "pack.zarr").mkdir(parents=True)
    (tmp / "out" / "pack.zarr" / "notes.txt").write_text("mine")
    return ["run", _text(tmp, "scene.yaml", "pack:\n  N: 12\n"), "-d", tmp / "out", "-q", "--force"]


CASES = {
    # configuration files and --set
    "yaml not utf-8": (
        lambda t, s: [
            "pack",
            "-c",
            _text(t, "s.yaml", b"pack:\n  N: 12\xe9\n"),
            "-o",
            t / "o.zarr",
        ],
        2,
        "not UTF-8",
    ),
    "yaml duplicate key": (
        lambda t, s: [
            "pack",
            "-c",
            _text(t, "s.yaml", "pack:\n  N: 12\n  dphi: 1e-4\n  N: 20\n"),
            "-o",
            t / "o.zarr",
        ],
        2,
        "duplicate key 'N' on line 4",
    ),
    "yaml duplicate section": (
        lambda t, s: [
            "pack",
            "-c",
            _text(t, "s.yaml", "pack:\n  N: 12\npack:\n  N: 20\n"),
            "-o",
            t / "o.zarr",
        ],
        2,
        "duplicate key 'pack'",
    ),
    "--set duplicate key": (
        lambda t, s: [
            "pack",
            "--set",
            "perturb.delta={ratio: [1], ratio: [2]}",
            "-o",
            t / "o.zarr",
        ],
        2,
        "duplicate key 'ratio'",
    ),
    "yaml invalid": (
        lambda t, s: ["pack", "-c", _text(t, "s.yaml", "pack: {N: 12\n"), "-o", t / "o.zarr"],
        2,
        "not valid YAML",
    ),
    "yaml missing": (
        lambda t, s: ["pack", "-c", t / "nope.yaml", "-o", t / "o.zarr"],
        2,
        "cannot read config",
    ),
    "yaml is a directory": (
        lambda t, s: ["pack", "-c", t, "-o", t / "o.zarr"],
        2,
        "cannot read config",
    ),
    "dphi beyond reach": (
        lambda t, s: ["pack", "--set", "pack.dphi=0.9", "-o", t / "o.zarr"],
        2,
        "pack.dphi",
    ),
    "N too small": (lambda t, s: ["pack", "--set", "pack.N=3", "-o", t / "o.zarr"], 2, "pack.N"),
    "unknown potential": (
        lambda t, s: ["pack", "--set", "pack.potential=sprign", "-o", t / "o.zarr"],
        2,
        "did you mean 'spring'",
    ),
    "--set without =": (
        lambda t, s: ["pack", "--set", "pack.N", "-o", t / "o.zarr"],
        2,
        "section.key=value",
    ),
    # outputs that would lose data (bug 5)
    "-o is a file, --force": (
        lambda t, s: ["pack", "-q", "-o", _text(t, "data.csv", "1,2\n"), "--force"],
        2,
        "is a file",
    ),
    "-o is a user directory, --force": (_user_dir, 2, "not a jamcli store"),
    "-o is an empty directory, --force": (
        lambda t, s: ["pack", "-q", "-o", (t / "e").mkdir() or t / "e", "--force"],
        2,
        "empty directory",
    ),
    "-o is a foreign zarr store, --force": (_foreign_zarr, 2, "not written by jamcli"),
    "-o is the input, --force": (
        lambda t, s: ["modes", _copy(s, t, "p.zarr"), "-q", "-o", t / "p.zarr", "--force"],
        2,
        "an input of this command",
    ),
    "-o is the --deltac input, --force": (
        lambda t, s: [
            "perturb",
            _copy(s, t, "m.zarr"),
            "--deltac",
            _copy(s, t, "d.zarr"),
            "-q",
            "-o",
            t / "d.zarr",
            "--force",
        ],
        2,
        "an input of this command",
    ),
    "-o is a merge input, --force": (
        lambda t, s: [
            "merge",
            _copy(s, t, "p.zarr"),
            _copy(s, t, "p3.zarr"),
            "-o",
            t / "p3.zarr",
            "--force",
        ],
        2,
        "an input of this command",
    ),
    "-o is a scaling input, --force": (
        lambda t, s: ["scaling", _copy(s, t, "d.zarr"), "-o", t / "d.zarr", "--force"],
        2,
        "an input of this command",
    ),
    "-o exists, no --force": (
        lambda t, s: ["pack", "-q", "-o", _copy(s, t, "p.zarr")],
        2,
        "--force",
    ),
    "-o in a missing directory": (
        lambda t, s: ["pack", "-q", "-o", t / "no" / "p.zarr"],
        2,
        "does not exist",
    ),
    "-o inside a store": (
        lambda t, s: ["modes", _copy(s, t, "p.zarr"), "-q", "-o", t / "p.zarr" / "m.zarr"],
        2,
        "inside the zarr",
    ),
    # damaged or wrong inputs (bug 7)
    "input: missing chunk": (_damaged("chunk"), 2, "chunk 1/0 of array `omega` is missing"),
    "input: truncated chunk": (_damaged("truncated"), 2, "`positions` has an unreadable chunk"),
    "input: corrupted chunk": (_damaged("corrupt"), 2, "`omega` has an unreadable chunk"),
    "input: missing array": (_damaged("array"), 2, "`rattler` is missing"),
    "input: missing zarr.json": (_damaged("zarr.json"), 2, "root zarr.json is missing"),
    "input does not exist": (
        lambda t, s: ["modes", t / "nope.zarr", "-o", t / "o.zarr"],
        2,
        "does not exist",
    ),
    "input is a file": (
        lambda t, s: ["modes", _text(t, "p.zarr", "x"), "-o", t / "o.zarr"],
        2,
        "is a file",
    ),
    "input of the wrong stage": (
        lambda t, s: ["deltac", _copy(s, t, "p.zarr"), "-q", "-o", t / "o.zarr"],
        2,
        "`modes` needed",
    ),
    # run checks the whole chain first (bug 8) and leaves no empty -d (bug 10)
    "run: deltac without modes": (_scene("pack:\n  N: 12\ndeltac:\n"), 2, "`deltac` needs `modes`"),
    "run: spectrum without perturb": (
        _scene("pack:\nmodes:\nspectrum:\n"),
        2,
        "`spectrum` needs `perturb`",
    ),
    "run: modes without pack": (_scene("modes:\n"), 2, "`modes` needs `pack`"),
    "run: ratio grid without deltac": (
        _scene("pack:\nmodes:\nperturb:\n  delta: {ratio: [0.5]}\n"),
        2,
        "needs δ_c from",
    ),
    "run: bisect without deltac": (
        _scene("pack:\nmodes:\nperturb:\n  bisect: true\n"),
        2,
        "bisect needs δ_c",
    ),
    "run: no stage": (_scene("{}\n"), 2, "names no stage"),
    "run: bad key": (_scene("pack:\n  NN: 12\n"), 2, "did you mean 'N'"),
    "run: -d holds a user directory": (_run_over_user_dir, 2, "not a jamcli store"),
    # merge and scaling (bug 10)
    "merge: overlapping seeds": (
        lambda t, s: ["merge", _copy(s, t, "p.zarr"), t / "p.zarr", "-o", t / "o.zarr"],
        2,
        "seed(s) 0 (in",
    ),
    "merge: stores of different stages": (
        lambda t, s: ["merge", _copy(s, t, "p.zarr"), _copy(s, t, "m.zarr"), "-o", t / "o.zarr"],
        2,
        "is a `modes` store",
    ),
    "scaling: one group": (
        lambda t, s: ["scaling", _copy(s, t, "d.zarr"), "-o", t / "o.zarr"],
        2,
        "≥ 2 groups",
    ),
    "scaling: a packing twice": (
        lambda t, s: ["scaling", _copy(s, t, "d.zarr"), t / "d.zarr", "-o", t / "o.zarr"],
        2,
        "overlap: seed(s) 0",
    ),
    # figures
    "plot -o is a directory": (
        lambda t, s: ["plot", _copy(s, t, "p.zarr"), "-o", t],
        2,
        "is a directory",
    ),
    "plot -o is the store": (
        lambda t, s: ["plot", _copy(s, t, "p.zarr"), "-o", t / "p.zarr"],
        2,
        "is a directory",
    ),
}


#: Bad inputs of issue 9 caught by a stage itself (bug 6 in `modes`, the δ beyond the basin
#: in `perturb`) rather than by the shared store/CLI mechanism.
CASES.update(
    {
        "selection beyond the modes": (
            lambda t, s: [
                "modes",
                _copy(s, t, "p.zarr"),
                "--set",
                "modes.select=1-1000",
                "-q",
                "-o",
                t / "o.zarr",
            ],
            2,
            "modes",
        ),
        "delta beyond the basin": (
            lambda t, s: [
                "perturb",
                _copy(s, t, "m.zarr"),
                "--set",
                "perturb.delta=[5]",
                "--set",
                "perturb.packings=[0]",
                "--set",
                "perturb.oscillations=2",
                "-q",
                "-o",
                t / "o.zarr",
            ],
            2,
            "perturb.delta",
        ),
    }
)


@pytest.mark.parametrize("name", list(CASES))
def test_hostile_input(name, stores, tmp_path):
    setup, code, text = CASES[name]
    args = setup(tmp_path, stores)
    before = snapshot(tmp_path)
    r = cli(*args)
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert r.exit_code == code, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert len(lines) == 1 and lines[0].startswith("Error: "), r.output
    assert text in lines[0], lines[0]
    assert snapshot(tmp_path) == before, "the command changed the directory"


# --- real processes ---------------------------------------------------------------------

JAMCLI = [sys.executable, "-m", "jamcli.cli"]


def test_terminal_shows_one_line(stores, tmp_path):
    """What a user sees in a terminal for a damaged input: one line on stderr, nothing else."""
    args = _damaged("chunk")(tmp_path, stores)
    p = subprocess.run(JAMCLI + list(map(str, args)), capture_output=True, text=True)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr, p.stderr


def _readonly_mount(path):
    """Command prefix running inside a mount namespace where ``path`` is read-only (None if
    this machine cannot make one)."""
    probe = subprocess.run(
        [
            "unshare",
            "-m",
            "sh",
            "-c",
            f"mount --bind {path} {path} && mount -o remount,bind,ro {path} "
            f"{path} && ! touch {path}/probe",
        ],
        capture_output=True,
    )
    if probe.returncode != 0:
        return None
    return [
        "unshare",
        "-m",
        "sh",
        "-c",
        f'mount --bind {path} {path} && mount -o remount,bind,ro {path} {path} && exec "$@"',
        "sh",
    ]


def test_read_only_output_directory(tmp_path):
    """A directory the user cannot write in: exit 2 naming it, before any work is done."""
    ro = tmp_path / "ro"
    ro.mkdir()
    prefix = _readonly_mount(ro)
    if prefix is None and os.geteuid() != 0:
        ro.chmod(0o555)
        prefix = []
    if prefix is None:
        pytest.skip("root without mount namespaces: no way to make a read-only directory")
    p = subprocess.run(
        prefix + JAMCLI + ["pack", "-q", "-o", str(ro / "p.zarr")], capture_output=True, text=True
    )
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and str(ro) in p.stderr and "Traceback" not in p.stderr
    assert list(ro.iterdir()) == []


def test_permission_error_mid_run_is_one_line(tmp_path, monkeypatch):
    """A PermissionError from inside a run (here: creating the checkpoint) is mapped to
    exit 2 naming the path, never a traceback, and the half-built store is removed."""
    from jamcli.store import io as store

    def refuse(self, out, key):
        raise PermissionError(13, "Permission denied", f"{out}.partial")

    monkeypatch.setattr(store.Checkpoint, "__init__", refuse)
    r = cli("pack", "-q", "-o", tmp_path / "p.zarr")
    assert r.exit_code == 2 and "p.zarr.partial" in r.output and "Permission denied" in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "signal_exc, code, word",
    [(KeyboardInterrupt, 130, "interrupted"), ("Terminated", 143, "terminated")],
)
def test_interrupt_wrapped_by_numba_is_an_interrupt(tmp_path, monkeypatch, signal_exc, code, word):
    """A signal landing while numba unpickles a compiled function's constants surfaces as
    SystemError chained to the KeyboardInterrupt (seen in CI): still exit 130 / 143, one
    line; a SystemError without an interrupt behind it is not swallowed. (Raised where the
    driver runs: saving a finished task; the tasks themselves run in worker processes.)"""
    from jamcli import cli as jcli
    from jamcli.store import io as store

    intr = jcli.Terminated if signal_exc == "Terminated" else signal_exc

    def wrapped(*args, **kwargs):
        try:
            raise intr()
        except KeyboardInterrupt as exc:
            raise SystemError("returned a result with an exception set") from exc

    monkeypatch.setattr(store.Checkpoint, "save", wrapped)
    r = cli("pack", "-q", "-o", tmp_path / "p.zarr")
    assert r.exit_code == code and word in r.output, r.output
    assert len(r.output.strip().splitlines()) == 1 and "Traceback" not in r.output
    assert not (tmp_path / "p.zarr").exists()

    def plain(*args, **kwargs):
        raise SystemError("not an interrupt")

    monkeypatch.setattr(store.Checkpoint, "save", plain)
    r = cli("pack", "-q", "-o", tmp_path / "q.zarr")
    assert r.exit_code != 0 and isinstance(r.exception, SystemError)


def _start(args, cwd):
    return subprocess.Popen(
        JAMCLI + list(map(str, args)),
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.fixture
def start(tmp_path):
    """start(args): ``_start`` in tmp_path; at the end a process still running is stopped
    (``processes.stop``: terminate, a bounded wait, kill), never failing the test."""
    procs = []

    def go(args):
        procs.append(_start(args, tmp_path))
        return procs[-1]

    yield go
    stop(*procs)


def _done(part):
    """The finished tasks in the checkpoint ``part`` (not a half-written ``.*.tmp.npz``)."""
    return {f.name for f in part.glob("*.npz") if not f.name.startswith(".")}


# long enough that it cannot finish between two checkpoints and the signal, even on a loaded
# machine (60 packings did: FIRE got 3× faster and the run ended before SIGINT arrived)
LONG_PACK = [
    "pack",
    "--set",
    "pack.N=40",
    "--set",
    "pack.packings=2000",
    "--set",
    "pack.workers=1",
    "-q",
    "-o",
    "p.zarr",
]


@pytest.mark.parametrize("workers, to", [(1, "process"), (2, "group")])
def test_sigint_exits_130_and_keeps_the_checkpoint(tmp_path, start, workers, to):
    """Ctrl-C (SIGINT to the process group, workers included) or SIGINT to jamcli alone:
    exit 130, one line, no worker tracebacks, finished tasks kept, no half-built store."""
    args = [a.replace("workers=1", f"workers={workers}") for a in LONG_PACK]
    p = start(args)
    part = tmp_path / "p.zarr.partial"
    wait_for(lambda: len(_done(part)) >= 2, p)
    if to == "group":
        os.killpg(p.pid, signal.SIGINT)
    else:
        p.send_signal(signal.SIGINT)
    out, err = p.communicate()
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err and err.count("\n") == 1
    kept = _done(part)
    assert len(kept) >= 2
    assert f"{len(kept)} finished tasks are kept in {part.resolve()} (" in err  # not OUT.partial/
    assert not list(tmp_path.glob(".p.zarr.tmp-*")) and not (tmp_path / "p.zarr").exists()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_sigterm_exits_143_and_stops_the_workers(tmp_path, start):
    """SIGTERM (kill, a batch system's time limit) to jamcli alone: exit 143, one line, the
    finished tasks kept, no half-built store, and no worker left running (they used to go on
    computing, orphaned, after the driver died)."""
    p = start([a.replace("workers=1", "workers=2") for a in LONG_PACK])
    part = tmp_path / "p.zarr.partial"
    wait_for(lambda: len(_done(part)) >= 2, p)
    workers = tree(p.pid)[1:]
    assert workers, "no worker processes"
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate()
    assert p.returncode == 143, err
    assert "terminated" in err and "Traceback" not in err and err.count("\n") == 1
    assert len(_done(part)) >= 2
    assert not list(tmp_path.glob(".p.zarr.tmp-*")) and not (tmp_path / "p.zarr").exists()
    wait_for(lambda: not any(map(alive, workers)))  # a hang is pytest-timeout's to name


def test_sigkill_leftovers_are_cleaned_by_the_next_run(tmp_path, start):
    """SIGKILL leaves ``.OUT.tmp-PID``; the next run removes it (its PID is dead) and resumes
    from the checkpoint; a live PID's directory and other names are never touched."""
    p = start(LONG_PACK)
    part = tmp_path / "p.zarr.partial"
    wait_for(lambda: len(_done(part)) >= 2, p)
    p.kill()
    p.communicate()
    stale = tmp_path / f".p.zarr.tmp-{p.pid}"
    assert stale.is_dir()
    live = tmp_path / f".p.zarr.tmp-{os.getpid()}x"  # not our pattern (suffix)
    live.mkdir()
    alive = tmp_path / f".p.zarr.tmp-{os.getppid()}"  # a live pid: another writer
    alive.mkdir()
    other = tmp_path / ".q.zarr.tmp-1"  # another output's
    other.mkdir()
    done = _done(part)
    r = cli(
        "pack", "--set", "pack.N=40", "--set", "pack.packings=3", "-q", "-o", tmp_path / "p.zarr"
    )
    assert r.exit_code == 0, r.output
    assert not stale.exists() and live.exists() and alive.exists() and other.exists()
    assert not part.exists() and done  # resumed and then cleared


def _dead_pid():
    q = subprocess.Popen(["true"])
    q.wait()
    return q.pid


def test_interrupted_replacement_is_recovered(stores, tmp_path):
    """A writer killed between the two renames of --force left ``.OUT.old-PID`` and no
    OUT: the next writer puts the old store back first (then refuses without --force);
    an ``.old`` beside a complete OUT is removed."""
    old = tmp_path / f".p.zarr.old-{_dead_pid()}"
    shutil.copytree(stores / "p.zarr", old)
    r = cli("pack", "-q", "-o", tmp_path / "p.zarr")
    assert r.exit_code == 2 and "--force" in r.output
    assert (tmp_path / "p.zarr" / "zarr.json").exists() and not old.exists()
    shutil.copytree(stores / "p.zarr", old)
    r = cli("pack", "-q", "-o", tmp_path / "p.zarr", "--force")
    assert r.exit_code == 0, r.output
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.zarr"]
