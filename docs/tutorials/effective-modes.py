# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Effective modes from dynamics
#
# The paper closes on "dynamic steady-state packings with robust effective harmonic modes
# obtained from average particle positions". This tutorial computes them. A *thermal* start
# puts every harmonic mode of the packing at the same energy with a random phase and
# integrates at constant energy; from the run's displacement covariance C = ⟨(u − ū)(u − ū)ᵀ⟩
# and velocity covariance K = ⟨v vᵀ⟩, the `effective` stage solves
#
# <div class="equation">K ê = ω² C ê</div>
#
# (for a harmonic system this gives back the harmonic modes exactly) and compares each
# effective mode with the harmonic ones. Below an energy of order E* — the energy at which the
# first contact changes — they agree; above it they do not. The physics is on the
# [effective modes](../../concepts/effective-modes/) concept page.
#
# It takes about 20 s of CPU (source: `docs/tutorials/effective-modes.py`).

# %%
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import jamcli as jamcli_package

JAMCLI = Path(sys.executable).with_name("jamcli")
ROOT = Path(jamcli_package.__file__).resolve().parents[1]  # the repository (editable install)


def jamcli(*args):
    """Run `jamcli ARGS…`, print its output, stop if it fails."""
    print("$ jamcli", " ".join(str(a) for a in args))
    r = subprocess.run([str(JAMCLI), *map(str, args)], capture_output=True, text=True)
    print(r.stdout + r.stderr, end="")
    r.check_returncode()


os.chdir(tempfile.mkdtemp(prefix="jamcli-effective-"))

# %% [markdown]
# ## The scene
#
# `configs/effective.yaml` is the scene of the study (`make -C examples effective` runs it,
# one- and two-sided). Its `perturb` section sets `initial: thermal`, the energies as ratios
# E/E* of the packing's own E* (which is why it has a `deltac` section), and the number of
# repeats with different random phases:

# %%
print((ROOT / "configs" / "effective.yaml").read_text())

# %% [markdown]
# That scene (N = 32, 2 packings, 7 energies × 3 repeats) takes a few minutes of CPU. Here
# the same scene is made smaller with `--set`: one packing of N = 16, 2 repeats per energy.
# `jamcli run` runs every stage the scene has a section for:
# pack → modes → deltac → perturb → effective.

# %%
jamcli(
    "run", ROOT / "configs" / "effective.yaml", "-d", "eff",
    "--set", "pack.N=16", "--set", "pack.packings=1", "--set", "perturb.repeats=2",
    "--set", "pack.workers=1", "--set", "perturb.workers=1", "--set", "effective.workers=1",
)  # fmt: skip

# %% [markdown]
# The `perturb` line counts the thermal runs and their worst energy error (constant-energy
# dynamics: the error is the integrator's); runs that escaped the packing's basin (at the
# largest energies the packing can melt) are flagged and left out. The `effective` line
# gives, at the smallest and largest energy, the median relative frequency shift
# |ω_eff/ω_k − 1| and the median *best overlap*: for each harmonic mode ê_k, the largest
# |ê_k · ê_eff,j|² over the effective modes j (1 when ê_k is itself an effective mode).
#
# ## Reading the store

# %%
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

eff = xr.open_zarr("eff/effective.zarr").load()
print(eff.overlap.attrs)
print(eff.frequency_error.attrs)
ok = eff.present & ~eff.flag  # existing modes of runs that did not escape
overlap = eff.overlap.where(ok)
ferr = np.abs(eff.frequency_error.where(ok))
ratio = eff.energy_ratio.isel(packing=0).values
levels = np.unique(ratio)
med_overlap = [float(overlap.isel(packing=0)[ratio == r].median()) for r in levels]
med_ferr = [float(ferr.isel(packing=0)[ratio == r].median()) for r in levels]
for r, o, f in zip(levels, med_overlap, med_ferr):
    print(f"E/E* = {r:8.0e}: median best overlap {o:.4f}, median |ω_eff/ω_k − 1| {f:.1e}")

# %% [markdown]
# ## The plot
#
# Left: the median best overlap against E/E*. Right: the effective frequencies against the
# harmonic ones at the lowest and the highest energy (one point per mode; on the diagonal the
# effective mode has the harmonic frequency).

# %%
fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
left.semilogx(levels, med_overlap, "o-")
left.axvline(1, color="grey", lw=0.8, ls="--")
left.set(xlabel="E / E*", ylabel="median best overlap", ylim=(0, 1.05), title="mode shapes")
omega = eff.omega.isel(packing=0)
for r, style in ((levels[0], "o"), (levels[-1], "x")):
    runs = np.flatnonzero(ratio == r)
    for i, run in enumerate(runs):
        w = eff.omega_eff.isel(packing=0, run=run)
        label = f"E/E* = {r:.0e}" if i == 0 else None
        right.loglog(omega, w, style, ms=4, label=label)
lim = [float(omega.min()) / 2, float(omega.max()) * 2]
right.plot(lim, lim, color="grey", lw=0.8)
right.set(xlabel="harmonic ω_k", ylabel="effective ω_eff", title="frequencies")
right.legend()
plt.show()

# %% [markdown]
# At E/E* = 10⁻³ every harmonic mode is an effective mode (overlap ≈ 1, frequencies on the
# diagonal to ~10⁻⁴, the averaging error of a finite run); by E/E* ~ 1 the overlaps fall, and
# at 10³ E* the effective modes have little to do with the harmonic ones. With one packing of
# 16 disks the crossover is noisy; the study over N = 16 … 256 and four Δφ that locates it is
# in the [reproduction report](../../reproduction/) (`make -C examples effective-threshold`).
#
# `jamcli plot` draws the stage's own figure:

# %%
from IPython.display import Image, display  # noqa: E402

jamcli("plot", "eff/effective.zarr", "-o", "effective.png")
display(Image("effective.png"))

# %% [markdown]
# ## What next
#
# - Two-sided contacts (`--set perturb.contact=two-sided`) make the dynamics exactly harmonic
#   in the bond lengths: the overlaps stay ≈ 1 at every energy.
# - Every array of the `effective` store: [Store arrays](../../reference/stores/); the stage
#   in detail: [Effective modes from the dynamics](../../guide/effective/).
