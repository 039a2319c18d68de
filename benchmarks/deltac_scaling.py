"""Scaling of the critical amplitudes δ_c(k) with N and Δφ (paper Fig. 3), driven by the CLI.

For every (N, Δφ) of the grid it runs, as a user's Makefile would,

    jamcli pack   --set pack.N=N --set pack.dphi=Δφ --set pack.packings=M --set pack.seed=S \
                  -q -o pack.zarr
    jamcli modes  pack.zarr  -q -o modes.zarr
    jamcli deltac modes.zarr -q -o deltac.zarr

in ``--out-dir`` (one sub-directory per cell), then ``jamcli scaling`` over all deltac stores, and
prints per (N, Δφ): ⟨δ_c⟩ ± se [σ], E* = ⟨ω_k² δ_c²⟩ ± se [ε] (se over packings), the tail slope α
of P(δ_c) (the sign is that of the fitted slope: the tail decays, so α < 0; the paper quotes its
magnitude, 2 or 1.5), and how many modes had a new contact form before an existing one broke. Then
the fitted exponents ⟨δ_c⟩ ∝ Δφ^a N^−λ, E* ∝ Δφ² N^−β and E* ∝ Δφ^γ N^−β′ with errors beside the
paper's values, per-Δφ λ and β, and the collapse figures (Fig. 3a, 3b) via
``jamcli.figures.arrays``.

Caching: a store is reused when it exists, was written for the same N, Δφ, packings, seed and (for
modes and deltac) from the current upstream store; otherwise it is rebuilt with ``--force``. A rerun
of the same command therefore only re-prints the tables (seconds). ``--drop-modes`` deletes each
modes store (≈ 0.3 GB at N = 960, M = 10) once its deltac store exists.

    python -m benchmarks.deltac_scaling                                   # the full grid, M = 10
    python -m benchmarks.deltac_scaling --N 30 --N 60 --dphi 1e-5 --packings 4 --out-dir /tmp/q
"""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import click
import numpy as np
import zarr

from jamcli.physics.api import fit_delta_scaling, fit_energy_scaling, tail_slope

PAPER = {
    "a": "≈ 1 (⟨δ_c⟩ ∼ Δφ/N^λ)",
    "lambda": "0.5 < λ < 1",
    "beta": "≈ 1.7",
    "gamma": "2 (fixed in the paper, A(Δφ) weakly dependent)",
    "alpha": "|α| ≈ 2 (large Δφ) / 1.5 (small Δφ)",
}


def jamcli_exe():
    """The `jamcli` next to this interpreter (the venv's), else the one on PATH."""
    cand = Path(sys.executable).with_name("jamcli")
    return str(cand) if cand.exists() else (shutil.which("jamcli") or "jamcli")


def meta_of(path):
    """The store's ``jamcli`` attribute dict, or None if it is missing or unreadable."""
    try:
        return zarr.open_group(str(path), mode="r", zarr_format=3).attrs.get("jamcli")
    except Exception:  # noqa: BLE001 - any failure means "not a usable store"
        return None


def fresh(path, stage, want_pack, upstream_id=None):
    """Meta of ``path`` if it is a ``stage`` store for ``want_pack`` (and from ``upstream_id``)."""
    m = meta_of(path)
    if not m or m.get("stage") != stage:
        return None
    pk = m.get("config", {}).get("pack", {})
    if any(pk.get(k) != v for k, v in want_pack.items()):
        return None
    if upstream_id is not None and upstream_id not in [i.get("id") for i in m.get("inputs", [])]:
        return None
    return m


def run_cli(args, log):
    """Run one jamcli command; return (stdout, wall seconds); raise with stderr on failure."""
    t0 = time.perf_counter()
    p = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    log.write("$ " + " ".join(args) + "\n" + p.stdout + p.stderr + "\n")
    log.flush()
    if p.returncode != 0:
        raise RuntimeError(f"exit {p.returncode}: {' '.join(args)}\n{p.stderr.strip()}")
    return p.stdout.strip(), wall


def wk(stage, a):
    """``--set STAGE.workers=W`` if ``--workers`` was given."""
    return [] if a.workers is None else ["--set", f"{stage}.workers={a.workers}"]


def cell(exe, out_dir, n, dphi, a, log):
    """Make (or reuse) the pack → modes → deltac chain of one (N, Δφ); return a row dict."""
    d = out_dir / f"N{n}_dphi{dphi:.0e}"
    d.mkdir(parents=True, exist_ok=True)
    m = a.packings_for.get(n, a.packings)
    want = {"N": n, "dphi": dphi, "packings": m, "seed": a.seed}
    sets = [
        "--set",
        f"pack.N={n}",
        "--set",
        f"pack.dphi={dphi!r}",
        "--set",
        f"pack.packings={m}",
        "--set",
        f"pack.seed={a.seed}",
    ]
    sets += wk("pack", a)
    P, Mo, D = d / "pack.zarr", d / "modes.zarr", d / "deltac.zarr"
    saved = d / "modes_meta.json"  # provenance of a modes store dropped by --drop-modes
    row = {"N": n, "dphi": dphi, "dir": d, "cached": []}
    mp = fresh(P, "pack", want)
    if mp is None:
        run_cli([exe, "pack", *sets, "-q", "--force", "-o", str(P)], log)
        mp = fresh(P, "pack", want)
    else:
        row["cached"].append("pack")
    mm = fresh(Mo, "modes", want, mp["id"])
    if mm is None and saved.exists() and not Mo.exists():
        m = json.loads(saved.read_text())
        mm = m if mp["id"] in [i.get("id") for i in m.get("inputs", [])] else None
    md = fresh(D, "deltac", want, mm["id"]) if mm else None
    if md is None:
        if mm is None or not Mo.exists():
            run_cli([exe, "modes", str(P), *wk("modes", a), "-q", "--force", "-o", str(Mo)], log)
            mm = fresh(Mo, "modes", want, mp["id"])
        else:
            row["cached"].append("modes")
        run_cli([exe, "deltac", str(Mo), *wk("deltac", a), "-q", "--force", "-o", str(D)], log)
        md = fresh(D, "deltac", want, mm["id"])
    else:
        row["cached"] += ["modes", "deltac"]
    if a.drop_modes and Mo.exists():
        saved.write_text(json.dumps(mm))
        shutil.rmtree(Mo)
    g = zarr.open_group(str(D), mode="r", zarr_format=3)
    dc = g["delta_c"][...]
    ev = g["event"][...]
    mt = md["metrics"]
    row.update(
        pack_meta=mp,
        modes_meta=mm,
        deltac_meta=md,
        delta_c=dc,
        M=mt["packings"],
        ok=mt["ok"],
        K=mt["modes"],
        mean=mt["mean_delta_c"],
        se=mt["se_delta_c"],
        median=float(np.nanmedian(np.where(np.isfinite(dc), dc, np.nan))),
        E=mt["E_star"],
        seE=mt["se_E_star"],
        alpha=mt["tail_slope"],
        alpha_err=mt["tail_slope_err"],
        n_form=int((ev == 1).sum()),
        n_events=int((ev >= 0).sum()),
        pack_ok=mp["metrics"]["ok"],
        pack_fail=mp["metrics"].get("failures", {}),
        modes_ok=(mm or {}).get("metrics", {}).get("ok"),
        modes_fail=(mm or {}).get("metrics", {}).get("failures", {}),
        residual=(mm or {}).get("metrics", {}).get("eigen_residual"),
        orth=(mm or {}).get("metrics", {}).get("orthonormality"),
        root_res=mt["root_residual"],
        wall={
            "pack": mp["wall_seconds"],
            "modes": (mm or {}).get("wall_seconds", np.nan),
            "deltac": md["wall_seconds"],
        },
    )
    return row


def fmt_fit(name, v, e, paper):
    return f"  {name:<28} {v:>8.3f} ± {e:<7.3f}  paper: {paper}"


@click.command(help=__doc__.splitlines()[0])
@click.option(
    "--N",
    "N",
    type=int,
    multiple=True,
    default=(30, 60, 120, 240, 480, 960),
    show_default=True,
    help="system sizes (repeat the option)",
)
@click.option(
    "--dphi",
    type=float,
    multiple=True,
    default=(1e-7, 1e-5, 1e-3, 1e-2),
    show_default=True,
    help="Δφ values (repeat the option)",
)
@click.option(
    "--packings", type=int, default=10, show_default=True, help="packings (seeds) per (N, Δφ)"
)
@click.option(
    "--packings-at",
    multiple=True,
    metavar="N:M",
    help="override --packings for some sizes, e.g. 960:4 (repeat the option)",
)
@click.option("--seed", type=int, default=0, show_default=True, help="first seed")
@click.option(
    "--workers",
    type=int,
    default=None,
    help="worker processes per stage (default: the stages' own, one per core)",
)
@click.option(
    "--out-dir",
    type=click.Path(path_type=Path),
    default=Path("deltac_scaling.out"),
    show_default=True,
    help="where the stores live (reused on a rerun)",
)
@click.option(
    "--figures",
    type=click.Path(path_type=Path),
    default=Path("docs/figures"),
    show_default=True,
    help="directory for fig3a.png / fig3b.png",
)
@click.option("--no-figures", is_flag=True)
@click.option(
    "--fig-N",
    "fig_N",
    type=int,
    multiple=True,
    default=(60, 240, 960),
    show_default=True,
    help="system sizes drawn in the P(δ_c) collapse (those that were run)",
)
@click.option(
    "--drop-modes", is_flag=True, help="delete each modes store once its deltac store is written"
)
def main(**kw):
    a = SimpleNamespace(**kw)
    a.packings_for = {int(k): int(v) for k, v in (x.split(":") for x in a.packings_at)}
    exe = jamcli_exe()
    a.out_dir.mkdir(parents=True, exist_ok=True)
    log = open(a.out_dir / "commands.log", "a")
    t_start = time.perf_counter()
    print(
        f"deltac scaling: N = {a.N}, Δφ = {a.dphi}, {a.packings} packings from seed {a.seed}"
        f"{' (' + ', '.join(a.packings_at) + ')' if a.packings_at else ''}; "
        f"stores in {a.out_dir}",
        flush=True,
    )
    rows, crashes = [], []
    for n in a.N:
        for dphi in a.dphi:
            t0 = time.perf_counter()
            try:
                r = cell(exe, a.out_dir, n, dphi, a, log)
            except Exception as exc:  # report, keep going
                crashes.append((n, dphi, str(exc)))
                print(f"  N={n:>4} Δφ={dphi:.0e}: FAILED {exc}", flush=True)
                continue
            rows.append(r)
            w = r["wall"]
            print(
                f"  N={n:>4} Δφ={dphi:.0e}: {r['ok']}/{r['M']} ok, {r['K']} modes; "
                f"pack {w['pack']:.1f} s, modes {w['modes']:.1f} s, deltac {w['deltac']:.1f} s"
                f"{' (cached: ' + ','.join(r['cached']) + ')' if r['cached'] else ''}; "
                f"this call {time.perf_counter() - t0:.1f} s",
                flush=True,
            )
    if not rows:
        print("nothing ran")
        return 1

    # jamcli scaling over every deltac store, as a user would
    S = a.out_dir / "scaling.zarr"
    stores = [str(r["dir"] / "deltac.zarr") for r in rows]
    sc_out, _ = run_cli([exe, "scaling", *stores, "--force", "-o", str(S)], log)
    sm = meta_of(S)["metrics"]

    print(
        "\nper (N, Δφ)   [⟨δ_c⟩ in σ, E* = ⟨ω_k² δ_c²⟩ in ε; se over packings; α = fitted slope "
        "of log P(δ_c) over the upper half of δ_c]"
    )
    hdr = (
        f"{'N':>5} {'Δφ':>7} {'ok/M':>6} {'modes Σ':>7} {'⟨δ_c⟩':>10} {'± se':>8} "
        f"{'⟨δ_c⟩N/Δφ':>10} {'med N/Δφ':>9} {'E*':>10} {'± se':>8} {'E*/Δφ²':>9} "
        f"{'α':>6} {'± ':>5} "
        f"{'form first':>12} {'eig res':>8} {'orth':>8}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        frac = r["n_form"] / max(r["n_events"], 1)
        print(
            f"{r['N']:>5} {r['dphi']:>7.0e} {r['ok']:>2}/{r['M']:<3} {r['n_events']:>7d} "
            f"{r['mean']:>10.3e} {r['se']:>8.1e} {r['mean'] * r['N'] / r['dphi']:>10.3f} "
            f"{r['median'] * r['N'] / r['dphi']:>9.3f} "
            f"{r['E']:>10.3e} {r['seE']:>8.1e} {r['E'] / r['dphi'] ** 2:>9.3f} "
            f"{r['alpha']:>6.2f} {r['alpha_err']:>5.2f} "
            f"{r['n_form']:>4d} ({frac:>5.1%}) "
            f"{(r['residual'] or np.nan):>8.1e} {(r['orth'] or np.nan):>8.1e}"
        )

    R = {k: np.array([r[k] for r in rows], float) for k in ("N", "dphi", "mean", "se", "E", "seE")}
    print(
        "\nfits over all groups (weighted least squares in logs, errors scaled by √χ²_red; "
        "from `jamcli scaling`)"
    )
    print(fmt_fit("a   (⟨δ_c⟩ ∝ Δφ^a N^-λ)", sm["a"], sm["a_err"], PAPER["a"]))
    print(fmt_fit("λ", sm["lambda"], sm["lambda_err"], PAPER["lambda"]))
    print(fmt_fit("β   (E* ∝ Δφ² N^-β)", sm["beta"], sm["beta_err"], PAPER["beta"]))
    fe = fit_energy_scaling(R["E"], R["seE"], R["N"], R["dphi"])
    print(fmt_fit("γ   (E* ∝ Δφ^γ N^-β′)", sm["gamma"], sm["gamma_err"], PAPER["gamma"]))
    print(fmt_fit("β′  (same free fit)", fe["beta_free"], fe["beta_free_err"], PAPER["beta"]))
    print(
        f"  χ²_red: ⟨δ_c⟩ fit {sm['chi2_red_delta']:.1f}, E* fit {sm['chi2_red_E']:.1f}, "
        f"E* free fit {fe['chi2_red_free']:.1f}"
    )
    med = np.array([r["median"] for r in rows])
    fm = fit_delta_scaling(med, None, R["N"], R["dphi"])
    print(fmt_fit("a_med (median δ_c, unweighted)", fm["a"], fm["a_err"], PAPER["a"]))
    print(fmt_fit("λ_med", fm["lam"], fm["lam_err"], PAPER["lambda"]))
    print(
        "  if the paper's eigenvectors are normalised to Σ_i |e_i|² = N (δ' = δ/√N) and E* is\n"
        "  per particle (E' = E*/N, the Fig. 3b caption), its exponents are λ' = λ + 1/2,\n"
        "  β' = β + 1:"
    )
    print(fmt_fit("λ' = λ + 1/2", sm["lambda"] + 0.5, sm["lambda_err"], PAPER["lambda"]))
    print(fmt_fit("β' = β + 1", sm["beta"] + 1.0, sm["beta_err"], PAPER["beta"]))

    print("\nper Δφ (fits over N only)")
    print(
        f"{'Δφ':>7} {'λ':>7} {'± ':>6} {'λ_med':>6} {'± ':>5} {'β':>7} {'± ':>6} "
        f"{'α pooled':>9} {'± ':>5} "
        f"{'|α|−1':>6}   [α pooled: tail slope of P(x), x = δ_c N/Δφ, all N pooled; "
        f"a tail δ^−|α| cut off below at Δφ/N gives ⟨δ_c⟩ ∝ N^−(|α|−1)]"
    )
    for dphi in sorted(set(R["dphi"]), reverse=True):
        s = R["dphi"] == dphi
        if s.sum() >= 3:
            fd = fit_delta_scaling(R["mean"][s], R["se"][s], R["N"][s], R["dphi"][s])
            fes = fit_energy_scaling(R["E"][s], R["seE"][s], R["N"][s], R["dphi"][s])
            fdm = fit_delta_scaling(med[s], None, R["N"][s], R["dphi"][s])
        else:
            fd = fes = fdm = {"lam": np.nan, "lam_err": np.nan, "beta": np.nan, "beta_err": np.nan}
        x = np.concatenate(
            [(r["delta_c"] * r["N"] / r["dphi"]).ravel() for r in rows if r["dphi"] == dphi]
        )
        t = tail_slope(x[np.isfinite(x)])
        print(
            f"{dphi:>7.0e} {fd['lam']:>7.3f} {fd['lam_err']:>6.3f} {fdm['lam']:>6.3f} "
            f"{fdm['lam_err']:>5.3f} {fes['beta']:>7.3f} "
            f"{fes['beta_err']:>6.3f} {t['alpha']:>9.2f} {t['alpha_err']:>5.2f} "
            f"{abs(t['alpha']) - 1:>6.2f}"
        )
    print("\nper N (fit over Δφ only)")
    print(f"{'N':>5} {'a':>7} {'± ':>6} {'γ (E* ∝ Δφ^γ)':>14} {'± ':>6}")
    for n in sorted(set(R["N"])):
        s = R["N"] == n
        if s.sum() >= 3:
            fd = fit_delta_scaling(R["mean"][s], R["se"][s], R["N"][s], R["dphi"][s])
            # γ from a plain fit of log E* on log Δφ at fixed N
            from jamcli.physics.api import weighted_lstsq

            ld = np.log(R["dphi"][s])
            f = weighted_lstsq(
                np.column_stack([np.ones_like(ld), ld]), np.log(R["E"][s]), R["seE"][s] / R["E"][s]
            )
            g, ge = f["params"][1], f["errors"][1]
        else:
            fd, g, ge = {"a": np.nan, "a_err": np.nan}, np.nan, np.nan
        print(f"{int(n):>5} {fd['a']:>7.3f} {fd['a_err']:>6.3f} {g:>14.3f} {ge:>6.3f}")

    n_form = sum(r["n_form"] for r in rows)
    n_ev = sum(r["n_events"] for r in rows)
    print(f"\nnew contact formed before any existing contact broke: {n_form} of {n_ev} modes")
    for r in rows:
        if r["n_form"]:
            print(f"  N={r['N']} Δφ={r['dphi']:.0e}: {r['n_form']} of {r['n_events']} modes")
    flagged = [(r["N"], r["dphi"], "pack", k, v) for r in rows for k, v in r["pack_fail"].items()]
    flagged += [
        (r["N"], r["dphi"], "modes", k, v)
        for r in rows
        for k, v in (r["modes_fail"] or {}).items()
        if v != "packing failed in `pack`"
    ]
    print(f"packings flagged not ok: {len(flagged)}")
    for n, dphi, st, k, v in flagged:
        print(f"  N={n} Δφ={dphi:.0e} {st} packing/seed {k}: {v}")
    for n, dphi, msg in crashes:
        print(f"CRASH N={n} Δφ={dphi:.0e}: {msg}")
    tot = {
        s: sum(r["wall"][s] for r in rows if np.isfinite(r["wall"][s]))
        for s in ("pack", "modes", "deltac")
    }
    print(
        "stage wall time summed over cells (as recorded in the stores): "
        + ", ".join(f"{s} {v:.0f} s" for s, v in tot.items())
    )
    print(
        f"this invocation: {time.perf_counter() - t_start:.0f} s; load "
        f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    print("\n`jamcli scaling` printed:\n" + sc_out)

    if not a.no_figures:
        from jamcli.figures.arrays import deltac_distribution_figure, deltac_scaling_figure, save

        a.figures.mkdir(parents=True, exist_ok=True)
        sel = [r for r in rows if r["N"] in a.fig_N] or rows
        f1 = deltac_distribution_figure(
            [{"N": r["N"], "dphi": r["dphi"], "delta_c": r["delta_c"]} for r in sel],
            title=rf"$P(\delta_c)$ collapse ({a.packings} packings per curve"
            + (f"; N:M {', '.join(a.packings_at)}" if a.packings_at else "")
            + ")",
        )
        f2 = deltac_scaling_figure(
            [
                {
                    "N": r["N"],
                    "dphi": r["dphi"],
                    "delta_c_mean": r["mean"],
                    "delta_c_err": r["se"],
                    "E_star": r["E"],
                    "E_star_err": r["seE"],
                }
                for r in rows
            ]
        )
        print(f"figures: {save(f1, a.figures / 'fig3a.png')}, {save(f2, a.figures / 'fig3b.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
