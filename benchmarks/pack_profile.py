"""Where the time of one `pack` packing goes: a table of CPU time and call/step counts per phase.

Run it on one thread (NUMBA_NUM_THREADS=1, OPENBLAS_NUM_THREADS=1): the CPU time of the thread
then measures the work also on a shared machine, where wall time does not. The protocol's
building blocks (FIRE, Newton polish, lowest Hessian mode, neighbour builds, stiffness scan,
ulp polish) and, inside ``minimize``, the rattlers' FIRE, the Hessian and the sparse solves are
wrapped with timers for the duration of a run and attributed to the phase they run in: the
soft start, the coarse minimisations of the bracketing (``relax(full=False)``), the full ones
of the reference state, and the compression from Δφ_ref to Δφ. Times are inclusive (the
rattlers' FIRE also counts under Newton). The first packing (N = 12) warms numba's caches.

    python -m benchmarks.pack_profile --N 1920 --dphi 1e-7 --seed 5
"""

import os
import time
from collections import defaultdict
from contextlib import contextmanager

import click

from jamcli.physics.interactions.potentials import POTENTIALS
from jamcli.physics.packing import fire as minimize
from jamcli.physics.packing import protocol

WRAPPED = (
    "fire",
    "newton_polish",
    "lowest_mode",
    "build_pairs",
    "max_stiffness",
    "state",
    "ulp_polish",
)
#: inside ``minimize`` (called by newton_polish): FIRE on the rattlers, Hessian, sparse solve
INNER = ("fire", "hessian_csr", "spla")


class Profile:
    """Inclusive CPU time (one thread: robust on a shared machine), calls and FIRE/Newton
    steps by (phase, function)."""

    def __init__(self):
        self.t = defaultdict(float)
        self.calls = defaultdict(int)
        self.steps = defaultdict(int)
        self.phase = "start"

    def wrap(self, name, fn):
        def timed(*args, **kw):
            t0 = time.process_time()
            out = fn(*args, **kw)
            key = (self.phase, name)
            self.t[key] += time.process_time() - t0
            self.calls[key] += 1
            if name in ("fire", "newton_polish", "rattler fire"):
                self.steps[key] += int(out[1])
            return out

        return timed


class _Spla:
    """scipy.sparse.linalg with spsolve and eigsh timed."""

    def __init__(self, prof, mod):
        self._mod = mod
        self.spsolve = prof.wrap("spsolve", mod.spsolve)
        self.eigsh = prof.wrap("eigsh", mod.eigsh)

    def __getattr__(self, name):
        return getattr(self._mod, name)


@contextmanager
def profiled():
    """Patch the protocol's helpers with timers; yield the Profile."""
    prof = Profile()
    saved = {n: getattr(protocol, n) for n in WRAPPED}
    relax0, find0, run0 = (
        protocol._Jammer.relax,
        protocol._Jammer.find_reference,
        protocol._Jammer.run,
    )

    def relax(self, full=True):
        outer = prof.phase
        if outer == "bracket":
            prof.phase = "bracket full" if full else "bracket coarse"
        try:
            return relax0(self, full)
        finally:
            prof.phase = outer

    def find_reference(self, dphi_ref):
        prof.phase = "bracket"
        try:
            return find0(self, dphi_ref)
        finally:
            prof.phase = "compress"

    def run(self, dphi):
        prof.phase = "compress"
        try:
            return run0(self, dphi)
        finally:
            prof.phase = "final"

    for n in WRAPPED:
        setattr(protocol, n, prof.wrap(n, saved[n]))
    inner = {n: getattr(minimize, n) for n in INNER}
    minimize.fire = prof.wrap("rattler fire", inner["fire"])
    minimize.hessian_csr = prof.wrap("hessian_csr", inner["hessian_csr"])
    minimize.spla = _Spla(prof, inner["spla"])
    protocol._Jammer.relax, protocol._Jammer.find_reference = relax, find_reference
    protocol._Jammer.run = run
    try:
        yield prof
    finally:
        for n in WRAPPED:
            setattr(protocol, n, saved[n])
        for n in INNER:
            setattr(minimize, n, inner[n])
        protocol._Jammer.relax, protocol._Jammer.find_reference = relax0, find0
        protocol._Jammer.run = run0


def print_table(prof, total):
    """Rows by phase and function, sorted by time."""
    print(f"{'phase':<15} {'function':<14} {'CPU [s]':>9} {'share':>6} {'calls':>7} {'steps':>9}")
    for key in sorted(prof.t, key=lambda k: -prof.t[k]):
        phase, name = key
        steps = prof.steps[key] if name in ("fire", "newton_polish", "rattler fire") else ""
        print(
            f"{phase:<15} {name:<14} {prof.t[key]:9.3f} {prof.t[key] / total:6.1%} "
            f"{prof.calls[key]:7d} {steps!s:>9}"
        )
    top = sum(
        v
        for (ph, nm), v in prof.t.items()
        if nm in ("fire", "newton_polish", "lowest_mode", "ulp_polish")
    )
    print(
        f"{'total':<30} {total:9.3f}   (timed leaves {top / total:.1%}; rest is python glue "
        "and nested calls)"
    )


@click.command(help=__doc__.splitlines()[0])
@click.option("--N", "n", type=int, default=1920, show_default=True, help="disks")
@click.option("--dphi", type=float, default=1e-7, show_default=True, help="Δφ = φ − φ_J")
@click.option(
    "--seed", type=int, multiple=True, default=(5,), show_default=True, help="seeds (repeatable)"
)
@click.option(
    "--potential", type=click.Choice(sorted(POTENTIALS)), default="spring", show_default=True
)
def main(n, dphi, seed, potential):
    pot = POTENTIALS[potential]
    protocol.make_packing(12, 1e-4, pot, 10**6)  # compile / load numba caches
    print(
        "load average: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()),
        f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'unset')}",
    )
    for s in seed:
        with profiled() as prof:
            t0, c0 = time.perf_counter(), time.process_time()
            pk = protocol.make_packing(n, dphi, pot, s)
            total, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(
            f"\nN={n} Δφ={dphi:g} {potential} seed {s}: wall {total:.2f} s (CPU {cpu:.2f} s), "
            f"FIRE steps {pk['fire_steps']}, Newton steps {pk['newton_steps']}, "
            f"minimisations {pk['minimisations']}, max|F| {pk['max_force']:.2e}, "
            f"φ_J {pk['phi_J']:.12f}, Δφ/target−1 "
            f"{(pk['phi'] - pk['phi_J']) / dphi - 1:+.1e}, attempts {pk['attempts']}"
            f"{', FAILED: ' + pk['reason'] if pk.get('reason') else ''}"
        )
        print_table(prof, cpu)


if __name__ == "__main__":
    main()
