"""docs/data/ provenance (issue 25): every table carries a jamcli_version on every row, and the
quick form of `make -C examples check-data` remakes the cheapest rows and finds them as written
(equal for rows of this version, within the stated error for older ones)."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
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
