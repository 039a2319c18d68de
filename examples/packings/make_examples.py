"""Write the example packing files of this folder (one per format) with ``jamcli.formats``.

The packing: 16 bidisperse disks (8 of diameter 1, 8 of 1.4 [σ]) in a square periodic box,
φ = 0.9, spring contacts, minimised by the real LAMMPS to max |F| ≤ 1e-12 ε/σ
(``tests/data/lammps_sphere.data``, made by ``tests/data/make_lammps_fixtures.py``), with its
lowest normal mode ê_1 (jamcli's ``normal_modes``) as the per-particle vector ``mode_1`` (zero
on rattlers) where the format carries vectors. Run from the repository root:

    .venv/bin/python examples/packings/make_examples.py
"""

from pathlib import Path

from jamcli import formats
from jamcli.physics.api import normal_modes

HERE = Path(__file__).parent
ROOT = HERE.parent.parent


def main():
    rec = formats.read(ROOT / "tests/data/lammps_sphere.data")
    fr = rec.frames[0]
    m = normal_modes(fr.positions, fr.box[0], fr.diameters, 0, select=[1])
    data = formats.Packings(
        [formats.Frame(fr.positions, fr.diameters, fr.box, fr.origin, types=fr.types)]
    )
    fr.vectors = {"mode_1": m["vectors"][0]}
    for name, r in (
        ("bidisperse16.data", data),
        ("bidisperse16.dump", rec),
        ("bidisperse16.gsd", rec),
        ("bidisperse16.xyz", rec),
        ("bidisperse16.csv", rec),
        ("bidisperse16.npz", rec),
    ):
        formats.write(HERE / name, r)
        print(HERE / name)


if __name__ == "__main__":
    main()
