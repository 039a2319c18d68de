"""File formats (``jamcli.formats``): exact round trips, real tools' files, hostile files.

Round trips are bit for bit (hypothesis: random N, rectangular boxes, origins, diameters,
types, vectors, frames). GSD and extended XYZ are checked against the real ``gsd`` and ASE
libraries both ways; LAMMPS against files the real LAMMPS wrote (``tests/data``, made by
``tests/data/make_lammps_fixtures.py``), and, where LAMMPS is installed, LAMMPS reading ours.
Every hostile file is refused with one line naming the file.
"""

import json
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jamcli import formats as F
from jamcli.errors import UsageError
from jamcli.formats.common import Frame, Packings, ensemble, in_sigma

DATA = Path(__file__).resolve().parents[1] / "data"
EXT = {
    "lammps-data": ".data",
    "lammps-dump": ".dump",
    "gsd": ".gsd",
    "extxyz": ".xyz",
    "csv": ".csv",
    "npz": ".npz",
}


def same(a, b):
    """Bit-for-bit equality of float arrays (−0.0 ≠ 0.0, NaN = NaN)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


@st.composite
def records(draw, fmt):
    n = draw(st.integers(1, 10))
    box = (draw(st.floats(0.5, 60.0)), draw(st.floats(0.5, 60.0)))
    if fmt in ("lammps-data", "lammps-dump"):  # lo/hi in the file: exact for 0 and −L/2
        origin = draw(st.sampled_from([(0.0, 0.0), (-box[0] / 2, -box[1] / 2)]))
    elif fmt == "csv":
        origin = (0.0, 0.0)
    else:
        origin = (draw(st.floats(-1e3, 1e3)), draw(st.floats(-1e3, 1e3)))
    m = 1 if fmt == "lammps-data" else draw(st.integers(1, 3))
    vec = draw(st.booleans()) and fmt != "lammps-data"
    frames = []
    for _ in range(m):
        xy = draw(
            st.lists(
                st.tuples(
                    st.floats(0.0, 1.0, exclude_max=True), st.floats(0.0, 1.0, exclude_max=True)
                ),
                min_size=n,
                max_size=n,
                unique=True,
            )
        )
        x = origin + np.array(xy) * box  # may round up to the far side: fine, it is data
        if len({tuple(r) for r in np.mod(x - origin, box).tolist()}) < n:
            x = origin + np.array(xy)  # (rare) rounding made two coincide: take the unit cell
        d = np.array(draw(st.lists(st.floats(0.05, 5.0), min_size=n, max_size=n)))
        t = np.array(draw(st.lists(st.integers(1, 3), min_size=n, max_size=n)))
        v = (
            {
                "mode": np.array(
                    draw(
                        st.lists(
                            st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=n, max_size=n
                        )
                    )
                )
            }
            if vec
            else {}
        )
        frames.append(Frame(x, d, box, origin, v, t))
    return Packings(frames)


def roundtrip(fmt, rec):
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "f" + EXT[fmt])
        F.write(p, rec, format=fmt)
        opts = {"box": rec.frames[0].box} if fmt == "csv" else {}
        return F.read(p, **opts)


@pytest.mark.parametrize("fmt", list(EXT))
def test_round_trip_bit_for_bit(fmt):
    @settings(max_examples=25)
    @given(records(fmt))
    def check(rec):
        back = roundtrip(fmt, rec)
        assert back.format == fmt and len(back.sha256) == 64
        assert len(back.frames) == len(rec.frames)
        for a, b in zip(rec.frames, back.frames):
            assert same(a.positions, b.positions) and same(a.diameters, b.diameters)
            assert same(a.box, b.box) and same(a.origin, b.origin)
            assert np.array_equal(a.types, b.types)
            assert a.vectors.keys() == b.vectors.keys()
            assert all(same(a.vectors[k], b.vectors[k]) for k in a.vectors)

    check()


def test_scaled_dump_is_exact_to_rounding(tmp_path):
    rng = np.random.default_rng(1)
    fr = Frame(rng.random((9, 2)) * [3.0, 7.0], rng.random(9) + 0.5, (3.0, 7.0))
    F.write(tmp_path / "s.dump", Packings([fr]), scaled=True)
    back = F.read(tmp_path / "s.dump").frames[0]
    assert np.allclose(back.positions, fr.positions, rtol=0, atol=4e-16 * 7)
    assert same(back.diameters, fr.diameters)


def test_in_sigma_and_ensemble():
    fr = Frame(
        np.array([[-1.0, 0.5], [0.5, -0.25]]), np.array([2.0, 2.8]), (4.0, 3.0), (-1.0, -1.0)
    )
    rec = in_sigma(Packings([fr, fr], source="f"))
    assert (rec.scale, rec.unit) == (2.0, "smallest diameter")
    g = rec.frames[0]
    assert same(g.positions, [[0.0, 0.75], [0.75, 0.375]]) and same(g.diameters, [1.0, 1.4])
    assert g.box == (2.0, 1.5) and g.origin == (0.0, 0.0)
    x, d, box = ensemble(rec)
    assert x.shape == (2, 2, 2) and d.shape == (2, 2) and same(box, [[2.0, 1.5]] * 2)
    assert in_sigma(rec, scale=0.5).unit == "given"
    assert rec.mapping()["length_unit"] == {
        "sigma_in_file_units": 2.0,
        "chosen_as": "smallest diameter",
    }
    with pytest.raises(UsageError, match="same N"):
        ensemble(Packings([fr, Frame(fr.positions[:1], fr.diameters[:1], fr.box)], source="f"))


# ----------------------------------------------------------------------- the real gsd library


def test_frames_from_store_arrays_and_unwrapped_dump(tmp_path):
    rng = np.random.default_rng(6)
    x, d = rng.random((2, 5, 2)) * 3.0, rng.random((2, 5)) + 1
    mode = rng.standard_normal((2, 5, 2))
    for box in (np.array([3.0, 3.0]), np.array([[3.0, 2.0], [3.0, 2.5]])):
        frames = F.frames_from_arrays(x, d, box, vectors={"mode_1": mode}, types=np.ones(5, int))
        F.write(tmp_path / "s.gsd", Packings(frames))
        back = F.read(tmp_path / "s.gsd")
        for m, fr in enumerate(back.frames):
            assert same(fr.positions, x[m]) and same(fr.diameters, d[m])
            assert same(fr.box, box[m] if box.ndim == 2 else [box[m]] * 2)
            assert same(fr.vectors["mode_1"], mode[m])
    # unwrapped coordinates (xu yu) are read as written; in_sigma wraps them into the box
    (tmp_path / "u.dump").write_text(
        "ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n"
        "0 2\n0 4\n-0.5 0.5\nITEM: ATOMS id xu yu radius\n2 -1.5 9.0 0.5\n1 0.25 0.5 0.7\n"
    )
    rec = F.read(tmp_path / "u.dump")
    assert same(rec.frames[0].positions, [[0.25, 0.5], [-1.5, 9.0]]) and rec.frames[0].step == 5
    s = in_sigma(rec).frames[0]
    assert same(s.positions, [[0.25, 0.5], [0.5, 1.0]]) and same(s.diameters, [1.4, 1.0])


def test_gsd_written_by_gsd_reads_back(tmp_path):
    import gsd.hoomd

    rng = np.random.default_rng(2)
    p = tmp_path / "h.gsd"
    want = []
    with gsd.hoomd.open(p, "w") as t:
        for step in (0, 10):
            f = gsd.hoomd.Frame()
            f.configuration.box = [6.0, 4.0, 0.0, 0, 0, 0]
            f.configuration.dimensions = 2
            f.configuration.step = step
            f.particles.N = 12
            f.particles.types = ["A", "B"]
            f.particles.typeid = np.arange(12) % 2
            pos = np.zeros((12, 3), np.float32)
            pos[:, :2] = (rng.random((12, 2)) - 0.5) * [6.0, 4.0]
            f.particles.position = pos
            f.particles.diameter = np.where(np.arange(12) % 2, 1.4, 1.0).astype(np.float32)
            f.log = {
                "particles/mode": rng.standard_normal((12, 3)) * [1, 1, 0],
                "particles/torque": np.ones((12, 3)),  # along z in 2D: left out
                "particles/virial": np.ones((12, 6)),
            }
            t.append(f)
            want.append(f)
    rec = F.read(p)
    assert len(rec.frames) == 2
    for f, fr in zip(want, rec.frames):
        assert same(fr.positions, f.particles.position[:, :2].astype(np.float64))
        assert same(fr.diameters, f.particles.diameter.astype(np.float64))
        assert fr.box == (6.0, 4.0) and fr.origin == (-3.0, -2.0)
        assert fr.step == f.configuration.step
        assert np.array_equal(fr.types, [0, 1] * 6)
        assert same(fr.vectors["mode"], f.log["particles/mode"][:, :2])
        assert list(fr.vectors) == ["mode"]
    assert same(F.read(p, frame=-1).frames[0].positions, rec.frames[1].positions)


def test_gsd_we_write_read_by_gsd(tmp_path):
    import gsd.hoomd

    rng = np.random.default_rng(3)
    fr = Frame(
        rng.random((10, 2)) * [5.0, 3.0],
        rng.random(10) + 1,
        (5.0, 3.0),
        vectors={"mode": rng.standard_normal((10, 2))},
        types=np.arange(10) % 2 + 1,
    )
    F.write(tmp_path / "j.gsd", Packings([fr, fr]))
    with gsd.hoomd.open(tmp_path / "j.gsd", "r") as t:
        assert len(t) == 2
        f = t[1]
        assert f.particles.N == 10 and f.configuration.dimensions == 2
        assert np.allclose(f.configuration.box, [5, 3, 0, 0, 0, 0])
        x = f.particles.position
        assert (np.abs(x[:, :2]) <= [2.5, 1.5]).all() and (x[:, :2] < [2.5, 1.5]).all()
        assert not x[:, 2].any()
        hoomd = np.mod(fr.positions + [2.5, 1.5], [5.0, 3.0]) - [2.5, 1.5]  # same points
        assert np.allclose(x[:, :2], hoomd, rtol=0, atol=1e-6)
        assert np.allclose(f.particles.diameter, fr.diameters, rtol=1e-7)
        assert list(f.particles.types) == ["1", "2"]
        assert same(f.log["particles/mode"][:, :2], fr.vectors["mode"])


# ---------------------------------------------------------------------------------- ASE


def test_extxyz_written_by_ase_reads_back(tmp_path):
    pytest.importorskip("ase")
    import ase
    import ase.io

    rng = np.random.default_rng(4)
    frames = []
    for n in (7, 7):
        a = ase.Atoms(
            numbers=np.zeros(n, int),
            positions=np.column_stack([rng.random((n, 2)) * [4.0, 5.0], np.zeros(n)]),
            cell=[4.0, 5.0, 1.0],
            pbc=[True, True, False],
        )
        a.arrays["radius"] = rng.random(n) + 0.5
        a.arrays["mode"] = np.column_stack([rng.standard_normal((n, 2)), np.zeros(n)])
        frames.append(a)
    ase.io.write(tmp_path / "a.xyz", frames, format="extxyz")
    rec = F.read(tmp_path / "a.xyz")
    assert len(rec.frames) == 2
    for a, fr in zip(frames, rec.frames):
        eight = np.vectorize(lambda v: float(f"{v:.8f}"))  # ASE writes %16.8f
        assert same(fr.positions, eight(a.positions[:, :2]))
        assert same(fr.diameters, 2 * eight(a.arrays["radius"]))
        assert fr.box == (4.0, 5.0)
        assert same(fr.vectors["mode"], eight(a.arrays["mode"][:, :2]))


def test_extxyz_we_write_read_by_ase(tmp_path):
    pytest.importorskip("ase")
    import ase.io

    rng = np.random.default_rng(5)
    fr = Frame(
        rng.random((8, 2)) * [3.0, 4.0],
        rng.random(8) + 1,
        (3.0, 4.0),
        (0.5, -1.0),
        vectors={"mode": rng.standard_normal((8, 2))},
        types=np.arange(8) % 2 + 1,
    )
    F.write(tmp_path / "j.xyz", Packings([fr, fr]))
    atoms = ase.io.read(tmp_path / "j.xyz", index=":")
    assert len(atoms) == 2
    a = atoms[0]
    assert same(a.positions[:, :2], fr.positions) and not a.positions[:, 2].any()
    assert same(2 * a.arrays["radius"], fr.diameters)
    assert np.allclose(a.cell[:2, :2], np.diag([3.0, 4.0]), rtol=0, atol=0)
    assert list(a.pbc) == [True, True, False]
    assert same(a.arrays["mode"][:, :2], fr.vectors["mode"])
    assert np.array_equal(a.arrays["type_id"], fr.types)


# -------------------------------------------------------------- files the real LAMMPS wrote


def lammps_info():
    return json.loads((DATA / "lammps_fixtures.json").read_text())


def spring_forces(x, d, L):
    """Forces of V = ½ (1 − r/σ_ij)² in a square periodic box (O(N²), for checks)."""
    dx = x[:, None, :] - x[None, :, :]
    dx -= L * np.round(dx / L)
    r = np.sqrt((dx**2).sum(-1))
    np.fill_diagonal(r, np.inf)
    s = (d[:, None] + d[None, :]) / 2
    f = np.where(r < s, (1 - r / s) / s, 0.0)  # −dV/dr
    return (f[:, :, None] * dx / r[:, :, None]).sum(1)


def test_lammps_files_agree():
    info = lammps_info()
    table = {int(k): v for k, v in info["type_diameters"].items()}
    sphere = F.read(DATA / "lammps_sphere.data").frames[0]
    atomic = F.read(DATA / "lammps_atomic.data", type_diameters=table).frames[0]
    dump = F.read(DATA / "lammps_min.dump")
    last = dump.frames[-1]
    assert len(dump.frames) == 11 and last.step == info["fire_steps"]
    for fr in (atomic, last):
        assert same(fr.positions, sphere.positions) and same(fr.diameters, sphere.diameters)
        assert fr.box == sphere.box == (info["box"], info["box"])
    assert np.array_equal(atomic.types, sphere.types)
    scaled = F.read(DATA / "lammps_scaled.dump").frames[0]
    assert np.allclose(scaled.positions, sphere.positions, rtol=0, atol=1e-15)
    assert same(scaled.diameters, sphere.diameters)
    assert same(F.read(DATA / "lammps_min.dump", frame=-1).frames[0].positions, last.positions)


def test_lammps_forces_agree():
    """Positions, diameters and box as imported give LAMMPS's own forces: per atom in the
    first dumped frame (|F| ~ 1), and the largest component at the minimum (~1e-12)."""
    info = lammps_info()
    L = info["box"]
    first = F.read(DATA / "lammps_min.dump", frame=0).frames[0]
    f = spring_forces(first.positions, first.diameters, L)
    assert np.abs(f).max() > 0.1
    assert np.allclose(f, first.vectors["f"], rtol=0, atol=1e-13)
    m = F.read(DATA / "lammps_sphere.data").frames[0]
    fmax = np.abs(spring_forces(m.positions, m.diameters, L)).max()
    assert fmax <= 1e-12 and abs(fmax - info["max_force_component"]) < 1e-14


def lammps_env():
    """Environment to run the real LAMMPS in a subprocess, or None if it is not installed."""
    venv = Path(sys.executable).parent.parent
    env = dict(os.environ, LD_LIBRARY_PATH=str(venv / "lib"))
    ok = subprocess.run(
        [
            sys.executable,
            "-c",
            "import lammps; lammps.lammps(cmdargs=['-log','none','-screen','none']).close()",
        ],
        env=env,
        capture_output=True,
        timeout=120,
    )
    return env if ok.returncode == 0 else None


@pytest.mark.slow
def test_lammps_reads_our_files(tmp_path):
    env = lammps_env()
    if env is None:
        pytest.skip("LAMMPS is not installed (the bench extra)")
    m = F.read(DATA / "lammps_sphere.data")
    F.write(tmp_path / "ours.data", m)
    F.write(tmp_path / "ours.dump", m)
    script = f"""
import json, numpy as np
from lammps import lammps
out = {{}}
for how in ("data", "dump"):
    l = lammps(cmdargs=["-log", "none", "-screen", "none"])
    l.commands_string('''units lj
dimension 2
atom_style sphere
boundary p p p
pair_style harmonic/cut''')
    if how == "data":
        l.command("read_data {tmp_path / "ours.data"}")
    else:
        l.command("read_data {DATA / "lammps_sphere.data"}")
        l.command("read_dump {tmp_path / "ours.dump"} 0 x y box yes replace yes")
    x = np.array(l.gather_atoms("x", 1, 3)).reshape(-1, 3)
    ids = np.array(l.gather_atoms("id", 0, 1))
    d = 2 * np.array(l.gather_atoms("radius", 1, 1))
    o = np.argsort(ids)
    out[how] = [x[o, :2].tolist(), d[o].tolist(), l.extract_box()[1][0]]
    l.close()
print(json.dumps(out))
"""
    r = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    fr = m.frames[0]
    for how in ("data", "dump"):
        x, d, L = out[how]
        assert same(x, fr.positions) and same(d, fr.diameters) and L == fr.box[0], how


# ------------------------------------------------------------------------------ hostile files

SPHERE = (DATA / "lammps_sphere.data").read_text()
DUMP = (DATA / "lammps_min.dump").read_text().split("ITEM: TIMESTEP")[-1]
DUMP = "ITEM: TIMESTEP" + DUMP
XYZ = (
    '3\nLattice="4 0 0 0 4 0 0 0 1" Properties=species:S:1:pos:R:3:radius:R:1 pbc="T T F"\n'
    "X 0.5 0.5 0 0.5\nX 1.5 1.5 0 0.5\nX 2.5 2.5 0 0.7\n"
)
CSV = "x,y,diameter\n0.5,0.5,1\n1.5,1.5,1\n2.5,2.5,1.4\n"


def sub(text, old, new, count=1):
    assert old in text, old
    return text.replace(old, new, count)


def atoms_line(k):
    """The k-th line of the sphere fixture's Atoms section."""
    return SPHERE.split("Atoms # sphere\n\n")[1].splitlines()[k]


def _gsd(path, box=(4.0, 4.0, 0, 0, 0, 0), pos=None, dims=2, diameter=True):
    import gsd.hoomd

    f = gsd.hoomd.Frame()
    f.configuration.box = list(box)
    f.configuration.dimensions = dims
    f.particles.N = 3
    f.particles.position = pos if pos is not None else [[0, 0, 0], [1, 1, 0], [-1, 1, 0]]
    if diameter:
        f.particles.diameter = [1.0, 1.0, 1.4]
    with gsd.hoomd.open(path, "w") as t:
        t.append(f)


def _huge_gsd(path):
    import gsd.hoomd

    f = gsd.hoomd.Frame()  # 10⁹ particles, no position chunk (the default would be 12 GB)
    f.configuration.box = [4.0, 4.0, 0, 0, 0, 0]
    f.particles.N = 10**9
    with gsd.hoomd.open(path, "w") as t:
        t.append(f)


def _truncated_gsd(path):
    _gsd(path)
    data = Path(path).read_bytes()
    Path(path).write_bytes(data[: len(data) // 2])


def _npz(path, **arrays):
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _bomb(path):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("positions.npy", b"\0" * (32 << 20))


OK_NPZ = {
    "positions": np.array([[0.5, 0.5], [1.5, 1.5]]),
    "diameters": np.array([1.0, 1.4]),
    "box": np.array([4.0, 4.0]),
}
A1, A2 = atoms_line(0), atoms_line(1)
HOSTILE = {
    # name: (file name, text or writer(path), read options, words in the message)
    "data 3D": ("f.data", sub(SPHERE, A1, A1.replace(" 0 0 0 0", " 0.3 0 0 0")), {}, "3D data"),
    "data tilted": (
        "f.data",
        sub(SPHERE, "-0.5 0.5 zlo zhi", "-0.5 0.5 zlo zhi\n0.5 0 0 xy xz yz"),
        {},
        "tilted",
    ),
    "data box 0": ("f.data", sub(SPHERE, "0 4.545844073834128 xlo", "0 0 xlo"), {}, "box"),
    "data box < 0": (
        "f.data",
        sub(SPHERE, "0 4.545844073834128 ylo", "5 4.545844073834128 ylo"),
        {},
        "box",
    ),
    "data NaN": ("f.data", sub(SPHERE, A1, A1.replace("1.3041454947741415", "nan")), {}, "NaN"),
    "data inf": ("f.data", sub(SPHERE, A1, A1.replace("1.3041454947741415", "inf")), {}, "inf"),
    "data truncated": ("f.data", SPHERE.split(A2)[0], {}, "truncated"),
    "data wrong columns": ("f.data", sub(SPHERE, A1, " ".join(A1.split()[:5])), {}, "columns"),
    "data not numbers": (
        "f.data",
        sub(SPHERE, A1, A1.replace("1.4 1", "big 1")),
        {},
        "not numbers",
    ),
    "data duplicate": (
        "f.data",
        sub(SPHERE, A2, A2.split()[0] + " " + " ".join(A1.split()[1:])),
        {},
        "same position",
    ),
    "data duplicate ids": ("f.data", sub(SPHERE, A2, A1), {}, "duplicate atom ids"),
    "data huge count": (
        "f.data",
        sub(SPHERE, "16 atoms", "1000000000000 atoms"),
        {},
        "declares 1000000000000 atoms",
    ),
    "data unknown style": (
        "f.data",
        sub(SPHERE, "Atoms # sphere", "Atoms # full"),
        {},
        "atom_style 'full'",
    ),
    "data no style": ("f.data", sub(SPHERE, "Atoms # sphere", "Atoms"), {}, "atom_style"),
    "data atomic no diameters": (
        "f.data",
        (DATA / "lammps_atomic.data").read_text(),
        {},
        "no diameters",
    ),
    "data atomic missing type": (
        "f.data",
        (DATA / "lammps_atomic.data").read_text(),
        {"type_diameters": {1: 1.0}},
        "type(s) 2",
    ),
    "data not a data file": ("f.data", "hello\n\nworld\n", {}, "no 'N atoms' line"),
    "dump open x": (
        "f.dump",
        sub(DUMP, "BOX BOUNDS pp pp pp", "BOX BOUNDS ff pp pp"),
        {},
        "boundaries ff pp pp",
    ),
    "dump shrink y": (
        "f.dump",
        sub(DUMP, "BOX BOUNDS pp pp pp", "BOX BOUNDS pp sm pp"),
        {},
        "periodic in x and y",
    ),
    "dump tilted": (
        "f.dump",
        sub(
            sub(DUMP, "BOX BOUNDS pp pp pp", "BOX BOUNDS xy xz yz pp pp pp"),
            "4.5458440738341279e+00\n",
            "4.5458440738341279e+00 0.25\n",
        ),
        {},
        "tilted",
    ),
    "dump truncated": ("f.dump", DUMP[: len(DUMP) // 2].rsplit("\n", 1)[0], {}, "truncated"),
    "dump no coordinates": ("f.dump", DUMP.replace(" x y z ", " a b z "), {}, "coordinate"),
    "dump no diameter": (
        "f.dump",
        DUMP.replace("type x y z diameter", "kind x y z width"),
        {},
        "neither a diameter",
    ),
    "dump huge count": (
        "f.dump",
        sub(DUMP, "ATOMS\n16", "ATOMS\n999999999999"),
        {},
        "declares 999999999999",
    ),
    "dump 3D": ("f.dump", sub(DUMP, " 0 1 ", " 0.1 1 "), {}, "3D data"),
    "dump NaN": ("f.dump", sub(DUMP, " 0 1 ", " 0 nan "), {}, "NaN"),
    "dump no frame 3": ("f.dump", DUMP, {"frame": 3}, "no frame 3"),
    "dump not a dump": ("f.dump", "ITEM: SOMETHING\n1\n", {}, "ITEM: TIMESTEP"),
    "gsd 3D": (
        "f.gsd",
        lambda p: _gsd(p, (4, 4, 4, 0, 0, 0), [[0, 0, 0], [1, 1, 1], [1, 0, 0]], 3),
        {},
        "3D data",
    ),
    "gsd tilted": ("f.gsd", lambda p: _gsd(p, (4, 4, 0, 0.3, 0, 0)), {}, "tilted"),
    "gsd box 0": ("f.gsd", lambda p: _gsd(p, (0, 4, 0, 0, 0, 0)), {}, "box"),
    "gsd NaN": ("f.gsd", lambda p: _gsd(p, pos=[[0, 0, 0], [np.nan, 1, 0], [1, 0, 0]]), {}, "NaN"),
    "gsd duplicate": (
        "f.gsd",
        lambda p: _gsd(p, pos=[[0, 0, 0], [1, 1, 0], [1, 1, 0]]),
        {},
        "same position",
    ),
    "gsd type without diameter": (
        "f.gsd",
        lambda p: _gsd(p, diameter=False),
        {"type_diameters": {1: 1.0}},
        "type(s) 0",
    ),
    "gsd truncated": ("f.gsd", _truncated_gsd, {}, "cannot be read as GSD"),
    "gsd huge count": ("f.gsd", _huge_gsd, {}, "declares 1000000000 particles"),
    "gsd not gsd": ("f.gsd", "just text\n", {}, "cannot be read as GSD"),
    "xyz open y": ("f.xyz", sub(XYZ, 'pbc="T T F"', 'pbc="T F F"'), {}, "open boundaries"),
    "xyz tilted": ("f.xyz", sub(XYZ, "4 0 0 0 4 0", "4 0 0 1 4 0"), {}, "tilted"),
    "xyz 3D": ("f.xyz", sub(XYZ, "1.5 1.5 0", "1.5 1.5 0.2"), {}, "3D data"),
    "xyz box 0": ("f.xyz", sub(XYZ, "4 0 0 0 4 0", "4 0 0 0 0 0"), {}, "box"),
    "xyz truncated": ("f.xyz", XYZ.rsplit("X", 1)[0], {}, "truncated"),
    "xyz huge count": ("f.xyz", sub(XYZ, "3\n", "123456789012\n"), {}, "declares 123456789012"),
    "xyz no lattice": ("f.xyz", sub(XYZ, 'Lattice="4 0 0 0 4 0 0 0 1" ', ""), {}, "no Lattice"),
    "xyz no radius": ("f.xyz", sub(XYZ, ":radius:R:1", ":q:I:1"), {}, "no diameter or radius"),
    "xyz wrong columns": ("f.xyz", sub(XYZ, "X 0.5 0.5 0 0.5", "X 0.5 0.5 0"), {}, "columns"),
    "xyz NaN": ("f.xyz", sub(XYZ, "X 0.5 0.5 0 0.5", "X NaN 0.5 0 0.5"), {}, "NaN"),
    "xyz duplicate": ("f.xyz", sub(XYZ, "X 1.5 1.5", "X 0.5 0.5"), {}, "same position"),
    "xyz wrapped duplicate": ("f.xyz", sub(XYZ, "X 1.5 1.5", "X 4.5 -3.5"), {}, "same position"),
    "csv no box": ("f.csv", CSV, {}, "carries no box"),
    "csv no y": ("f.csv", CSV.replace("x,y,", "x,w,"), {"box": 4}, "no 'y' column"),
    "csv no diameter": ("f.csv", CSV.replace("diameter", "size"), {"box": 4}, "no diameter"),
    "csv short row": ("f.csv", CSV + "3.5,3.5\n", {"box": 4}, "2 values for 3"),
    "csv NaN": ("f.csv", CSV.replace("1.5,1.5", "nan,1.5"), {"box": 4}, "NaN"),
    "csv 3D": ("f.csv", "x,y,z,diameter\n0,0,0,1\n1,1,1,1\n", {"box": 4}, "3D data"),
    "csv duplicate": ("f.csv", CSV.replace("1.5,1.5", "0.5,0.5"), {"box": 4}, "same position"),
    "csv box 0": ("f.csv", CSV, {"box": (4, 0)}, "box"),
    "csv empty": ("f.csv", "", {"box": 4}, "no table"),
    "npz no positions": ("f.npz", lambda p: _npz(p, a=np.zeros(3)), {}, "neither positions"),
    "npz shapes": (
        "f.npz",
        lambda p: _npz(p, **{**OK_NPZ, "diameters": np.ones(3)}),
        {},
        "diameters of shape",
    ),
    "npz box 0": ("f.npz", lambda p: _npz(p, **{**OK_NPZ, "box": np.array([4.0, 0.0])}), {}, "box"),
    "npz 3D positions": (
        "f.npz",
        lambda p: _npz(p, **{**OK_NPZ, "positions": np.zeros((2, 3))}),
        {},
        "not (N, 2)",
    ),
    "npz pickle": (
        "f.npz",
        lambda p: _npz(p, positions=np.array([{}], dtype=object)),
        {},
        "cannot be read",
    ),
    "npz bomb": ("f.npz", _bomb, {}, "unpacks to"),
    "npz not zip": ("f.npz", "text\n", {}, "cannot be read"),
    "npz inf": (
        "f.npz",
        lambda p: _npz(p, **{**OK_NPZ, "diameters": np.array([1, np.inf])}),
        {},
        "infinite",
    ),
    "unknown extension": ("f.pdb", "x", {}, "names no format"),
    "missing file": ("nothere.xyz", None, {}, "does not exist"),
    "option the format lacks": (
        "f.xyz",
        XYZ,
        {"type_diameters": {1: 1.0}},
        "takes no type_diameters option",
    ),
    "ragged ensemble": (
        "f.xyz",
        XYZ + XYZ.replace("3\n", "2\n", 1).rsplit("X", 1)[0],
        {},
        "same N",
    ),
}


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_file_refused_in_one_line(tmp_path, name):
    fname, content, opts, words = HOSTILE[name]
    p = tmp_path / fname
    if callable(content):
        content(p)
    elif content is not None:
        p.write_text(content)
    with pytest.raises(UsageError) as e:
        rec = F.read(p, **opts)
        ensemble(rec)
    msg = e.value.message
    assert "\n" not in msg and msg.startswith(str(p)), msg
    assert words in msg, msg


def test_write_refusals(tmp_path):
    a = Frame(np.zeros((1, 2)), np.ones(1), (1.0, 1.0))
    b = Frame(np.zeros((2, 2)) + [[0, 0], [0.5, 0]], np.ones(2), (1.0, 1.0))
    with pytest.raises(UsageError, match=f"^{tmp_path / 'r.npz'}: .*rectangular"):
        F.write(tmp_path / "r.npz", Packings([a, b]))
    with pytest.raises(UsageError, match=f"^{tmp_path / 'r.data'}: .*one packing"):
        F.write(tmp_path / "r.data", Packings([a, b]))
    assert not list(tmp_path.iterdir())  # nothing written, no temporary left


def test_example_files_hold_one_packing():
    ex = Path(__file__).resolve().parents[2] / "examples" / "packings"
    ref = F.read(DATA / "lammps_sphere.data").frames[0]
    names = sorted(p.name for p in ex.glob("bidisperse16.*"))
    assert [Path(n).suffix for n in names] == [".csv", ".data", ".dump", ".gsd", ".npz", ".xyz"]
    for n in names:
        rec = F.read(ex / n, **({"box": ref.box} if n.endswith(".csv") else {}))
        fr = rec.frames[0]
        assert len(rec.frames) == 1 and fr.n == 16, n
        assert same(fr.positions, ref.positions) and same(fr.diameters, ref.diameters), n
        assert same(fr.box, ref.box) and np.array_equal(fr.types, ref.types), n
        if not n.endswith(".data"):
            v = fr.vectors["mode_1"]
            assert abs(np.linalg.norm(v) - 1) < 1e-12, n
