"""jamcli side by side with LAMMPS and JAX-MD: constant-energy MD throughput and FIRE time.

Same system in every code: the backbone (rattlers removed) of a cached ``make_packing(N, 1e-5,
spring, seed 0)`` packing, bidisperse disks σ = 1, 1.4, spring contacts V = ε/2 (1 − r/σ_ij)²
(LAMMPS ``pair_style harmonic/cut`` with K = ε/(2σ_ij²), r_c = σ_ij; JAX-MD
``energy.soft_sphere_neighbor_list`` with α = 2), unit masses, periodic square box, float64.

MD: start from rest at R⁰ + u₀, u₀ Gaussian with 1e-6σ per component (the overlaps are ≈ 5e-6σ:
the small-motion regime of the perturb stage; disks move ≈ 2e-5σ in 1000 steps). The dynamics
is chaotic: round-off differences between the codes grow ≈ 10× per 500 steps (at N = 1920 from
3e-13σ after 250 steps to 2e-11σ after 1000), so the 1e-10σ check at 1000 steps fails for
u₀ = 1e-5σ at N = 1920 (2e-10σ) although all three codes integrate the same equations;
velocity Verlet at dt = 1/16 √(m/ε)σ (ω_max dt ≈ 0.14; a power of two because JAX-MD rounds dt
to float32 with f32(dt)). First the trajectories are checked against each other: positions
after 1000 steps must agree to 1e-10σ (minimum image); a code that disagrees is not timed.
Throughput is particle-steps per second; jamcli is run both as one trajectory and as a batch
of 32 independent trajectories (what the perturb stage does: throughput counts every lane).
Neighbour lists: LAMMPS bin + 0.3σ skin checked every step (default spatial sorting of atoms
every 1000 steps); JAX-MD dense list with 0.3σ capacity/threshold, updated every step inside
the jit-compiled ``lax.fori_loop``; jamcli a fixed list at R⁰ with a 0.1σ skin (valid because
|u| stays ≪ skin/2, checked by the kernel).

FIRE: from R⁰ + u₁ (u₁ Gaussian, 1e-2σ per component) to a largest force component below
1e-10 ε/σ (LAMMPS ``min_style fire`` + ``min_modify norm inf``; JAX-MD ``minimize.fire_descent``
in a jitted ``lax.while_loop`` on max |F_i,α|; jamcli ``minimise_packing`` on max |F_i|
(slightly stricter)); dt₀ = 0.05, dt_max = 0.5 everywhere. The final max |F| of every code is
recomputed by jamcli.

Timing: every measurement (jamcli MD × 1, jamcli MD × 32, each peer's MD, each code's FIRE) is
run once untimed (compile, allocation, caches), then ``--rounds`` times in interleaved rounds
A B C C B A A B C …, so that load changes on a shared machine hit every code alike; the MD
jobs and the FIRE jobs are interleaved among themselves, the order reversed every other round,
so that every job follows each other one alike (a millisecond FIRE run right after a long
vector MD run was measured 10 % slower than after a FIRE run: 3.7 against 3.4 ms at N = 60,
whichever code ran the MD — the core's clock recovering from the vector code). Printed: the
median and the spread (min–max over rounds, as a fraction of the median) of each, and the
ratios of medians in the issue-11 table. A peer that cannot be imported or run is skipped with
the reason printed.

    pip install "lammps[mpi]" jax jax-md        # the `bench` extra
    python -m benchmarks.peers                  # N = 60, 240, 1920, from the repository root
    python -m benchmarks.peers --N 60 --no-jax --rounds 7
"""

import ctypes
import dataclasses
import glob
import os
import sys
import time
import traceback

import click
import numpy as np

from jamcli.physics.api import SPRING, System, integrate_batch, minimise_packing, pair_state

from .perturb import cached_packing

DT = 0.0625  # exactly representable in float32: JAX-MD casts dt with f32()
CHECK_STEPS = 1000
FTOL = 1e-10


def system(n):
    p, _ = cached_packing(n, 1e-5, 0)
    s0 = System(p["positions"], p["box"], p["diameters"], SPRING, "one-sided")
    R, d, L = p["positions"][s0.keep].copy(), p["diameters"][s0.keep].copy(), float(p["box"])
    rng = np.random.default_rng(0)
    return dict(
        R=R,
        d=d,
        L=L,
        n=len(R),
        u0=1e-6 * rng.normal(size=R.shape),
        u1=1e-2 * rng.normal(size=R.shape),
    )


def min_image(a, b, L):
    d = a - b
    return d - L * np.round(d / L)


# ------------------------------------------------------------------------------------------
# jamcli
# ------------------------------------------------------------------------------------------


class Jamcli:
    name = "jamcli"

    def __init__(self, S):
        self.S = S
        self.sysm = System(S["R"], S["L"], S["d"], SPRING, "one-sided", skin=0.1)
        assert self.sysm.n == S["n"], "the backbone-only packing has rattlers"

    def _run(self, steps, lanes):
        """``lanes`` trajectories, lane 0 from u₀; one "period" of ``steps`` steps of DT."""
        u0 = self.S["u0"].reshape(1, -1)
        rng = np.random.default_rng(1)
        modes = np.concatenate([u0] + [1e-6 * rng.normal(size=u0.shape) for _ in range(lanes - 1)])
        delta = np.sqrt((modes**2).sum(1))
        omega = np.full(lanes, 2 * np.pi / (steps * DT))
        t = time.perf_counter()
        r = integrate_batch(
            self.sysm, modes, omega, delta, 1, steps, 2.5, dt=np.full(lanes, DT)
        )  # exactly DT, as the peers take
        wall = time.perf_counter() - t
        assert not r["skin_bad"].any()
        return wall, r

    def trajectory(self, steps):
        return self.S["R"] + self._run(steps, 1)[1]["u"][0]

    def md(self, steps, lanes=1):
        return self._run(steps, lanes)[0]

    def fire(self):
        t = time.perf_counter()
        r = minimise_packing(self.S["R"] + self.S["u1"], self.S["L"], self.S["d"], SPRING, FTOL)
        return time.perf_counter() - t, r["steps"], r["positions"]


# ------------------------------------------------------------------------------------------
# LAMMPS
# ------------------------------------------------------------------------------------------


def _preload_mpi():
    """The lammps[mpi] wheel links libmpi.so.12 from <venv>/lib, which is not on the loader's
    path: load it globally first (same effect as LD_LIBRARY_PATH=<venv>/lib)."""
    for lib in glob.glob(os.path.join(sys.prefix, "lib", "libmpi.so.12")):
        ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)


class Lammps:
    name = "LAMMPS"

    def __init__(self, S):
        _preload_mpi()
        from lammps import lammps

        self.S = S
        self.lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        self.types = np.where(S["d"] > 1.2, 2, 1)

    def _setup(self, pos):
        L, lmp = self.S["L"], self.lmp
        lmp.command("clear")
        for c in (
            "units lj",
            "dimension 2",
            "atom_style atomic",
            "atom_modify map array",
            "boundary p p p",
            f"region box block 0 {L!r} 0 {L!r} -0.5 0.5",
            "create_box 2 box",
            "mass * 1.0",
            "pair_style harmonic/cut",
            f"pair_coeff 1 1 {0.5:.17g} 1.0",
            f"pair_coeff 2 2 {0.5 / 1.96:.17g} 1.4",
            f"pair_coeff 1 2 {0.5 / 1.44:.17g} 1.2",
            "neighbor 0.3 bin",
            "neigh_modify every 1 delay 0 check yes",
            f"timestep {DT!r}",
            "thermo 0",
        ):
            lmp.command(c)
        pos = pos - L * np.floor(pos / L)
        x = np.zeros((len(pos), 3))
        x[:, :2] = pos
        n = len(pos)
        lmp.create_atoms(n, list(range(1, n + 1)), self.types.tolist(), x.ravel().tolist())

    def positions(self):
        x = np.ctypeslib.as_array(self.lmp.gather_atoms("x", 1, 3)).reshape(-1, 3)
        return x[:, :2].copy()

    def trajectory(self, steps):
        self._setup(self.S["R"] + self.S["u0"])
        self.lmp.command("fix 1 all nve")
        self.lmp.command("fix 2 all enforce2d")
        self.lmp.command(f"run {steps}")
        return self.positions()

    def md(self, steps, lanes=1):
        self._setup(self.S["R"] + self.S["u0"])
        self.lmp.command("fix 1 all nve")
        self.lmp.command("fix 2 all enforce2d")
        self.lmp.command("run 10")
        t = time.perf_counter()
        self.lmp.command(f"run {steps} pre no post no")
        return time.perf_counter() - t

    def fire(self):
        self._setup(self.S["R"] + self.S["u1"])
        for c in ("fix 2 all enforce2d", "min_style fire", "min_modify norm inf tmax 10.0"):
            self.lmp.command(c)
        t = time.perf_counter()
        self.lmp.command(f"minimize 0.0 {FTOL!r} 10000000 100000000")
        wall = time.perf_counter() - t
        steps = int(self.lmp.get_thermo("step"))
        return wall, steps, self.positions()


# ------------------------------------------------------------------------------------------
# JAX-MD
# ------------------------------------------------------------------------------------------


class JaxMD:
    name = "JAX-MD"

    def __init__(self, S):
        import jax

        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp
        from jax_md import energy, partition, space

        self.jax, self.jnp, self.S = jax, jnp, S
        L = S["L"]
        self.disp, self.shift = space.periodic(L)
        species = jnp.asarray(np.where(S["d"] > 1.2, 1, 0))
        sigma = jnp.array([[1.0, 1.2], [1.2, 1.4]])
        self.neighbor_fn, self.energy_fn = energy.soft_sphere_neighbor_list(
            self.disp,
            L,
            species=species,
            sigma=sigma,
            epsilon=1.0,
            alpha=2.0,
            dr_threshold=0.3,
            format=partition.Dense,
            disable_cell_list=S["n"] < 500,
        )
        self._md = {}

    def _md_loop(self, steps):
        if steps in self._md:
            return self._md[steps]
        jax = self.jax
        from jax_md import simulate

        init, apply = simulate.nve(self.energy_fn, self.shift, DT)

        def run(st, nb):
            def body(i, c):
                s, n = c
                s = apply(s, neighbor=n)
                return s, n.update(s.position)

            return jax.lax.fori_loop(0, steps, body, (st, nb))

        self._md[steps] = (init, jax.jit(run))
        return self._md[steps]

    def _run(self, steps):
        jnp = self.jnp
        init, run = self._md_loop(steps)
        R = jnp.asarray((self.S["R"] + self.S["u0"]) % self.S["L"])
        nb = self.neighbor_fn.allocate(R)
        st = init(self.jax.random.PRNGKey(0), R, kT=0.0, neighbor=nb)
        st = dataclasses.replace(st, momentum=jnp.zeros_like(R))
        run(st, nb)[0].position.block_until_ready()  # compile
        t = time.perf_counter()
        s, n = run(st, nb)
        s.position.block_until_ready()
        wall = time.perf_counter() - t
        if bool(n.did_buffer_overflow):
            raise RuntimeError("JAX-MD neighbour list overflowed")
        return wall, np.asarray(s.position)

    def trajectory(self, steps):
        return self._run(steps)[1]

    def md(self, steps, lanes=1):
        return self._run(steps)[0]

    def fire(self):
        jax, jnp = self.jax, self.jnp
        from jax_md import minimize

        init, apply = minimize.fire_descent(self.energy_fn, self.shift, dt_start=0.05, dt_max=0.5)
        R = jnp.asarray((self.S["R"] + self.S["u1"]) % self.S["L"])
        nb0 = self.neighbor_fn.allocate(R)

        def run(st, nb):
            def cond(c):
                return (jnp.max(jnp.abs(c[0].force)) > FTOL) & (c[2] < 2_000_000)

            def body(c):
                s, n, k = c
                s = apply(s, neighbor=n)
                return s, n.update(s.position), k + 1

            return jax.lax.while_loop(cond, body, (st, nb, 0))

        run = jax.jit(run)
        st = init(R, neighbor=nb0)
        run(st, nb0)[0].position.block_until_ready()  # compile (and a full warm-up run)
        t = time.perf_counter()
        s, n, k = run(st, nb0)
        s.position.block_until_ready()
        return time.perf_counter() - t, int(k), np.asarray(s.position)


# ------------------------------------------------------------------------------------------


def maxforce(S, pos):
    _, _, f, _, _ = pair_state(np.ascontiguousarray(pos % S["L"]), S["L"], S["d"], SPRING)
    return float(np.sqrt((f**2).sum(1)).max())


def agreeing(codes, S, n):
    """The codes whose positions after CHECK_STEPS agree with jamcli's to 1e-10σ."""
    ref, ok = None, []
    for c in codes:
        try:
            x = c.trajectory(CHECK_STEPS)
        except Exception as exc:
            print(f"SKIP {c.name} at N={n}: trajectory failed: {exc}")
            traceback.print_exc()
            continue
        ref = x if ref is None else ref
        dev = float(np.abs(min_image(x, ref, S["L"])).max())
        moved = float(np.abs(min_image(x, S["R"] + S["u0"], S["L"])).max())
        print(
            f"N={n} ({S['n']} backbone disks) {c.name:>7}: max |x − x_jamcli| after "
            f"{CHECK_STEPS} steps = {dev:.1e} σ (max motion {moved:.1e} σ)"
            + ("" if dev <= 1e-10 else "  ** DISAGREES: its speed is not compared **"),
            flush=True,
        )
        if dev <= 1e-10:
            ok.append(c)
    return ok


def interleaved(jobs, rounds):
    """jobs {key: f() → (wall, extra)}: one untimed call each, then ``rounds`` rounds calling
    every job once in turn, the order reversed every other round. Returns {key: (walls
    (rounds,), extra of the last call)}."""
    out = {}
    for key, f in list(jobs.items()):
        try:
            f()
        except Exception as exc:
            print(f"SKIP {key}: {type(exc).__name__}: {exc}")
            del jobs[key]
    walls = {k: [] for k in jobs}
    order = list(jobs)
    for r in range(rounds):
        for key in order if r % 2 == 0 else order[::-1]:
            w, extra = jobs[key]()
            walls[key].append(w)
            out[key] = extra
    return {k: (np.asarray(walls[k]), out[k]) for k in jobs}


def spread(w):
    """'median s (−a %/+b %)': the min and max over rounds relative to the median."""
    m = float(np.median(w))
    return f"{m:.3g} s ({100 * (w.min() / m - 1):+.0f}/{100 * (w.max() / m - 1):+.0f} %)"


def measure(n, classes, rounds):
    S = system(n)
    codes = []
    for cls in classes:
        try:
            codes.append(cls(S))
        except Exception as exc:
            print(f"SKIP {cls.name} at N={n}: cannot start: {type(exc).__name__}: {exc}")
    codes = agreeing(codes, S, n)
    steps = max(200, int(4e6 / S["n"]))
    jobs, work = {}, {}
    for c in codes:
        for lanes in (1, 32) if c.name == "jamcli" else (1,):
            st = steps if lanes == 1 else max(100, steps // 8)
            jobs[("MD", c.name, lanes)] = lambda c=c, st=st, lanes=lanes: (c.md(st, lanes), None)
            work[("MD", c.name, lanes)] = S["n"] * st * lanes
    fire_jobs = {
        ("FIRE", c.name, 1): (lambda c=c: (lambda r: (r[0], r[1:]))(c.fire())) for c in codes
    }
    res = {**interleaved(jobs, rounds), **interleaved(fire_jobs, rounds)}
    for key, (w, extra) in res.items():
        what = (
            f"{work[key] / np.median(w):.3g} particle-steps/s"
            if key[0] == "MD"
            else f"{extra[0]} steps, max|F| {maxforce(S, extra[1]):.1e}"
        )
        print(f"N={n} {key[0]:>4} {key[1]:>7} ×{key[2]:<2} {spread(w)}  {what}", flush=True)
    tp = {k[1:]: work[k] / float(np.median(w)) for k, (w, _) in res.items() if k[0] == "MD"}
    fire = {k[1]: float(np.median(w)) for k, (w, _) in res.items() if k[0] == "FIRE"}
    return S["n"], tp, fire


def summary(rows, peers):
    for p in peers:
        print(f"\n{p}, {'interleaved rounds, medians; >1: jamcli faster'}")
        print(
            f"| N (N′) | MD, 32 trajectories / {p} | MD, 1 trajectory / {p} | FIRE: {p} / jamcli |"
        )
        print("|---|---|---|---|")
        for n, nb, tp, fire in rows:
            peer = tp.get((p, 1), np.nan)
            print(
                f"| {n} ({nb}) | {tp.get(('jamcli', 32), np.nan) / peer:.2f} "
                f"| {tp.get(('jamcli', 1), np.nan) / peer:.2f} "
                f"| {fire.get(p, np.nan) / fire.get('jamcli', np.nan):.2f} |"
            )


@click.command(help=__doc__.splitlines()[0])
@click.option(
    "--N",
    "sizes",
    type=int,
    multiple=True,
    default=(60, 240, 1920),
    show_default=True,
    help="packing sizes (repeat the option)",
)
@click.option("--no-lammps", is_flag=True, help="skip LAMMPS")
@click.option("--no-jax", is_flag=True, help="skip JAX-MD")
@click.option(
    "--rounds",
    type=click.IntRange(1),
    default=5,
    show_default=True,
    help="interleaved timed rounds per measurement (after one untimed)",
)
def main(sizes, no_lammps, no_jax, rounds):
    print(f"uptime: {os.popen('uptime').read().strip()}")
    classes = [Jamcli] + ([] if no_lammps else [Lammps]) + ([] if no_jax else [JaxMD])
    rows = [(n, *measure(n, classes, rounds)) for n in sizes]
    summary(rows, [c.name for c in classes if c.name != "jamcli"])
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
