"""Peak RSS of the driver (the `jamcli` process itself, not its workers) of `modes` and `deltac`
against the ensemble size M, for this tree and, optionally, a git revision (issue 23: the driver
must not hold M × a packing's vectors).

Each pack store (``--pack``, any N and M) is run through ``modes`` (all modes, dense) and
``deltac`` by ``python -c 'from jamcli.cli import main; main()'`` under
``/work/shared/tools/peak_rss.py`` (VmHWM of the main process, polled from /proc). ``--before
REV`` also runs the tree of that revision (``git archive``, first on ``PYTHONPATH``) with this
venv. The table gives MB per stage and the stores' vectors size M·K·N·2·8 bytes.

    nice -n 5 python -m benchmarks.driver_memory --pack p_10.zarr --pack p_40.zarr --before main
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import click

from jamcli.store.io import open_store

PEAK_RSS = "/work/shared/tools/peak_rss.py"
MAIN = "from jamcli.cli import main; main()"


def _peak(cmd, tree, cwd):
    """(peak RSS MB of the driver, wall s) of ``jamcli cmd`` with ``tree`` first on the path,
    run in ``cwd`` (not the repository: ``python -c`` puts the working directory first on the
    path, which would import this tree's jamcli whatever ``tree`` is)."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = f"{tree}:{env.get('PYTHONPATH', '')}".rstrip(":")
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, PEAK_RSS, sys.executable, "-c", MAIN, *cmd],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
    )
    if r.returncode:
        raise SystemExit(f"{' '.join(cmd)}: {r.stderr.strip()}")
    return float(r.stdout.split()[-1]), time.perf_counter() - t0


@click.command()
@click.option("--pack", "packs", multiple=True, required=True, type=click.Path(exists=True))
@click.option("--before", default=None, help="git revision to compare with (e.g. main)")
@click.option("--workers", default=2, type=int)
@click.option("--out", default=None, type=click.Path(), help="where the stores go (temp dir)")
@click.option("--this/--no-this", "this", default=True, help="also run this tree")
def main(packs, before, workers, out, this):
    work = Path(out or tempfile.mkdtemp(prefix="driver-memory-")).resolve()
    work.mkdir(parents=True, exist_ok=True)
    packs = [str(Path(p).resolve()) for p in packs]
    trees = [("this", None)] if this else []
    if before:
        src = work / f"tree-{before.replace('/', '_')}"
        if not src.exists():
            src.mkdir()
            archive = subprocess.run(["git", "archive", before], capture_output=True, check=True)
            subprocess.run(["tar", "-x", "-C", str(src)], input=archive.stdout, check=True)
        trees.append((before, str(src)))
    print(
        f"# driver peak RSS [MB] (VmHWM of the jamcli process; {workers} workers), "
        "modes: all modes (dense), then deltac"
    )
    print(
        f"{'tree':>8} {'N':>6} {'M':>4} {'vectors MB':>10} {'modes MB':>9} {'modes s':>8} "
        f"{'deltac MB':>10} {'deltac s':>9}"
    )
    for name, tree in trees:
        for p in packs:
            g, _ = open_store(p, "pack")
            M, N = g["diameters"].shape
            tag = f"{name.replace('/', '_')}-{Path(p).stem}"
            m, d = work / f"modes-{tag}.zarr", work / f"deltac-{tag}.zarr"
            w = [f"--set=modes.workers={workers}"]
            rm, tm = _peak(["modes", p, "-q", "--force", "-o", str(m), *w], tree, work)
            w = [f"--set=deltac.workers={workers}"]
            rd, td = _peak(["deltac", str(m), "-q", "--force", "-o", str(d), *w], tree, work)
            gm, _ = open_store(m, "modes")
            vec_mb = gm["vectors"].nbytes / 2**20
            print(
                f"{name:>8} {N:6d} {M:4d} {vec_mb:10.0f} {rm:9.0f} {tm:8.1f} {rd:10.0f} {td:9.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
