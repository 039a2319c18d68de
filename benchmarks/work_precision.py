"""Work-precision tables: what each numerical knob of jamcli costs (wall time) and buys (error).

Every error is measured against an independent reference, never against the code's own
estimate. Three tables, each also drawn to docs/figures/wp_<table>.png:

``step``   perturb time step and integrator (verlet, bm4) on an N = 58 spring packing at
           Δφ = 1e-5, for a low (k = 1), a middle (k = K/2) and the highest (k = K) mode, at
           δ = δ_c/2 (smooth: no contact changes) and, for n = 1, δ = 2δ_c (contacts change).
           Steps are given as steps per period spp of the excited mode, as multiples of the
           tool's automatic choice ``steps_per_period`` (energy_tol 1e-2, matched step).
           Reference: bm4 at 16× the largest bm4 spp in the table; its own error is bounded by
           comparing with bm4 at half that spp (column "ref±"). Errors: |A − A_ref| (paper
           Eq. 4), trajectory |u(nT) − u_ref(nT)|₂/δ, energy max_t |E − E₀|/E₀. Wall time is one
           run of a 16-lane SIMD group (one lane = the perturbation; the tool fills all 16).
           n = 10⁴ is run for the middle and the highest mode only (they share spp); the low mode
           at its default step costs ≈ 190 s a run here, its reference hours.
``pack``   pack minimiser tolerances at Δφ = 1e-7 and 1e-2, N = 58, seeds 0-2: FIRE alone
           (Newton target = FIRE tolerance, so Newton never steps) and FIRE + Newton, against a
           reference packing (FIRE 1e-13 + Newton to round-off) of the same seed. Errors: max |F|
           (recomputed), |φ − φ_J^ref − Δφ|/Δφ and |ω_1/ω_1^ref − 1|, only where the row and the
           reference reached the same minimum (same contacts, positions within 1e-6σ);
           otherwise the row is counted in "other min". "eff. ftol" is the FIRE tolerance the
           protocol actually uses: ``set_target`` caps it at 2e-3 of the contact force at Δφ_ref/2.
``bisect`` bisection tolerance rtol and n_b on all K modes of the N = 58 packing: quantiles of
           |δ_c^a/δ_c − 1| against the exact static δ_c (``critical_amplitudes``, paper Eq. 5)
           and against a dynamic reference (rtol 1e-9, same n_b, 4× the steps per period).

    python -m benchmarks.work_precision                 # all tables (≈ 15 min on 2 cores)
    python -m benchmarks.work_precision --only step --quick
"""

import dataclasses
import glob
import json
import os
import sys
import time
from types import SimpleNamespace

import click
import numpy as np

from jamcli.physics.api import (
    SPRING,
    Protocol,
    System,
    bisect_delta_c,
    check_step,
    critical_amplitudes,
    integrate_batch,
    make_packing,
    newton_polish,
    normal_modes,
    pair_state,
    steps_per_period,
)

from .perturb import CACHE, cached_packing

FIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "figures")


# ------------------------------------------------------------------------------------------
# shared: the N = 58 packing, its modes and δ_c
# ------------------------------------------------------------------------------------------


def setup(n=58, dphi=1e-5, seed=0):
    p, _ = cached_packing(n, dphi, seed)
    m = normal_modes(p["positions"], p["box"], p["diameters"], SPRING)
    ca = critical_amplitudes(
        p["positions"], p["box"], p["diameters"], m["vectors"], m["omega"], m["rattler"]
    )
    sysm = System(p["positions"], p["box"], p["diameters"], SPRING, "one-sided")
    assert np.array_equal(sysm.keep, ~m["rattler"])
    K = m["n_modes"]
    V = m["vectors"][:, sysm.keep].reshape(K, -1)
    return dict(p=p, m=m, dc=ca["delta_c"], sysm=sysm, V=V, K=K, wmax=float(m["omega"][-1]))


def run_final(sysm, modes, omega, delta, n_periods, integrator, spp, omega_max):
    """One SIMD group of the NVE kernel (``integrate_batch``) from u = δ ê, v = 0 for n periods
    at spp steps per period, energy sampled 32 times a period; returns A (B,), energy error
    (B,), changed (B,) and u(nT) (B, N′, 2)."""
    check_step(2.0 * np.pi / np.asarray(omega) / spp, omega_max, integrator)
    r = integrate_batch(
        sysm,
        modes,
        omega,
        delta,
        n_periods,
        spp,
        omega_max,
        integrator,
        energy_every=max(1, spp // 32),
    )
    assert not r["skin_bad"].any(), "skin exceeded: choose a smaller δ"
    return r["A"], r["energy_error"], r["changed"], r["u"]


def timed(f, *a, reps=1):
    ts, out = [], None
    for _ in range(reps):
        t = time.perf_counter()
        out = f(*a)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), out


# ------------------------------------------------------------------------------------------
# table 1: time step and integrator
# ------------------------------------------------------------------------------------------


def step_table(S, quick=False, periods=(1, 100, 10_000)):
    K, wmax, sysm, V = S["K"], S["wmax"], S["sysm"], S["V"]
    om, dc = S["m"]["omega"], S["dc"]
    ks = {"low": 0, "mid": K // 2 - 1, "high": K - 1}
    plan = [
        (n, ("low", "mid", "high") if n < 10_000 else ("mid", "high"))
        for n in periods
        if not (quick and n >= 10_000)
    ]
    rows = []
    # warm-up (compile)
    run_final(sysm, V[[-1]], om[[-1]], np.array([1e-9]), 1, "verlet", 64, wmax)
    run_final(sysm, V[[-1]], om[[-1]], np.array([1e-9]), 1, "bm4", 64, wmax)
    for n, names in plan:
        kk = np.array([ks[a] for a in names])
        groups = [[k] for k in kk] if n < 10_000 else [list(kk)]  # n = 10⁴: mid+high share spp
        fv = (0.25, 0.5, 1.0, 2.0) if n < 10_000 else (0.25, 0.5, 1.0)  # verlet spp / auto
        fb = (1.0, 2.0, 4.0) if n < 10_000 else (1.0, 2.0)  # bm4 spp / auto(bm4)
        for g in groups:
            g = np.array(g)
            auto_v = int(steps_per_period(om[g], wmax, "verlet").max())
            auto_b = int(steps_per_period(om[g], wmax, "bm4").max())
            smooth = 0.5 * dc[g]
            # for n = 1 a second lane per mode at δ = 2δ_c (contact changes) rides along free
            deltas = np.concatenate([smooth, 2.0 * dc[g]]) if n == 1 else smooth
            lanes = np.concatenate([g, g]) if n == 1 else g
            ref_spp = 16 * int(fb[-1] * auto_b)
            ref_spp += ref_spp % 2
            tref, (Ar, _, _, ur) = timed(
                run_final, sysm, V[lanes], om[lanes], deltas, n, "bm4", ref_spp, wmax
            )
            _, (Ah, _, _, uh) = timed(
                run_final, sysm, V[lanes], om[lanes], deltas, n, "bm4", ref_spp // 2, wmax
            )
            ref_unc = np.abs(Ah - Ar) / 15, np.sqrt(((uh - ur) ** 2).sum((1, 2))) / deltas / 15
            cfg = [("verlet", f, max(2, int(round(f * auto_v / 2)) * 2)) for f in fv]
            cfg += [("bm4", f, max(2, int(round(f * auto_b / 2)) * 2)) for f in fb]
            for integ, f, spp in cfg:
                try:
                    wall, (A, ee, ch, u) = timed(
                        run_final, sysm, V[lanes], om[lanes], deltas, n, integ, spp, wmax
                    )
                except ValueError:
                    continue  # beyond the stability limit
                tr = np.sqrt(((u - ur) ** 2).sum((1, 2))) / deltas
                for b, k in enumerate(lanes):
                    name = [a for a in names if ks[a] == k][0]
                    rows.append(
                        dict(
                            n=n,
                            mode=name,
                            k=int(k) + 1,
                            ratio=deltas[b] / dc[k],
                            integ=integ,
                            f=f,
                            spp=spp,
                            wall=wall,
                            dA=abs(A[b] - Ar[b]),
                            traj=tr[b],
                            energy=ee[b],
                            changed=bool(ch[b]),
                            A=A[b],
                            ref_spp=ref_spp,
                            ref_wall=tref,
                            refA=ref_unc[0][b],
                            refu=ref_unc[1][b],
                        )
                    )
            print(
                f"  done n={n} modes={[int(x) + 1 for x in g]} (ref spp {ref_spp}, {tref:.1f} s)",
                file=sys.stderr,
                flush=True,
            )
    hdr = (
        f"{'n':>6} {'mode':>4} {'k':>4} {'δ/δc':>5} {'integ':>6} {'spp/auto':>8} "
        f"{'spp':>6} {'wall[s]':>8} {'|A-Aref|':>9} {'|Δu|/δ':>9} {'energy':>9} {'chg':>3} "
        f"{'ref±A':>8} {'ref±u':>8}"
    )
    print("\nTable step — N = 58, Δφ = 1e-5, one-sided spring; reference bm4 at ref spp")
    print(hdr)
    print("-" * len(hdr))
    with open(os.path.join(CACHE, f"wp_step_{'_'.join(map(str, periods))}.json"), "w") as fh:
        json.dump(rows, fh)
    for r in sorted(
        rows, key=lambda r: (r["n"], r["ratio"], r["k"], r["integ"] != "verlet", r["spp"])
    ):
        print(
            f"{r['n']:>6} {r['mode']:>4} {r['k']:>4} {r['ratio']:>5.1f} {r['integ']:>6} "
            f"{r['f']:>8.2f} {r['spp']:>6d} {r['wall']:>8.3f} {r['dA']:>9.2e} "
            f"{r['traj']:>9.2e} {r['energy']:>9.2e} {'y' if r['changed'] else 'n':>3} "
            f"{r['refA']:>8.1e} {r['refu']:>8.1e}"
        )
    return rows


def plot_step(rows):
    """All step tables run so far (cached JSON of every --periods run) in one figure."""
    rows = [
        r
        for f in sorted(glob.glob(os.path.join(CACHE, "wp_step_*.json")))
        for r in json.load(open(f))
    ]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted({r["n"] for r in rows})
    fig, axs = plt.subplots(2, len(ns), figsize=(4.2 * len(ns), 7), squeeze=False)
    for c, n in enumerate(ns):
        for key, ax, lab in (
            ("traj", axs[0, c], "|u(nT) − u_ref|/δ"),
            ("dA", axs[1, c], "|A − A_ref|"),
        ):
            for (mode, integ), mk in zip(
                [(m, i) for m in ("low", "mid", "high") for i in ("verlet", "bm4")],
                "o^sDv<",
                strict=True,
            ):
                rr = [
                    r
                    for r in rows
                    if r["n"] == n and r["mode"] == mode and r["integ"] == integ and r["ratio"] < 1
                ]
                if not rr:
                    continue
                rr.sort(key=lambda r: r["spp"])
                x = [r["wall"] for r in rr]
                y = [max(r[key], 1e-17) for r in rr]
                ax.loglog(
                    x, y, marker=mk, ls="-" if integ == "verlet" else "--", label=f"{mode} {integ}"
                )
                for r in rr:
                    if r["f"] == 1.0:
                        ax.plot(r["wall"], max(r[key], 1e-17), "k*", ms=11, zorder=5)
            ax.set_title(f"n = {n} periods, δ = δ_c/2")
            ax.set_xlabel("wall time per 16-lane run [s]")
            ax.set_ylabel(lab)
            ax.grid(True, which="both", alpha=0.3)
        axs[0, c].legend(fontsize=7)
    fig.suptitle("perturb: time step × integrator (★ = automatic step), N = 58")
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "wp_step.png"), dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------
# table 2: pack minimiser tolerances
# ------------------------------------------------------------------------------------------


def _same_minimum(a, b):
    if a["n_contacts"] != b["n_contacts"] or a["n_backbone"] != b["n_backbone"]:
        return False
    L = b["box"]
    d = a["positions"] * (L / a["box"]) - b["positions"]
    d -= L * np.round(d / L)
    d -= np.median(d, axis=0)  # a common translation is the same minimum
    d -= L * np.round(d / L)
    return bool(np.abs(d).max() < 1e-6)


def _omega1(p):
    return float(
        normal_modes(p["positions"], p["box"], p["diameters"], SPRING, select=[1])["omega"][0]
    )


def pack_table(quick=False, n=58):
    seeds = (0,) if quick else (0, 1, 2)
    settings = [("FIRE", ft, ft) for ft in (1e-9, 1e-10, 1e-11, 1e-12, 1e-13)]
    settings += [("FIRE+Newton", ft, 1e-14) for ft in (1e-9, 1e-11, 1e-13)]
    settings += [("FIRE+Newton", 1e-11, 1e-12)]
    make_packing(12, 1e-4, SPRING, 10**6)  # warm-up
    rows = []
    for dphi in (1e-7, 1e-2):
        f_ref = 0.5 * min(dphi, Protocol().dphi_ref)
        refs = {}
        for s in seeds:
            p = make_packing(
                n, dphi, SPRING, s, dataclasses.replace(Protocol(), fire_ftol=1e-13, ftol=1e-16)
            )
            newton_polish(p["positions"], p["box"], p["diameters"], SPRING, 1e-16)
            p["omega1"] = _omega1(p)
            refs[s] = p
        for kind, ft, nt in settings:
            walls, fmax, dph, dom, other, fails = [], [], [], [], 0, 0
            for s in seeds:
                proto = dataclasses.replace(Protocol(), fire_ftol=ft, ftol=nt)
                t = time.perf_counter()
                try:
                    p = make_packing(n, dphi, SPRING, s, proto)
                except Exception:
                    fails += 1
                    continue
                walls.append(time.perf_counter() - t)
                if p.get("reason"):
                    fails += 1
                    continue
                _, _, f, _, _ = pair_state(p["positions"], p["box"], p["diameters"], SPRING)
                fmax.append(float(np.sqrt((f**2).sum(1)).max()))
                r = refs[s]
                if not _same_minimum(p, r):
                    other += 1
                    continue
                dph.append(abs(p["phi"] - r["phi_J"] - dphi) / dphi)
                dom.append(abs(_omega1(p) / r["omega1"] - 1))
            rows.append(
                dict(
                    dphi=dphi,
                    kind=kind,
                    fire_ftol=ft,
                    ftol=nt,
                    eff=min(ft, 2e-3 * f_ref),
                    wall=np.median(walls) if walls else np.nan,
                    fmax=max(fmax) if fmax else np.nan,
                    dphi_err=max(dph) if dph else np.nan,
                    om_err=max(dom) if dom else np.nan,
                    other=other,
                    fails=fails,
                    seeds=len(seeds),
                )
            )
    hdr = (
        f"{'Δφ':>6} {'kind':>11} {'fire_ftol':>9} {'eff.':>7} {'ftol':>7} {'wall[s]':>8} "
        f"{'max|F|':>8} {'Δφ err':>8} {'ω1 err':>8} {'other min':>9} {'failed':>6}"
    )
    print(
        f"\nTable pack — N = {n}, seeds {list(seeds)}: medians of wall, worst errors over the "
        "seeds that reached the reference's minimum"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(
            f"{r['dphi']:>6.0e} {r['kind']:>11} {r['fire_ftol']:>9.0e} {r['eff']:>7.0e} "
            f"{r['ftol']:>7.0e} {r['wall']:>8.3f} {r['fmax']:>8.1e} {r['dphi_err']:>8.1e} "
            f"{r['om_err']:>8.1e} {r['other']:>5}/{r['seeds']:<3} {r['fails']:>6}"
        )
    return rows


def plot_pack(rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    for key, ax, lab in zip(
        ("fmax", "dphi_err", "om_err"),
        axs,
        ("max |F| [ε/σ]", "|φ − φ_J^ref − Δφ|/Δφ", "|ω₁/ω₁^ref − 1|"),
        strict=True,
    ):
        for dphi, c in ((1e-7, "C0"), (1e-2, "C3")):
            for kind, mk in (("FIRE", "o"), ("FIRE+Newton", "s")):
                rr = [r for r in rows if r["dphi"] == dphi and r["kind"] == kind]
                ax.loglog(
                    [r["wall"] for r in rr],
                    [max(r[key], 1e-17) for r in rr],
                    mk,
                    color=c,
                    ls="-" if kind == "FIRE" else "--",
                    label=f"Δφ={dphi:g} {kind}",
                )
                for r in rr:
                    ax.annotate(
                        f"{r['fire_ftol']:.0e}", (r["wall"], max(r[key], 1e-17)), fontsize=6
                    )
        ax.set_xlabel("wall time per packing [s]")
        ax.set_ylabel(lab)
        ax.grid(True, which="both", alpha=0.3)
    axs[0].legend(fontsize=7)
    fig.suptitle("pack: minimiser tolerance (labels: fire_ftol), N = 58")
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "wp_pack.png"), dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------
# table 3: bisection tolerance and n_b
# ------------------------------------------------------------------------------------------


def bisect_table(S, quick=False):
    sysm, V, om, wmax, dc = S["sysm"], S["V"], S["m"]["omega"], S["wmax"], S["dc"]
    rtols = (1e-2, 1e-3, 1e-4, 1e-6) if not quick else (1e-2, 1e-4)
    nbs = (1, 2, 4) if not quick else (2,)
    bisect_delta_c(sysm, V[:4], om[:4], wmax, n_b=1, rtol=1e-2)  # warm-up
    rows = []
    for nb in nbs:
        spp = steps_per_period(om, wmax)
        ref = bisect_delta_c(sysm, V, om, wmax, n_b=nb, rtol=1e-9, spp=4 * spp)["hi"]
        for rt in rtols:
            t = time.perf_counter()
            b = bisect_delta_c(sysm, V, om, wmax, n_b=nb, rtol=rt)
            wall = time.perf_counter() - t
            es = np.abs(b["hi"] / dc - 1)
            ed = np.abs(b["hi"] / ref - 1)
            rows.append(
                dict(
                    n_b=nb,
                    rtol=rt,
                    wall=wall,
                    runs=int(b["runs"].sum()),
                    s50=np.median(es),
                    s90=np.quantile(es, 0.9),
                    smax=es.max(),
                    d50=np.median(ed),
                    dmax=ed.max(),
                    refstat=np.median(np.abs(ref / dc - 1)),
                )
            )
    hdr = (
        f"{'n_b':>3} {'rtol':>7} {'wall[s]':>8} {'runs':>6} {'vs δc: 50%':>10} {'90%':>8} "
        f"{'max':>8} {'vs dyn ref: 50%':>15} {'max':>8} {'ref vs δc 50%':>13}"
    )
    print(f"\nTable bisect — N = 58, all {len(om)} modes, verlet, automatic step")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(
            f"{r['n_b']:>3} {r['rtol']:>7.0e} {r['wall']:>8.2f} {r['runs']:>6} "
            f"{r['s50']:>10.1e} {r['s90']:>8.1e} {r['smax']:>8.1e} {r['d50']:>15.1e} "
            f"{r['dmax']:>8.1e} {r['refstat']:>13.1e}"
        )
    return rows


def plot_bisect(rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for nb, c in zip(sorted({r["n_b"] for r in rows}), ("C0", "C1", "C2"), strict=False):
        rr = [r for r in rows if r["n_b"] == nb]
        axs[0].loglog(
            [r["wall"] for r in rr], [r["smax"] for r in rr], "o-", color=c, label=f"n_b={nb} max"
        )
        axs[0].loglog(
            [r["wall"] for r in rr], [r["s50"] for r in rr], "o:", color=c, label=f"n_b={nb} median"
        )
        axs[1].loglog(
            [r["wall"] for r in rr],
            [max(r["dmax"], 1e-17) for r in rr],
            "o-",
            color=c,
            label=f"n_b={nb}",
        )
        for r in rr:
            axs[0].annotate(f"{r['rtol']:.0e}", (r["wall"], r["smax"]), fontsize=6)
    axs[0].set_ylabel("|δ_c^a/δ_c − 1| (static δ_c)")
    axs[1].set_ylabel("|δ_c^a/δ_c^a,ref − 1| (max over modes)")
    for ax in axs:
        ax.set_xlabel("wall time, all 110 modes [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("perturb bisection: rtol (labels) and n_b, N = 58")
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "wp_bisect.png"), dpi=110)
    plt.close(fig)


@click.command(help=__doc__.splitlines()[0])
@click.option(
    "--only",
    type=click.Choice(("step", "pack", "bisect")),
    multiple=True,
    default=("step", "pack", "bisect"),
    show_default=True,
    help="tables to make (repeat the option)",
)
@click.option("--quick", is_flag=True, help="fewer rows (smoke test)")
@click.option(
    "--periods",
    type=int,
    multiple=True,
    default=(1, 100, 10_000),
    show_default=True,
    help="oscillation counts n of the step table (repeat the option)",
)
@click.option("--no-plot", is_flag=True)
def main(**kw):
    a = SimpleNamespace(**kw)
    os.makedirs(FIG, exist_ok=True)
    print(f"uptime: {os.popen('uptime').read().strip()}")
    S = setup() if {"step", "bisect"} & set(a.only) else None
    if S is not None:
        print(f"N = 58, Δφ = 1e-5: N′ = {S['sysm'].n}, K = {S['K']}, ω_max = {S['wmax']:.4f}")
    for name, fn, pl in (
        ("step", step_table, plot_step),
        ("pack", None, plot_pack),
        ("bisect", bisect_table, plot_bisect),
    ):
        if name not in a.only:
            continue
        t = time.perf_counter()
        rows = (
            pack_table(a.quick)
            if name == "pack"
            else step_table(S, a.quick, a.periods)
            if name == "step"
            else fn(S, a.quick)
        )
        print(f"[{name}: {time.perf_counter() - t:.0f} s]", flush=True)
        if not a.no_plot:
            pl(rows)
    print(f"uptime: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
