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
to float32 with f32(dt)). First the three trajectories are checked against each other:
positions after 1000 steps must agree to 1e-10σ (minimum image). Throughput is particle-steps
per second (median of 3); jamcli is run both as one trajectory (its SIMD group is 16 lanes, so
one trajectory costs like 16) and as a batch of 32 independent trajectories (what the perturb
stage does: throughput counts every lane).
Neighbour lists: LAMMPS bin + 0.3σ skin checked every step (default spatial sorting of atoms
every 1000 steps); JAX-MD dense list with 0.3σ
capacity/threshold, updated every step inside the jit-compiled ``lax.fori_loop``; jamcli a
fixed list at R⁰ with a 0.1σ skin (valid because |u| stays ≪ skin/2, checked by the kernel).

FIRE: from R⁰ + u₁ (u₁ Gaussian, 1e-2σ per component) to a largest force component below
1e-10 ε/σ (LAMMPS ``min_style fire`` + ``min_modify norm inf``; JAX-MD ``minimize.fire_descent``
in a jitted ``lax.while_loop`` on max |F_i,α|; jamcli ``minimize.fire`` on max |F_i| (slightly
stricter)); dt₀ = 0.05, dt_max = 0.5 everywhere. The final max |F| of every code is recomputed
by jamcli. Compile/allocation time is excluded for JAX-MD (warm-up run) and numba.

A peer that cannot be imported or run is skipped with the reason printed.

    pip install "lammps[mpi]" jax jax-md        # the `bench` extra
    python benchmarks/peers.py                  # N = 60, 240, 1920
    python benchmarks/peers.py --N 60 --no-jax
"""

import argparse
import ctypes
import dataclasses
import glob
import os
import sys
import time
import traceback

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from perturb import cached_packing  # noqa: E402

from jamcli.physics import nve  # noqa: E402
from jamcli.physics.minimize import fire, state  # noqa: E402
from jamcli.physics.potentials import SPRING  # noqa: E402

DT = 0.0625  # exactly representable in float32: JAX-MD casts dt with f32()
CHECK_STEPS = 1000
FTOL = 1e-10


def system(n):
    p, _ = cached_packing(n, 1e-5, 0)
    s0 = nve.System(p["positions"], p["diameters"], p["box"], SPRING, "one-sided")
    R, d, L = p["positions"][s0.keep].copy(), p["diameters"][s0.keep].copy(), float(p["box"])
    rng = np.random.default_rng(0)
    return dict(R=R, d=d, L=L, n=len(R), u0=1e-6 * rng.normal(size=R.shape),
                u1=1e-2 * rng.normal(size=R.shape))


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
        self.sysm = nve.System(S["R"], S["d"], S["L"], SPRING, "one-sided", skin=0.1)
        assert self.sysm.n == S["n"], "the backbone-only packing has rattlers"

    def _args(self, steps, lanes):
        u0 = self.S["u0"].reshape(1, -1)
        rng = np.random.default_rng(1)
        modes = np.concatenate([u0] + [1e-6 * rng.normal(size=u0.shape)
                                       for _ in range(lanes - 1)])
        delta = np.sqrt((modes**2).sum(1))
        spp = steps                                    # one "period" of `steps` steps of DT
        omega = np.full(lanes, 2 * np.pi / (spp * DT))
        return modes, omega, delta, spp

    def trajectory(self, steps):
        import work_precision as wp
        modes, omega, delta, spp = self._args(steps, 1)
        _, _, _, u = wp.run_final(self.sysm, modes, omega, delta, 1, "verlet", spp, 2.5)
        return self.S["R"] + u[0]

    def md(self, steps, lanes=1):
        modes, omega, delta, spp = self._args(steps, lanes)
        t = time.perf_counter()
        nve.run_batch(None, None, None, SPRING, "one-sided", modes, omega, delta, 1, 2.5,
                      steps_per_period=spp, system=self.sysm, lanes=max(lanes, 16))
        return time.perf_counter() - t

    def fire(self):
        pos = self.S["R"] + self.S["u1"]
        mobile = np.ones(len(pos), np.bool_)
        t = time.perf_counter()
        status, steps, *_ = fire(pos, self.S["L"], self.S["d"], SPRING, mobile, FTOL, 0.0,
                                 10**7, 0.5, 0.3)
        return time.perf_counter() - t, steps, pos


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
        for c in ("units lj", "dimension 2", "atom_style atomic",
                  "atom_modify map array", "boundary p p p",
                  f"region box block 0 {L!r} 0 {L!r} -0.5 0.5", "create_box 2 box",
                  "mass * 1.0", "pair_style harmonic/cut",
                  f"pair_coeff 1 1 {0.5:.17g} 1.0", f"pair_coeff 2 2 {0.5 / 1.96:.17g} 1.4",
                  f"pair_coeff 1 2 {0.5 / 1.44:.17g} 1.2",
                  "neighbor 0.3 bin", "neigh_modify every 1 delay 0 check yes",
                  f"timestep {DT!r}", "thermo 0"):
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
            self.disp, L, species=species, sigma=sigma, epsilon=1.0, alpha=2.0,
            dr_threshold=0.3, format=partition.Dense, disable_cell_list=S["n"] < 500)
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
        init, apply = minimize.fire_descent(self.energy_fn, self.shift, dt_start=0.05,
                                            dt_max=0.5)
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
    _, _, f, _, _ = state(np.ascontiguousarray(pos % S["L"]), S["L"], S["d"], SPRING)
    return float(np.sqrt((f**2).sum(1)).max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[60, 240, 1920])
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--no-jax", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"uptime: {os.popen('uptime').read().strip()}")
    classes = [Jamcli] + ([] if a.no_lammps else [Lammps]) + ([] if a.no_jax else [JaxMD])
    rows = []
    for n in a.N:
        S = system(n)
        codes = []
        for cls in classes:
            try:
                codes.append(cls(S))
            except Exception as exc:
                print(f"SKIP {cls.name} at N={n}: cannot start: {type(exc).__name__}: {exc}")
        # 1. agreement of the trajectories after CHECK_STEPS steps
        ref = None
        ok = {}
        for c in codes:
            try:
                x = c.trajectory(CHECK_STEPS)
            except Exception as exc:
                print(f"SKIP {c.name} at N={n}: trajectory failed: {exc}")
                traceback.print_exc()
                continue
            if ref is None:
                ref = x
            dev = float(np.abs(min_image(x, ref, S["L"])).max())
            moved = float(np.abs(min_image(x, S["R"] + S["u0"], S["L"])).max())
            ok[c.name] = dev
            print(f"N={n} ({S['n']} backbone disks) {c.name:>7}: max |x − x_jamcli| after "
                  f"{CHECK_STEPS} steps = {dev:.1e} σ (max motion {moved:.1e} σ)"
                  + ("" if dev <= 1e-10 else "  ** DISAGREES: its speed is not compared **"),
                  flush=True)
        codes = [c for c in codes if ok.get(c.name, np.inf) <= 1e-10]
        # 2. MD throughput
        steps = max(200, int(4e6 / S["n"]))
        tp = {}
        for c in codes:
            for lanes in ((1, 32) if c.name == "jamcli" else (1,)):
                ts = [c.md(steps, lanes) for _ in range(a.repeats)]
                tp[(c.name, lanes)] = S["n"] * steps * lanes / float(np.median(ts))
        # 3. FIRE
        fr = {}
        for c in codes:
            try:
                res = [c.fire() for _ in range(a.repeats)]
            except Exception as exc:
                print(f"SKIP {c.name} FIRE at N={n}: {type(exc).__name__}: {exc}")
                continue
            wall = float(np.median([r[0] for r in res]))
            fr[c.name] = (wall, res[0][1], maxforce(S, res[0][2]))
        rows.append((n, S["n"], tp, fr))
        print(f"N={n}: MD " + ", ".join(f"{k[0]}×{k[1]} {v:.3g}/s" for k, v in tp.items())
              + "; FIRE " + ", ".join(f"{k} {v[0]:.3g} s ({v[1]} steps, max|F| {v[2]:.1e})"
                                     for k, v in fr.items()), flush=True)
    peers = [c.name for c in classes if c.name != "jamcli"]
    print("\nMD throughput [particle-steps/s] and ratios jamcli/peer (>1: jamcli faster)")
    hdr = (f"{'N':>5} {'N′':>5} {'jamcli 1':>9} {'jamcli 32':>9} "
           + " ".join(f"{p:>9}" for p in peers)
           + " " + " ".join(f"{'1/' + p:>10} {'32/' + p:>10}" for p in peers))
    print(hdr)
    print("-" * len(hdr))
    for n, nb, tp, _ in rows:
        j1, j32 = tp.get(("jamcli", 1), np.nan), tp.get(("jamcli", 32), np.nan)
        line = f"{n:>5} {nb:>5} {j1:>9.3g} {j32:>9.3g} "
        line += " ".join(f"{tp.get((p, 1), np.nan):>9.3g}" for p in peers)
        line += " " + " ".join(f"{j1 / tp.get((p, 1), np.nan):>10.2f} "
                               f"{j32 / tp.get((p, 1), np.nan):>10.2f}" for p in peers)
        print(line)
    print(f"\nFIRE to max force {FTOL:g} ε/σ: wall [s] (steps) and ratios peer/jamcli "
          "(>1: jamcli faster)")
    hdr = (f"{'N':>5} {'jamcli':>16} " + " ".join(f"{p:>16}" for p in peers) + " "
           + " ".join(f"{p + '/jamcli':>14}" for p in peers) + "   max|F| (recomputed)")
    print(hdr)
    print("-" * len(hdr))
    for n, _, _, fr in rows:
        cell = {k: f"{v[0]:.3g} ({v[1]})" for k, v in fr.items()}
        jw = fr.get("jamcli", (np.nan,))[0]
        print(f"{n:>5} {cell.get('jamcli', '-'):>16} "
              + " ".join(f"{cell.get(p, '-'):>16}" for p in peers) + " "
              + " ".join(f"{fr.get(p, (np.nan,))[0] / jw:>14.2f}" for p in peers) + "   "
              + " ".join(f"{k} {v[2]:.1e}" for k, v in fr.items()))
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
