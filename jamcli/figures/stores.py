"""Each store's natural figure (``jamcli plot``): read the store, call ``figures.arrays``,
save it in the format the file's suffix names.

Stores are read here and only arrays go to ``figures.arrays``, which knows nothing about zarr.
``--packing`` is an index along the store's packing axis (0-based); a title names the packing
by its index in the modes store (the ``packing`` coordinate) where that differs.
"""

import warnings

import numpy as np

from ..errors import UsageError
from ..stages.common import bisection_metrics, pick_packings
from ..store.io import open_store


def _has(g, name):
    """Whether the store holds array ``name``; one whose metadata does not read counts as
    held (reading it then reports the damage in one line)."""
    try:
        return name in g
    except Exception:  # noqa: BLE001 - garbage metadata has no common error type
        return True


def _packing(g, meta, a):
    """Check packing index ``a`` of the store (0 … M−1) and that the packing has a result;
    return its label for a title."""
    stage = meta["stage"]
    M = g["positions" if stage in ("pack", "modes") else "present"].shape[0]
    pick_packings(np.array([a]), M)
    if _has(g, "ok") and not g["ok"][a]:
        key = str(int(g["seed"][a])) if stage == "pack" else str(a)
        why = (meta.get("metrics") or {}).get("failures", {}).get(key)
        good = np.flatnonzero(g["ok"][...]).tolist()
        raise UsageError(
            f"packing {a} failed in `{stage}` (ok = false"
            f"{': ' + why if why else ''}): it has no mechanically stable state to "
            f"draw; choose another --packing (ok: {', '.join(map(str, good))})"
        )
    if stage in ("pack", "modes") or not _has(g, "packing"):
        return f"packing {a}"
    q = int(g["packing"][a])
    return f"packing {a}" if q == a else f"packing {q} of the modes store (index {a} here)"


def _packing_fig(g, meta, packing, mode, af):
    m = packing
    label = _packing(g, meta, m)
    rattler = g["rattler"][m] if _has(g, "rattler") else None
    vec, title = None, label
    if mode is not None:
        if not _has(g, "vectors"):
            raise UsageError("--mode needs a modes store (this one holds no eigenvectors)")
        k = np.searchsorted(g["mode"][...], mode)
        if k >= g["mode"].shape[0] or g["mode"][k] != mode:
            raise UsageError(f"mode {mode} is not in this store")
        _check_present(g, m, k, mode)
        vec = g["vectors"][m, k]
        title += f", mode {mode} (ω = {g['omega'][m, k]:.4g} √(ε/m)/σ)"
    return af.packing_figure(
        g["positions"][m],
        g["diameters"][m],
        float(g["box"][m]),
        rattler=rattler,
        mode=vec,
        title=title,
    )


def _check_present(g, a, k, mode):
    """Refuse to draw an absent mode (one the packing does not have, see ``stages.modes``)."""
    if not g["present"][a, k]:
        raise UsageError(
            f"mode {mode} is absent in packing {a} (its backbone has fewer "
            "modes, or the packing failed): choose another --packing or --mode"
        )


def _effective_fig(g, meta, a, af):
    """ω_eff of packing ``a`` (first repeat) at a few energies, the median best overlap
    against E/E* (ε_p without E*), the density of states of ω_eff beside the harmonic one."""
    label = _packing(g, meta, a)
    if not np.isfinite(g["omega_eff"][...]).any():
        m = meta.get("metrics") or {}
        reasons = ", ".join(f"{n} {why}" for why, n in (m.get("flag_reasons") or {}).items())
        hint = (
            "; an escaped run left its basin: a lower perturb.energy keeps it there"
            if "escaped" in (m.get("flag_reasons") or {})
            else ""
        )
        raise UsageError(
            f"no run of this store was solved ({m.get('flagged', '?')} of "
            f"{m.get('runs', '?')} flagged{': ' + reasons if reasons else ''}): "
            f"it holds no effective modes to draw{hint}"
        )
    levels, run_level = g["level"][...], g["run_level"][...]
    have = g["present"][a]
    ov = np.where(g["present"][...][:, None, :], g["overlap"][...], np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: flagged runs
        per_run = np.nanmedian(ov, axis=2)  # (P, R)
        stats = np.array(
            [
                [f(per_run[:, run_level == lv]) for f in (np.nanmedian, np.nanmin, np.nanmax)]
                for lv in range(levels.size)
            ]
        )
    ratio = "energy_ratio" in g
    x_run = g["energy_ratio"][...] if ratio else g["energy"][...]
    x = np.array([np.median(x_run[:, run_level == lv]) for lv in range(levels.size)])
    first = [
        int(np.flatnonzero((run_level == lv) & (g["run_repeat"][...] == 0))[0])
        for lv in range(levels.size)
    ]
    oe = g["omega_eff"][a][first][:, have]
    shown = np.unique(np.linspace(0, levels.size - 1, min(levels.size, 4)).round().astype(int))
    label = r"$E/E^*$" if ratio else r"$\varepsilon_p$ [$\varepsilon$]"
    pc = meta["config"]["perturb"]
    return af.effective_figure(
        g["omega"][a][have],
        oe,
        x,
        x,
        stats[:, 0],
        stats[:, 1],
        stats[:, 2],
        label,
        shown.tolist(),
        title=f"{label}, {pc['contact']}, n = {pc['oscillations']} periods of ω_min",
    )


def _onset_fig(g, meta, packing, af):
    """δ_c^a against δ_c of a bisect perturb store: every packing's modes (``packing`` None)
    or one packing's; the error statistics are the ensemble's, computed as the perturb
    summary computes them (``bisection_metrics``), so the two print the same numbers."""
    dc, da = g["delta_c"][...], g["delta_ca"][...]
    P, K = dc.shape
    if packing is None:
        what = f"all {P} packing(s) × {K} mode(s)"
    else:
        what = f"{_packing(g, meta, packing)}, {K} mode(s)"
        dc, da = dc[packing], da[packing]
    m = bisection_metrics(g["delta_ca_error"][...])
    note = (
        f"ensemble of {P} packing(s), as in the perturb summary: "
        f"median {m['delta_ca_error_median']:.1e}, max {m['delta_ca_error_max']:.1e}"
    )
    if not (np.isfinite(dc) & np.isfinite(da) & (dc > 0) & (da > 0)).any():
        raise UsageError(f"no mode of {what} has both δ_c and δ_c^a: nothing to draw")
    return af.deltac_comparison_figure(
        dc, da, note=note, title=f"onset of nonharmonicity = first broken contact: {what}"
    )


def figure(stores, packing=None, mode=None):
    """(Figure, stage) for ``stores`` (one store, or several deltac stores). ``packing``: an
    index into the store's packings (None: the first; a bisect perturb store: all)."""
    from . import arrays as af

    opened = [open_store(s) for s in stores]
    stage = opened[0][1]["stage"]
    if len(opened) > 1 and {m["stage"] for _, m in opened} != {"deltac"}:
        raise UsageError("several stores can only be drawn together when all are deltac stores")
    g, meta = opened[0]
    a = 0 if packing is None else packing
    if stage == "perturb" and meta["config"]["perturb"].get("initial") == "thermal":
        raise UsageError(
            "a thermal perturb store holds running sums, not a figure: draw "
            "the store `jamcli effective` makes from it"
        )
    if stage in ("pack", "modes"):
        fig = _packing_fig(g, meta, a, mode, af)
    elif stage == "spectrum":
        label = _packing(g, meta, a)
        ks = g["mode"][...]
        k = 0 if mode is None else int(np.searchsorted(ks, mode))
        if k >= ks.size or (mode is not None and ks[k] != mode):
            raise UsageError(f"mode {mode} is not in this store (it holds {ks.tolist()})")
        _check_present(g, a, k, int(ks[k]))
        amp = g["amplitude"][a, k]
        order = np.argsort(amp)
        dc = float(g["delta_c"][a, k]) if _has(g, "delta_c") else None
        F = int(g["grid_size"][a])
        fig = af.spectrum_map_figure(
            amp[order],
            g["omega_grid"][a, :F],
            g["power"][a, k][order][:, :F],
            g["omega_harmonic"][a][np.isfinite(g["omega_harmonic"][a])],
            omega_k=float(g["omega"][a, k]),
            delta_c=dc,
            title=f"{label}, mode {int(ks[k])}, {meta['config']['perturb']['contact']}, "
            f"n = {meta['config']['perturb']['oscillations']}",
        )
    elif stage == "perturb" and _has(g, "delta_ca"):
        fig = _onset_fig(g, meta, packing, af)
    elif stage == "perturb":
        label = _packing(g, meta, a)
        have = g["present"][a]
        if not have.any():
            raise UsageError(
                f"none of the store's modes ({g['mode'][...].tolist()}) exists in "
                f"{label}: choose another --packing"
            )
        amp = g["amplitude"][a][have]
        order = np.argsort(amp[0])
        fig = af.harmonicity_figure(
            amp[0][order],
            g["A"][a][have][:, order],
            g["delta_nc"][a][have][:, order],
            g["mode"][...][have],
            title=rf"{label}: harmonicity $A_k^k$ and lost contacts "
            r"$\Delta N_c$",
        )
    elif stage == "effective":
        fig = _effective_fig(g, meta, a, af)
    elif stage == "deltac":
        groups = []
        for gg, mm in opened:
            pk = mm["config"]["pack"]
            groups.append({"N": pk["N"], "dphi": pk["dphi"], "delta_c": gg["delta_c"][...]})
        fig = af.deltac_distribution_figure(groups)
    elif stage == "scaling":
        groups = [
            {"N": n, "dphi": d, "delta_c_mean": m, "delta_c_err": s, "E_star": e, "E_star_err": se}
            for n, d, m, s, e, se in zip(
                g["N"][...],
                g["dphi"][...],
                g["mean_delta_c"][...],
                g["se_delta_c"][...],
                g["E_star"][...],
                g["se_E_star"][...],
            )
        ]
        fig = af.deltac_scaling_figure(groups)
    else:
        raise UsageError(f"no figure for `{stage}` stores")
    return fig, stage


def draw(stores, out, packing=None, mode=None):
    """Draw the figure for ``stores`` into ``out``, in the format its suffix names."""
    from . import arrays as af

    fig, stage = figure(stores, packing, mode)
    af.save(fig, out)
    return f"figure: {stage} → {out}"
