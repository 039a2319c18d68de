"""Each store's natural figure (``jamcli plot``): read the store, call ``array_figures``,
save a PNG.

Stores are read here and only arrays go to ``array_figures``, which knows nothing about zarr.
"""

import warnings

import numpy as np

from .errors import UsageError
from .store import open_store


def _packing_fig(g, packing, mode, af):
    m = packing
    if m >= g["positions"].shape[0]:
        raise UsageError(f"packing {m} out of range (the store holds "
                         f"{g['positions'].shape[0]})")
    names = list(g.array_keys())
    rattler = g["rattler"][m] if "rattler" in names else None
    vec, title = None, f"packing {m}"
    if mode is not None:
        if "vectors" not in names:
            raise UsageError("--mode needs a modes store (this one holds no eigenvectors)")
        k = np.searchsorted(g["mode"][...], mode)
        if k >= g["mode"].shape[0] or g["mode"][k] != mode:
            raise UsageError(f"mode {mode} is not in this store")
        _check_present(g, m, k, mode)
        vec = g["vectors"][m, k]
        title += f", mode {mode} (ω = {g['omega'][m, k]:.4g} √(ε/m)/σ)"
    return af.packing_figure(g["positions"][m], g["diameters"][m], float(g["box"][m]),
                                rattler=rattler, mode=vec, title=title)


def _check_present(g, a, k, mode):
    """Refuse to draw an absent mode (one the packing does not have, see ``stages.modes``)."""
    if not g["present"][a, k]:
        raise UsageError(f"mode {mode} is absent in packing {a} (its backbone has fewer "
                         "modes, or the packing failed): choose another --packing or --mode")


def _effective_fig(g, meta, a, af):
    """ω_eff of packing ``a`` (first repeat) at a few energies, the median best overlap
    against E/E* (ε_p without E*), the density of states of ω_eff beside the harmonic one."""
    if not 0 <= a < g["packing"].shape[0]:
        raise UsageError(f"packing {a} out of range (the store holds {g['packing'].shape[0]})")
    levels, run_level = g["level"][...], g["run_level"][...]
    have = g["present"][a]
    ov = np.where(g["present"][...][:, None, :], g["overlap"][...], np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: flagged runs
        per_run = np.nanmedian(ov, axis=2)  # (P, R)
        stats = np.array([[f(per_run[:, run_level == lv]) for f in
                           (np.nanmedian, np.nanmin, np.nanmax)] for lv in range(levels.size)])
    ratio = "energy_ratio" in g
    x_run = g["energy_ratio"][...] if ratio else g["energy"][...]
    x = np.array([np.median(x_run[:, run_level == lv]) for lv in range(levels.size)])
    first = [int(np.flatnonzero((run_level == lv) & (g["run_repeat"][...] == 0))[0])
             for lv in range(levels.size)]
    oe = g["omega_eff"][a][first][:, have]
    shown = np.unique(np.linspace(0, levels.size - 1, min(levels.size, 4)).round().astype(int))
    label = r"$E/E^*$" if ratio else r"$\varepsilon_p$ [$\varepsilon$]"
    pc = meta["config"]["perturb"]
    return af.effective_figure(g["omega"][a][have], oe, x, x, stats[:, 0], stats[:, 1],
                               stats[:, 2], label, shown.tolist(),
                               title=f"packing {int(g['packing'][a])}, {pc['contact']}, "
                                     f"n = {pc['oscillations']} periods of ω_min")


def draw(stores, out, packing=0, mode=None):
    """Draw the figure for ``stores`` (one store, or several deltac stores) into ``out``."""
    from . import array_figures as af

    opened = [open_store(s) for s in stores]
    stage = opened[0][1]["stage"]
    if len(opened) > 1 and {m["stage"] for _, m in opened} != {"deltac"}:
        raise UsageError("several stores can only be drawn together when all are deltac stores")
    g, meta = opened[0]
    a = packing
    if stage == "perturb" and meta["config"]["perturb"].get("initial") == "thermal":
        raise UsageError("a thermal perturb store holds running sums, not a figure: draw "
                         "the store `jamcli effective` makes from it")
    if stage in ("perturb", "spectrum") and not 0 <= a < g["amplitude"].shape[0]:
        raise UsageError(f"packing {a} out of range (the store holds "
                         f"{g['amplitude'].shape[0]})")
    if stage in ("pack", "modes"):
        fig = _packing_fig(g, packing, mode, af)
    elif stage == "spectrum":
        ks = g["mode"][...]
        k = 0 if mode is None else int(np.searchsorted(ks, mode))
        if k >= ks.size or (mode is not None and ks[k] != mode):
            raise UsageError(f"mode {mode} is not in this store (it holds {ks.tolist()})")
        _check_present(g, a, k, int(ks[k]))
        names = list(g.array_keys())
        amp = g["amplitude"][a, k]
        order = np.argsort(amp)
        dc = float(g["delta_c"][a, k]) if "delta_c" in names else None
        F = int(g["grid_size"][a])
        fig = af.spectrum_map_figure(
            amp[order], g["omega_grid"][a, :F], g["power"][a, k][order][:, :F],
            g["omega_harmonic"][a][np.isfinite(g["omega_harmonic"][a])],
            omega_k=float(g["omega"][a, k]), delta_c=dc,
            title=f"mode {int(ks[k])}, {meta['config']['perturb']['contact']}, "
                  f"n = {meta['config']['perturb']['oscillations']}")
    elif stage == "perturb":
        names = list(g.array_keys())
        if "delta_ca" in names:
            fig = af.deltac_comparison_figure(g["delta_c"][a], g["delta_ca"][a])
        else:
            have = g["present"][a]
            amp = g["amplitude"][a][have]
            order = np.argsort(amp[0])
            fig = af.harmonicity_figure(amp[0][order], g["A"][a][have][:, order],
                                           g["delta_nc"][a][have][:, order],
                                           g["mode"][...][have])
    elif stage == "effective":
        fig = _effective_fig(g, meta, a, af)
    elif stage == "deltac":
        groups = []
        for gg, mm in opened:
            pk = mm["config"]["pack"]
            groups.append({"N": pk["N"], "dphi": pk["dphi"], "delta_c": gg["delta_c"][...]})
        fig = af.deltac_distribution_figure(groups)
    elif stage == "scaling":
        groups = [{"N": n, "dphi": d, "delta_c_mean": m, "delta_c_err": s, "E_star": e,
                   "E_star_err": se} for n, d, m, s, e, se in zip(
            g["N"][...], g["dphi"][...], g["mean_delta_c"][...], g["se_delta_c"][...],
            g["E_star"][...], g["se_E_star"][...])]
        fig = af.deltac_scaling_figure(groups)
    else:
        raise UsageError(f"no figure for `{stage}` stores")
    af.save(fig, out)
    return f"figure: {stage} → {out}"
