"""Join shards of one ensemble into a single store (``jamcli merge``).

Shards are stores of the same stage and schema whose configs agree on everything except what
selects the shard (``pack.seed``, ``pack.packings``, ``*.workers``). Arrays whose first
dimension is ``packing`` are concatenated in the order given; every other array must be
identical across shards. Duplicate seeds are refused.
"""

import time

import numpy as np

from .errors import UsageError
from .store import StoreWriter, input_ref, open_store

SHARD_KEYS = {"seed", "packings", "workers"}


def _strip(cfg):
    return {s: {k: v for k, v in body.items() if k not in SHARD_KEYS} for s, body in cfg.items()}


def merge_stores(paths, out, force=False):
    t0 = time.perf_counter()
    opened = [open_store(p) for p in paths]
    g0, m0 = opened[0]
    for p, (g, m) in zip(paths[1:], opened[1:]):
        if m["stage"] != m0["stage"]:
            raise UsageError(f"{p} is a `{m['stage']}` store, {paths[0]} is `{m0['stage']}`")
        if _strip(m["config"]) != _strip(m0["config"]):
            raise UsageError(f"{p} was made with a different config than {paths[0]}; only "
                             f"{', '.join(sorted(SHARD_KEYS))} may differ between shards")
        if set(g.array_keys()) != set(g0.array_keys()):
            raise UsageError(f"{p} holds different arrays than {paths[0]}")
    if "seed" in g0.array_keys():
        seeds = np.concatenate([g["seed"][:] for g, _ in opened])
        if len(np.unique(seeds)) != len(seeds):
            raise UsageError("shards overlap: some seeds appear twice")
    for name in sorted(g0.array_keys()):  # shared axes (mode, delta, …) must agree first
        if list(g0[name].metadata.dimension_names or [])[:1] != ["packing"]:
            for p, (g, _) in zip(paths[1:], opened[1:]):
                if not np.array_equal(g[name][...], g0[name][...], equal_nan=True):
                    raise UsageError(f"{p}: array `{name}` differs from {paths[0]}"
                                     + ("; shards of different mode counts cannot be joined: "
                                        "merge the pack shards and run `modes` on the result"
                                        if name == "mode" else ""))
    cfg = m0["config"]
    with StoreWriter(out, m0["stage"], cfg, [input_ref(p, m) for p, (_, m) in zip(paths, opened)],
                     force=force) as w:
        for name in sorted(g0.array_keys()):
            a0 = g0[name]
            dims = list(a0.metadata.dimension_names or [])
            if dims and dims[0] == "packing":
                data = np.concatenate([g[name][...] for g, _ in opened])
                chunks = (a0.chunks[0],) + tuple(a0.chunks[1:])
            else:
                data = a0[...]
                chunks = a0.chunks
            w.array(name, data, dims, chunks=chunks)
        metrics = {"merged_from": len(paths),
                   "shards": [m["metrics"] for _, m in opened]}
        w.finish(metrics, time.perf_counter() - t0)
    n = sum(g0["ok"].shape[0] if "ok" in g0.array_keys() else 0 for g0, _ in opened)
    return f"merge: {len(paths)} `{m0['stage']}` shards, {n} packings → {out}"
