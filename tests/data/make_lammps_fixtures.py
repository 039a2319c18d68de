"""Make the LAMMPS fixture files of ``tests/unit/test_formats.py`` with the real LAMMPS (run once;
the files are committed, so ``make test`` does not need LAMMPS).

    pip install "lammps[mpi]>=2025.7.22"      # the ``bench`` extra
    LD_LIBRARY_PATH=.venv/lib .venv/bin/python tests/data/make_lammps_fixtures.py

16 bidisperse disks (8 of diameter 1, 8 of 1.4) at random positions (seed 7) in a square
periodic box at φ = 0.9, spring contacts V = ε/2 (1 − r/σ_ij)² (``pair_style harmonic/cut``
with k = 1/(2σ_ij²), rc = σ_ij), minimised by FIRE with ``min_modify norm inf`` to
max |F_i,α| ≤ 1e-12 (``fix enforce2d``). Written:

- ``lammps_sphere.data``  ``write_data`` of the minimum (atom_style sphere: the diameters);
- ``lammps_atomic.data``  the same positions as atom_style atomic (types 1 → d 1, 2 → d 1.4);
- ``lammps_min.dump``     ``dump custom`` every 200 FIRE steps (id type x y z diameter fx fy fz
                          ix iy iz, floats %.17g): a multi-frame dump, its last frame the minimum;
- ``lammps_scaled.dump``  ``write_dump`` of the minimum in scaled coordinates (xs ys zs radius);
- ``lammps_fixtures.json`` LAMMPS's version, box, energy and its own largest force component.
"""

import json
import math
from pathlib import Path

import numpy as np
from lammps import lammps

HERE = Path(__file__).parent
N, PHI, SEED = 16, 0.9, 7
D = np.where(np.arange(N) < N // 2, 1.0, 1.4)
L = math.sqrt(math.pi / 4 * float((D**2).sum()) / PHI)


def system(style):
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    lmp.commands_string(f"""
        units lj
        dimension 2
        atom_style {style}
        boundary p p p
        region box block 0 {L!r} 0 {L!r} -0.5 0.5
        create_box 2 box
        """)
    return lmp


def springs(lmp):
    sig = {(1, 1): 1.0, (1, 2): 1.2, (2, 2): 1.4}
    lmp.command("pair_style harmonic/cut")
    for (i, j), s in sig.items():
        lmp.command(f"pair_coeff {i} {j} {1 / (2 * s * s)!r} {s!r}")
    lmp.command("neighbor 0.3 bin")


def main():
    rng = np.random.default_rng(SEED)
    x0 = rng.random((N, 2)) * L
    lmp = system("sphere")
    for i in range(N):
        lmp.command(
            f"create_atoms {1 if D[i] == 1.0 else 2} single "
            f"{float(x0[i, 0])!r} {float(x0[i, 1])!r} 0.0 units box"
        )
    lmp.commands_string("""
        set type 1 diameter 1.0
        set type 2 diameter 1.4
        set group all density 1.0
        """)
    springs(lmp)
    lmp.commands_string(f"""
        fix 2d all enforce2d
        thermo_style custom step pe fmax fnorm
        dump traj all custom 200 {HERE / "lammps_min.dump"} id type x y z diameter fx fy fz ix iy iz
        dump_modify traj format float %.17g sort id
        min_style fire
        min_modify norm inf
        minimize 0.0 1e-12 1000000 10000000
        undump traj
        write_data {HERE / "lammps_sphere.data"}
        write_dump all custom {HERE / "lammps_scaled.dump"} id type xs ys zs radius &
            modify format float %.17g sort id
        """)
    fmax, pe = lmp.get_thermo("fmax"), lmp.get_thermo("pe")
    steps = lmp.get_thermo("step")
    x = np.array(lmp.gather_atoms("x", 1, 3)).reshape(N, 3)
    types = np.array(lmp.gather_atoms("type", 0, 1))
    version = lmp.version()
    lmp.close()

    lmp = system("atomic")
    lmp.command("mass * 1.0")
    for i in range(N):
        lmp.command(
            f"create_atoms {types[i]} single {float(x[i, 0])!r} {float(x[i, 1])!r} 0.0 units box"
        )
    lmp.command(f"write_data {HERE / 'lammps_atomic.data'}")
    lmp.close()
    info = {
        "lammps_version": version,
        "N": N,
        "box": L,
        "phi": PHI,
        "seed": SEED,
        "energy_per_atom": pe,
        "max_force_component": fmax,
        "fire_steps": steps,
        "potential": "spring: V = 1/2 (1 - r/sigma_ij)^2, sigma_ij = (d_i + d_j)/2",
        "type_diameters": {"1": 1.0, "2": 1.4},
    }
    (HERE / "lammps_fixtures.json").write_text(json.dumps(info, indent=1) + "\n")
    print(json.dumps(info))


if __name__ == "__main__":
    main()
