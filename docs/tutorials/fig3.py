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
# # Reproducing Fig. 3
#
# Fig. 3 of Schreck et al. is about the *statistics* of the critical amplitude δ_c over
# ensembles of packings: (a) its distribution P(δ_c), which collapses when δ_c is scaled by
# Δφ/N, and (b) how its mean ⟨δ_c⟩ and the energy scale E* = ⟨ω_k² δ_c²⟩ go with Δφ and N,
#
# <div class="equation">⟨δ<sub>c</sub>⟩ ∝ Δφ<sup>a</sup> N<sup>−λ</sup>,&emsp;
# E* ∝ Δφ² N<sup>−β</sup></div>
#
# `examples/Makefile` makes it with the CLI: one `pack → modes → deltac` chain per (N, Δφ)
# cell, then `jamcli scaling` over all cells and `jamcli plot` for the two panels. This page
# reads that Makefile, shows what `SIZE=small` (the default) and `SIZE=paper` run, and then
# runs the same recipe on a much smaller grid here, so the figure below is computed when this
# page is built (under a minute of CPU), not pasted.
#
# Source: `docs/tutorials/fig3.py` (jupytext percent format; run it with `python`).

# %%
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import jamcli as jamcli_package

JAMCLI = Path(sys.executable).with_name("jamcli")
# the repository this jamcli is installed from (`pip install -e .`)
ROOT = Path(jamcli_package.__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
CONFIGS = ROOT / "configs"


def jamcli(*args):
    """Run `jamcli ARGS…`, print its output, stop if it fails."""
    print("$ jamcli", " ".join(str(a) for a in args))
    r = subprocess.run([str(JAMCLI), *map(str, args)], capture_output=True, text=True)
    print(r.stdout + r.stderr, end="")
    r.check_returncode()


# %% [markdown]
# ## SIZE=small against SIZE=paper
#
# The Makefile picks the grid of the sweep by `SIZE`. Here is the block that sets it, as it
# is in the repository today:

# %%
makefile = (EXAMPLES / "Makefile").read_text()
block = makefile[makefile.index("ifeq ($(SIZE),paper)") : makefile.index("endif") + 5]
print(block)

# %% [markdown]
# Fig. 3 uses `NS` (the disk numbers N), `DPHIS` (the Δφ) and `PACKINGS` (packings per cell,
# with per-N overrides `PACKINGS_<N>` at the paper size). `make -n` prints the commands a
# target would run without running them, so we can count the cells each size makes:


# %%
def dry_run(size):
    """The commands `make -C examples fig3 SIZE=size` would run (none is run)."""
    r = subprocess.run(
        [
            "make",
            "-n",
            "-C",
            str(EXAMPLES),
            "fig3",
            f"SIZE={size}",
            "OUT=out",
            "JAMCLI=jamcli",
            "CONFIGS=../configs",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    lines = r.stdout.replace("\\\n", " ").splitlines()  # join the continued lines
    return [" ".join(line.split()) for line in lines if "jamcli" in line]


for size in ("small", "paper"):
    cmds = dry_run(size)
    packs = [c for c in cmds if " pack " in c]
    counts = sorted(
        {
            (int(re.search(r"pack\.N=(\d+)", c)[1]), int(re.search(r"packings=(\d+)", c)[1]))
            for c in packs
        }
    )
    total = sum(int(re.search(r"packings=(\d+)", c)[1]) for c in packs)
    print(f"SIZE={size}: {len(packs)} cells, {total} packings; packings per N: {counts}")
print()
print("the chain of one cell (SIZE=small):")
chain = [c for c in dry_run("small") if c.split()[1] in ("pack", "modes", "deltac")]
print("\n".join(c for c in chain if "_30_1e-7." in c))

# %% [markdown]
# So `SIZE=paper` differs in three ways: the grid reaches N = 1920 and six Δφ (10⁻⁷ … 10⁻²)
# instead of N ≤ 240 and four; it has far more packings where they are cheap (100 at N = 60) and
# fewer where they are dear (5 at N = 1920); and every other target of the Makefile grows with
# it (`NLONG`, the Fig. 2c run lengths `FIG2C_NS`, the onset modes at N = 1920). The Makefile's
# own header gives the cost of each: about an hour on 2 cores for `SIZE=small`, about ten for
# `SIZE=paper`. The commands per cell are the same at both sizes.
#
# ## A small Fig. 3, computed here
#
# The same three commands per cell as the Makefile, on a grid this page can afford: N = 16
# and 32 at Δφ = 10⁻⁵ and 10⁻³, 4 packings each, with the Makefile's scene
# `configs/fig3.yaml` (springs, every mode, new contacts searched too).

# %%
os.chdir(tempfile.mkdtemp(prefix="jamcli-fig3-"))
NS = [16, 32]
DPHIS = ["1e-5", "1e-3"]
PACKINGS = 4
deltac_stores = []
for n in NS:
    for dphi in DPHIS:
        cell = f"{n}_{dphi}"
        jamcli(
            "pack", "-c", CONFIGS / "fig3.yaml", "--set", f"pack.N={n}",
            "--set", f"pack.dphi={dphi}", "--set", f"pack.packings={PACKINGS}",
            "--set", "pack.workers=1", "-q", "-o", f"pack_{cell}.zarr",
        )  # fmt: skip
        jamcli(
            "modes",
            f"pack_{cell}.zarr",
            "--set",
            "modes.workers=1",
            "-q",
            "-o",
            f"modes_{cell}.zarr",
        )
        jamcli(
            "deltac",
            f"modes_{cell}.zarr",
            "--set",
            "deltac.workers=1",
            "-q",
            "-o",
            f"deltac_{cell}.zarr",
        )
        deltac_stores.append(f"deltac_{cell}.zarr")

# %% [markdown]
# `jamcli scaling` pools the cells, one group per (N, Δφ), and fits the two power laws
# (weighted least squares in logs; the errors are scaled by √χ²_red):

# %%
jamcli("scaling", *deltac_stores, "-o", "scaling.zarr")

# %% [markdown]
# The fitted exponents are in the store's metrics, and the groups as arrays:

# %%
import xarray as xr  # noqa: E402

scaling = xr.open_zarr("scaling.zarr").load()
print(scaling)
fits = scaling.attrs["jamcli"]["metrics"]
for name in ("a", "lambda", "beta", "gamma"):
    print(f"{name:>6} = {fits[name]:.3f} ± {fits[name + '_err']:.3f}")

# %% [markdown]
# ## The two panels
#
# `jamcli plot` draws each store's natural figure, as `make -C examples fig3` does: from the
# deltac stores, P(δ_c) Δφ/N against δ_c N/Δφ (Fig. 3a); from the scaling store, ⟨δ_c⟩
# against N per Δφ and E* (Fig. 3b).

# %%
from IPython.display import Image, display  # noqa: E402

jamcli("plot", *deltac_stores, "-o", "fig3a.png")
jamcli("plot", "scaling.zarr", "-o", "fig3b.png")
display(Image("fig3a.png"))
display(Image("fig3b.png"))

# %% [markdown]
# ## What to expect at the paper's size
#
# With two N a factor 2 apart and four packings per cell the exponents above carry large
# errors, and N = 16 is far from the large-N limit; do not read physics into them. At
# `SIZE=paper` the same recipe gives the numbers of the [δ_c scaling report](../../deltac_scaling/)
# and the [reproduction report](../../reproduction/), where the exponents also depend on a
# convention: whether δ_c and E* are totals or per particle (see
# [the λ and β conventions](../../concepts/conventions/)).
#
# To run the real thing:
#
# ```sh
# make -C examples -j2 fig3               # SIZE=small: N = 30 … 240
# make -C examples -j2 SIZE=paper fig3    # N = 60 … 1920
# ```
#
# On a cluster, see [Run on a Dask cluster](../../how-to/dask-cluster/); to grow an ensemble
# in pieces, [Shard and merge an ensemble](../../how-to/shard-merge/).
