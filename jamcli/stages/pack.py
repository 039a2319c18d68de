"""`pack` stage: an ensemble of MS disk packings at φ = φ_J + Δφ.

Sizes (``pack.sizes``): bidisperse 1:1.4 (the paper's, the default), a list or file of
diameters, or a distribution drawn per packing from its seed (``packing_diameters``).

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
from dataclasses import fields

import numpy as np

from ..errors import RunError
from ..physics.interactions.potentials import potential_id
from ..physics.packing.protocol import PackingFailed, Protocol, make_packing, packing_diameters
from .runner import Stage, Task

SCALARS = ("box", "phi", "phi_J", "energy", "pressure", "max_force")


def protocol_from(c):
    """The physics ``Protocol`` named by the ``pack`` config section (its knobs that the
    section sets; the others keep their defaults)."""
    return Protocol(**{f.name: getattr(c, f.name) for f in fields(Protocol) if f.name in c.raw})


def diameters_of(c, seed):
    """(N,) diameters of packing ``seed`` for the ``pack`` section ``c``; None for the default
    bidisperse sizes (the packer's own, so its packings stay what they were)."""
    s = c.sizes
    if s.kind == "bidisperse":
        return None
    return packing_diameters(s.kind, c.N, seed, s.values, s.width)


def one_packing(n, dphi, pot, seed, proto, diam=None):
    """Make one packing (diameters ``diam`` (N,), None: bidisperse); failures come back as a
    result with ``reason`` (never raised)."""
    t0 = time.perf_counter()
    try:
        extra = {} if diam is None else {"diameters": diam}
        res = make_packing(n, dphi, pot, seed, proto, **extra)
    except PackingFailed as exc:
        res = {
            "reason": str(exc),
            "attempts": getattr(exc, "attempts", 1),
            "attempt_failures": getattr(exc, "attempt_failures", [str(exc)]),
        }
    res["wall"] = time.perf_counter() - t0
    res["seed"] = seed
    if "positions" not in res:
        res.update(
            positions=np.full((n, 2), np.nan),
            diameters=packing_diameters("bidisperse", n, seed) if diam is None else diam,
            **{k: math.nan for k in SCALARS},
        )
    res.setdefault("reason", "")
    return res


def reasons(r):
    """The failed attempts' reasons of a result as a list of str (the checkpoint stores the
    list as a numpy array)."""
    return [str(x) for x in np.atleast_1d(r.get("attempt_failures", []))]


class Pack(Stage):
    """Tasks: one packing per seed. Error: the largest residual force and |Δφ/target − 1|."""

    name = "pack"
    fixed = ("packings", "seed", "workers")  # shards of one ensemble share their packings

    task_function = "one_packing"

    def prepare(self):
        c = self.c
        proto, pot = protocol_from(c), potential_id(c.potential)
        return [
            Task(f"seed-{s}", (c.N, c.dphi, pot, s, proto, diameters_of(c, s)))
            for s in range(c.seed, c.seed + c.packings)
        ]

    def reduce(self, w, results):
        c = self.c
        rs = [r for _, r in results]
        ok = np.array([r["reason"] == "" for r in rs])
        if not ok.any():
            results.discard()
            raise RunError(
                "no packing succeeded: "
                + "; ".join(f"seed {r['seed']}: {r['reason']}" for r in rs[:5])
            )
        M = len(rs)
        w.array(
            "positions",
            np.stack([r["positions"] for r in rs]),
            ("packing", "particle", "xy"),
            chunks=(1, c.N, 2),
        )
        w.array("diameters", np.stack([r["diameters"] for r in rs]), ("packing", "particle"))
        for k in SCALARS:
            w.array(k, np.array([float(r[k]) for r in rs]), ("packing",), chunks=(M,))
        w.array("seed", np.arange(c.seed, c.seed + M, dtype=np.int64), ("packing",), chunks=(M,))
        w.array("ok", ok, ("packing",), chunks=(M,))
        for k in ("n_contacts", "n_backbone"):
            w.array(k, np.array([int(r.get(k, -1)) for r in rs]), ("packing",), chunks=(M,))
        attempts = np.array([int(r.get("attempts", 1)) for r in rs], dtype=np.int64)
        w.array("attempts", attempts, ("packing",), chunks=(M,))
        self.restarted = int((attempts > 1).sum())
        good = [r for r, g in zip(rs, ok) if g]
        walls = np.array([r["wall"] for r in rs])
        return {
            "packings": M,
            "ok": int(ok.sum()),
            "failures": {str(r["seed"]): r["reason"] for r in rs if r["reason"]},
            "attempt_failures": {str(r["seed"]): reasons(r) for r in rs if reasons(r)},
            "attempts_max": int(attempts.max()),
            "max_force": max(r["max_force"] for r in good),
            "dphi_rel_error": max(abs((r["phi"] - r["phi_J"]) / c.dphi - 1.0) for r in good),
            "wall_per_packing_median": float(np.median(walls)),
            "wall_per_packing_max": float(walls.max()),
            "fire_steps_median": float(np.median([r.get("fire_steps", 0) for r in good])),
        }

    def summary(self, m, wall):
        c, M, ok, again = self.c, m["packings"], m["ok"], self.restarted
        return (
            f"pack: {ok}/{M} packings ok (N={c.N}, {c.potential}{sizes_text(c.sizes)}, "
            f"Δφ={c.dphi:g}){f', {M - ok} FAILED (see jamcli info)' if M - ok else ''}"
            f"{f', {again} restarted' if again else ''}; "
            f"max|F|={m['max_force']:.1e} ε/σ, |Δφ/target−1|≤{m['dphi_rel_error']:.1e}; "
            f"wall {wall:.2f} s (task median {m['wall_per_packing_median']:.2f} s per "
            f"packing) → {self.out}"
        )


def sizes_text(s):
    """', <the size distribution in a few words>' for the summary line ('' if bidisperse)."""
    if s.kind == "bidisperse":
        return ""
    if s.kind == "list":
        return f", {s.values.size} given diameters"
    return f", {s.kind} width {s.width:g}"


def run(cfg, out, force=False, quiet=False):
    """Run the stage; return the one-line summary."""
    return Pack(cfg, out, force, quiet).run()
