"""Join shards of one ensemble into a single store (``jamcli merge``).

Shards are stores of the same stage and schema whose configs agree on everything except what
selects the shard (``pack.seed``, ``pack.packings``, ``*.workers``). Shards are ordered by
their first seed; arrays whose first dimension is ``packing`` are concatenated in that order,
every other array must be identical across shards, except that `modes` shards computed
with ``select: all`` may hold different numbers of modes (packings with different rattler
counts): the merged store holds as many as the largest, the others padded as the modes stage
pads them (ω NaN, ê 0), so it equals the store one run over all packings makes. A seed in
two shards is refused (naming it). The merged provenance holds the total ``pack.packings``
with ``pack.seed`` the first seed, and ``metrics.seeds`` every seed (not always contiguous).
"""

import time

import numpy as np

from ..errors import UsageError
from ..stages.registry import mergeable
from .io import StoreWriter, check_disjoint_seeds, input_ref, open_store, seeds_of

SHARD_KEYS = {"seed", "packings", "workers"}
# The stages whose shards merge (``StageSpec.mergeable``) are those whose stores are one row
# per packing and nothing else along other axes. A `deltac` store also holds P(δ_c), a
# statistic of its whole ensemble: merge the `modes` shards and run `deltac` on the merged one.


#: Value of an absent mode (a packing with fewer modes than the ensemble's most) in a `modes`
#: store, as the modes stage writes it: NaN, zero eigenvectors.
ABSENT_MODE = {"vectors": 0.0, "present": False}


def _common_modes(opened):
    """The merged mode axis of `modes` shards computed with ``select: all``: each holds
    1 … K_i, the merged store 1 … max K_i. None if the mode arrays are not such prefixes."""
    ms = [g["mode"][...] for _, g, _ in opened]
    longest = max(ms, key=len)
    return longest if all(np.array_equal(m, longest[: m.size]) for m in ms) else None


def _pad_modes(data, k, name):
    """Pad the mode axis (1) of (M, K_i, …) ``data`` to ``k`` with the absent-mode value."""
    pad = [(0, 0)] * data.ndim
    pad[1] = (0, k - data.shape[1])
    # an absent mode is NaN in float arrays, False in flags (``present``, ``degenerate``)
    absent = ABSENT_MODE.get(name, False if data.dtype == np.bool_ else np.nan)
    return np.pad(data, pad, constant_values=absent)


def _strip(cfg):
    return {s: {k: v for k, v in body.items() if k not in SHARD_KEYS} for s, body in cfg.items()}


def _differences(a, b):
    """'section.key a vs b' for every key whose value differs between configs ``a``, ``b``."""
    keys = sorted({(s, k) for c in (a, b) for s, body in c.items() for k in body})
    missing = "(absent)"
    return [
        f"{s}.{k} {a.get(s, {}).get(k, missing)!r} vs {b.get(s, {}).get(k, missing)!r}"
        for s, k in keys
        if a.get(s, {}).get(k, missing) != b.get(s, {}).get(k, missing)
    ]


def merge_stores(paths, out, force=False):
    """Merge the shard stores at ``paths`` into ``out``; return the summary line."""
    t0 = time.perf_counter()
    opened = [(p, *open_store(p)) for p in paths]
    _, g0, m0 = opened[0]
    for p, g, m in opened[1:]:
        if m["stage"] != m0["stage"]:
            raise UsageError(f"{p} is a `{m['stage']}` store, {paths[0]} is `{m0['stage']}`")
        diff = _differences(_strip(m0["config"]), _strip(m["config"]))
        if diff:
            raise UsageError(
                f"{p} was made with a different config than {paths[0]}: "
                f"{'; '.join(diff)}; only {', '.join(sorted(SHARD_KEYS))} may "
                "differ between shards"
            )
        if set(g.array_keys()) != set(g0.array_keys()):
            raise UsageError(f"{p} holds different arrays than {paths[0]}")
    if m0["stage"] not in mergeable():
        raise UsageError(
            f"{paths[0]} is a `{m0['stage']}` store; merge joins "
            f"{' and '.join(mergeable())} shards (merge the `modes` shards and run "
            "later stages on the merged store)"
        )
    seeds = [seeds_of(g, m) for _, g, m in opened]
    check_disjoint_seeds(paths, seeds)
    order = sorted(range(len(opened)), key=lambda i: (int(seeds[i][0]) if seeds[i].size else 0, i))
    opened = [opened[i] for i in order]
    all_seeds = np.concatenate([seeds[i] for i in order])
    _, g0, m0 = opened[0]
    total = int(all_seeds.size)
    cfg = {s: dict(body) for s, body in m0["config"].items()}
    if "pack" in cfg:
        cfg["pack"].update(packings=total, seed=int(all_seeds[0]))
    inputs = [input_ref(p, m) for p, _, m in opened]
    modes = _common_modes(opened) if m0["stage"] == "modes" else None
    with StoreWriter(out, m0["stage"], cfg, inputs, force=force) as w:
        for name in sorted(g0.array_keys()):
            a0 = g0[name]
            dims = list(a0.metadata.dimension_names or [])
            if dims and dims[0] == "packing":
                parts = [g[name][...] for _, g, _ in opened]
                if modes is not None and dims[1:2] == ["mode"]:
                    parts = [_pad_modes(x, modes.size, name) for x in parts]
                data = np.concatenate(parts)
            elif name == "mode" and modes is not None:
                data = modes
            else:
                data = a0[...]
                for p, g, _ in opened[1:]:
                    if not np.array_equal(g[name][...], data, equal_nan=True):
                        why = (
                            "the shards hold different modes"
                            if name == "mode"
                            else "it is a statistic of the whole ensemble"
                        )
                        raise UsageError(
                            f"{p}: array `{name}` differs from {opened[0][0]} "
                            f"({why}): merge the shards of the stage before "
                            f"`{m0['stage']}` and run it on the merged store"
                        )
            w.array(name, data, dims, chunks=a0.chunks)
        ok = int(np.sum(w.group["ok"][...]))
        metrics = {
            "merged_from": len(paths),
            "packings": total,
            "ok": ok,
            "seeds": all_seeds.tolist(),
            "seeds_contiguous": bool(np.all(np.diff(all_seeds) == 1)),
            "shards": [m["metrics"] for _, _, m in opened],
        }
        w.finish(metrics, time.perf_counter() - t0)
    return f"merge: {len(paths)} `{m0['stage']}` shards, {total} packings ({ok} ok) → {out}"
