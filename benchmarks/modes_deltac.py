"""Wall time and accuracy of `normal_modes` and `critical_amplitudes` per packing (work-precision).

For each N a real MS spring packing at Δφ (default 1e-4) is made with ``make_packing`` (or loaded
from ``--cache-dir/packing_N{N}_dphi{Δφ}_seed{s}.npz``; a failed seed is skipped for the next) and

* ``normal_modes`` (all 2N′ − 2 modes: build the analytic dynamical matrix, project out the
  translations, dense symmetric eigensolver) is timed ``--repeats`` times; beside the median wall
  time: the eigen-residual max_k |D v_k − λ_k v_k|/λ_max and the orthonormality error
  max |WᵀW − I| (W = [t_x, t_y, V]) that the function reports;
* ``critical_amplitudes`` (breaking and forming amplitudes of every mode) is timed the same way,
  with forming (the `deltac` default) and without (``max_reach=0``, the paper's Eq. 3 only);
  beside it the largest relative error of δ_c implied by the event geometry (the `deltac`
  stage's ``root_residual``: the pair's gap at R⁰ ± δ_c ê_k over the distance it moved).

Targets (issue 3, 2-core machine): N = 1920 ``normal_modes`` ≤ 30 s, ``critical_amplitudes``
≤ 1 s per packing. The first call of each kernel (numba compile / cache load) is not timed. The
machine load (1-min average) before and after each row is printed: the machine may be shared.

    python benchmarks/modes_deltac.py                       # N = 240, 960, 1920, 3 repeats
    python benchmarks/modes_deltac.py --N 1920 --repeats 5
    OPENBLAS_NUM_THREADS=1 python benchmarks/modes_deltac.py    # one BLAS thread

On a loaded 2-core machine OpenBLAS's default of one thread per core makes the dense eigensolver
several times slower (busy-waiting threads fighting other processes); compare both settings.
"""

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from jamcli.physics.breaking import critical_amplitudes
from jamcli.physics.eigen import normal_modes
from jamcli.physics.potentials import POTENTIALS
from jamcli.physics.protocol import PackingFailed, make_packing
from jamcli.stages.deltac import root_residual

TARGETS = {"modes": 30.0, "deltac": 1.0}  # seconds at N = 1920


def load_or_make(n, dphi, pot, seed, cache_dir, tries=5):
    """(positions, diameters, L, seed, make seconds or None if cached) of an MS packing."""
    for s in range(seed, seed + tries):
        f = cache_dir / f"packing_N{n}_dphi{dphi:.0e}_seed{s}.npz"
        if f.exists():
            z = np.load(f)
            if str(z["reason"]) == "":
                return z["positions"], z["diameters"], float(z["box"]), s, None
            continue
        t0 = time.perf_counter()
        try:
            pk = make_packing(n, dphi, pot, s)
            reason = pk.get("reason", "")
        except PackingFailed as exc:
            pk, reason = None, f"PackingFailed: {exc}"
        wall = time.perf_counter() - t0
        if pk is None:
            np.savez(f, reason=reason)
        else:
            np.savez(f, positions=pk["positions"], diameters=pk["diameters"], box=pk["box"],
                     reason=reason)
        if reason:
            print(f"  N={n} seed {s}: not usable ({reason}); trying the next seed", flush=True)
            continue
        print(f"  N={n} seed {s}: packing made in {wall:.1f} s (cached as {f})", flush=True)
        return pk["positions"], pk["diameters"], float(pk["box"]), s, wall
    raise RuntimeError(f"no usable packing for N={n}, Δφ={dphi:g} "
                       f"in seeds {seed}…{seed + tries - 1}")


def timed(repeats, fn, *args, **kw):
    """(median seconds, min seconds, last result) over ``repeats`` calls of fn(*args, **kw)."""
    walls, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fn(*args, **kw)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), min(walls), res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[240, 960, 1920])
    ap.add_argument("--dphi", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--potential", default="spring", choices=sorted(POTENTIALS))
    ap.add_argument("--cache-dir", type=Path, default=Path("modes_deltac.cache"),
                    help="where packings are cached as .npz")
    a = ap.parse_args(argv)
    a.cache_dir.mkdir(parents=True, exist_ok=True)
    pot = POTENTIALS[a.potential]

    # warm up numba (compile or load caches) on a small packing
    p, d, L, _, _ = load_or_make(30, 1e-4, pot, 10**6, a.cache_dir)
    r = normal_modes(p, L, d, pot)
    critical_amplitudes(p, L, d, r["vectors"], omega=r["omega"], rattler=r["rattler"])
    critical_amplitudes(p, L, d, r["vectors"], omega=r["omega"], rattler=r["rattler"],
                        max_reach=0.0)

    threads = {k: os.environ.get(k, "unset")
               for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS")}
    print(f"modes/deltac benchmark: {a.potential}, Δφ = {a.dphi:g}, median of {a.repeats}; "
          f"cores {len(os.sched_getaffinity(0))}, {threads}")
    print(f"targets at N = 1920: normal_modes ≤ {TARGETS['modes']:g} s, "
          f"critical_amplitudes ≤ {TARGETS['deltac']:g} s per packing")
    rows = []
    for n in a.N:
        pos, diam, L, seed, _ = load_or_make(n, a.dphi, pot, a.seed, a.cache_dir)
        load0 = os.getloadavg()[0]
        tm, tm_min, nm = timed(a.repeats, normal_modes, pos, L, diam, pot)
        V, w, ratt = nm["vectors"], nm["omega"], nm["rattler"]
        tf, tf_min, cf = timed(a.repeats, critical_amplitudes, pos, L, diam, V, omega=w,
                               rattler=ratt)
        tb, tb_min, _ = timed(a.repeats, critical_amplitudes, pos, L, diam, V, omega=w,
                              rattler=ratt, max_reach=0.0)
        rr = root_residual(pos, L, diam, V, cf)
        load1 = os.getloadavg()[0]
        rows.append(dict(N=n, seed=seed, nb=int(nm["n_backbone"]), K=int(nm["n_modes"]),
                         ok=bool(nm["ok"]), reason=str(nm["reason"]), solver=str(nm["solver"]),
                         tm=tm, tm_min=tm_min, res=float(nm["residual"]),
                         orth=float(nm["orthonormality"]), tf=tf, tf_min=tf_min, tb=tb,
                         tb_min=tb_min, rr=rr, n_form=int((cf["event"] == 1).sum()),
                         load=(load0, load1)))
        print(f"  N={n}: done (load {load0:.2f} → {load1:.2f})", flush=True)

    hdr = (f"{'N':>5} {'seed':>4} {'N′':>5} {'modes':>5} {'MS':>3} {'solver':>6} "
           f"{'modes [s]':>9} {'min':>7} {'eig res':>8} {'orth':>8} "
           f"{'δ_c [s]':>8} {'min':>7} {'break-only':>10} {'δ_c rel err':>11} {'form 1st':>8} "
           f"{'load':>11}")
    print()
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        ms = "yes" if r["ok"] else "NO"
        print(f"{r['N']:>5} {r['seed']:>4} {r['nb']:>5} {r['K']:>5} {ms:>3} "
              f"{r['solver']:>6} {r['tm']:>9.2f} {r['tm_min']:>7.2f} {r['res']:>8.1e} "
              f"{r['orth']:>8.1e} {r['tf']:>8.3f} {r['tf_min']:>7.3f} {r['tb']:>10.3f} "
              f"{r['rr']:>11.1e} {r['n_form']:>8d} {r['load'][0]:>5.2f}→{r['load'][1]:<5.2f}")
        if not r["ok"]:
            print(f"      not MS: {r['reason']}")
    big = [r for r in rows if r["N"] == 1920]
    for r in big:
        vm = "meets" if r["tm"] <= TARGETS["modes"] else "MISSES"
        vd = "meets" if r["tf"] <= TARGETS["deltac"] else "MISSES"
        print(f"N = 1920: normal_modes {r['tm']:.1f} s ({vm} ≤ {TARGETS['modes']:g} s), "
              f"critical_amplitudes {r['tf']:.2f} s ({vd} ≤ {TARGETS['deltac']:g} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
