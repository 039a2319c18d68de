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
# # Your first ensemble study
#
# This tutorial runs the whole pipeline on a small ensemble, one stage at a time, and reads
# the results back with xarray:
#
# **pack** (jammed packings) → **modes** (harmonic eigenmodes ω_k, ê_k) → **deltac** (the
# amplitude δ_c at which a displacement along ê_k first changes the contact network) →
# **perturb** (constant-energy runs from R⁰ + δ ê_k) → **spectrum** (the power spectrum of
# those runs).
#
# It is a notebook executed on every build of this site, so what you see below is what the
# commands print today. Its source is plain Python (`docs/tutorials/first-ensemble.py`, in
# [jupytext](https://jupytext.readthedocs.io)'s percent format): run it as a script,
# `python docs/tutorials/first-ensemble.py`, or open it in Jupyter. It takes about a minute.
#
# Each stage is one `jamcli` command that reads the store of the stage before it and writes
# its own zarr store. In a terminal you would type the commands; here a small helper runs
# them and stops the notebook if one fails.

# %%
import os
import subprocess
import sys
import tempfile
from pathlib import Path

# the jamcli installed beside this Python
JAMCLI = Path(sys.executable).with_name("jamcli")


def jamcli(*args):
    """Run `jamcli ARGS…`, print its output, stop if it fails."""
    print("$ jamcli", " ".join(args))
    r = subprocess.run([str(JAMCLI), *args], capture_output=True, text=True)
    print(r.stdout + r.stderr, end="")
    r.check_returncode()


# the stores go to a scratch directory
os.chdir(tempfile.mkdtemp(prefix="jamcli-tutorial-"))

# %% [markdown]
# ## The scene
#
# A *scene* is a YAML file with one section per stage; every key not given takes its default
# (all of them: [Configuration keys](../../reference/config/)). Here: 4 packings of N = 16
# one-sided harmonic springs at Δφ = 10⁻³ above jamming; runs along modes 2 and 10 at eight
# amplitudes from δ_c/10 to 10 δ_c, each 130 periods long, recorded for the spectrum.

# %%
with open("scene.yaml", "w") as f:
    f.write("""\
pack:
  N: 16
  dphi: 1.0e-3
  potential: spring
  packings: 4
  seed: 0
  workers: 1       # small tasks: one process beats a pool
modes:
  workers: 1
deltac:
  workers: 1
perturb:
  modes: [2, 10]
  delta: {ratio: [0.1, 0.3, 0.6, 0.9, 1.2, 2, 5, 10]}
  oscillations: 130
  record: true     # keep the trajectories, for the spectrum
  workers: 1
""")

# %% [markdown]
# ## 1. Packings
#
# `jamcli pack` makes mechanically stable packings (seeds `seed` … `seed + packings − 1`).
# Its summary line gives the wall time and the error of the result: the largest net force
# left on any disk, and how far the packing fraction is from φ_J + Δφ.

# %%
jamcli("pack", "-c", "scene.yaml", "-q", "-o", "pack.zarr")

# %% [markdown]
# ## 2. Modes
#
# `jamcli modes` removes the rattlers (disks with fewer than 3 contacts) and diagonalises the
# dynamical matrix of the rest (the *backbone*, N′ disks): 2N′ − 2 modes per packing, numbered
# k = 1, 2, … from the lowest frequency. Different packings have different numbers of
# rattlers, so the mode axis runs to the largest count and `present` marks the entries that
# exist.

# %%
jamcli("modes", "pack.zarr", "-q", "-o", "modes.zarr")

# %% [markdown]
# ## 3. Critical amplitudes δ_c
#
# `jamcli deltac` finds, for every mode, the smallest amplitude along ±ê_k at which an
# existing contact breaks (`delta_break`) or a new one forms (`delta_form`); δ_c is the
# smaller of the two.

# %%
jamcli("deltac", "modes.zarr", "-q", "-o", "deltac.zarr")

# %% [markdown]
# ## 4. Constant-energy runs
#
# `jamcli perturb` starts each run at R⁰ + δ ê_k at rest and integrates it at constant
# energy. The amplitudes are given relative to δ_c (`{ratio: [...]}`), so it needs the
# deltac store too. For each run it stores the harmonicity A_k^k — 1 while the motion stays
# on the mode, smaller once the energy leaks into other modes — and whether contacts changed.

# %%
jamcli(
    "perturb",
    "modes.zarr",
    "--deltac",
    "deltac.zarr",
    "-c",
    "scene.yaml",
    "-q",
    "-o",
    "perturb.zarr",
)

# %% [markdown]
# ## 5. Spectra
#
# `jamcli spectrum` transforms the recorded displacements and finds, per mode, the amplitude
# where the power at ω_k first drops (the onset).

# %%
jamcli("spectrum", "perturb.zarr", "-q", "-o", "spectrum.zarr")

# %% [markdown]
# ## Reading the stores
#
# `jamcli info` describes a store: the config it was made with, where its inputs came from,
# its metrics, and every array with its dimensions, units and meaning.

# %%
jamcli("info", "perturb.zarr")

# %% [markdown]
# Every store opens as an xarray Dataset; each array carries its meaning and units
# (all of them: [Store arrays](../../reference/stores/)).

# %%
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

# small stores: read them into memory
deltac = xr.open_zarr("deltac.zarr").load()
perturb = xr.open_zarr("perturb.zarr").load()
print(deltac.delta_c.attrs)
print(deltac)

# %% [markdown]
# δ_c of the present modes, over the ensemble (a mode whose contacts never change has
# δ_c = ∞ and is left out):

# %%
dc = deltac.delta_c.where(deltac.present & np.isfinite(deltac.delta_c))
print(f"<δ_c> = {float(dc.mean()):.3g} σ, median {float(dc.median()):.3g} σ,")
print(f"over {int(dc.count())} (packing, mode) pairs")
print(perturb.A.mean("packing").to_pandas().round(4))

# %% [markdown]
# ## The plot
#
# Left: the distribution of δ_c over all modes of the ensemble. Right: ⟨A_k^k⟩ against
# δ/δ_c for the two modes — flat at 1 below δ_c (harmonic: the run stays on its mode),
# falling above it, where contacts break and the energy spreads into other modes. That is
# the paper's point: a jammed packing is harmonic only below an amplitude that vanishes as
# Δφ → 0.

# %%
fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
edges = deltac.hist_edges.values
density = deltac.hist_density.where(deltac.hist_density > 0)
left.loglog(np.sqrt(edges[1:] * edges[:-1]), density, "o-")
M = deltac.sizes["packing"]
left.set(
    xlabel=f"δ_c [{deltac.hist_edges.units}]",
    ylabel="P(δ_c)",
    title=f"{int(dc.count())} modes of {M} packings",
)
for k in perturb.mode.values:
    mean_a = perturb.A.sel(mode=k).mean("packing")
    right.semilogx(perturb.delta, mean_a, "o-", label=f"k = {k}")
right.axvline(1, color="grey", lw=0.8, ls="--")
right.set(xlabel="δ / δ_c", ylabel="⟨A_k^k⟩ over packings", title="harmonicity")
right.legend()
plt.show()

# %% [markdown]
# ## What next
#
# - Every command and option: [Command line](../../reference/cli/).
# - `jamcli run scene.yaml -d out/` runs all the stages a scene has a section for in one go
#   (what `make demo` does).
# - Every key of a scene: [Configuration keys](../../reference/config/).
