"""Hostile input to the readers of stores (issue 21): `jamcli info` and `jamcli plot` on
damaged, failed and odd stores, figure paths that cannot be written, and the bisect figure's
statistics against the perturb summary.

Each refusal is exit 2 with exactly one line, ``Error: …``, on stderr and nothing on stdout
(no traceback); a figure refused is never written, and ``spectrum --png`` refuses its figure
path before it writes its store.
"""

import re
import shutil

import pytest
from click.testing import CliRunner

from jamcli.cli import main
from jamcli.physics.packing.protocol import PackingFailed
from jamcli.stages import pack as pack_stage

pytest.importorskip("matplotlib")

FAILED_SEED = 1  # packing 1 of 3 fails in `pack` (injected)


def cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def ok(r):
    assert r.exit_code == 0, (r.output, r.exception)
    return r.output


def refused(r, *words):
    """Exit 2, nothing on stdout, one ``Error:`` line on stderr naming ``words``."""
    assert r.exit_code == 2, (r.output, r.exception)
    assert r.stdout == "" and "Traceback" not in r.stderr, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error:"), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """A directory of small real stores (N = 12, 3 packings, packing 1 failed in `pack`):
    pack, modes, deltac; a recorded perturb store; a thermal perturb store whose runs all
    escape and its effective store."""
    d = tmp_path_factory.mktemp("outputs")
    s = {k: d / f"{k}.zarr" for k in ("pack", "modes", "deltac", "rec", "thermal", "effective")}
    real = pack_stage.make_packing

    def make(n, dphi, pot, seed, proto):
        if seed == FAILED_SEED:
            raise PackingFailed("injected failure (test)")
        return real(n, dphi, pot, seed, proto)

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("JAMCLI_IN_PROCESS", "1")  # the patch must reach the task
        mp.setattr(pack_stage, "make_packing", make)
        ok(
            cli(
                "pack", "--set", "pack.packings=3", "--set", "pack.workers=1", "-q", "-o", s["pack"]
            )
        )
    ok(cli("modes", s["pack"], "-q", "-o", s["modes"]))
    ok(cli("deltac", s["modes"], "-q", "-o", s["deltac"]))
    ok(
        cli(
            "perturb",
            s["modes"],
            "--set",
            "perturb.record=true",
            "--set",
            "perturb.modes=[1]",
            "--set",
            "perturb.packings=[0]",
            "--set",
            "perturb.delta=[1e-8, 1e-6]",
            "--set",
            "perturb.oscillations=10",
            "-q",
            "-o",
            s["rec"],
        )
    )
    ok(
        cli(
            "perturb",
            s["modes"],
            "--set",
            "perturb.initial=thermal",
            "--set",
            "perturb.energy=[10.0]",
            "--set",
            "perturb.packings=[0]",
            "--set",
            "perturb.oscillations=5",
            "-q",
            "-o",
            s["thermal"],
        )
    )
    ok(cli("effective", s["thermal"], "-q", "-o", s["effective"]))
    return s


# --- item 2: garbage in one array's zarr.json ------------------------------------------


@pytest.fixture
def garbage(stores, tmp_path):
    """A copy of the modes store with garbage in the `rattler` array's zarr.json."""
    m = tmp_path / "m.zarr"
    shutil.copytree(stores["modes"], m)
    (m / "rattler" / "zarr.json").write_text("garbage{")
    return m


def test_info_describes_a_store_with_garbage_metadata(garbage):
    r = cli("info", garbage)
    assert r.exit_code == 0 and "Traceback" not in r.output, (r.output, r.exception)
    assert "DAMAGED: `rattler`: its zarr.json is unreadable (JSONDecodeError)" in r.output
    assert re.search(r"^\s+positions\s+float64", r.output, re.M)  # the rest is described


def test_info_check_lists_garbage_metadata(garbage):
    r = cli("info", "--check", garbage)
    assert r.exit_code == 2 and "Traceback" not in r.output, (r.output, r.exception)
    assert f"{garbage}: `rattler`: its zarr.json is unreadable (JSONDecodeError)" in r.stdout
    assert r.stderr.strip().splitlines() == [
        f"Error: {garbage} is damaged (1 problem(s) above); rerun `jamcli modes` to remake it"
    ]


def test_plot_of_a_store_with_garbage_metadata(garbage, tmp_path):
    refused(
        cli("plot", garbage, "-o", tmp_path / "f.png"),
        "`rattler` is unreadable",
        "rerun `jamcli modes`",
    )
    assert not (tmp_path / "f.png").exists()


# --- item 5: a directory of stores ----------------------------------------------------------


def test_info_on_a_directory_of_stores_names_them(stores):
    d = stores["pack"].parent
    for args in ((), ("--check",)):
        line = refused(
            cli("info", *args, d),
            "is a directory of 6 jamcli store(s), not a store",
            "deltac.zarr, effective.zarr, modes.zarr, pack.zarr",
            "name one",
        )
        assert "damaged" not in line


# --- item 2: a failed packing, an effective store whose runs all escaped -----------------


@pytest.mark.parametrize("stage", ["pack", "modes"])
def test_plot_of_a_failed_packing_is_refused(stores, stage, tmp_path):
    refused(
        cli("plot", stores[stage], "--packing", 1, "-o", tmp_path / "f.png"),
        f"packing 1 failed in `{stage}` (ok = false",
        "ok: 0, 2",
    )
    assert not (tmp_path / "f.png").exists()
    ok(cli("plot", stores[stage], "--packing", 2, "-o", tmp_path / "f.png"))


def test_plot_of_an_effective_store_whose_runs_all_escaped(stores, tmp_path):
    refused(
        cli("plot", stores["effective"], "-o", tmp_path / "f.png"),
        "no run of this store was solved (1 of 1 flagged: 1 escaped)",
    )
    assert not (tmp_path / "f.png").exists()


# --- items 2 and 3: figure paths ------------------------------------------------------------


def test_figure_in_a_missing_directory_is_refused_first(stores, tmp_path):
    png = tmp_path / "no" / "f.png"
    refused(cli("plot", stores["modes"], "-o", png), "does not exist")
    out = tmp_path / "s.zarr"
    refused(cli("spectrum", stores["rec"], "--png", png, "-q", "-o", out), "does not exist")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no store, no .partial, no tmp


def test_figure_inside_a_store_is_refused(stores, tmp_path):
    before = sorted(p.name for p in stores["modes"].iterdir())
    refused(
        cli("plot", stores["modes"], "-o", stores["modes"] / "fig.png"), "inside the zarr store"
    )
    refused(
        cli(
            "spectrum",
            stores["rec"],
            "--png",
            stores["rec"] / "fig.png",
            "-q",
            "-o",
            tmp_path / "s.zarr",
        ),
        "inside the zarr store",
    )
    assert sorted(p.name for p in stores["modes"].iterdir()) == before
    assert not (stores["rec"] / "fig.png").exists() and not (tmp_path / "s.zarr").exists()


def test_negative_packing_is_refused_like_one_past_the_end(stores, tmp_path):
    for p in (-1, 3):
        refused(
            cli("plot", stores["modes"], "--packing", p, "-o", tmp_path / "f.png"),
            f"packing index {p} out of range",
            "indices 0 … 2",
        )
    assert not (tmp_path / "f.png").exists()


def test_figure_format_is_the_one_the_suffix_names(stores, tmp_path):
    ok(cli("plot", stores["modes"], "-o", tmp_path / "f.pdf"))
    assert (tmp_path / "f.pdf").read_bytes()[:4] == b"%PDF"
    ok(cli("plot", stores["modes"], "-o", tmp_path / "f.svg"))
    assert b"<svg" in (tmp_path / "f.svg").read_bytes()[:1000]
    ok(cli("plot", stores["modes"], "-o", tmp_path / "f.png"))
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
    for bad in ("f.xyz", "f"):
        refused(
            cli("plot", stores["modes"], "-o", tmp_path / bad), "use one of", ".pdf", ".png", ".svg"
        )
        assert not (tmp_path / bad).exists()
    out = tmp_path / "s.zarr"
    refused(
        cli("spectrum", stores["rec"], "--png", tmp_path / "s.xyz", "-q", "-o", out),
        "suffix .xyz names no figure format",
    )
    assert not out.exists()
    ok(cli("spectrum", stores["rec"], "--png", tmp_path / "s.pdf", "-q", "-o", out))
    assert (tmp_path / "s.pdf").read_bytes()[:4] == b"%PDF"


# --- item 6: the bisect figure and the perturb summary ---------------------------------------


@pytest.mark.slow
def test_bisect_figure_states_its_packings_and_the_summary_median(stores, tmp_path):
    from jamcli.figures.stores import figure

    out = tmp_path / "b.zarr"
    line = ok(
        cli(
            "perturb",
            stores["modes"],
            "--deltac",
            stores["deltac"],
            "--set",
            "perturb.bisect=true",
            "--set",
            "perturb.modes=[1,2,3]",
            "-q",
            "-o",
            out,
        )
    )
    summary = re.search(r"\|δ_c\^a/δ_c − 1\| median (\S+), max (\S+);", line)
    assert summary, line
    fig, _ = figure([out])  # the default: every packing of the store
    assert fig.get_suptitle().endswith("all 2 packing(s) × 3 mode(s)")
    note = fig.axes[1].get_title()
    assert f"median {summary[1]}, max {summary[2]}" in note and "ensemble of 2" in note
    assert fig.axes[0].get_legend().get_texts()[1].get_text() == "modes (6)"
    one, _ = figure([out], packing=1)
    assert "packing 2 of the modes store (index 1 here), 3 mode(s)" in one.get_suptitle()
    assert one.axes[1].get_title() == note  # the ensemble's numbers, not the packing's
    assert one.axes[0].get_legend().get_texts()[1].get_text() == "modes (3)"
