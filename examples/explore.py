"""A study read back with xarray: P(δ_c) from a deltac store, ⟨A_k^k⟩ against δ from a perturb
store. Axis labels come from the stores' own long_name and units attributes.

Usage: python examples/explore.py DELTAC.zarr PERTURB.zarr [FIG.png]
e.g. after `make demo`: python examples/explore.py demo-out/deltac.zarr demo-out/perturb.zarr
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import xarray as xr  # noqa: E402

deltac, perturb = xr.open_zarr(sys.argv[1]), xr.open_zarr(sys.argv[2])
fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
edges = deltac.hist_edges.values
density = deltac.hist_density.where(deltac.hist_density > 0)  # empty bins left out
left.loglog((edges[1:] * edges[:-1]) ** 0.5, density, "o-")  # at the bins' geometric centres
left.set(xlabel=f"δ_c [{deltac.hist_edges.units}]", ylabel=f"P(δ_c) [{density.units}]")
mean_a = perturb.A.mean("packing")  # ⟨A_k^k⟩ over the packings (absent modes are NaN, skipped)
mean_a.plot.line(x="delta", hue="mode", xscale="log", marker="o", ax=right)
dc = deltac.delta_c.where(deltac.delta_c < float("inf"))  # present modes whose contacts change
print(f"⟨δ_c⟩ = {float(dc.mean()):.4g} {dc.units} over {int(dc.count())} (packing, mode) pairs")
print(mean_a.to_pandas().to_string(float_format="{:.4f}".format))
fig.savefig(sys.argv[3] if len(sys.argv) > 3 else "explore.png")
