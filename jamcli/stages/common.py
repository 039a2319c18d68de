"""Helpers shared by the stages: reading packings from an upstream store, failure bookkeeping."""

from pathlib import Path

import numpy as np

from ..errors import UsageError
from ..store.slices import StoreSlice, columns

#: Arrays describing the packings, copied into every downstream store so a stage needs only
#: its direct input.
PACKING_ARRAYS = ("positions", "diameters", "box", "phi", "phi_J", "seed")


def read_packings(g):
    """Dict of the packing arrays of store group ``g`` (numpy, loaded)."""
    return {k: g[k][...] for k in PACKING_ARRAYS + ("ok",)}


def vector_slices(path, meta):
    """``slices(m, mask)``: the ``StoreSlice`` of packing m's vectors at the modes ``mask``
    (bool (K,) or column indices) of the modes store at ``path`` (``meta`` its attributes):
    a task reads them where it runs, so the driver never holds an ensemble's vectors."""
    src = (str(Path(path).resolve()), meta["id"])

    def slices(m, mask):
        cols = columns(mask) if np.asarray(mask).dtype == bool else np.asarray(mask, np.int64)
        return StoreSlice(*src, "vectors", int(m), cols)

    return slices


def copy_packings(w, pk):
    """Write the packing arrays ``pk`` (from ``read_packings``) into StoreWriter ``w``."""
    M, N = pk["diameters"].shape
    w.array("positions", pk["positions"], ("packing", "particle", "xy"), chunks=(1, N, 2))
    w.array("diameters", pk["diameters"], ("packing", "particle"), chunks=(1, N))
    for k in ("box", "phi", "phi_J", "seed"):
        w.array(k, pk[k], ("packing",), chunks=(M,))


def pick_packings(idx, m):
    """Packing indices of a parsed selection (``config.parse_packings``: None for all, else
    sorted 0-based indices), checked against the ``m`` packings of a store."""
    if idx is None:
        return np.arange(m)
    if idx.size and (idx[0] < 0 or idx[-1] >= m):
        raise UsageError(
            f"packing index {idx[-1] if idx[-1] >= m else idx[0]} out of range: "
            f"the store holds {m} packing(s), indices 0 … {m - 1}"
        )
    return idx


def worst(values, default=float("nan")):
    """Largest finite value (NaN if none): the error metric an ensemble reports."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else default


def bisection_metrics(err):
    """The bisection's error |δ_c^a/δ_c − 1| over the finite entries of ``err`` (δ_c^a/δ_c − 1,
    any shape): max, median and 0.5/0.9/0.99 quantiles, as the perturb summary and its
    figure (``jamcli plot``) report them."""
    ae = np.abs(np.asarray(err, float))
    ae = ae[np.isfinite(ae)]
    return dict(
        delta_ca_error_max=worst(ae),
        delta_ca_error_median=float(np.median(ae)) if ae.size else np.nan,
        delta_ca_error_quantiles=np.quantile(ae, [0.5, 0.9, 0.99]).tolist() if ae.size else [],
    )


def codes_attr(members):
    """{name: code} of IntEnum ``members`` (lower-case names): the ``codes`` attribute a store
    keeps beside an array of such codes."""
    return {m.name.lower(): int(m) for m in members}


def write_flags(w, reason, dims, chunks, legend):
    """Write ``flag`` (reason ≠ 0) and ``flag_reason`` (int8 ``FlagReason`` codes) of a stage's
    runs into StoreWriter ``w``, with the attributes ``legend`` {code: text} (``legend``
    {FlagReason: text}) and ``codes`` {name: code} of the reasons the stage can give."""
    w.array("flag", reason != 0, dims, chunks=chunks)
    arr = w.array("flag_reason", reason, dims, chunks=chunks)
    arr.attrs["legend"] = {str(int(k)): v for k, v in legend.items()}
    arr.attrs["codes"] = codes_attr(legend)


def flag_counts(reason, legend):
    """{short reason: count} of the flagged runs (codes ≠ 0 that occur), the short reason
    being the legend text before its colon."""
    return {
        legend[k].split(":")[0]: int((reason == k).sum())
        for k in legend
        if k and (reason == k).any()
    }


def flagged_text(m, what="FLAGGED"):
    """' (n FLAGGED: reason count, …)' of a stage's metrics ``m``, '' when nothing is."""
    if not m["flagged"]:
        return ""
    why = ", ".join(f"{n} {k}" for k, n in m["flag_reasons"].items())
    return f" ({m['flagged']} {what}: {why})"


def chosen_ms_packings(g, c, path):
    """The packings of ``c.packings`` (a ``perturb`` section) that are MS in the store group
    ``g`` at ``path`` (list of store indices); refuses an empty choice."""
    packs = [p for p in pick_packings(c.packings, g["ok"].shape[0]) if g["ok"][p]]
    if not packs:
        raise UsageError(f"{path}: none of the chosen packings is mechanically stable")
    return packs


def check_user_step(c, packs, omega_max):
    """Refuse a user's step ``c.dt`` beyond the integrator's stability limit for any packing
    (ω_max (P,) [1/time] of ``packs``): refused, not run. No-op for the automatic step."""
    from ..physics.dynamics.integrators import check_step

    if not c.dt:
        return
    for p, om in zip(packs, omega_max):
        try:
            check_step(c.dt, float(om), c.integrator)
        except ValueError as exc:
            raise UsageError(f"perturb.dt: {exc} (packing {p})") from None


def open_deltac_of(stage, deltac_path, modes_meta):
    """The deltac store at ``deltac_path`` opened by ``stage`` (``Stage.open``: recorded as an
    input), refused unless it was computed from the modes store whose metadata is
    ``modes_meta``."""
    gd, md = stage.open(deltac_path, "deltac")
    if md["inputs"][0]["id"] != modes_meta["id"]:
        raise UsageError(
            f"{deltac_path} was computed from another modes store "
            f"(id {md['inputs'][0]['id']}, not {modes_meta['id']})"
        )
    return gd


def packing_geometry(g, p):
    """(positions (N, 2) [σ], box side L [σ], diameters (N,) [σ]) of packing ``p`` of a pack
    or modes store ``g`` (a zarr group or a dict of its arrays): the first three arguments of
    every physics call, in their one order."""
    return g["positions"][p], float(g["box"][p]), g["diameters"][p]
