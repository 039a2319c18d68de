"""Stages on a real Dask cluster (loopback only): the same arrays as the local run, bit for bit;
resume from a checkpoint; a worker killed mid-ensemble; an unreachable scheduler; and without a
scheduler, `distributed` is never imported."""

import io
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zarr
from click.testing import CliRunner
from processes import running, stop, wait_for

from jamcli.cli import main
from jamcli.store.io import Checkpoint, open_store

distributed = pytest.importorskip("distributed")

BIN = Path(sys.executable).parent
#: pack → modes → deltac → perturb at N = 12: 3 packings, 2 perturb tasks per packing.
CHAIN = (
    "--set",
    "pack.N=12",
    "--set",
    "pack.packings=3",
    "--set",
    "perturb.modes=1-18",
    "--set",
    "perturb.delta={ratio: [0.5, 2.0]}",
    "--set",
    "perturb.oscillations=5",
)


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


def arrays(path):
    """Every array of a store (recursively) as numpy, by path."""
    out = {}

    def walk(g, prefix):
        for name, a in g.arrays():
            out[prefix + name] = a[...]
        for name, sub in g.groups():
            walk(sub, prefix + name + "/")

    walk(zarr.open_group(str(path), mode="r"), "")
    return out


def assert_same_arrays(a, b):
    x, y = arrays(a), arrays(b)
    assert x.keys() == y.keys()
    for k in x:
        assert x[k].dtype == y[k].dtype and x[k].shape == y[k].shape, k
        assert np.array_equal(x[k], y[k], equal_nan=x[k].dtype.kind == "f"), k


def chain(d, *opts, workers=2):
    """Run the four task stages into directory ``d`` with CLI options ``opts``."""
    d.mkdir(exist_ok=True)
    w = [
        x
        for s in ("pack", "modes", "deltac", "perturb")
        for x in ("--set", f"{s}.workers={workers}")
    ]
    sets = (*CHAIN, *w)
    for cmd in (
        ["pack"],
        ["modes", d / "pack.zarr"],
        ["deltac", d / "modes.zarr"],
        ["perturb", d / "modes.zarr", "--deltac", d / "deltac.zarr"],
    ):
        r = cli(*cmd, *sets, *opts, "-q", "-o", d / f"{cmd[0]}.zarr")
        assert r.exit_code == 0, r.output
    return d


@pytest.fixture(scope="module")
def local_chain(tmp_path_factory):
    return chain(tmp_path_factory.mktemp("local"))


@pytest.fixture(scope="module")
def cluster():
    """LocalCluster on loopback: 2 worker processes of 1 thread, no dashboard."""
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    ) as c:
        assert_loopback_only([os.getpid()])
        yield c


def assert_loopback_only(pids):
    """Every socket these processes (and their children) listen on is bound to 127.0.0.1."""
    import psutil

    procs = [psutil.Process(p) for p in pids]
    procs += [c for p in procs for c in p.children(recursive=True)]
    listening = [
        c.laddr
        for p in procs
        for c in p.net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN
    ]
    assert listening and all(a.ip == "127.0.0.1" for a in listening), listening


def test_chain_on_cluster_equals_local(local_chain, cluster, tmp_path, monkeypatch):
    from jamcli.execution import dask as executor

    monkeypatch.setattr(executor, "SCATTER_BYTES", 1000)  # eigenvectors go by scatter too
    d = chain(tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    for stage in ("pack", "modes", "deltac", "perturb"):
        assert_same_arrays(local_chain / f"{stage}.zarr", d / f"{stage}.zarr")
        _, meta = open_store(d / f"{stage}.zarr", stage)
        rt = meta["runtime"]
        assert rt["executor"] == "dask" and rt["scheduler"] == cluster.scheduler_address
        assert rt["workers"] == 2 and 1 <= rt["workers_used"] <= 2
        assert rt["tasks"] == len(rt["task_log"]) and rt["resumed"] == 0
        workers = set(cluster.scheduler_info["workers"])
        assert all(w in workers and t > 0 for w, t in rt["task_log"].values())
        # the workers share this filesystem: they wrote the results themselves
        assert rt["written_by_workers"] == rt["tasks"]
        _, lmeta = open_store(local_chain / f"{stage}.zarr", stage)
        assert lmeta["runtime"]["executor"] == "local"
    # perturb: each packing's modes split by cost into ≥ min(MIN_TASKS, K) tasks
    g, _ = open_store(d / "perturb.zarr", "perturb")
    from jamcli.stages.perturb import MIN_TASKS

    held = g["present"][...].sum(axis=1)
    assert meta["runtime"]["tasks"] >= int(np.minimum(MIN_TASKS, held).sum())
    r = cli("info", d / "modes.zarr")
    assert f"ran on Dask scheduler {cluster.scheduler_address}, 2 workers" in r.output


def test_resume_on_cluster(local_chain, cluster, tmp_path, monkeypatch):
    """A task in the checkpoint from a local run: the cluster computes only the rest, into the
    same checkpoint, equal to the local store; the bar starts at 1/3 and counts futures."""
    from jamcli import config
    from jamcli.execution import tasks
    from jamcli.physics.interactions.potentials import potential_id
    from jamcli.stages import pack

    out = tmp_path / "pack.zarr"
    r = cli("pack", *CHAIN, "--set", "pack.workers=1", "-q", "-o", out)
    assert r.exit_code == 0
    g, _ = open_store(out, "pack")
    c = config.load(None, ["pack.N=12"]).pack
    ckpt = Checkpoint(tmp_path / "x", {"test": "resume"})
    job = [
        (f"seed-{s}", (c.N, c.dphi, potential_id(c.potential), s, pack.protocol_from(c)))
        for s in range(3)
    ]
    assert tasks.run_tasks(pack.one_packing, job[:1], ckpt, 1, quiet=True) == 1
    bars = []

    class Bar(tasks.tqdm):  # the real bar, shown (not a TTY here) and its counts recorded
        def __init__(self, **kw):
            super().__init__(**{**kw, "disable": False, "file": io.StringIO()})
            bars.append([self.n])

        def update(self, n=1):
            super().update(n)
            bars[-1].append(self.n)

    monkeypatch.setattr(tasks, "tqdm", Bar)
    from jamcli.execution import dask as executor

    monkeypatch.setattr(executor, "WORKERS_WRITE", False)  # as without a shared filesystem
    with tasks.executor(scheduler=cluster.scheduler_address):
        assert tasks.run_tasks(pack.one_packing, job, ckpt) == 2
    assert bars == [[1, 2, 3]] and ckpt.runtime["written_by_workers"] == 0
    assert ckpt.runtime["resumed"] == 1 and sorted(ckpt.runtime["task_log"]) == ["seed-1", "seed-2"]
    for m, (name, _) in enumerate(job):
        assert np.array_equal(ckpt.load(name)["positions"], g["positions"][m])


def test_unreachable_scheduler_exit_2(tmp_path, monkeypatch):
    """Nobody listens at the address: exit 2, one line naming it, no store; the connection
    is tried for CONNECT_TIMEOUT s (a few), not for Dask's default 30 s."""
    import socket

    from jamcli.execution import dask as cluster

    with socket.socket() as s:  # a free loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    addr = f"tcp://127.0.0.1:{port}"
    p = subprocess.run(
        [BIN / "jamcli", "pack", "--scheduler", addr, "-o", tmp_path / "p.zarr"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and addr in lines[0] and "Traceback" not in p.stderr
    assert f"within {cluster.CONNECT_TIMEOUT} s" in lines[0]
    assert not (tmp_path / "p.zarr").exists()
    env = {**os.environ, "JAMCLI_SCHEDULER": addr}  # the environment variable names it too
    p = subprocess.run(
        [BIN / "jamcli", "pack", "-o", tmp_path / "p.zarr"], env=env, capture_output=True, text=True
    )
    assert p.returncode == 2 and addr in p.stderr
    timeouts = []  # in-process: the one connection attempt is bounded by CONNECT_TIMEOUT

    def client(*args, **kw):
        timeouts.append(kw.get("timeout"))
        return real(*args, **kw)

    real = cluster.Client
    monkeypatch.setattr(cluster, "Client", client)
    r = cli("pack", "--scheduler", addr, "-o", tmp_path / "p.zarr")
    assert r.exit_code == 2 and addr in r.output
    assert timeouts == [cluster.CONNECT_TIMEOUT] and 0 < cluster.CONNECT_TIMEOUT <= 10


def test_scheduler_usage_errors(tmp_path):
    r = cli("pack", "--scheduler-file", tmp_path / "none.json", "-o", tmp_path / "p.zarr")
    assert r.exit_code == 2 and "does not exist" in r.output
    r = cli("pack", "--security", tmp_path / "none.yaml", "-o", tmp_path / "p.zarr")
    assert r.exit_code == 2 and "--security needs --scheduler" in r.output
    bad = tmp_path / "sec.yaml"
    bad.write_text("tls_ca_file: missing.pem\n")
    r = cli(
        "pack", "--scheduler", "tls://127.0.0.1:1", "--security", bad, "-o", tmp_path / "p.zarr"
    )
    assert r.exit_code == 2 and "missing.pem" in r.output


def test_local_run_never_imports_distributed(tmp_path):
    code = (
        "import sys; from jamcli.cli import main\n"
        f"main(['pack', '--set', 'pack.N=12', '-q', '-o', {str(tmp_path / 'p.zarr')!r}],"
        " standalone_mode=False)\n"
        "assert 'distributed' not in sys.modules, 'distributed imported'\n"
        "assert 'dask' not in sys.modules, 'dask imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def _start(*args):
    return subprocess.Popen(
        [str(BIN / "dask"), *map(str, args)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


@pytest.fixture
def dask_processes(tmp_path):
    """`dask scheduler` on loopback with a scheduler file, two `dask worker --no-nanny`;
    stopped (workers first) by ``processes.stop`` whatever the test did."""
    sf = tmp_path / "scheduler.json"
    # --no-dashboard alone still serves HTTP on 0.0.0.0:8787: bind that to loopback too
    procs = [
        _start(
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--dashboard-address",
            "127.0.0.1:0",
            "--scheduler-file",
            sf,
        )
    ]
    try:
        wait_for(sf.exists, procs[0])
        procs += [
            _start(
                "worker",
                "--scheduler-file",
                sf,
                "--nthreads",
                "1",
                "--no-nanny",
                "--host",
                "127.0.0.1",
                "--dashboard-address",
                "127.0.0.1:0",
                "--name",
                f"w{i}",
            )
            for i in range(2)
        ]
        with distributed.Client(scheduler_file=str(sf), timeout=30) as c:
            wait_for(lambda: len(c.scheduler_info(n_workers=-1)["workers"]) == 2, *procs)
        assert_loopback_only([p.pid for p in procs])
        yield sf, procs
    finally:
        stop(*procs[1:])  # the workers, then the scheduler they would try to reach
        stop(procs[0])


@pytest.mark.slow
def test_cli_scheduler_file_worker_killed(dask_processes, local_chain, tmp_path):
    """Via the CLI and a scheduler file: `jamcli run` of the chain equals the local chain; then
    an N = 240 ensemble with one worker SIGKILLed (no nanny) once the first results are in:
    Dask reruns its task on the other, every packing is ok and equal to the local run."""
    sf, procs = dask_processes
    scene = tmp_path / "scene.yaml"
    scene.write_text("pack: {}\nmodes: {}\ndeltac: {}\nperturb: {}\n")
    sets = [x for x in CHAIN if x != "--set"]
    p = subprocess.run(
        [
            BIN / "jamcli",
            "run",
            scene,
            "-d",
            tmp_path / "run",
            "-q",
            "--scheduler-file",
            sf,
            *[f"--set={x}" for x in sets],
        ],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    for stage in ("pack", "modes", "deltac", "perturb"):
        assert_same_arrays(local_chain / f"{stage}.zarr", tmp_path / "run" / f"{stage}.zarr")
        assert open_store(tmp_path / "run" / f"{stage}.zarr")[1]["runtime"]["executor"] == "dask"

    sets = ["--set", "pack.N=240", "--set", "pack.dphi=0.01", "--set", "pack.packings=4"]
    local, remote = tmp_path / "local.zarr", tmp_path / "dask.zarr"
    partial = Path(f"{remote}.partial")
    with running(
        [BIN / "jamcli", "pack", *sets, "--scheduler-file", sf, "-q", "-o", remote],
        stderr=subprocess.PIPE,
        text=True,
    ) as job:
        wait_for(lambda: partial.exists() and list(partial.glob("seed-*.npz")), job)
        procs[1].send_signal(signal.SIGKILL)  # it holds a task: one is running on each worker
        _, err = job.communicate()
        assert job.returncode == 0, err
    r = cli("pack", *sets, "--set", "pack.workers=2", "-q", "-o", local)
    assert r.exit_code == 0
    assert_same_arrays(local, remote)
    g, meta = open_store(remote, "pack")
    log = meta["runtime"]["task_log"]
    assert g["ok"][...].all() and sorted(log) == [f"seed-{s}" for s in range(4)]
    assert meta["runtime"]["workers"] == 2


def test_tls_scheduler_with_security_file(tmp_path):
    """A tls:// LocalCluster (self-signed certificate made by openssl): `--security` connects,
    without it the TLS handshake fails → exit 2 naming the address."""
    import shutil

    if not shutil.which("openssl"):
        pytest.skip("openssl not found")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "1",
            "-subj",
            "/CN=localhost",
            "-keyout",
            key,
            "-out",
            cert,
        ],
        check=True,
        capture_output=True,
    )
    sec = {
        f"tls_{who}_{what}": str(f)
        for who in ("scheduler", "worker", "client")
        for what, f in (("cert", cert), ("key", key))
    }
    security = distributed.Security(tls_ca_file=str(cert), require_encryption=True, **sec)
    yaml_file = tmp_path / "security.yaml"
    yaml_file.write_text(
        "tls_ca_file: cert.pem\ntls_client_cert: cert.pem\n"
        "tls_client_key: key.pem\nrequire_encryption: true\n"
    )
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        protocol="tls://",
        security=security,
    ) as c:
        addr = c.scheduler_address
        assert addr.startswith("tls://127.0.0.1:")
        r = cli(
            "pack",
            "--set",
            "pack.N=12",
            "--scheduler",
            addr,
            "--security",
            yaml_file,
            "-q",
            "-o",
            tmp_path / "p.zarr",
        )
        assert r.exit_code == 0, r.output
        assert open_store(tmp_path / "p.zarr")[1]["runtime"]["scheduler"] == addr
        r = cli("pack", "--set", "pack.N=12", "--scheduler", addr, "-o", tmp_path / "q.zarr")
        assert r.exit_code == 2 and addr in r.output


@pytest.mark.parametrize(
    "content, why",
    [("garbage{", "JSONDecodeError"), ('{"x": 1}', "KeyError"), ("[1]", "TypeError")],
)
def test_scheduler_file_that_is_not_one_exit_2(tmp_path, content, why):
    """A --scheduler-file that is not the JSON `dask scheduler` writes: one line, exit 2
    (an AssertionError traceback from distributed before)."""
    f = tmp_path / "sched.json"
    f.write_text(content)
    p = subprocess.run(
        [BIN / "jamcli", "pack", "--scheduler-file", f, "-o", tmp_path / "p.zarr"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert p.stderr.splitlines() == [
        f"Error: scheduler file {f} is not one that `dask "
        "scheduler --scheduler-file` writes (JSON with an "
        f"address): {why}"
    ]


def test_scheduler_with_a_protocol_dask_does_not_speak_exit_2(tmp_path):
    """`--scheduler http://…` (a dashboard's address): the protocol is named as the problem
    (not "cannot reach"), one line, and no `Client.__del__` traceback after it."""
    addr = "http://127.0.0.1:8786"
    p = subprocess.run(
        [BIN / "jamcli", "pack", "--scheduler", addr, "-o", tmp_path / "p.zarr"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert p.stderr.splitlines() == [
        f"Error: the Dask scheduler address {addr} has protocol "
        "http://, which Dask does not speak (use tcp:// or "
        "tls://; an http:// address is a dashboard's)"
    ]


@pytest.mark.slow
def test_scheduler_killed_mid_run_is_one_line_and_resumes(dask_processes, tmp_path):
    """SIGKILL of the scheduler while a pack runs on it: exit 1 with one line that names the
    lost scheduler (distributed's reconnect traceback used to be printed first), the finished
    tasks kept; the same command on a new cluster resumes and equals a local run."""
    sf, procs = dask_processes
    sets = ["--set", "pack.N=24", "--set", "pack.packings=400"]
    out = tmp_path / "p.zarr"
    partial = Path(f"{out}.partial")
    with running(
        [BIN / "jamcli", "pack", *sets, "--scheduler-file", sf, "-q", "-o", out],
        stderr=subprocess.PIPE,
        text=True,
    ) as job:
        wait_for(lambda: partial.exists() and len(list(partial.glob("seed-*.npz"))) >= 2, job)
        procs[0].send_signal(signal.SIGKILL)
        _, err = job.communicate()
    assert job.returncode == 1, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("Error: ") and "lost the scheduler" in err, err
    kept = {f.stem for f in partial.glob("seed-*.npz")}
    assert kept and not out.exists()
    # resume on a fresh local run (the checkpoint does not depend on where tasks ran)
    r = cli("pack", *sets, "--set", "pack.workers=2", "-q", "-o", out)
    assert r.exit_code == 0, r.output
    meta = open_store(out, "pack")[1]
    assert meta["runtime"]["resumed"] >= len(kept)
