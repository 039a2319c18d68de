"""The choices a scene names, as ids, without importing numba (so ``jamcli.config`` and every
``--help`` stay light): pair potentials and contact laws. The kernels read the same ids."""

#: pair potentials: harmonic spring, Hertz (V ∝ u^{5/2}), repulsive Lennard-Jones
SPRING, HERTZ, RLJ = 0, 1, 2
POTENTIALS = {"spring": SPRING, "hertz": HERTZ, "rlj": RLJ}

#: contact laws of a perturbed run: one-sided (contacts break and form), two-sided (bonds)
ONE_SIDED, TWO_SIDED = 0, 1
CONTACTS = {"one-sided": ONE_SIDED, "two-sided": TWO_SIDED}
