"""Speed of two jamcli trees side by side: does a refactor keep the speed? (CONTRIBUTING).

    python -m benchmarks.ab_trees OLD_TREE [NEW_TREE] [--N 240] [--rounds 6]

Each tree is timed by its own ``benchmarks.peers.Jamcli`` (the jobs ``python -m
benchmarks.peers`` times for jamcli: constant-energy MD of one trajectory and of 32 lanes, and
FIRE) in a fresh process of the tree's own ``.venv`` (so each runs its own compiled kernels).
Rounds alternate the order A B, B A, … so load changes on a shared machine hit both alike;
each process compiles (untimed), then times every job ``--reps`` times and reports the median.
Printed: per job the median over rounds of each tree, its spread (min–max over rounds as a
fraction of the median) and the ratio NEW/OLD of the medians.
"""

import json
import statistics
import subprocess
import sys
from pathlib import Path

import click

SNIPPET = r"""
import json, statistics, sys
from benchmarks.peers import Jamcli, system
n, steps, reps = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
J = Jamcli(system(n))
jobs = {"MD x1": lambda: J.md(steps, 1), "MD x32": lambda: J.md(steps, 32),
        "FIRE": lambda: J.fire()[0]}
for f in jobs.values():
    f()  # compile, allocate
print(json.dumps({k: statistics.median(f() for _ in range(reps)) for k, f in jobs.items()}))
"""


def one(tree, n, steps, reps):
    py = tree / ".venv" / "bin" / "python"
    r = subprocess.run(
        [str(py), "-c", SNIPPET, str(n), str(steps), str(reps)],
        cwd=tree,
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode:
        sys.exit(f"{tree}: {r.stderr.strip().splitlines()[-1]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


@click.command()
@click.argument("old", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.argument("new", default=".", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--N", "n", default=240, show_default=True, help="disks of the packing")
@click.option("--steps", default=2000, show_default=True, help="MD steps per job")
@click.option("--reps", default=3, show_default=True, help="timed repetitions per process")
@click.option("--rounds", default=6, show_default=True, help="interleaved rounds (A B, B A, …)")
def main(old, new, n, steps, reps, rounds):
    trees = {"old": old.resolve(), "new": new.resolve()}
    res = {"old": [], "new": []}
    for r in range(rounds):
        order = ("old", "new") if r % 2 == 0 else ("new", "old")
        for k in order:
            res[k].append(one(trees[k], n, steps, reps))
    print(f"N = {n}, {steps} MD steps, {rounds} rounds × {reps} reps; old = {trees['old']}")
    print(f"{'job':8} {'old [s]':>10} {'spread':>7} {'new [s]':>10} {'spread':>7} {'new/old':>8}")
    for job in res["old"][0]:
        med = {}
        for k in ("old", "new"):
            w = [x[job] for x in res[k]]
            med[k] = statistics.median(w)
            med[k + "_s"] = (max(w) - min(w)) / med[k]
        print(
            f"{job:8} {med['old']:10.4g} {med['old_s']:7.0%} {med['new']:10.4g} "
            f"{med['new_s']:7.0%} {med['new'] / med['old']:8.3f}"
        )


if __name__ == "__main__":
    main()
