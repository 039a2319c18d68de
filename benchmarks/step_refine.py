"""How the automatic step meets ``energy_tol`` across δ_c: refinement vs event-driven steps.

Usage (from the repository root): python -m benchmarks.step_refine [--quick]

Part 1 (``events``): one trajectory of velocity Verlet on a one-sided spring packing at
δ = 2…100 δ_c (contacts break and re-form twice a period), energy error max_m |E_m − E₀|/E₀
sampled at every step, against the number of force evaluations per period, for
(a) plain Verlet at spp = 1, 2, 4, 8 × the automatic guess, and
(b) event-driven Verlet: a step in which any pair crosses r = σ_ij is split at the crossing
    time τ (the root of |r⁰ + du + τ dv|² = σ² along the drift, dv = the half-kicked velocity
    difference), KDK(τ) then the rest of the step, so the force's kink falls on a sub-step
    boundary; every split costs one force evaluation.
Both are the same scalar prototype (B = 1, the kernel's own ``lane_forces``/``lane_energy``), so the
comparison is at equal implementation.

Part 2 (``refine``): the tool's ``run_batch`` over every mode × δ/δ_c ∈ {0.5, 2, 5, 20}: the
first guess of the automatic step (fastest-mode harmonic energy bound 1e-2 as before, or
``energy_tol``) followed by refinement (rerun at 2× spp, ≤ REFINE times) of the runs that miss
energy_tol = 1e-3: wall time, lane-steps, refined runs, worst error, flagged runs.
"""

import os
import time

import click
import numpy as np
from numba import njit

from jamcli.physics.api import (
    REFINE,
    SPRING,
    RunOptions,
    System,
    build_pairs,
    hessian_csr,
    lane_count,
    lane_energy,
    lane_forces,
    run_batch,
    steps_per_period,
)

from .perturb import brute_delta_c, cached_packing


def setup(n, seed=1):
    p = cached_packing(n, 1e-5, seed)[0]
    R0, d, L = p["positions"], p["diameters"], p["box"]
    sysm = System(R0, L, d, SPRING, "one-sided", skin=0.2)
    H, _ = hessian_csr(R0, L, d, build_pairs(R0, L, d, 0.0), SPRING, sysm.keep)
    w2, V = np.linalg.eigh(H.toarray())
    w, V = np.sqrt(w2[2:]), np.ascontiguousarray(V[:, 2:].T)
    return sysm, w, V, brute_delta_c(sysm, V)


@njit(cache=True)
def _pair_state(u, ci, cj, cg, ni, nj, ng, st):
    """st[p] = 1 if pair p (contacts, then near pairs) overlaps at u (lane 0)."""
    for p in range(ci.shape[0]):
        i, j = ci[p], cj[p]
        dx = cg[p, 0] + u[j, 0, 0] - u[i, 0, 0]
        dy = cg[p, 1] + u[j, 1, 0] - u[i, 1, 0]
        st[p] = 1 if dx * dx + dy * dy < cg[p, 7] ** 2 else 0
    for q in range(ni.shape[0]):
        i, j = ni[q], nj[q]
        dx = ng[q, 0] + u[j, 0, 0] - u[i, 0, 0]
        dy = ng[q, 1] + u[j, 1, 0] - u[i, 1, 0]
        st[ci.shape[0] + q] = 1 if dx * dx + dy * dy < ng[q, 6] ** 2 else 0


@njit(cache=True)
def _first_crossing(u, dv, ci, cj, cg, ni, nj, ng, st0, st1, h):
    """Earliest τ ∈ (0, h) at which a pair whose state differs (st0 ≠ st1) crosses r = σ on
    the straight drift u + τ dv; h if none."""
    best = h
    P = ci.shape[0]
    for p in range(P + ni.shape[0]):
        if st0[p] == st1[p]:
            continue
        if p < P:
            i, j, x0, y0, s = ci[p], cj[p], cg[p, 0], cg[p, 1], cg[p, 7]
        else:
            q = p - P
            i, j, x0, y0, s = ni[q], nj[q], ng[q, 0], ng[q, 1], ng[q, 6]
        rx = x0 + u[j, 0, 0] - u[i, 0, 0]
        ry = y0 + u[j, 1, 0] - u[i, 1, 0]
        ax = dv[j, 0, 0] - dv[i, 0, 0]
        ay = dv[j, 1, 0] - dv[i, 1, 0]
        a = ax * ax + ay * ay
        b = rx * ax + ry * ay
        c = rx * rx + ry * ry - s * s
        disc = b * b - a * c
        if a <= 0.0 or disc < 0.0:
            continue
        sq = np.sqrt(disc)
        for tau in ((-b - sq) / a, (-b + sq) / a):
            if 1e-9 * h < tau < best:
                best = tau
    return best


@njit(cache=True)
def verlet_events(tab, u, v, h, n_steps, events):
    """Velocity Verlet for n_steps of h (lane 0 of (N′, 2, 1) arrays); with ``events`` a step
    is split at every contact crossing; tab ``System.tables``. Returns (max |E − E₀|/E₀ over
    steps, force calls)."""
    ci, cj, cg, ni, nj, ng = tab.ci, tab.cj, tab.cg, tab.ni, tab.nj, tab.ng
    f = np.zeros_like(u)
    brk = np.zeros(1)
    frm = np.zeros(1)
    en = np.zeros(1)
    nvec = ci.shape[0] + ni.shape[0]
    st0 = np.zeros(nvec, np.int64)
    st1 = np.zeros(nvec, np.int64)
    lane_forces(tab, u, f, brk, frm)
    lane_energy(tab, u, v, en)
    e0 = en[0]
    calls = 1
    emax = 0.0
    u1 = np.empty_like(u)
    vh = np.empty_like(u)
    for _ in range(n_steps):
        left = h
        for _split in range(64):
            for i in range(u.shape[0]):
                for k in range(2):
                    vh[i, k, 0] = v[i, k, 0] + 0.5 * left * f[i, k, 0]
                    u1[i, k, 0] = u[i, k, 0] + left * vh[i, k, 0]
            tau = left
            if events:
                _pair_state(u, ci, cj, cg, ni, nj, ng, st0)
                _pair_state(u1, ci, cj, cg, ni, nj, ng, st1)
                tau = _first_crossing(u, vh, ci, cj, cg, ni, nj, ng, st0, st1, left)
            # KDK over tau (the whole remaining step if no crossing)
            for i in range(u.shape[0]):
                for k in range(2):
                    v[i, k, 0] += 0.5 * tau * f[i, k, 0]
                    u[i, k, 0] += tau * v[i, k, 0]
            lane_forces(tab, u, f, brk, frm)
            calls += 1
            for i in range(u.shape[0]):
                for k in range(2):
                    v[i, k, 0] += 0.5 * tau * f[i, k, 0]
            left -= tau
            if left <= 1e-12 * h:
                break
        lane_energy(tab, u, v, en)
        d = abs(en[0] - e0)
        emax = d if d > emax else emax
    return emax / e0, calls


def events_table(sysm, w, V, dc, k, ratios, n, mults):
    spp0 = int(steps_per_period(w[k], w[-1], "verlet")[0])
    e = sysm.modes_layout(V[k : k + 1])[0]
    rows = []
    for ratio in ratios:
        for m in mults:
            spp = spp0 * m
            for events in (False, True):
                u = np.ascontiguousarray((ratio * dc[k] * e)[:, :, None])
                v = np.zeros_like(u)
                t = time.perf_counter()
                err, calls = verlet_events(
                    sysm.tables, u, v, 2 * np.pi / w[k] / spp, n * spp, events
                )
                rows.append((ratio, m, spp, events, calls / n, err, time.perf_counter() - t))
    return spp0, rows


def padded_steps(spp, n, lanes=32):
    """Lane-steps run_batch executes for these spp: groups of ``lanes`` by descending spp, each
    at its largest spp, padded as ``lane_count`` pads them."""
    s = np.sort(spp)[::-1]
    tot = 0
    for a in range(0, len(s), lanes):
        g = s[a : a + lanes]
        tot += int(lane_count(len(g)) * g[0] * n)
    return tot


def refine_table(sysm, w, V, dc, n, ratios=(0.5, 2.0, 5.0, 20.0), tol=1e-3):
    K = len(w)
    modes = np.repeat(V, len(ratios), axis=0)
    om = np.repeat(w, len(ratios))
    delta = (dc[:, None] * np.array(ratios)[None, :]).ravel()
    out = []
    for guess in (tol, 1e-2, tol, 1e-2):  # twice each, alternating (shared machine)
        spp = steps_per_period(om, w[-1], "verlet", guess)
        t = time.perf_counter()
        steps = 0
        r = None
        idx = np.arange(len(om))
        refined = np.zeros(len(om), bool)
        err = np.empty(len(om))
        for _ in range(REFINE + 1):
            rr = run_batch(
                sysm, modes[idx], om[idx], delta[idx], RunOptions(n, w[-1], spp=spp[idx])
            )
            steps += padded_steps(spp[idx], n)
            err[idx] = rr["energy_error"]
            r = rr if r is None else r
            bad = idx[~(rr["energy_error"] <= tol)]
            if bad.size == 0:
                break
            refined[bad] = True
            spp[bad] *= 2
            idx = bad
        out.append(
            (
                guess,
                time.perf_counter() - t,
                steps,
                int(refined.sum()),
                float(err.max()),
                int((err > tol).sum()),
                K * len(ratios),
            )
        )
    return out


@click.command(help=__doc__.splitlines()[0])
@click.option("--quick", is_flag=True, help="fewer amplitudes, steps and periods")
def main(quick):
    print("uptime:", os.popen("uptime").read().strip())
    for n_part, k_of, n_per in ((12, lambda K: 5, 170), (58, lambda K: K // 2, 100)):
        sysm, w, V, dc = setup(n_part)
        k = k_of(len(w))
        ratios = (2.0, 5.0, 20.0, 100.0) if not quick else (2.0, 20.0)
        spp0, rows = events_table(
            sysm, w, V, dc, k, ratios, 20 if quick else n_per, (1, 2, 4) if quick else (1, 2, 4, 8)
        )
        print(
            f"\nN = {n_part}, mode k = {k + 1} (ω = {w[k]:.3f}, ω_max = {w[-1]:.3f}), "
            f"δ_c = {dc[k]:.3e}, n = {20 if quick else n_per}, automatic spp {spp0}"
        )
        print(
            f"{'δ/δ_c':>6} {'spp/auto':>8} {'spp':>5} {'stepping':>8} {'forces/T':>9} "
            f"{'energy err':>10} {'wall [s]':>8}"
        )
        for ratio, m, spp, ev, calls, err, wall in rows:
            print(
                f"{ratio:>6g} {m:>8d} {spp:>5d} {'events' if ev else 'plain':>8} "
                f"{calls:>9.1f} {err:>10.2e} {wall:>8.3f}"
            )
        print(
            f"\nrun_batch, all {len(w)} modes × δ/δ_c ∈ {{0.5, 2, 5, 20}}, n = {n_per}, "
            "energy_tol 1e-3"
        )
        print(
            f"{'first guess':>11} {'wall [s]':>8} {'lane-steps':>11} (padded) {'refined':>8} "
            f"{'max err':>9} {'missed':>6}"
        )
        for guess, wall, steps, nref, emax, miss, tot in refine_table(sysm, w, V, dc, n_per):
            print(
                f"{guess:>11g} {wall:>8.2f} {steps:>11d} {nref:>4d}/{tot:<3d} {emax:>9.2e} "
                f"{miss:>6d}"
            )
    print("uptime:", os.popen("uptime").read().strip())


if __name__ == "__main__":
    main()
