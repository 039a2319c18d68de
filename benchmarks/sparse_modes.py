"""Wall time and peak memory of the dense and the sparse modes solvers against N, and the sparse
path's check against the dense one (issue 23).

For each N an MS spring packing at Δφ (default 1e-4) is made with ``make_packing`` (or loaded from
``--cache-dir``, as ``benchmarks.modes_deltac``). Each measurement runs in a fresh process (spawn)
on one BLAS thread, and reports its wall time and the process's peak RSS (``ru_maxrss``: SuperLU
allocates outside Python, so tracemalloc would miss its factors); ``base`` is the peak RSS of a
process that only loads the packing and builds the sparse dynamical matrix. Solvers:

* ``dense``: ``eigen.normal_modes``, all 2N′ − 2 modes (LAPACK syevd);
* ``lowest``: ``sparse_eigen.sparse_modes(lowest=100)``;
* ``window``: ``sparse_modes(window=…)`` centred at ω_max/2 with width ω_max·100/(2N′ − 2) (about
  100 modes where the density of states is near its mean).

``--check`` N values: dense and both sparse selections in one process; the table gives the
largest relative ω difference and the smallest |⟨v_dense, v_sparse⟩| over non-degenerate modes
(smallest principal-angle cosine within degenerate clusters).

    nice -n 19 python -m benchmarks.sparse_modes --N 240 --N 960 --N 1920 --check 1920
"""

import multiprocessing as mp
import resource
import time
from pathlib import Path

import click
import numpy as np

from benchmarks.modes_deltac import load_or_make


def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _window(nmodes, lam_max):
    wmax = np.sqrt(lam_max)
    half = 0.5 * wmax * 100.0 / nmodes
    return 0.5 * wmax - half, 0.5 * wmax + half


def _agreement(s, d, pos, L, diam):
    """(max relative ω difference, min overlap / principal-angle cosine, modes in degenerate
    clusters, max relative δ_c difference over the non-degenerate modes) of sparse vs dense."""
    from jamcli.physics.harmonic.delta_c import critical_amplitudes

    idx = s["mode"] - 1
    rel = float(np.max(np.abs(s["omega"] / d["omega"][idx] - 1.0)))
    vs = s["vectors"].reshape(idx.size, -1)
    vd = d["vectors"][idx].reshape(idx.size, -1)
    cos = [
        np.linalg.svd(vd[k] @ vs[k].T, compute_uv=False).min()
        for k in (s["cluster"] == c for c in np.unique(s["cluster"]))
    ]
    nd = ~s["degenerate"]  # δ_c of a mode inside a cluster depends on the basis chosen there
    dc = [
        critical_amplitudes(pos, L, diam, v[nd], rattler=s["rattler"])["delta_c"]
        for v in (s["vectors"], d["vectors"][idx])
    ]
    both = np.isfinite(dc[0]) & np.isfinite(dc[1])
    same_inf = bool(np.array_equal(np.isfinite(dc[0]), np.isfinite(dc[1])))
    rel_dc = float(np.max(np.abs(dc[0][both] / dc[1][both] - 1.0), initial=0.0))
    return rel, float(min(cos)), int(s["degenerate"].sum()), rel_dc if same_inf else np.inf


def _child(job):
    from threadpoolctl import threadpool_limits

    from jamcli.physics.api import backbone_hessian, lambda_max_estimate, normal_modes, sparse_modes

    kind, pos, L, diam, pot = job
    with threadpool_limits(1):
        bk = backbone_hessian(pos, L, diam, pot)  # numba warm-up, not timed
        nmodes = 2 * bk["nb"] - 2
        win = _window(nmodes, lambda_max_estimate(bk["H"]))
        t0 = time.perf_counter()
        if kind == "base":
            out = {}
        elif kind == "dense":
            r = normal_modes(pos, L, diam, pot)
            out = dict(k=r["mode"].size)
        elif kind == "lowest":
            r = sparse_modes(pos, L, diam, pot, lowest=100)
            out = dict(k=r["mode"].size)
        elif kind == "window":
            r = sparse_modes(pos, L, diam, pot, window=win)
            out = dict(k=r["mode"].size, first=int(r["mode"][0]))
        else:  # check
            d = normal_modes(pos, L, diam, pot)
            out = {}
            for name, sel in (("lowest", dict(lowest=100)), ("window", dict(window=win))):
                s = sparse_modes(pos, L, diam, pot, **sel)
                out[name] = _agreement(s, d, pos, L, diam) + (s["mode"].size, s["ok"] == d["ok"])
        out.update(wall=time.perf_counter() - t0, rss=_rss_mb(), nmodes=nmodes)
    return out


def _run(job):
    with mp.get_context("spawn").Pool(1, maxtasksperchild=1) as pool:
        return pool.apply(_child, (job,))


@click.command()
@click.option("--N", "ns", type=int, multiple=True, default=(240, 480, 960, 1920))
@click.option("--check", "checks", type=int, multiple=True, default=())
@click.option("--dphi", type=float, default=1e-4)
@click.option("--seed", type=int, default=0)
@click.option("--dense-max", type=int, default=4096, help="largest N timed densely")
@click.option("--cache-dir", type=click.Path(path_type=Path), default=Path(".bench-cache"))
def main(ns, checks, dphi, seed, dense_max, cache_dir):
    cache_dir.mkdir(parents=True, exist_ok=True)
    print(
        f"# modes solvers, spring, dphi = {dphi:g}, one BLAS thread, fresh process each; "
        "wall [s], peak RSS [MB]"
    )
    print(
        f"{'N':>6} {'modes':>6} {'base MB':>8} {'dense s':>8} {'dense MB':>9} "
        f"{'low100 s':>9} {'low MB':>7} {'window s':>9} {'win MB':>7} {'win k':>6}"
    )
    for n in ns:
        pos, diam, L, s, made = load_or_make(n, dphi, 0, seed, cache_dir)
        r = {k: _run((k, pos, L, diam, 0)) for k in ("base", "lowest", "window")}
        r["dense"] = _run(("dense", pos, L, diam, 0)) if n <= dense_max else None
        d = r["dense"]
        dense = f"{d['wall']:8.2f} {d['rss']:9.0f}" if d else f"{'-':>8} {'-':>9}"
        print(
            f"{n:6d} {r['base']['nmodes']:6d} {r['base']['rss']:8.0f} {dense} "
            f"{r['lowest']['wall']:9.2f} {r['lowest']['rss']:7.0f} "
            f"{r['window']['wall']:9.2f} {r['window']['rss']:7.0f} {r['window']['k']:6d}",
            flush=True,
        )
    if checks:
        print(
            "\n# sparse vs dense: max |ω_s/ω_d − 1|, min |<v_d, v_s>| (principal-angle cosine "
            "in degenerate clusters), modes in degenerate clusters, max |δ_c,s/δ_c,d − 1| over "
            "the non-degenerate modes, same MS verdict"
        )
        print(
            f"{'N':>6} {'sel':>7} {'k':>5} {'max rel ω':>10} {'1 − min ov':>11} {'degen':>6} "
            f"{'max rel δc':>10} {'verdict':>8} {'wall s':>7}"
        )
    for n in checks:
        pos, diam, L, s, made = load_or_make(n, dphi, 0, seed, cache_dir)
        c = _run(("check", pos, L, diam, 0))
        for name in ("lowest", "window"):
            rel, ov, deg, rel_dc, k, same = c[name]
            print(
                f"{n:6d} {name:>7} {k:5d} {rel:10.1e} {1 - ov:11.1e} {deg:6d} {rel_dc:10.1e} "
                f"{'same' if same else 'DIFF':>8} {c['wall']:7.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
