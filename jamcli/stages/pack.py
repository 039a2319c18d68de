"""`pack` stage: an ensemble of MS bidisperse disk packings at φ = φ_J + Δφ.

Packings with seeds seed … seed+M−1 are made in parallel; each is independent, so large
ensembles can be made in shards (disjoint seed ranges, by separate processes or machines) and
joined with ``jamcli merge``. A packing that fails (no convergence, not jammed, hypostatic) is
kept in the store with ``ok = false`` and its reason in ``metrics.failures``. Each packing
restarts from fresh random positions derived from (seed, attempt) when an attempt fails
(``Protocol.max_attempts`` in all); ``attempts`` (M,) records how many it took and
``metrics.attempt_failures`` the reasons of the failed attempts, by seed.
"""

import math
import time

import numpy as np

from ..errors import RunError
from ..physics.potentials import potential_id
from ..physics.protocol import PackingFailed, Protocol, bidisperse_diameters, make_packing
from ..store import Checkpoint, StoreWriter, fingerprint
from ..tasks import run_tasks

SCALARS = ("box", "phi", "phi_J", "energy", "pressure", "max_force")


def protocol_from(c):
    """The physics ``Protocol`` named by the ``pack`` config section."""
    return Protocol(phi_init=c.phi_init, dphi_step=c.dphi_step, dphi_ref=c.dphi_ref,
                    dphi_rtol=c.dphi_rtol, fire_ftol=c.fire_ftol, ftol=c.ftol,
                    max_fire_steps=c.max_fire_steps, max_attempts=c.max_attempts)


def one_packing(n, dphi, pot, seed, proto):
    """Make one packing; failures come back as a result with ``reason`` (never raised)."""
    t0 = time.perf_counter()
    try:
        res = make_packing(n, dphi, pot, seed, proto)
    except PackingFailed as exc:
        res = {"reason": str(exc), "attempts": getattr(exc, "attempts", 1),
               "attempt_failures": getattr(exc, "attempt_failures", [str(exc)])}
    res["wall"] = time.perf_counter() - t0
    res["seed"] = seed
    if "positions" not in res:
        res.update(positions=np.full((n, 2), np.nan), diameters=bidisperse_diameters(n),
                   **{k: math.nan for k in SCALARS})
    res.setdefault("reason", "")
    return res


def reasons(r):
    """The failed attempts' reasons of a result as a list of str (the checkpoint stores the
    list as a numpy array)."""
    return [str(x) for x in np.atleast_1d(r.get("attempt_failures", []))]


def run(cfg, out, force=False, quiet=False):
    """Run the stage; return the one-line summary."""
    c = cfg.pack
    t0 = time.perf_counter()
    pot = potential_id(c.potential)
    proto = protocol_from(c)
    seeds = list(range(c.seed, c.seed + c.packings))
    section = cfg.as_dict()["pack"]
    key = {"stage": "pack", "config": {k: v for k, v in section.items()
                                       if k not in ("packings", "seed", "workers")}}
    with StoreWriter(out, "pack", {"pack": section}, force=force) as w:
        ckpt = Checkpoint(out, fingerprint(key))
        tasks = [(f"seed-{s}", (c.N, c.dphi, pot, s, proto)) for s in seeds]
        run_tasks(one_packing, tasks, ckpt, c.workers, quiet, desc="pack")
        rs = [ckpt.load(name) for name, _ in tasks]
        ok = np.array([r["reason"] == "" for r in rs])
        if not ok.any():
            ckpt.clear()
            raise RunError("no packing succeeded: " + "; ".join(
                f"seed {r['seed']}: {r['reason']}" for r in rs[:5]))
        M = len(rs)
        w.array("positions", np.stack([r["positions"] for r in rs]),
                ("packing", "particle", "xy"), chunks=(1, c.N, 2))
        w.array("diameters", np.stack([r["diameters"] for r in rs]), ("packing", "particle"))
        for k in SCALARS:
            w.array(k, np.array([float(r[k]) for r in rs]), ("packing",), chunks=(M,))
        w.array("seed", np.array(seeds, dtype=np.int64), ("packing",), chunks=(M,))
        w.array("ok", ok, ("packing",), chunks=(M,))
        w.array("n_contacts", np.array([int(r.get("n_contacts", -1)) for r in rs]),
                ("packing",), chunks=(M,))
        w.array("n_backbone", np.array([int(r.get("n_backbone", -1)) for r in rs]),
                ("packing",), chunks=(M,))
        attempts = np.array([int(r.get("attempts", 1)) for r in rs], dtype=np.int64)
        w.array("attempts", attempts, ("packing",), chunks=(M,))
        good = [r for r, g in zip(rs, ok) if g]
        dphi_err = max(abs((r["phi"] - r["phi_J"]) / c.dphi - 1.0) for r in good)
        walls = np.array([r["wall"] for r in rs])
        metrics = {
            "packings": M, "ok": int(ok.sum()),
            "failures": {str(r["seed"]): r["reason"] for r in rs if r["reason"]},
            "attempt_failures": {str(r["seed"]): reasons(r) for r in rs if reasons(r)},
            "attempts_max": int(attempts.max()),
            "max_force": max(r["max_force"] for r in good),
            "dphi_rel_error": dphi_err,
            "wall_per_packing_median": float(np.median(walls)),
            "wall_per_packing_max": float(walls.max()),
            "fire_steps_median": float(np.median([r.get("fire_steps", 0) for r in good])),
        }
        wall = time.perf_counter() - t0
        w.finish(metrics, wall, runtime=ckpt.runtime)
        ckpt.clear()
    nfail = M - int(ok.sum())
    return (f"pack: {int(ok.sum())}/{M} packings ok (N={c.N}, {c.potential}, "
            f"Δφ={c.dphi:g}){f', {nfail} FAILED (see jamcli info)' if nfail else ''}"
            f"{f', {int((attempts > 1).sum())} restarted' if (attempts > 1).any() else ''}; "
            f"max|F|={metrics['max_force']:.1e} ε/σ, |Δφ/target−1|≤{dphi_err:.1e}; "
            f"wall {wall:.2f} s ({metrics['wall_per_packing_median']:.2f} s/packing) → {out}")
