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
the cache level that holds it. After a warm-up, ``--rounds`` interleaved rounds time the peak
loop, every kernel and every triad back to back (the machine's speed drifts over seconds);
the fraction of peak is taken per round against that round's peak, medians over rounds.

    python -m benchmarks.roofline                   # N = 60, 240, 1920, B = 32
"""

import os
import time

import click
import numpy as np
from numba import njit

from jamcli.physics.api import SPRING, System, energy_stride, integrate_batch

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


def timed(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def _peak_job():
    x = np.ones(64)
    n = 1_000_000
    return (lambda: _fma_chains(x, n)), 2 * 64 * n  # (job, flops)


def _triad_job(nbytes):
    m = max(int(nbytes / 24), 1024)
    a, b, c = np.zeros(m), np.ones(m), np.ones(m)
    n = max(int(2e8 / (24 * m)), 1)
    return (lambda: _triad(a, b, c, 0.5, n)), 24 * m * n  # (job, bytes)


def _kernel_job(n, lanes, steps):
    """(job, model dict) of B = ``lanes`` lanes for ``steps`` steps on the peers packing n."""
    S = system(n)
    sysm = System(S["R"], S["L"], S["d"], SPRING, "one-sided", skin=0.1)
    rng = np.random.default_rng(1)
    modes = 1e-6 * rng.normal(size=(lanes, S["n"] * 2))
    delta = np.sqrt((modes**2).sum(1))
    omega = np.full(lanes, 2 * np.pi / (steps * DT))
    nb = S["n"]
    every = energy_stride(steps, DT * 2.5)
    cpp, npp = sysm.nc0 / nb, len(sysm.ni) / nb
    flops = cpp * CONTACT_FLOPS + npp * NEAR_FLOPS + PARTICLE_FLOPS + cpp * ENERGY_FLOPS / every
    nbytes = cpp * CONTACT_BYTES + npp * NEAR_BYTES + PARTICLE_BYTES

    def job():
        return integrate_batch(
            sysm,
            modes,
            omega,
            delta,
            1,
            steps,
            2.5,
            dt=np.full(lanes, DT),
        )

    return job, dict(
        n=n,
        nb=nb,
        pls=nb * lanes * steps,
        flops=flops,
        bytes=nbytes,
        cpp=cpp,
        npp=npp,
        ws=4 * nb * 2 * lanes * 8,
    )


@click.command(help=__doc__.splitlines()[0])
@click.option("--N", "sizes", type=int, multiple=True, default=(60, 240, 1920), show_default=True)
@click.option("--lanes", type=int, default=32, show_default=True)
@click.option("--rounds", type=click.IntRange(1), default=7, show_default=True)
def main(sizes, lanes, rounds):
    print(f"uptime: {os.popen('uptime').read().strip()}")
    peak, flops = _peak_job()
    kernels = [_kernel_job(n, lanes, max(100, int(4e6 / 8 / (0.95 * n)))) for n in sizes]
    triads = [_triad_job(m["ws"]) for _, m in kernels]
    jobs = [peak] + [k for k, _ in kernels] + [t for t, _ in triads]
    for f in jobs:  # compile and warm up
        f()
    # the machine's speed drifts over seconds: every round times the peak loop, each kernel and
    # each triad back to back, and the fraction of peak is taken per round (median over rounds)
    w = np.array([[timed(f) for f in jobs] for _ in range(rounds)])
    K = len(kernels)
    gpeak = flops / w[:, 0]
    print(
        f"peak: 64 mul+add chains {np.median(gpeak) / 1e9:.1f} GFLOP/s median, "
        f"{gpeak.max() / 1e9:.1f} best, {rounds} interleaved rounds"
    )
    print(
        "\n| N (N′) | B | contacts, near pairs / particle | flops / pls | bytes / pls "
        "| ns / pls (median) | GFLOP/s | of peak (median of rounds) | GB/s | working set "
        "| triad GB/s at that size |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for a, (_, m) in enumerate(kernels):
        ns = w[:, 1 + a] / m["pls"] * 1e9
        gf = m["flops"] / ns
        frac = np.median(gf * 1e9 / gpeak)
        bw = triads[a][1] / w[:, 1 + K + a]
        print(
            f"| {m['n']} ({m['nb']}) | {lanes} | {m['cpp']:.2f}, {m['npp']:.2f} "
            f"| {m['flops']:.0f} | {m['bytes']:.0f} | {np.median(ns):.2f} "
            f"| {np.median(gf):.1f} | {100 * frac:.0f} % | {m['bytes'] / np.median(ns):.0f} "
            f"| {m['ws'] / 1e6:.2f} MB | {np.median(bw) / 1e9:.0f} |"
        )
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
