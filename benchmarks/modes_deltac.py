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
  ``threshold.root_residual``: the pair's gap at R⁰ ± δ_c ê_k over the distance it moved).

Targets (issue 3, 2-core machine): N = 1920 ``normal_modes`` ≤ 30 s, ``critical_amplitudes``
≤ 1 s per packing. The first call of each kernel (numba compile / cache load) is not timed. The
machine load (1-min average) before and after each row is printed: the machine may be shared.

    python -m benchmarks.modes_deltac                       # N = 240, 960, 1920, 3 repeats
    python -m benchmarks.modes_deltac --N 1920 --repeats 5
    OPENBLAS_NUM_THREADS=1 python -m benchmarks.modes_deltac    # one BLAS thread

On a loaded 2-core machine OpenBLAS's default of one thread per core makes the dense eigensolver
several times slower (busy-waiting threads fighting other processes); compare both settings.

``--solvers`` (issue 11) instead compares the dense symmetric eigensolvers on the reduced
dynamical matrix D′ of each packing on ONE core (threadpoolctl), in interleaved rounds (A B C …
A B C …, ``--repeats`` rounds after one warm-up round), and prints per solver the median wall,
the spread (min–max), the eigen-residual max_k ‖D′u_k − λ_k u_k‖/λ_max and the orthonormality
max|UᵀU − I|. Candidates: ``scipy.linalg.eigh`` drivers evd (syevd, divide and conquer), evr
(syevr, MRRR), evx (syevx, bisection + inverse iteration), ev (syev, implicit QL/QR);
``numpy.linalg.eigh`` (syevd of numpy's own OpenBLAS); eigenvalues only with syevd and with the
two-stage ``dsyevd_2stage`` (not wrapped by scipy 1.17: called through LAPACKE in numpy's
OpenBLAS; LAPACK's two-stage drivers refuse JOBZ = 'V', which is checked and printed). Then the
wall of every phase of `normal_modes` and of the `modes` stage's store writing of the vectors
(chunks of ``--chunk`` modes), and a plain n × n dgemm for the core's GFLOP/s.

    python -m benchmarks.modes_deltac --solvers --store-1920 p1920.zarr --repeats 5
"""

import ctypes
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import click
import numpy as np
import scipy.linalg as sla
import zarr
from threadpoolctl import threadpool_info, threadpool_limits

from jamcli.physics.api import (
    POTENTIALS,
    PackingFailed,
    build_pairs,
    contact_mask,
    critical_amplitudes,
    find_rattlers,
    hessian_csr,
    make_packing,
    normal_modes,
    reduced_matrix,
    root_residual,
)
from jamcli.store.io import COMPRESSOR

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
            np.savez(
                f,
                positions=pk["positions"],
                diameters=pk["diameters"],
                box=pk["box"],
                reason=reason,
            )
        if reason:
            print(f"  N={n} seed {s}: not usable ({reason}); trying the next seed", flush=True)
            continue
        print(f"  N={n} seed {s}: packing made in {wall:.1f} s (cached as {f})", flush=True)
        return pk["positions"], pk["diameters"], float(pk["box"]), s, wall
    raise RuntimeError(
        f"no usable packing for N={n}, Δφ={dphi:g} in seeds {seed}…{seed + tries - 1}"
    )


def timed(repeats, fn, *args, **kw):
    """(median seconds, min seconds, last result) over ``repeats`` calls of fn(*args, **kw)."""
    walls, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fn(*args, **kw)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), min(walls), res


def _openblas64():
    """numpy's bundled ILP64 OpenBLAS (it exports LAPACKE, including the two-stage drivers)."""
    libs = Path(np.__file__).parent.parent / "numpy.libs"
    return ctypes.CDLL(str(next(libs.glob("libscipy_openblas64_*.so"))))


def lapacke_syevd(A, jobz, two_stage=False):
    """(λ, U or None) of symmetric A by LAPACKE dsyevd[_2stage] (lower triangle); jobz b'V'/b'N'.
    Raises RuntimeError with LAPACK's info (the two-stage driver refuses b'V': info = −2)."""
    f = getattr(_openblas64(), f"scipy_LAPACKE_dsyevd{'_2stage' if two_stage else ''}64_")
    f.restype = ctypes.c_int64
    f.argtypes = [
        ctypes.c_int,
        ctypes.c_char,
        ctypes.c_char,
        ctypes.c_int64,
        ctypes.c_void_p,
        ctypes.c_int64,
        ctypes.c_void_p,
    ]
    A = np.asfortranarray(A)
    w = np.empty(A.shape[0])
    info = f(102, jobz, b"L", A.shape[0], A.ctypes.data, A.shape[0], w.ctypes.data)
    if info:
        raise RuntimeError(f"LAPACKE info {info}")
    return w, (A if jobz == b"V" else None)


def _eigh(driver, vals_only=False):
    return lambda A: sla.eigh(
        A, driver=driver, overwrite_a=True, check_finite=False, eigvals_only=vals_only
    )


#: candidate → A ↦ (λ, U) (U None: eigenvalues only); every call may overwrite A.
SOLVERS = {
    "evd": _eigh("evd"),
    "evr": _eigh("evr"),
    "evx": _eigh("evx"),
    "ev": _eigh("ev"),
    "evd_lower=False": lambda A: sla.eigh(
        A, driver="evd", lower=False, overwrite_a=True, check_finite=False
    ),
    "numpy.eigh": np.linalg.eigh,
    "evd_vals": lambda A: (_eigh("evd", True)(A), None),
    "evd_2stage_vals": lambda A: lapacke_syevd(A, b"N", two_stage=True),
}


def reduced_problem(pos, L, diam, pot):
    """(H sparse 2N′×2N′, D′ dense, w_x, w_y, dof, N′) exactly as `normal_modes` builds them."""
    pairs = build_pairs(pos, float(L), diam, 0.0)
    touching = contact_mask(pos, float(L), diam, pairs)
    rattler, _ = find_rattlers(pos.shape[0], pairs, touching)
    keep = ~rattler
    bb = touching & keep[pairs[:, 0]] & keep[pairs[:, 1]]
    H, dof = hessian_csr(pos, float(L), diam, pairs[bb], pot, keep=keep)
    nb = int(keep.sum())
    return (H, *reduced_matrix(H, nb), dof, nb)


def accuracy(D, lam, U):
    """(max_k ‖D u_k − λ_k u_k‖/λ_max, max|UᵀU − I|) of an eigendecomposition of dense D."""
    R = D @ U - U * lam
    res = float(np.sqrt((R * R).sum(0)).max() / np.abs(lam).max())
    G = U.T @ U
    G[np.diag_indices_from(G)] -= 1.0
    return res, float(np.abs(G).max())


def spread(walls):
    """'median (min–max)' of a list of seconds."""
    return f"{statistics.median(walls):.3f} ({min(walls):.3f}–{max(walls):.3f})"


def phase_walls(pos, L, diam, pot, chunks, walls):
    """Append to ``walls`` the seconds of each phase of `normal_modes` + the store writing."""

    def lap(name, t0):
        walls.setdefault(name, []).append(time.perf_counter() - t0)
        return time.perf_counter()

    t = time.perf_counter()
    pairs = build_pairs(pos, float(L), diam, 0.0)
    touching = contact_mask(pos, float(L), diam, pairs)
    rattler, _ = find_rattlers(pos.shape[0], pairs, touching)
    keep = ~rattler
    bb = touching & keep[pairs[:, 0]] & keep[pairs[:, 1]]
    t = lap("pairs, contacts, rattlers", t)
    H, dof = hessian_csr(pos, float(L), diam, pairs[bb], pot, keep=keep)
    t = lap("Hessian assembly (CSR)", t)
    nb = int(keep.sum())
    Dp, wx, wy = reduced_matrix(H, nb)
    t = lap("densify + 2 reflections", t)
    n = Dp.shape[0]
    A = Dp.copy()
    t = time.perf_counter()
    sla.lapack.dsytrd(
        A, lower=1, overwrite_a=1, lwork=int(sla.lapack.dsytrd_lwork(n, lower=1)[0])
    )  # blocked
    t = lap("  dsytrd alone (tridiagonalisation, part of evd)", t)
    A = Dp.copy()
    t = time.perf_counter()
    lam, U = sla.eigh(A, driver="evd", overwrite_a=True, check_finite=False)
    t = lap("eigensolve (evd) alone", t)
    W = np.zeros((2 * nb, n + 2))
    W[2:, 2:] = U
    del A, U
    t = time.perf_counter()
    G = W.T @ W
    t = lap("orthonormality check WᵀW", t)
    del G, W
    t = time.perf_counter()
    r = normal_modes(pos, L, diam, pot)
    t = lap("normal_modes, total", t)
    vec = r.pop("vectors")
    N = pos.shape[0]
    for ck in chunks:
        d = Path(tempfile.mkdtemp(prefix="modes_chunks."))
        t = time.perf_counter()
        g = zarr.open_group(str(d), mode="w", zarr_format=3)
        a = g.create_array(
            "v",
            shape=(1, n, N, 2),
            dtype="f8",
            chunks=(1, ck, N, 2),
            fill_value=0.0,
            compressors=COMPRESSOR,
        )
        a[0, :n] = vec
        t = lap(f"store: write vectors, {ck} mode(s)/chunk", t)
        b = zarr.open_array(str(d / "v"), mode="r")
        for k in range(0, n, 16):
            b[0, k]
        t = lap(f"store: read every 16th mode, {ck}/chunk", t)
        shutil.rmtree(d)
    a = np.random.default_rng(0).standard_normal((n, n))
    t = time.perf_counter()
    a @ a.T.copy()
    lap("dgemm n × n", t)
    return n


def solver_table(ns, dphi, seed, rounds, pot, cache_dir, names, chunks):
    """Print the solver comparison and the phase walls (see module docstring); one core."""
    info = [
        (i["internal_api"], i["version"], i["architecture"], i["num_threads"])
        for i in threadpool_info()
    ]
    print(
        f"eigensolvers on D′, one core; {rounds} interleaved rounds after a warm-up; "
        f"BLAS {info}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'unset')}"
    )
    try:
        lapacke_syevd(np.eye(3), b"V", two_stage=True)
        print("dsyevd_2stage JOBZ='V': accepted")
    except RuntimeError as exc:
        print(f"dsyevd_2stage JOBZ='V': refused by LAPACK ({exc}); only eigenvalues timed")
    for n in ns:
        pos, diam, L, s, _ = load_or_make(n, dphi, pot, seed, cache_dir)
        H, Dp, wx, wy, dof, nb = reduced_problem(pos, L, diam, pot)
        walls, acc, load0 = {k: [] for k in names}, {}, os.getloadavg()[0]
        for r in range(rounds + 1):
            for k in names:
                A = Dp.copy(order="F" if "2stage" in k else "C")
                t0 = time.perf_counter()
                lam, U = SOLVERS[k](A)
                wall = time.perf_counter() - t0
                if r:
                    walls[k].append(wall)
                elif U is not None:
                    acc[k] = accuracy(Dp, lam, U)
                del A, U
        phases = {}
        for _r in range(rounds + 1):
            phase_walls(pos, L, diam, pot, chunks, phases)
        phases = {k: v[1:] for k, v in phases.items()}
        ref = statistics.median(walls[names[0]])
        print(
            f"\nN = {n} (seed {s}, Δφ = {dphi:g}), N′ = {nb}, D′ is {Dp.shape[0]}², "
            f"load {load0:.2f} → {os.getloadavg()[0]:.2f}"
        )
        print(
            f"| solver | wall median (min–max) [s] | / {names[0]} | eigen-residual | "
            f"orthonormality |\n|---|---|---|---|---|"
        )
        for k in names:
            res, orth = acc.get(k, (float("nan"), float("nan")))
            print(
                f"| {k} | {spread(walls[k])} | {statistics.median(walls[k]) / ref:.2f} | "
                f"{res:.1e} | {orth:.1e} |"
            )
        gf = 2 * Dp.shape[0] ** 3 / statistics.median(phases["dgemm n × n"]) / 1e9
        print(f"\n| phase of `modes` (N = {n}) | wall median (min–max) [s] |\n|---|---|")
        for k, v in phases.items():
            print(f"| {k} | {spread(v)} |")
        m = Dp.shape[0]
        print(
            f"dgemm: {gf:.1f} GFLOP/s on one core; syevd needs ≈ (4/3 + 2) m³ = "
            f"{(4 / 3 + 2) * m**3 / 1e9:.0f} GFLOP (+ divide and conquer) for m = {m}: "
            f"≥ {(4 / 3 + 2) * m**3 / 1e9 / gf:.2f} s at dgemm speed"
        )
    return 0


@click.command(help=__doc__.splitlines()[0])
@click.option("--N", "ns", type=int, multiple=True, default=(240, 960, 1920), show_default=True)
@click.option("--dphi", type=float, default=1e-4, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--repeats",
    type=int,
    default=3,
    show_default=True,
    help="timed calls (rounds with --solvers) per row",
)
@click.option("--potential", default="spring", type=click.Choice(sorted(POTENTIALS)))
@click.option(
    "--cache-dir",
    type=click.Path(path_type=Path),
    default=Path("modes_deltac.cache"),
    help="where packings are cached as .npz",
)
@click.option(
    "--solvers",
    "solvers",
    is_flag=True,
    help="compare the eigensolvers and time the phases of `modes` on one core",
)
@click.option(
    "--only",
    default=",".join(SOLVERS),
    show_default=True,
    help="with --solvers: comma-separated candidates",
)
@click.option(
    "--chunk",
    "chunks",
    type=int,
    multiple=True,
    default=(1, 16),
    show_default=True,
    help="with --solvers: modes per chunk of the stored vectors",
)
def main(ns, dphi, seed, repeats, potential, cache_dir, solvers, only, chunks):
    cache_dir.mkdir(parents=True, exist_ok=True)
    pot = POTENTIALS[potential]
    if solvers:
        with threadpool_limits(1):
            return solver_table(ns, dphi, seed, repeats, pot, cache_dir, only.split(","), chunks)
    # warm up numba (compile or load caches) on a small packing
    p, d, L, _, _ = load_or_make(30, 1e-4, pot, 10**6, cache_dir)
    r = normal_modes(p, L, d, pot)
    critical_amplitudes(p, L, d, r["vectors"], omega=r["omega"], rattler=r["rattler"])
    critical_amplitudes(
        p, L, d, r["vectors"], omega=r["omega"], rattler=r["rattler"], max_reach=0.0
    )

    threads = {
        k: os.environ.get(k, "unset")
        for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "NUMBA_NUM_THREADS")
    }
    print(
        f"modes/deltac benchmark: {potential}, Δφ = {dphi:g}, median of {repeats}; "
        f"cores {len(os.sched_getaffinity(0))}, {threads}"
    )
    print(
        f"targets at N = 1920: normal_modes ≤ {TARGETS['modes']:g} s, "
        f"critical_amplitudes ≤ {TARGETS['deltac']:g} s per packing"
    )
    rows = []
    for n in ns:
        pos, diam, L, seed, _ = load_or_make(n, dphi, pot, seed, cache_dir)
        load0 = os.getloadavg()[0]
        tm, tm_min, nm = timed(repeats, normal_modes, pos, L, diam, pot)
        V, w, ratt = nm["vectors"], nm["omega"], nm["rattler"]
        tf, tf_min, cf = timed(repeats, critical_amplitudes, pos, L, diam, V, omega=w, rattler=ratt)
        tb, tb_min, _ = timed(
            repeats, critical_amplitudes, pos, L, diam, V, omega=w, rattler=ratt, max_reach=0.0
        )
        rr = root_residual(pos, L, diam, V, cf)
        load1 = os.getloadavg()[0]
        rows.append(
            dict(
                N=n,
                seed=seed,
                nb=int(nm["n_backbone"]),
                K=int(nm["n_modes"]),
                ok=bool(nm["ok"]),
                reason=str(nm["reason"]),
                solver=str(nm["solver"]),
                tm=tm,
                tm_min=tm_min,
                res=float(nm["residual"]),
                orth=float(nm["orthonormality"]),
                tf=tf,
                tf_min=tf_min,
                tb=tb,
                tb_min=tb_min,
                rr=rr,
                n_form=int((cf["event"] == 1).sum()),
                load=(load0, load1),
            )
        )
        print(f"  N={n}: done (load {load0:.2f} → {load1:.2f})", flush=True)

    hdr = (
        f"{'N':>5} {'seed':>4} {'N′':>5} {'modes':>5} {'MS':>3} {'solver':>6} "
        f"{'modes [s]':>9} {'min':>7} {'eig res':>8} {'orth':>8} "
        f"{'δ_c [s]':>8} {'min':>7} {'break-only':>10} {'δ_c rel err':>11} {'form 1st':>8} "
        f"{'load':>11}"
    )
    print()
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        ms = "yes" if r["ok"] else "NO"
        print(
            f"{r['N']:>5} {r['seed']:>4} {r['nb']:>5} {r['K']:>5} {ms:>3} "
            f"{r['solver']:>6} {r['tm']:>9.2f} {r['tm_min']:>7.2f} {r['res']:>8.1e} "
            f"{r['orth']:>8.1e} {r['tf']:>8.3f} {r['tf_min']:>7.3f} {r['tb']:>10.3f} "
            f"{r['rr']:>11.1e} {r['n_form']:>8d} {r['load'][0]:>5.2f}→{r['load'][1]:<5.2f}"
        )
        if not r["ok"]:
            print(f"      not MS: {r['reason']}")
    big = [r for r in rows if r["N"] == 1920]
    for r in big:
        vm = "meets" if r["tm"] <= TARGETS["modes"] else "MISSES"
        vd = "meets" if r["tf"] <= TARGETS["deltac"] else "MISSES"
        print(
            f"N = 1920: normal_modes {r['tm']:.1f} s ({vm} ≤ {TARGETS['modes']:g} s), "
            f"critical_amplitudes {r['tf']:.2f} s ({vd} ≤ {TARGETS['deltac']:g} s)"
        )
    return 0


if __name__ == "__main__":
    main()
