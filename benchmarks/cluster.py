"""Tasks on a Dask cluster against local worker processes (loopback LocalClusters only).

    python -m benchmarks.cluster overhead   # per-task overhead [ms]: 2 Dask workers vs 2 processes
    python -m benchmarks.cluster scaling    # strong scaling 1 → 2 workers, N = 240 Fig. 3 ensemble
    python -m benchmarks.cluster scale16    # 16 workers, 1000 tasks of N = 12: none lost/repeated
    python -m benchmarks.cluster large      # the client-side path of a 110 MB `modes` result
    python -m benchmarks.cluster compile    # numba compile cost of a worker without the cache
    python -m benchmarks.cluster threads    # `modes`, 2 local workers: thread limits old vs new
    python -m benchmarks.cluster paper      # SIZE=paper on 100 cores, from per-task costs

Each prints a table and the load average (the machine may be shared). The clusters are
``LocalCluster(processes=True, threads_per_worker=1)`` bound to 127.0.0.1.
"""

import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import click
import numpy as np

from jamcli import config
from jamcli.execution import tasks
from jamcli.physics.api import potential_id
from jamcli.stages import pack
from jamcli.store.io import Checkpoint

ROOT = Path(__file__).resolve().parent.parent


def load():
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def local_cluster(n):
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    )


def pack_job(N, dphi, M, seed=0):
    """``run_tasks`` tasks of the pack stage: M packings of N disks at Δφ."""
    c = config.load(None, [f"pack.N={N}", f"pack.dphi={dphi}"]).pack
    proto = pack.protocol_from(c)
    return [
        (f"seed-{s}", (N, dphi, potential_id(c.potential), s, proto)) for s in range(seed, seed + M)
    ]


def timed(fn, job, scheduler=None, workers=0, tmp=None):
    """Run ``job`` into a fresh checkpoint; (elapsed s, runtime dict, checkpoint)."""
    ckpt = Checkpoint(Path(tmp or tempfile.mkdtemp()) / uuid.uuid4().hex, {"bench": 1})
    with tasks.executor(scheduler=scheduler):
        t0 = time.perf_counter()
        tasks.run_tasks(fn, job, ckpt, workers, quiet=True)
        elapsed = time.perf_counter() - t0
    return elapsed, ckpt.runtime, ckpt


def overhead_ms(elapsed, rt, nw):
    """Worker-slot time not spent in tasks, per task [ms]: (elapsed·workers − Σ wall)/tasks."""
    walls = [w for _, w in rt["task_log"].values()]
    return 1e3 * (elapsed * nw - sum(walls)) / len(walls), 1e3 * float(np.median(walls))


@click.group()
def main():
    """Cluster benchmarks (see the module docstring)."""


@main.command()
@click.option("--tasks", "M", default=200, show_default=True, help="packings (tasks)")
@click.option("--N", "N", default=12, show_default=True)
def overhead(M, N):
    """Per-task overhead [ms] of 2 Dask workers against 2 local processes, same ensemble."""
    job = pack_job(N, 1e-2, M)
    click.echo(f"N = {N}, {M} tasks, 2 workers; {load()}")
    click.echo("| executor | run | elapsed [s] | task median [ms] | overhead per task [ms] |")
    click.echo("|---|---|---|---|---|")
    rows = []
    for run in ("cold", "warm"):
        el, rt, _ = timed(pack.one_packing, job, workers=2)
        rows.append(("local processes", run, el, *overhead_ms(el, rt, 2)))
    with local_cluster(2) as cl:
        for run in ("cold", "warm"):
            el, rt, _ = timed(pack.one_packing, job, scheduler=cl.scheduler_address)
            rows.append(("Dask, 2 workers", run, el, *overhead_ms(el, rt, 2)))
    for name, run, el, ov, med in rows:
        click.echo(f"| {name} | {run} | {el:.2f} | {med:.1f} | {ov:.1f} |")
    click.echo(load())


def fig3_ensemble(outdir, N, dphi, M, scheduler):
    """pack → modes → deltac of one Fig. 3 cell; {stage: (stage wall, task-phase wall, Σ task
    walls) [s]}
    (the task phase is ``run_tasks`` from the store's runtime provenance; the rest of a stage,
    reading inputs and writing the store, runs on the client)."""
    from jamcli.stages import deltac, modes
    from jamcli.store.io import open_store

    cfg = config.load(None, [f"pack.N={N}", f"pack.dphi={dphi}", f"pack.packings={M}"])
    out = {s: str(Path(outdir) / f"{s}.zarr") for s in ("pack", "modes", "deltac")}
    walls = {}
    with tasks.executor(scheduler=scheduler):
        for s, call in (
            ("pack", lambda: pack.run(cfg, out["pack"], force=True, quiet=True)),
            ("modes", lambda: modes.run(cfg, out["pack"], out["modes"], force=True, quiet=True)),
            (
                "deltac",
                lambda: deltac.run(cfg, out["modes"], out["deltac"], force=True, quiet=True),
            ),
        ):
            t0 = time.perf_counter()
            call()
            rt = open_store(out[s])[1]["runtime"]
            walls[s] = (
                time.perf_counter() - t0,
                rt["wall_seconds"],
                sum(w for _, w in rt["task_log"].values()),
            )
    return walls


@main.command()
@click.option("--packings", "M", default=8, show_default=True)
@click.option("--N", "N", default=240, show_default=True)
@click.option("--dphi", default=1e-3, show_default=True)
def scaling(M, N, dphi):
    """Strong scaling 1 → 2 Dask workers for a Fig. 3 ensemble (pack → modes → deltac)."""
    click.echo(f"N = {N}, Δφ = {dphi:g}, {M} packings; before: {load()}")
    res = {}
    with tempfile.TemporaryDirectory() as d:
        for nw in (1, 2):
            with local_cluster(nw) as cl:
                fig3_ensemble(d, 12, dphi, 2, cl.scheduler_address)  # warm the workers
                res[nw] = fig3_ensemble(d, N, dphi, M, cl.scheduler_address)
            click.echo(f"  {nw} worker(s) done; {load()}")
    click.echo(
        "| stage | 1 worker [s] | 2 workers [s] | speed-up | task phase 1 → 2 [s] | "
        "speed-up | busy 1, 2 workers |"
    )
    click.echo("|---|---|---|---|---|---|---|")
    for s in (*res[1], "total"):
        (a, ta, sa), (b, tb, sb) = (
            (tuple(map(sum, zip(*r.values()))) if s == "total" else r[s]) for r in (res[1], res[2])
        )
        click.echo(
            f"| {s} | {a:.2f} | {b:.2f} | {a / b:.2f}× | {ta:.2f} → {tb:.2f} | "
            f"{ta / tb:.2f}× | {sa / ta:.0%}, {sb / (2 * tb):.0%} |"
        )
    click.echo(
        "busy: Σ task wall / (workers × task phase), the share of worker time in tasks; "
        "on a loaded machine the speed-up is bounded by the CPU share the workers get"
    )
    click.echo(f"after: {load()}")


def counted(logdir, name, *args):
    """``pack.one_packing(*args)``, appending ``name`` to this process's execution log first
    (one line per execution: a repeated task shows up twice)."""
    with open(Path(logdir) / f"{os.getpid()}.log", "a") as f:
        f.write(name + "\n")
    return pack.one_packing(*args)


@main.command()
@click.option("--workers", "nw", default=16, show_default=True)
@click.option("--tasks", "M", default=1000, show_default=True)
def scale16(nw, M):
    """1000-task N = 12 ensemble on 16 worker processes: no task lost or repeated, results
    equal to the local computation."""
    click.echo(f"{nw} workers, {M} tasks (N = 12); {load()}")
    with tempfile.TemporaryDirectory() as d:
        logdir = Path(d) / "log"
        logdir.mkdir()
        job = [(name, (str(logdir), name, *args)) for name, args in pack_job(12, 1e-2, M)]
        t0 = time.perf_counter()
        with local_cluster(nw) as cl:
            up = time.perf_counter() - t0
            el, rt, ckpt = timed(counted, job, scheduler=cl.scheduler_address, tmp=d)
        click.echo(f"cluster start {up:.1f} s, run {el:.1f} s ({1e3 * el / M:.0f} ms per task)")
        runs = [ln for f in logdir.glob("*.log") for ln in f.read_text().split()]
        names = {n for n, _ in job}
        saved = ckpt.done() & names
        rng = np.random.default_rng(0)
        check = rng.choice(M, size=min(50, M), replace=False)
        same = sum(
            np.array_equal(
                ckpt.load(job[i][0])["positions"],
                pack.one_packing(*job[i][1][2:])["positions"],
                equal_nan=True,
            )
            for i in check
        )
    click.echo(
        "| tasks | executions | distinct executed | results saved | logged | workers "
        "used | checked equal to local |"
    )
    click.echo("|---|---|---|---|---|---|---|")
    click.echo(
        f"| {M} | {len(runs)} | {len(set(runs))} | {len(saved)} | {len(rt['task_log'])} "
        f"| {rt['workers_used']} | {same}/{check.size} |"
    )
    ok = (
        len(runs)
        == len(set(runs))
        == len(saved)
        == len(rt["task_log"])
        == M
        == same + M - check.size
    )
    click.echo(("OK: none lost, none repeated" if ok else "MISMATCH") + f"; {load()}")


def big_result(nbytes, seed):
    """A stand-in for one N = 1920 ``modes`` result: float64 vectors of ``nbytes``."""
    K = nbytes // (1920 * 2 * 8)
    return {
        "vectors": np.random.default_rng(seed).standard_normal((K, 1920, 2)),
        "omega": np.arange(K, dtype=float),
    }


@main.command()
@click.option("--mb", default=110, show_default=True, help="result size [MB]")
@click.option("--tasks", "M", default=4, show_default=True)
def large(mb, M):
    """Client-side cost of large results: via the client (result sent back, saved by it) vs
    written by the worker into the shared checkpoint; plus the stage's zarr write of one."""
    from distributed import Client

    from jamcli.execution import dask as cluster

    job = [(f"packing-{m}", (mb * 10**6, m)) for m in range(M)]
    click.echo(f"{M} results of {mb} MB, 1 worker; {load()}")
    rows = []
    with local_cluster(1) as cl, tempfile.TemporaryDirectory() as d:
        with Client(cl.scheduler_address, set_as_default=False) as c:  # generation cost alone
            t0 = time.perf_counter()
            c.submit(lambda: big_result(mb * 10**6, 0)["omega"].size).result()
            gen = time.perf_counter() - t0
        for shared in (False, True):
            cluster.WORKERS_WRITE = shared
            el, rt, ckpt = timed(big_result, job, scheduler=cl.scheduler_address, tmp=d)
            rows.append(
                (
                    "worker writes the checkpoint" if shared else "through the client",
                    el,
                    rt["written_by_workers"],
                )
            )
        cluster.WORKERS_WRITE = True
        import zarr

        r = ckpt.load("packing-0")
        K = r["vectors"].shape[0]
        g = zarr.open_group(str(Path(d) / "z.zarr"), mode="w", zarr_format=3)
        a = g.create_array(
            "vectors", shape=(1, K, 1920, 2), dtype="f8", chunks=(1, 1, 1920, 2), fill_value=0.0
        )
        t0 = time.perf_counter()
        a[0] = r["vectors"]
        zw = time.perf_counter() - t0
        t0 = time.perf_counter()
        ckpt.load("packing-0")
        ld = time.perf_counter() - t0
    click.echo("| path | elapsed [s] | per result [s] | written by workers |")
    click.echo("|---|---|---|---|")
    for name, el, n in rows:
        click.echo(f"| {name} | {el:.2f} | {el / M:.2f} | {n} |")
    click.echo(
        f"generating one result on the worker: {gen:.2f} s; the stage's assembly on the "
        f"client: checkpoint load {ld:.2f} s + zarr write (chunks of one mode) {zw:.2f} s"
    )
    click.echo(load())


COMPILE = """
import sys, time
t0 = time.perf_counter()
from jamcli.cli import main
main(sys.argv[1:], standalone_mode=False)
print(f"WALL {time.perf_counter() - t0:.3f}")
"""


@main.command("compile")
def compile_cost():
    """First-task cost of each stage in a fresh process: numba cache hit vs empty cache (what a
    worker pays once per process when it does not share the package's filesystem)."""
    click.echo(load())
    with tempfile.TemporaryDirectory() as d:
        cmds = {
            "pack": ["pack", "--set", "pack.N=12"],
            "modes": ["modes", f"{d}/pack.zarr"],
            "deltac": ["deltac", f"{d}/modes.zarr"],
            "perturb": [
                "perturb",
                f"{d}/modes.zarr",
                "--set",
                "perturb.modes=[3]",
                "--set",
                "perturb.delta=[1e-6]",
                "--set",
                "perturb.oscillations=2",
            ],
        }
        res = {}
        for cache in ("warm", "empty"):
            env = {**os.environ}
            if cache == "empty":
                env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(dir=d)
            for s, args in cmds.items():
                p = subprocess.run(
                    [
                        sys.executable,
                        "-c",
                        COMPILE,
                        *args,
                        "-q",
                        "--force",
                        "--set",
                        f"{s}.workers=1",
                        "-o",
                        f"{d}/{s}.zarr",
                    ],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                )
                res[s, cache] = float(p.stdout.split("WALL")[1])
    click.echo("| stage | first task, cache warm [s] | cache empty [s] | compile cost [s] |")
    click.echo("|---|---|---|---|")
    for s in cmds:
        w, e = res[s, "warm"], res[s, "empty"]
        click.echo(f"| {s} | {w:.2f} | {e:.2f} | {e - w:.2f} |")
    tot = sum(res[s, "empty"] - res[s, "warm"] for s in cmds)
    click.echo(f"all four stages: {tot:.1f} s per worker process without the cache; {load()}")


@main.command()
@click.option("--N", "N", default=480, show_default=True)
@click.option("--packings", "M", default=6, show_default=True)
@click.option("--repeats", default=3, show_default=True)
def threads(N, M, repeats):
    """`modes` with 2 local workers: thread limits by environment variables around the fork
    server (jamcli before, commit b082b51) against threadpoolctl per task (now). Each run is a
    fresh process, so each starts its own fork server."""
    with tempfile.TemporaryDirectory() as d:
        cfg = config.load(
            None, [f"pack.N={N}", "pack.dphi=1e-2", f"pack.packings={M}", "pack.workers=2"]
        )
        pack.run(cfg, f"{d}/pack.zarr", quiet=True)
        click.echo(f"N = {N}, {M} packings, modes.workers = 2; {load()}")
        res = {"environment (before)": [], "threadpoolctl (now)": []}
        for _ in range(repeats):
            for name, which in zip(res, ("old", "new")):
                p = subprocess.run(
                    [sys.executable, __file__, "modes-once", which, d],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                res[name].append(tuple(map(float, p.stdout.split()[-2:])))
    click.echo("| thread limits | modes wall [s] (each run) | task median [s] (each run) |")
    click.echo("|---|---|---|")
    for name, r in res.items():
        click.echo(
            f"| {name} | {', '.join(f'{w:.2f}' for w, _ in r)} | "
            f"{', '.join(f'{t:.3f}' for _, t in r)} |"
        )
    click.echo(load())


@main.command("modes-once", hidden=True)
@click.argument("which", type=click.Choice(["old", "new"]))
@click.argument("d")
def modes_once(which, d):
    """One `modes` run on D/pack.zarr with the old or the new ``run_tasks``; prints the wall
    and the median task wall [s]."""
    import importlib.util

    from jamcli.stages import modes, runner
    from jamcli.store.io import open_store

    if which == "old":
        src = subprocess.run(
            ["git", "-C", str(ROOT), "show", "b082b51:jamcli/tasks.py"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        f = Path(d) / "old_tasks.py"
        f.write_text(src)
        spec = importlib.util.spec_from_file_location("old_tasks", f)
        old = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(old)
        runner.run_tasks = old.run_tasks  # the stage runner calls run_tasks
    cfg = config.load(None, ["modes.workers=2"])
    t0 = time.perf_counter()
    modes.run(cfg, f"{d}/pack.zarr", f"{d}/modes.zarr", force=True, quiet=True)
    wall = time.perf_counter() - t0
    click.echo(f"{wall} {open_store(f'{d}/modes.zarr')[1]['metrics']['wall_per_packing_median']}")


#: One-core seconds per packing, README "Scaling" table (Δφ = 1e-5, medians): N → stage → s.
#: N = 120 and 480 from the fitted powers (pack ∝ N^1.8, modes ∝ N^2.3, deltac ∝ N^2.0).
PER_TASK = {
    60: (0.092, 0.010, 0.001),
    120: (0.42, 0.024, 0.004),
    240: (1.48, 0.117, 0.017),
    480: (5.2, 0.80, 0.054),
    960: (11.6, 3.91, 0.216),
    1920: (58.8, 29.4, 0.889),
}


@main.command()
@click.option("--cores", default=100, show_default=True)
@click.option(
    "--overhead-ms",
    default=10.0,
    show_default=True,
    help="per-task overhead measured by `overhead` (Dask, warm)",
)
@click.option(
    "--client-s-per-gb",
    default=34.0,
    show_default=True,
    help="client-side s per GB of modes vectors: checkpoint load + zarr write (`large`)",
)
def paper(cores, overhead_ms, client_s_per_gb):
    """`make -C examples SIZE=paper` on CORES Dask worker cores, from per-task costs: Fig. 3
    (6 N × 6 Δφ × 100 packings, pack → modes → deltac) dominates; Fig. 1/2 are N ≤ 58."""
    packings = 100 * 6
    click.echo(
        "| N | pack [s] | modes [s] | deltac [s] | core-hours (600 packings) | modes vectors [GB] |"
    )
    click.echo("|---|---|---|---|---|---|")
    total = gb_total = 0.0
    for N, (p, m, dc) in PER_TASK.items():
        ch = packings * (p + m + dc) / 3600
        gb = packings * (2 * N) * N * 2 * 8 / 1e9
        total, gb_total = total + ch, gb_total + gb
        click.echo(f"| {N} | {p} | {m} | {dc} | {ch:.2f} | {gb:.1f} |")
    n_tasks = packings * 3 * len(PER_TASK)
    fig2c = 110 * 13 * (1 + 100 + 10_000) * 144 * 58 / 8e7 / 3600  # N = 58, all modes, verlet
    compute = (total + fig2c) * 3600 / cores
    tail = sum(PER_TASK[1920])  # the last N = 1920 packing's chain cannot be split
    over = n_tasks * overhead_ms / 1e3 / cores
    cell_gb = 100 * (2 * 1920) * 1920 * 2 * 8 / 1e9  # one N = 1920 modes store
    client = 2 * cell_gb * client_s_per_gb  # modes assembles it, deltac reads it back
    click.echo(
        f"Fig. 3: {total:.1f} core-hours over {n_tasks} tasks, {gb_total:.0f} GB of "
        f"modes vectors; Fig. 2c (N = 58, all 110 modes × 13 δ, n = 1, 100, 1e4): "
        f"{fig2c:.2f} core-hours"
    )
    click.echo(
        f"on {cores} cores, `make -j` running the 36 cells against one scheduler: "
        f"compute {compute / 60:.1f} min + the last N = 1920 chain {tail:.0f} s + task "
        f"overhead {over:.1f} s + client-side store I/O of one N = 1920 cell "
        f"({cell_gb:.1f} GB written by modes, read by deltac, {client_s_per_gb:g} s/GB): "
        f"{client / 60:.1f} min ⇒ ≈ {(compute + tail + over + client) / 60:.0f} min "
        f"(on 2 cores: ≈ {(total + fig2c) / 2:.0f} h of compute)"
    )


if __name__ == "__main__":
    main()
