"""docs/data/ provenance (issue 25): every table carries a jamcli_version on every row, and the
quick form of `make -C examples check-data` remakes the cheapest rows and finds them as written
(equal for rows of this version, within the stated error for older ones)."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data"


def test_every_table_row_names_its_version():
    tables = sorted(DATA.glob("*.csv"))
    assert len(tables) >= 6
    for t in tables:
        with open(t, newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert rows, t.name
        versions = {r.get("jamcli_version") for r in rows}
        assert None not in versions and "" not in versions, t.name
        assert all(v.count(".") == 2 for v in versions), (t.name, versions)


def test_every_table_has_one_make_target():
    make = (ROOT / "examples" / "Makefile").read_text()
    for t in sorted(DATA.glob("*.csv")):
        writers = [ln for ln in make.splitlines() if f"-csv $(DOCDATA)/{t.name}" in ln]
        assert len(writers) == 1, f"{len(writers)} make recipes write {t.name}"


@pytest.mark.slow
def test_check_data_quick_rows_reproduce(tmp_path):
    r = subprocess.run(
        [sys.executable, "check_data.py", "--quick", "--workdir", str(tmp_path)],
        cwd=ROOT / "examples",
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ": row " in ln]
    assert len(lines) >= 4, r.stdout
    assert all(ln.split(": ok;")[0] and ": ok;" in ln for ln in lines), r.stdout
    assert any("equal (same version)" in ln for ln in lines), r.stdout


def _examples(name):
    import importlib.util

    sys.path.insert(0, str(ROOT / "examples"))
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_write_table_keeps_older_rows_and_needs_a_version(tmp_path):
    t = _examples("tables")
    path = tmp_path / "x.csv"
    cols = ("N", "dphi", "value", "jamcli_version")
    t.write_table(
        path,
        cols,
        [
            dict(N=60, dphi="1e-02", value=1, jamcli_version="0.1.0"),
            dict(N=240, dphi="1e-02", value=2, jamcli_version="0.1.0"),
        ],
    )
    t.write_table(
        path, cols, [dict(N=60, dphi="0.01", value=3, jamcli_version="0.3.0")], key=("N", "dphi")
    )  # '0.01' is the key '1e-02'
    _, rows = t.read_table(path)
    assert [(r["N"], r["value"], r["jamcli_version"]) for r in rows] == [
        ("60", "3", "0.3.0"),
        ("240", "2", "0.1.0"),
    ]
    with pytest.raises(ValueError):
        t.write_table(path, ("N", "value"), [])
    import click

    with pytest.raises(click.ClickException):  # other columns: the whole table is remade
        t.write_table(path, ("N", "dphi", "jamcli_version"), [], key=("N", "dphi"))


def test_potential_fits_recover_a_power_law_and_compare_with_the_spring():
    pot = _examples("potentials")
    from jamcli import __version__

    rows = []
    for name, lam in (("spring", 0.46), ("hertz", 0.20)):
        for N, wiggle in ((60, 1.0), (240, 1.1), (960, 0.9), (1920, 1.05)):
            m = 1e-3 * (N / 60.0) ** -lam * wiggle
            rows.append(
                dict(
                    potential=name,
                    N=str(N),
                    dphi="0.01",
                    packings="10",
                    mean_delta_c=f"{m:.6e}",
                    se_delta_c=f"{0.05 * m:.3e}",
                    jamcli_version=__version__,
                )
            )
    rows.append(dict(rows[0], jamcli_version="0.1.0", N="480"))  # another version: left out
    fits = {(f["potential"], f["Ns"]): f for f in pot.fit_rows(rows)}
    s, h = fits[("spring", "60-240-960-1920")], fits[("hertz", "60-240-960-1920")]
    assert abs(float(s["lambda_T"]) - 0.46) < 0.06 and abs(float(h["lambda_T"]) - 0.20) < 0.06
    assert s["scaled"] == 1 and float(s["chi2_red"]) > 1  # the wiggle is ≫ the 5 % errors
    assert float(h["diff_vs_spring"]) == pytest.approx(
        float(h["lambda_T"]) - float(s["lambda_T"]), abs=2e-4
    )
    assert 0 < float(h["p"]) < 0.05 and s["p"] == ""
    assert ("spring", "60-240-960") in fits
    assert pot.seed_ranges([0, 1, 2, 5, 7, 8]) == "0-2,5,7-8"
