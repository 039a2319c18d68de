"""Recompute the cheapest row of each docs/data/ table with this jamcli and compare (issue 25).

Usage: python check_data.py [--quick] [--table NAME …] [--workdir DIR]

Each table's cheapest row (fewest packings × N², or the one-mode / one-group row) is made again
from scratch — the stages with that row's scene and seeds, then the table's own script — and
compared with the row as written. A row made by this version must come out **equal** (every
value column, formatted as the table writes it; timings excluded). A row made by an older
version (column jamcli_version) must agree **within its stated error**: |new − old| ≤ 2 σ with
σ the two rows' standard errors combined (Welch, ``difference_test``), or the stated tolerance
where the row has one (the bisection's rtol). One line per table says which test ran and how it
came out; exit 1 if any row fails. --quick checks the tables whose cheapest row takes seconds
(what `make test` runs: tests/system/test_check_data.py).
"""

import importlib.util
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import click
import numpy as np
from tables import VERSION_COLUMN, read_table

from jamcli import __version__
from jamcli.physics.api import difference_test

HERE = Path(__file__).resolve().parent
DATA = HERE.parent / "docs" / "data"
CONFIGS = HERE.parent / "configs"
JAMCLI = str(Path(sys.executable).with_name("jamcli"))
#: columns never compared (run times)
TIMINGS = {"cpu_s", "wall_s"}
#: |new − old| allowed for a row of an older version, in combined standard errors
SIGMAS = 2.0


def _script(name):
    """An examples/ script as a module (they import each other by bare name)."""
    sys.path.insert(0, str(HERE))
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def jamcli(*args):
    """Run one jamcli command quietly; click error with its stderr if it fails."""
    r = subprocess.run([JAMCLI, *map(str, args), "-q"], capture_output=True, text=True)
    if r.returncode:
        raise click.ClickException(f"jamcli {' '.join(map(str, args))}: {r.stderr.strip()}")


def deltac_store(work, potential, N, dphi, seed, packings, config=CONFIGS / "fig3.yaml"):
    """pack → modes → deltac in ``work`` for one scene; the deltac store's path."""
    stem = f"{potential}_{N}_{dphi}_{seed}_{packings}"
    pack, modes, dc = (work / f"{s}_{stem}.zarr" for s in ("pack", "modes", "deltac"))
    if not dc.exists():
        jamcli(
            "pack",
            "-c",
            config,
            "--set",
            f"pack.potential={potential}",
            "--set",
            f"pack.N={N}",
            "--set",
            f"pack.dphi={dphi}",
            "--set",
            f"pack.seed={seed}",
            "--set",
            f"pack.packings={packings}",
            "-o",
            pack,
            "--force",
        )
        jamcli("modes", pack, "-o", modes, "--force")
        jamcli("deltac", modes, "-o", dc, "--force")
    return dc


def cost(row):
    """Relative cost of remaking a row of a group table: packings × N²."""
    n = row.get("packings") or "1"
    return int(row["N"]) ** 2 * int(n)


class Check:
    """One table's verdict: ``equal`` / ``within`` / ``FAILED`` and a line saying why."""

    def __init__(self, table, key, version):
        self.table, self.key, self.version = table, key, version
        self.ok, self.notes = True, []

    @property
    def same_version(self):
        return self.version == __version__

    def equal(self, new, old, columns):
        """Every listed column equal as written."""
        bad = [c for c in columns if str(new[c]) != str(old[c])]
        if bad:
            self.ok = False
            self.notes += [f"{c}: {new[c]} ≠ {old[c]}" for c in bad]
        else:
            self.notes.append(f"{len(columns)} columns equal")

    def within(self, name, new, se_new, dof_new, old, se_old, dof_old):
        """|new − old| ≤ SIGMAS combined standard errors."""
        d = difference_test(new, se_new, dof_new, old, se_old, dof_old)
        good = math.isfinite(d["sigma"]) and d["sigma"] <= SIGMAS
        self.ok &= good
        self.notes.append(
            f"{name} {new:.5g} vs {old:.5g}: {d['sigma']:.2f}σ"
            + ("" if good else f" > {SIGMAS:g}σ")
        )

    def within_tol(self, name, new, old, rtol):
        """|new/old − 1| ≤ rtol (a stated tolerance)."""
        rel = abs(new / old - 1.0)
        good = rel <= rtol
        self.ok &= good
        self.notes.append(f"{name} {new:.7g} vs {old:.7g}: rel {rel:.1e} (tol {rtol:g})")

    def line(self):
        how = (
            "equal (same version)"
            if self.same_version
            else (f"within the stated error (made by {self.version}, this is {__version__})")
        )
        verdict = "ok" if self.ok else "FAILED"
        return f"{self.table}: row {self.key} — {how}: {verdict}; " + "; ".join(self.notes)


def _first_cheapest(rows, version_first=True):
    """The cheapest row, preferring rows of this version (their check is the stricter)."""
    cur = [r for r in rows if r[VERSION_COLUMN] == __version__]
    return min(cur if (cur and version_first) else rows, key=cost)


def check_potentials(work):
    """potentials.csv and potentials_packings.csv from one remade group; potential_fits.csv
    recomputed from potentials.csv."""
    pot = _script("potentials")
    fg = _script("fig3_groups")
    _, rows = read_table(DATA / "potentials.csv")
    row = _first_cheapest(rows)
    seeds = [int(x) for x in row["seeds"].split("-")]
    if len(seeds) == 1 or "," in row["seeds"]:
        raise click.ClickException(f"potentials.csv row {row}: seeds not one range")
    dc = deltac_store(
        work, row["potential"], row["N"], row["dphi"], seeds[0], seeds[1] - seeds[0] + 1
    )
    ((key, grp),) = fg.load_groups([dc]).items()
    per = pot.packing_rows(key, grp)
    new = pot.group_row(key, grp, per)
    c = Check(
        "potentials.csv", f"{row['potential']} N={row['N']} Δφ={row['dphi']}", row[VERSION_COLUMN]
    )
    if c.same_version:
        c.equal(new, row, [x for x in pot.GROUP_COLUMNS if x != VERSION_COLUMN])
    else:
        n_old, n_new = int(row["packings"]), int(new["packings"])
        c.within(
            "⟨δ_c⟩",
            float(new["mean_delta_c"]),
            float(new["se_delta_c"]),
            n_new - 1,
            float(row["mean_delta_c"]),
            float(row["se_delta_c"]),
            n_old - 1,
        )
    out = [c]
    _, prows = read_table(DATA / "potentials_packings.csv")
    match = [
        r
        for r in prows
        if (r["potential"], int(r["N"]), float(r["dphi"]), int(r["seed"]))
        == (key[0], key[1], key[2], seeds[0])
    ]
    if match:
        p = Check(
            "potentials_packings.csv",
            f"{key[0]} N={key[1]} seed {seeds[0]}",
            match[0][VERSION_COLUMN],
        )
        if p.same_version:
            p.equal(per[0], match[0], [x for x in pot.PACKING_COLUMNS if x != VERSION_COLUMN])
        else:
            p.notes.append("older version: no stated error per packing, compared as a group")
        out.append(p)
    _, frows = read_table(DATA / "potential_fits.csv")
    if frows:
        f = Check("potential_fits.csv", "every fit (from potentials.csv)", frows[0][VERSION_COLUMN])
        new_fits = pot.fit_rows(rows, frows[0][VERSION_COLUMN])
        f.version = __version__ if len(new_fits) == len(frows) else f.version
        if len(new_fits) != len(frows):
            f.ok = False
            f.notes.append(f"{len(new_fits)} fits from the table, {len(frows)} written")
        else:
            for a, b in zip(new_fits, frows):
                f.equal(a, b, [x for x in pot.FIT_COLUMNS if x != VERSION_COLUMN])
        out.append(f)
    return out


def check_fig3_groups(work):
    fg = _script("fig3_groups")
    _, rows = read_table(DATA / "fig3_groups.csv")
    row = _first_cheapest(rows)
    dc = deltac_store(work, row["potential"], row["N"], row["dphi"], row["seed"], row["packings"])
    ((key, grp),) = fg.load_groups([dc]).items()
    new = fg.group_row(key, grp)
    c = Check(
        "fig3_groups.csv", f"{row['potential']} N={row['N']} Δφ={row['dphi']}", row[VERSION_COLUMN]
    )
    if c.same_version:
        c.equal(new, row, [x for x in fg.COLUMNS if x != VERSION_COLUMN])
    else:
        n = int(row["packings"])
        for name, m, s in (("⟨δ_c⟩", "mean_delta_c", "se_delta_c"), ("E*", "E_star", "se_E_star")):
            c.within(name, float(new[m]), float(new[s]), n - 1, float(row[m]), float(row[s]), n - 1)
    return [c]


def check_onset(work):
    """One mode's bisected onset (the first row of the cheapest cell)."""
    _, rows = read_table(DATA / "onset.csv")
    row = min(rows, key=lambda r: int(r["N"]))
    N, dphi, mode = int(row["N"]), float(row["dphi"]), int(row["mode"])
    dc = deltac_store(work, "spring", N, f"{dphi:g}", int(row["packing"]), 1)
    modes = work / dc.name.replace("deltac_", "modes_")
    out = work / f"onset_{N}_{dphi:g}_{mode}.zarr"
    jamcli(
        "perturb",
        modes,
        "--deltac",
        dc,
        "--set",
        "perturb.packings=[0]",
        "--set",
        f"perturb.modes=[{mode}]",
        "--set",
        "perturb.bisect=true",
        "--set",
        f"perturb.bisect_rtol={row['rtol']}",
        "--set",
        "perturb.delta={ratio: [0.5]}",
        "--set",
        "perturb.oscillations=1",
        "-o",
        out,
        "--force",
    )
    csv_path = work / "onset.csv"
    onset = _script("onset")
    from click.testing import CliRunner

    r = CliRunner().invoke(onset.main, [str(out), "--second-order", "--csv", str(csv_path)])
    if r.exit_code:
        raise click.ClickException(f"onset.py: {r.output}")
    _, (new,) = read_table(csv_path)
    c = Check("onset.csv", f"N={N} Δφ={row['dphi']} mode {mode}", row[VERSION_COLUMN])
    if c.same_version:
        c.equal(new, row, [x for x in new if x not in (VERSION_COLUMN, "packing")])
    else:
        # the row's result is the miss δ_c^a/δ_c − 1, resolved to the bisection's rtol; δ_c
        # itself moves with the packing's rounding (0.2.0), which is reported, not judged
        rtol = float(row["rtol"])
        d = abs(float(new["miss"]) - float(row["miss"]))
        c.ok &= d <= 2 * rtol
        c.notes.append(
            f"miss {float(new['miss']):+.2e} vs {float(row['miss']):+.2e}: Δ {d:.1e} "
            f"(tol 2 × rtol = {2 * rtol:g}); δ_c moved by "
            f"{float(new['delta_c']) / float(row['delta_c']) - 1:+.1e} (the packing's rounding)"
        )
    return [c]


def _eff_group(work, N, dphi, packings, seed, extra=()):
    et = _script("effective_threshold")
    from click.testing import CliRunner

    runs = work / f"eff_{N}_{dphi}_{seed}_{packings}_{'_'.join(map(str, extra))}"
    r = CliRunner().invoke(
        et.main,
        [
            "run",
            "--N",
            str(N),
            "--dphi",
            str(dphi),
            "--packings",
            str(packings),
            "--seed",
            str(seed),
            *extra,
            "-o",
            str(runs),
        ],
    )
    if r.exit_code:
        raise click.ClickException(f"effective_threshold.py run: {r.output}")
    return et, runs


def check_effective_threshold(work):
    _, rows = read_table(DATA / "effective_threshold.csv")
    row = min(rows, key=lambda r: (int(r["N"]), float(r["dphi"])))
    et, runs = _eff_group(work, row["N"], row["dphi"], row["packings"], row["seed"])
    from click.testing import CliRunner

    table = work / "effective_threshold.csv"
    r = CliRunner().invoke(et.main, ["analyse", *map(str, runs.glob("*.csv")), "--csv", str(table)])
    if r.exit_code:
        raise click.ClickException(f"effective_threshold.py analyse: {r.output}")
    _, (new,) = read_table(table)
    c = Check("effective_threshold.csv", f"N={row['N']} Δφ={row['dphi']}", row[VERSION_COLUMN])
    if c.same_version:
        c.equal(new, row, [x for x in et.GROUP_COLUMNS if x not in TIMINGS | {VERSION_COLUMN}])
    else:
        n = int(row["packings"])
        for name, m, s in (
            ("ε_m/E*_p", "ratio", "se_ratio"),
            ("E*_p", "E_star_per_particle", "se_E_star_per_particle"),
        ):
            c.within(name, float(new[m]), float(new[s]), n - 1, float(row[m]), float(row[s]), n - 1)
    return [c]


def check_effective_convergence(work):
    _, rows = read_table(DATA / "effective_convergence.csv")
    if not rows:
        return []
    row = min(rows, key=lambda r: (float(r["periods"]), int(r["N"]), -int(r["per_decade"])))
    # the runs of `make effective-convergence` (examples/Makefile) for this run length
    seeds = [int(x) for x in row["seeds"].split(";")]
    extra = (
        "--periods",
        row["periods"],
        "--per-decade",
        "16",
        "--ratio-from",
        "0.1",
        "--ratio-to",
        "10",
    )
    et, d = _eff_group(work, row["N"], row["dphi"], len(seeds), seeds[0], extra)
    runs = list(d.glob("*.csv"))
    new = et.convergence_rows(et.read_runs(runs), float(row["level"]), [int(row["per_decade"])])
    c = Check(
        "effective_convergence.csv",
        f"N={row['N']} Δφ={row['dphi']} {row['periods']} periods {row['per_decade']}/decade",
        row[VERSION_COLUMN],
    )
    if c.same_version:
        c.equal(new[0], row, [x for x in et.CONVERGENCE_COLUMNS if x != VERSION_COLUMN])
    else:
        n = int(row["packings"])
        c.within(
            "log ε_m/E*_p",
            math.log(float(new[0]["ratio"])),
            float(new[0]["se_log_ratio"]),
            n - 1,
            math.log(float(row["ratio"])),
            float(row["se_log_ratio"]),
            n - 1,
        )
    return [c]


def check_smooth(work):
    _, rows = read_table(DATA / "smooth.csv")
    row = min(rows, key=lambda r: (r["potential"] != "spring", -float(r["dphi"])))
    dc = deltac_store(work, row["potential"], row["N"], row["dphi"], 0, 1)
    modes = work / dc.name.replace("deltac_", "modes_")
    out = work / f"smooth_{row['potential']}_{row['dphi']}_{row['ratio']}.zarr"
    jamcli(
        "perturb",
        modes,
        "--deltac",
        dc,
        "--set",
        "perturb.packings=[0]",
        "--set",
        f"perturb.delta={{ratio: [{row['ratio']}]}}",
        "--set",
        f"perturb.oscillations={row['n']}",
        "-o",
        out,
        "--force",
    )
    sm = _script("smooth")
    from click.testing import CliRunner

    table = work / "smooth.csv"
    r = CliRunner().invoke(sm.main, [str(out), "--csv", str(table)])
    if r.exit_code:
        raise click.ClickException(f"smooth.py: {r.output}")
    _, (new,) = read_table(table)
    c = Check(
        "smooth.csv",
        f"{row['potential']} N={row['N']} Δφ={row['dphi']} δ/δ_c={row['ratio']}",
        row[VERSION_COLUMN],
    )
    cols = ["modes", "max_dev", "median_dev", "changed", "flagged"]
    if c.same_version:
        c.equal(new, row, cols)
    else:
        # no standard error is stated for a maximum over modes: the integrator floor is
        # (max |A − 1| at δ/δ_c = 0.01 is 3.8e-4 for the spring), so agree to it
        for x in ("max_dev", "median_dev"):
            d = abs(float(new[x]) - float(row[x]))
            good = d <= 3.8e-4
            c.ok &= good
            c.notes.append(
                f"{x} {float(new[x]):.3e} vs {float(row[x]):.3e}: Δ {d:.1e} (floor 3.8e-4)"
            )
    return [c]


def check_fig2c(work):
    _, rows = read_table(DATA / "fig2c.csv")
    fin = [r for r in rows if math.isfinite(float(r["delta_star_minus_delta_c"]))]
    row = min(fin, key=lambda r: int(r["n"]))
    dc = deltac_store(work, "spring", 58, "1e-05", 1, 1, config=CONFIGS / "fig2.yaml")
    modes = work / dc.name.replace("deltac_", "modes_")
    out = work / f"fig2c_{row['n']}.zarr"
    offs = "[1e-10, 3e-10, 1e-9, 3e-9, 1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4]"
    jamcli(
        "perturb",
        modes,
        "--deltac",
        dc,
        "-c",
        CONFIGS / "fig2.yaml",
        "--set",
        "perturb.bisect=false",
        "--set",
        f"perturb.oscillations={row['n']}",
        "--set",
        "perturb.modes=all",
        "--set",
        "perturb.energy_tol=1e-2",
        "--set",
        f"perturb.delta={{offset: {offs}}}",
        "-o",
        out,
        "--force",
    )
    table = work / "fig2c.csv"
    r = subprocess.run(
        [sys.executable, str(HERE / "delta_star.py"), str(out), "--csv", str(table)],
        capture_output=True,
        text=True,
        cwd=HERE,
    )
    if r.returncode:
        raise click.ClickException(f"delta_star.py: {r.stderr}")
    _, (new,) = read_table(table)
    c = Check("fig2c.csv", f"n={row['n']}", row[VERSION_COLUMN])
    if c.same_version:
        c.equal(new, row, ["modes", "delta_star_minus_delta_c", "se"])
    else:
        m = int(row["modes"])
        c.within(
            "δ* − δ_c",
            float(new["delta_star_minus_delta_c"]),
            float(new["se"]),
            m - 1,
            float(row["delta_star_minus_delta_c"]),
            float(row["se"]),
            m - 1,
        )
    return [c]


CHECKS = {
    "potentials": (check_potentials, True),
    "onset": (check_onset, True),
    "effective_threshold": (check_effective_threshold, True),
    "fig3_groups": (check_fig3_groups, False),
    "effective_convergence": (check_effective_convergence, False),
    "smooth": (check_smooth, False),
    "fig2c": (check_fig2c, False),
}


@click.command(help=__doc__.split("\n\n")[0])
@click.option("--quick", is_flag=True, help="only the tables whose cheapest row takes seconds")
@click.option("--table", "names", multiple=True, type=click.Choice(sorted(CHECKS)))
@click.option("--workdir", type=click.Path(file_okay=False), help="keep the remade stores here")
def main(quick, names, workdir):
    names = names or [n for n, (_, q) in CHECKS.items() if q or not quick]
    with tempfile.TemporaryDirectory(prefix="check-data-") as tmp:
        work = Path(workdir or tmp)
        work.mkdir(parents=True, exist_ok=True)
        results = []
        for n in names:
            for c in CHECKS[n][0](work):
                click.echo(c.line())
                results.append(c)
    bad = [c for c in results if not c.ok]
    click.echo(f"{len(results) - len(bad)} of {len(results)} rows ok (jamcli {__version__})")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    np.seterr(all="ignore")
    main()
