"""`jamcli import` / `jamcli export` (issue 24): packing files into `pack` stores that every
later stage reads, and stores back out to files, checked against the real LAMMPS (its recorded
forces, and a live run when its python module is installed), bit-exact round trips through every
format, hostile files (one line, exit 2, nothing written), and ensembles with a failed frame."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zarr
from click.testing import CliRunner

from jamcli.cli import main
from jamcli.physics.interactions.neighbors import build_pairs

HERE = Path(__file__).resolve().parents[1]  # tests/
DATA = HERE / "data"
FIX = json.loads((DATA / "lammps_fixtures.json").read_text())
L16 = FIX["box"]


@pytest.fixture(autouse=True)
def in_process(monkeypatch):
    """Small tasks run in this process: no worker start-up per command."""
    monkeypatch.setenv("JAMCLI_IN_PROCESS", "1")


def cli(*args):
    return CliRunner().invoke(main, list(map(str, args)))


def ok(r):
    assert r.exit_code == 0, r.output + repr(r.exception)
    return r.output


def arrays(path):
    g = zarr.open_group(str(path), mode="r")
    return {k: g[k][...] for k in g.array_keys()}, dict(g.attrs["jamcli"])


def max_component(pos, L, diam):
    """Largest |F_i,α| of springs V = ½(1 − r/σ_ij)² by brute force over the 3×3 images."""
    f = np.zeros_like(pos)
    n = len(diam)
    for i in range(n):
        for j in range(n):
            for sx in (-1, 0, 1):
                for sy in (-1, 0, 1):
                    if i == j and sx == sy == 0:
                        continue
                    d = pos[j] - pos[i] + np.array([sx, sy]) * L
                    r, s = math.hypot(*d), 0.5 * (diam[i] + diam[j])
                    if r < s:
                        f[i] -= (1 - r / s) / s * d / r
    return float(np.abs(f).max())


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """The LAMMPS-minimised packing of tests/data imported, and its modes store."""
    d = tmp_path_factory.mktemp("imp")
    os.environ["JAMCLI_IN_PROCESS"] = "1"
    try:
        ok(cli("import", DATA / "lammps_sphere.data", "-o", d / "p.zarr", "-q"))
        ok(cli("modes", d / "p.zarr", "-o", d / "m.zarr", "-q"))
    finally:
        del os.environ["JAMCLI_IN_PROCESS"]
    return d


def test_import_records_checks_and_provenance(imported):
    a, meta = arrays(imported / "p.zarr")
    assert meta["stage"] == "pack" and a["ok"].tolist() == [True]
    imp = meta["config"]["pack"]["imported"]
    import hashlib

    assert imp["sha256"] == hashlib.sha256((DATA / "lammps_sphere.data").read_bytes()).hexdigest()
    assert imp["sigma_in_file_units"] == 1.0 and imp["unit_chosen_as"] == "smallest diameter"
    # max|F| agrees with LAMMPS's own largest force component (min_modify norm inf), and with a
    # brute-force sum over images, to round-off
    pos, d, L = a["positions"][0], a["diameters"][0], float(a["box"][0])
    brute = max_component(pos, L, d)
    assert abs(brute - FIX["max_force_component"]) < 1e-14
    assert brute <= a["max_force"][0] <= math.sqrt(2) * brute + 1e-15
    # LAMMPS's energy per atom, and the overlaps: the deepest 1 − r/σ_ij by brute force
    assert a["energy"][0] / 16 == pytest.approx(FIX["energy_per_atom"], rel=1e-12)
    assert a["n_rattlers"][0] == 0 and a["n_backbone"][0] == 16
    # Δφ estimate α V φ / (p A) and φ_J = φ − Δφ; far from jamming (0.06): not trusted
    assert a["phi"][0] == pytest.approx(0.9, rel=1e-14)
    dphi = 2 * a["energy"][0] * a["phi"][0] / (a["pressure"][0] * L * L)
    assert a["dphi"][0] == pytest.approx(dphi, rel=1e-14)
    assert a["phi_J"][0] == pytest.approx(0.9 - dphi, rel=1e-14)
    assert not a["dphi_trusted"][0] and "Δφ > 0.01" in meta["metrics"]["dphi_notes"]["0"]


def test_dphi_estimate_against_the_packers_phi_J(tmp_path):
    """The packer measured φ_J at Δφ_ref = 1e-6 and compressed to 1e-4 (commit 11cee9f's
    store): the state's own estimate at 1e-4 must agree to first order in Δφ."""
    ref = np.load(DATA / "pack_bidisperse_11cee9f.npz")
    np.savez(
        tmp_path / "p.npz",
        positions=ref["positions"],
        diameters=ref["diameters"],
        box=np.stack([ref["box"], ref["box"]], 1),
    )
    out = ok(cli("import", tmp_path / "p.npz", "-o", tmp_path / "p.zarr", "-q"))
    assert "2/2 packings MS" in out and "(trusted)" in out
    a, _ = arrays(tmp_path / "p.zarr")
    np.testing.assert_array_equal(a["positions"], ref["positions"])
    np.testing.assert_array_equal(a["phi"], ref["phi"])
    assert a["dphi_trusted"].all()
    np.testing.assert_allclose(a["dphi"], ref["phi"] - ref["phi_J"], rtol=3e-3)


EXPORTS = {
    "lammps-data": ".data",
    "lammps-dump": ".dump",
    "gsd": ".gsd",
    "extxyz": ".xyz",
    "csv": ".csv",
    "npz": ".npz",
}


@pytest.mark.parametrize("fmt", list(EXPORTS))
def test_export_import_round_trip_bit_for_bit(imported, tmp_path, fmt):
    f = tmp_path / f"x{EXPORTS[fmt]}"
    src = imported / ("p.zarr" if fmt == "lammps-data" else "m.zarr")
    modes = () if fmt == "lammps-data" else ("--modes", "1,6")
    out = ok(cli("export", src, "--format", fmt, "-o", f, *modes))
    assert "1 packing(s)" in out and (fmt == "lammps-data" or "mode_1, mode_6" in out)
    box = ("--box", repr(L16)) if fmt == "csv" else ()
    ok(cli("import", f, "-o", tmp_path / "back.zarr", "-q", *box))
    a, _ = arrays(src)
    b, _ = arrays(tmp_path / "back.zarr")
    for k in ("positions", "diameters", "box"):
        np.testing.assert_array_equal(b[k], a[k], err_msg=k)
    if modes:  # the vectors are the modes store's ê_k
        from jamcli import formats

        fr = formats.read(f, format=fmt, **({"box": L16} if fmt == "csv" else {})).frames[0]
        m = a["mode"].tolist()
        for k in (1, 6):
            np.testing.assert_array_equal(fr.vectors[f"mode_{k}"], a["vectors"][0, m.index(k)])


def test_export_refusals(imported, tmp_path):
    for args, what in (
        (("--modes", "1"), "needs a modes store"),
        (("--modes", "999"), "holds no mode 999"),
        (("--packings", "3"), "no packing 3"),
        (("--run", "p0_k1_d0"), "--run needs a perturb store"),
    ):
        src = imported / ("p.zarr" if what == "needs a modes store" else "m.zarr")
        r = cli("export", src, "-o", tmp_path / "x.xyz", *args)
        assert r.exit_code == 2 and what in r.output, r.output
        assert len(r.output.strip().splitlines()) == 1 and not (tmp_path / "x.xyz").exists()
    (tmp_path / "x.xyz").write_text("keep")
    r = cli("export", imported / "p.zarr", "-o", tmp_path / "x.xyz")
    assert r.exit_code == 2 and "--force" in r.output and (tmp_path / "x.xyz").read_text() == "keep"


def test_atomic_style_needs_and_takes_type_diameters(tmp_path):
    r = cli("import", DATA / "lammps_atomic.data", "-o", tmp_path / "a.zarr", "-q")
    assert r.exit_code == 2 and "diameter" in r.output and not (tmp_path / "a.zarr").exists()
    ok(
        cli(
            "import",
            DATA / "lammps_atomic.data",
            "--diameter",
            "1=1.0",
            "--diameter",
            "2=1.4",
            "-o",
            tmp_path / "a.zarr",
            "-q",
        )
    )
    ok(cli("import", DATA / "lammps_sphere.data", "-o", tmp_path / "s.zarr", "-q"))
    a, _ = arrays(tmp_path / "a.zarr")
    s, _ = arrays(tmp_path / "s.zarr")
    for k in ("positions", "diameters", "max_force"):
        np.testing.assert_array_equal(a[k], s[k])


def test_length_unit_given_and_default(tmp_path):
    """A file in other units (every length × 2.5): σ = the smallest diameter maps it back; a
    given unit divides every length by it."""
    from jamcli import formats

    rec = formats.read(DATA / "lammps_sphere.data")
    fr = rec.frames[0]
    big = formats.Packings(
        [formats.Frame(fr.positions * 2.5, fr.diameters * 2.5, (L16 * 2.5, L16 * 2.5))]
    )
    formats.write(tmp_path / "big.xyz", big)
    ok(cli("import", tmp_path / "big.xyz", "-o", tmp_path / "a.zarr", "-q"))
    ok(cli("import", tmp_path / "big.xyz", "--unit", "1.25", "-o", tmp_path / "b.zarr", "-q"))
    a, ma = arrays(tmp_path / "a.zarr")
    b, _ = arrays(tmp_path / "b.zarr")
    assert ma["config"]["pack"]["imported"]["sigma_in_file_units"] == 2.5
    np.testing.assert_allclose(a["positions"][0], fr.positions, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b["diameters"][0], 2 * fr.diameters, rtol=1e-15)
    assert a["ok"][0] and b["ok"][0]  # forces scale with 1/σ: both balanced


def test_multi_frame_ensemble_with_failed_frames_through_modes_and_deltac(tmp_path):
    """Frames 9, 6, 10 of LAMMPS's FIRE run: frame 6 is not force-balanced yet (max|F| 3e-5,
    ok = false with the reason) between two that are; modes and deltac skip it."""
    ok(cli("import", DATA / "lammps_min.dump", "--frames", "9,6,10", "-o", tmp_path / "p.zarr"))
    a, meta = arrays(tmp_path / "p.zarr")
    assert a["seed"].tolist() == [9, 6, 10] and a["ok"].tolist() == [True, False, True]
    assert "not force-balanced" in meta["metrics"]["failures"]["1"]
    ok(cli("modes", tmp_path / "p.zarr", "-o", tmp_path / "m.zarr", "-q"))
    ok(cli("deltac", tmp_path / "m.zarr", "-o", tmp_path / "d.zarr", "-q"))
    d, _ = arrays(tmp_path / "d.zarr")
    assert np.isnan(d["delta_c"][1]).all() and np.isfinite(d["delta_c"][[0, 2]]).all()
    # the minimum alone gives the same δ_c bit for bit
    ok(cli("import", DATA / "lammps_min.dump", "--frames", "last", "-o", tmp_path / "q.zarr"))
    ok(cli("modes", tmp_path / "q.zarr", "-o", tmp_path / "qm.zarr", "-q"))
    ok(cli("deltac", tmp_path / "qm.zarr", "-o", tmp_path / "qd.zarr", "-q"))
    q, _ = arrays(tmp_path / "qd.zarr")
    np.testing.assert_array_equal(q["delta_c"][0], d["delta_c"][2])


def test_polish_balances_a_frame_and_says_how_far_it_moved(tmp_path):
    ok(
        cli(
            "import",
            DATA / "lammps_min.dump",
            "--frames",
            "6",
            "--polish",
            "-o",
            tmp_path / "p.zarr",
        )
    )
    ok(cli("import", DATA / "lammps_min.dump", "--frames", "6", "-o", tmp_path / "r.zarr"))
    a, meta = arrays(tmp_path / "p.zarr")
    raw, _ = arrays(tmp_path / "r.zarr")
    assert a["ok"][0] and a["max_force"][0] <= 1e-11 and not raw["ok"][0]
    d = a["positions"][0] - raw["positions"][0]
    L = float(a["box"][0])
    d -= np.round(d / L) * L
    assert a["moved"][0] == pytest.approx(np.sqrt((d**2).sum(1)).max(), rel=1e-9)
    assert 0 < a["moved"][0] < 1e-3 and meta["metrics"]["polish_moved_max"] == a["moved"][0]


def _edit(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


SPHERE = (DATA / "lammps_sphere.data").read_text()
XYZ = (HERE.parent / "examples/packings/bidisperse16.xyz").read_text()
CSV = (HERE.parent / "examples/packings/bidisperse16.csv").read_text()


def _hostile():
    lines = SPHERE.splitlines()
    atoms = next(i for i, t in enumerate(lines) if t.startswith("Atoms")) + 2
    first = lines[atoms].split()
    dup = list(lines)
    x, y = float(first[4]), float(first[5])
    dup[atoms + 1] = " ".join(lines[atoms + 1].split()[:4] + [repr(x + 1e-3), repr(y), "0"])
    nan = list(lines)
    nan[atoms] = " ".join(first[:4] + ["nan"] + first[5:])
    z3 = list(lines)
    z3[atoms] = " ".join(first[:6] + ["0.3"] + first[7:])
    ylo = next(t for t in lines if t.endswith("ylo yhi"))
    return {
        "truncated.data": ("\n".join(lines[: atoms + 5]), "truncated"),
        "wrong-columns.data": (
            "\n".join(lines[:atoms] + [" ".join(first[:3])] + lines[atoms + 1 :]),
            "columns",
        ),
        "nan.data": ("\n".join(nan), "NaN"),
        "near-duplicate.data": ("\n".join(dup), "overlap by"),
        "zero-box.data": (_edit(SPHERE, ylo, "0.0 0.0 ylo yhi"), "box"),
        "3d.data": ("\n".join(z3), "3D"),
        "huge-header.data": (_edit(SPHERE, "16 atoms", "1000000000000 atoms"), "declares"),
        "rectangular.data": (
            _edit(SPHERE, ylo, f"0.0 {L16 * 1.5!r} ylo yhi"),
            "square periodic boxes only for now (rectangular boxes are a later step)",
        ),
        "tilted.data": (_edit(SPHERE, ylo, ylo + "\n0.1 0.0 0.0 xy xz yz"), "tilted"),
        "open.xyz": (_edit(XYZ, 'pbc="T T F"', 'pbc="T F F"'), "open boundaries"),
        "binary.data": (b"\x00\xff" * 40, "not a text file"),
        "ragged-frames.xyz": (XYZ + "15\n" + "\n".join(XYZ.splitlines()[1:-1]) + "\n", "same N"),
        "no-box.csv": (CSV, "box"),
    }


HOSTILE = _hostile()


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_file_one_line_exit_2_nothing_written(tmp_path, name):
    body, what = HOSTILE[name]
    f = tmp_path / name
    f.write_bytes(body if isinstance(body, bytes) else body.encode())
    r = cli("import", f, "-o", tmp_path / "out.zarr", "-q")
    assert r.exit_code == 2, (r.output, r.exception)
    assert r.output.startswith("Error: ") and len(r.output.strip().splitlines()) == 1
    assert "Traceback" not in r.output and what in r.output, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # no store, no temporary


def test_bad_options_refused(tmp_path):
    f = DATA / "lammps_sphere.data"
    for args, what in (
        (("--frames", "3"), "no frame 3"),
        (("--frames", "x"), "--frames"),
        (("--unit", "0"), "length unit"),
        (("--diameter", "1=0"), "finite and > 0"),
        (("--format", "pdb"), "unknown"),
        (("--box", "3"), "takes no box"),
    ):
        r = cli("import", f, "-o", tmp_path / "o.zarr", "-q", *args)
        assert r.exit_code == 2 and what in r.output, (args, r.output)
        assert not (tmp_path / "o.zarr").exists()


LAMMPS_RUN = r"""
import json, math, sys
import numpy as np
from lammps import lammps
out, n, phi, seed = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
d = np.where(np.arange(n) < n - round(n / 3), 1.0, 1.4)
L = math.sqrt(math.pi / 4 * float((d ** 2).sum()) / phi)
x = np.random.default_rng(seed).random((n, 2)) * L
lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
lmp.commands_string(f'''
units lj
dimension 2
atom_style sphere
boundary p p p
region box block 0 {L!r} 0 {L!r} -0.5 0.5
create_box 2 box
''')
for i in range(n):
    t = 1 if d[i] == 1.0 else 2
    lmp.command(f"create_atoms {t} single {float(x[i, 0])!r} {float(x[i, 1])!r} 0.0 units box")
lmp.commands_string('''
set type 1 diameter 1.0
set type 2 diameter 1.4
set group all density 1.0
pair_style harmonic/cut
pair_coeff 1 1 0.5 1.0
pair_coeff 1 2 0.3472222222222222 1.2
pair_coeff 2 2 0.25510204081632654 1.4
neighbor 0.3 bin
fix 2d all enforce2d
min_style fire
min_modify norm inf
minimize 0.0 1e-12 1000000 10000000
''')
lmp.command(f"write_data {out}")
json.dump({"fmax": lmp.get_thermo("fmax"), "pe": lmp.get_thermo("pe")}, sys.stdout)
"""


@pytest.mark.slow
def test_live_lammps_packing_imported_then_modes_and_deltac(tmp_path):
    """A random bidisperse spring system minimised by the real LAMMPS (FIRE, max component of
    F ≤ 1e-12): imported, its max|F| agrees with LAMMPS's own; modes → deltac run on it."""
    pytest.importorskip("lammps", reason="the real LAMMPS needs the bench extra")
    env = dict(os.environ, LD_LIBRARY_PATH=str(Path(sys.prefix) / "lib"))
    probe = "from lammps import lammps; lammps(cmdargs=['-log', 'none', '-screen', 'none'])"
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env)
    if p.returncode:
        pytest.skip(f"the lammps module does not run here: {p.stderr.strip().splitlines()[-1]}")
    data = tmp_path / "lmp.data"
    p = subprocess.run(
        [sys.executable, "-c", LAMMPS_RUN, str(data), "24", "0.88", "3"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    lmp = json.loads(p.stdout.strip().splitlines()[-1])
    assert lmp["fmax"] <= 1e-12
    ok(cli("import", data, "-o", tmp_path / "p.zarr", "-q"))
    a, _ = arrays(tmp_path / "p.zarr")
    pos, d, L = a["positions"][0], a["diameters"][0], float(a["box"][0])
    assert abs(max_component(pos, L, d) - lmp["fmax"]) < 1e-14
    assert a["energy"][0] == pytest.approx(lmp["pe"] * 24, rel=1e-10)
    ok(cli("modes", tmp_path / "p.zarr", "-o", tmp_path / "m.zarr", "-q"))
    ok(cli("deltac", tmp_path / "m.zarr", "-o", tmp_path / "d.zarr", "-q"))
    dc, _ = arrays(tmp_path / "d.zarr")
    assert a["ok"][0] == dc["ok"][0]
    if a["ok"][0]:
        assert np.isfinite(dc["delta_c"][0][dc["present"][0]]).all()


def test_deepest_overlap_and_its_pair():
    """1 − r/σ_ij of the deepest pair (here 0.51, disks 1 and 2 at 0.49 σ apart), its pair."""
    from jamcli.stages.importer import max_overlap

    pos = np.array([[1.0, 1.0], [1.49, 1.0], [3.0, 3.0]])
    diam = np.ones(3)
    u, ij = max_overlap(pos, 5.0, diam, build_pairs(pos, 5.0, diam, 0.0))
    assert u == pytest.approx(0.51, rel=1e-12) and sorted(ij) == [0, 1]


def test_square_crystal_is_force_balanced_but_not_ms(tmp_path):
    """A square lattice of equal disks, compressed by 1 %: every force cancels by symmetry and
    no disk is a rattler, but a compressed contact's transverse stiffness is −f/r < 0 and
    nothing else holds the rows, so sliding a row lowers the energy: a saddle, not MS
    (negative eigenvalues), ok = false with the reason."""
    a = 0.99
    g = (np.arange(4) + 0.5) * a
    pos = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    np.savez(tmp_path / "sq.npz", positions=pos, diameters=np.ones(16), box=[4 * a, 4 * a])
    out = cli("import", tmp_path / "sq.npz", "-o", tmp_path / "sq.zarr", "-q")
    assert out.exit_code == 0 and "0/1 packings MS" in out.output, out.output
    s, meta = arrays(tmp_path / "sq.zarr")
    assert s["max_force"][0] < 1e-15 and s["n_rattlers"][0] == 0 and not s["ok"][0]
    assert "not MS" in meta["metrics"]["failures"]["0"]
    assert "negative eigenvalue" in meta["metrics"]["failures"]["0"]
