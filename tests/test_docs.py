"""The docs site: the generated reference covers the code, and the site builds strictly.

The reference pages come from ``jamcli.docgen`` (the MkDocs hook of ``mkdocs.yml``); the
strict build also executes every tutorial notebook, so a tutorial that stops working fails.
"""

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from jamcli import docgen
from jamcli.cli import main
from jamcli.config import SCHEMA
from jamcli.store import variables

ROOT = Path(__file__).resolve().parent.parent


def test_config_reference_lists_every_key_with_default_and_range():
    page = docgen.config_reference()
    for sec, keys in SCHEMA.items():
        table = page.split(f"## `{sec}`\n", 1)[1].split("\n## ", 1)[0].splitlines()
        for name, key in keys.items():
            row = next(
                (r for r in table if r.startswith(f'| <span id="{sec}.{name}"></span>`{name}` |')),
                None,
            )
            assert row is not None, f"{sec}.{name} missing from the key reference"
            assert docgen._cell(key.doc) in row and docgen._cell(key.range_text()) in row
            assert f"`{docgen._cell(docgen._yaml(key.default))}`" in row


def test_stores_reference_lists_every_array_of_variables():
    rows = [r for r in docgen.stores_reference().splitlines() if r.startswith("| `")]
    for name, (long_name, units) in variables.VARIABLES.items():
        stage, _, array = name.rpartition(".")
        hits = [
            r
            for r in rows
            if r.startswith(f"| `{array}`") and (not stage or f"(`{stage}` store)" in r)
        ]
        assert hits, f"array {name} missing from the store reference"
        assert any(docgen._cell(long_name) in r and f"`{units}`" in r for r in hits), name
    assert len(rows) >= len(variables.VARIABLES)


def test_cli_reference_lists_every_command_and_option():
    page = docgen.cli_reference()
    for name, cmd in main.commands.items():
        assert f"## `jamcli {name}`" in page, name
        section = page.split(f"## `jamcli {name}`", 1)[1].split("\n## ", 1)[0]
        for p in cmd.params:
            for opt in getattr(p, "opts", []):
                if opt.startswith("-"):
                    assert opt in section, f"jamcli {name} {opt} missing"


@pytest.mark.slow
def test_site_builds_strictly_and_runs_the_tutorials(tmp_path):
    missing = [
        m
        for m in ("mkdocs", "material", "mkdocstrings", "mkdocs_jupyter")
        if importlib.util.find_spec(m) is None
    ]
    if missing:
        pytest.skip(
            f"the docs extra is not installed ({', '.join(missing)} missing): "
            "`make docs-test` installs it"
        )
    site = tmp_path / "site"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mkdocs",
            "build",
            "--strict",
            "-q",
            "-f",
            str(ROOT / "mkdocs.yml"),
            "-d",
            str(site),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for page in (
        "getting-started",
        "tutorials/first-ensemble",
        "reference/cli",
        "reference/config",
        "reference/stores",
        "reference/api",
    ):
        assert (site / page / "index.html").is_file(), page
    tutorial = (site / "tutorials/first-ensemble/index.html").read_text()
    assert "spectrum.zarr" in tutorial and "data:image/png" in tutorial  # executed, with a plot
    shutil.rmtree(site)
