"""Roofline of the MD kernel: flops and bytes per particle-lane-step, the core's measured peak, and
the fraction the kernel reaches (issue 11).

The kernel is ``integrate_batch`` (velocity Verlet, one-sided spring, fused energy every
``energy_stride`` steps) on the backbone of the cached ``peers`` packings (N = 60, 240, 1920,
Δφ = 1e-5), B lanes from rest at 1e-6σ Gaussian displacements (no contact changes, as in
``peers.py``). Per particle-lane-step the model counts, from the packing's own pair tables:

* each contact of R⁰ (N_c/N′ per particle): 31 flops (du, r⁰·du, |du|², t, √, r + r⁰, the
  overlap test, one division, g, the two force components, four scatter adds; √ and ÷ count
  1 each) and 64 bytes (u of both partners read, f of both read and written, 8 B each per
  lane);
* each near pair (gap test only): 12 flops, 32 bytes (u of both partners);
* kick-drift: 8 flops, 48 bytes (v, u read and written, f read, both coordinates);
* measure (q = u·ê, max |u_i|²): 8 flops, 16 bytes (ê; u is in registers from the drift);
* fused energy on every ``energy_every``-th step: 12 flops per contact.

Peak: a numba loop of 64 independent multiply-add chains over a register-resident array (no
FMA contraction, as the kernels are compiled) gives the FP throughput as numba code reaches
it; a triad a = b + s c over arrays of the kernel's working-set size gives the bandwidth of
the cache level that holds it. Best of ``--rounds`` after a warm-up (peaks are best cases).

    python -m benchmarks.roofline                   # N = 60, 240, 1920, B = 32
"""

import os
import time

import click
import numpy as np
from numba import njit

from jamcli.physics.api import System, integrate_batch
from jamcli.physics.integrators import energy_stride
from jamcli.physics.potentials import SPRING

from .peers import DT, system

CONTACT_FLOPS, CONTACT_BYTES = 31, 64
NEAR_FLOPS, NEAR_BYTES = 12, 32
PARTICLE_FLOPS, PARTICLE_BYTES = 16, 64
ENERGY_FLOPS = 12


@njit(cache=True, error_model="numpy")
def _fma_chains(x, n):
    """n rounds of x_k ← x_k a + c over 64 independent chains: 2 flops per chain and round."""
    a, c = 0.9999999, 1e-9
    for _ in range(n):
        for k in range(x.shape[0]):
            x[k] = x[k] * a + c
    return x


@njit(cache=True, error_model="numpy")
def _triad(a, b, c, s, n):
    """n rounds of a = b + s c: 24 bytes and 2 flops per element and round."""
    for _ in range(n):
        for k in range(a.shape[0]):
            a[k] = b[k] + s * c[k]
    return a


def best(f, rounds):
    f()
    walls = []
    for _ in range(rounds):
        t = time.perf_counter()
        f()
        walls.append(time.perf_counter() - t)
    return min(walls), float(np.median(walls))


def peak_flops(rounds):
    x = np.ones(64)
    n = 2_000_000
    w, _ = best(lambda: _fma_chains(x, n), rounds)
    return 2 * 64 * n / w


def bandwidth(nbytes, rounds):
    m = max(int(nbytes / 24), 1024)
    a, b, c = np.zeros(m), np.ones(m), np.ones(m)
    n = max(int(4e8 / (24 * m)), 1)
    w, _ = best(lambda: _triad(a, b, c, 0.5, n), rounds)
    return 24 * m * n / w


def kernel(n, lanes, steps, rounds):
    """(ns per particle-lane-step median, best, model flops, bytes per pls, N′, working set)."""
    S = system(n)
    sysm = System(S["R"], S["d"], S["L"], SPRING, "one-sided", skin=0.1)
    rng = np.random.default_rng(1)
    modes = 1e-6 * rng.normal(size=(lanes, S["n"] * 2))
    delta = np.sqrt((modes ** 2).sum(1))
    omega = np.full(lanes, 2 * np.pi / (steps * DT))
    run = lambda: integrate_batch(sysm, modes, omega, delta, 1, steps, 2.5,  # noqa: E731
                                  dt=np.full(lanes, DT))
    w_best, w_med = best(run, rounds)
    nb = S["n"]
    every = energy_stride(steps, DT * 2.5)
    cpp, npp = sysm.nc0 / nb, len(sysm.ni) / nb
    flops = (cpp * CONTACT_FLOPS + npp * NEAR_FLOPS + PARTICLE_FLOPS
             + cpp * ENERGY_FLOPS / every)
    nbytes = cpp * CONTACT_BYTES + npp * NEAR_BYTES + PARTICLE_BYTES
    per = 1e9 / (nb * lanes * steps)
    return dict(n=n, nb=nb, ns=w_med * per, ns_best=w_best * per, flops=flops, bytes=nbytes,
                cpp=cpp, npp=npp, every=every, ws=4 * nb * 2 * lanes * 8)


@click.command(help=__doc__.splitlines()[0])
@click.option("--N", "sizes", type=int, multiple=True, default=(60, 240, 1920),
              show_default=True)
@click.option("--lanes", type=int, default=32, show_default=True)
@click.option("--rounds", type=click.IntRange(1), default=7, show_default=True)
def main(sizes, lanes, rounds):
    print(f"uptime: {os.popen('uptime').read().strip()}")
    peak = peak_flops(rounds)
    print(f"peak: 64 mul+add chains {peak / 1e9:.1f} GFLOP/s (best of {rounds})")
    rows = [kernel(n, lanes, max(100, int(4e6 / 8 / (n * 0.95))), rounds) for n in sizes]
    print("\n| N (N′) | B | contacts, near pairs / particle | flops / pls | bytes / pls "
          "| ns / pls (median, best) | GFLOP/s | of peak | GB/s | working set | triad GB/s "
          "at that size |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        gf = r["flops"] / r["ns_best"]
        gb = r["bytes"] / r["ns_best"]
        bw = bandwidth(r["ws"], rounds)
        print(f"| {r['n']} ({r['nb']}) | {lanes} | {r['cpp']:.2f}, {r['npp']:.2f} "
              f"| {r['flops']:.0f} | {r['bytes']:.0f} | {r['ns']:.2f}, {r['ns_best']:.2f} "
              f"| {gf:.1f} | {100 * gf * 1e9 / peak:.0f} % | {gb:.0f} "
              f"| {r['ws'] / 1e6:.2f} MB | {bw / 1e9:.0f} |")
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
