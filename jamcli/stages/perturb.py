"""`perturb` stage: constant-energy response to a displacement δ along eigenmode ê_k.

R(0) = R⁰ + δ ê_k (rattlers removed), zero velocities, then Newton's equations at constant
energy for n periods T_k = 2π/ω_k (an exact whole number of steps per period). Measured on the
fly (``physics.nve``): the harmonicity A_k^k (paper Eq. 4), ⟨N_c⟩_t and ΔN_c = N_c⁰ − ⟨N_c⟩_t,
whether and when (in periods) the contact network first changed, and the energy error
max|E(t) − E₀|/E₀, which is the stage's error measure: runs above ``energy_tol`` are flagged.
Optionally δ_c^a(k) by bisection, compared with the analytic δ_c(k) of a deltac store.
Trajectory samples ΔR(t) are stored only when ``record`` is set (for a power spectrum).
A run whose displacements grow beyond half the box (a perturbation energy far above the
packing's own, which melts it) is kept as NaN with ``escaped`` and ``flag`` set.
Only the present modes of each packing are run (``present`` (P, K), from the modes store; see
``stages.modes``): an absent mode's results are NaN (``changed``, ``escaped``, ``flag`` false)
and it enters no count, error or flag. Amplitudes are checked before any task starts: δ must
be positive and finite, and (one-sided) move no disk by L/4 or more (``check_reach``).
"""

import time

import numpy as np

from ..config import delta_grid, parse_select
from ..errors import UsageError
from ..physics.nve import (
    FLAG_REASONS,
    LeftBasin,
    System,
    check_step,
    flag_reasons,
    run_batch,
)
from ..physics.potentials import potential_id
from ..physics.threshold import bisect_delta_c
from ..store import Checkpoint, StoreWriter, fingerprint, input_ref, open_store
from ..tasks import run_tasks
from .common import pick_packings, worst

#: modes per task: one task = one checkpoint unit and one SIMD-batched run.
MODES_PER_TASK = 16
RESULTS = ("A", "nc_mean", "changed", "t_change", "energy_error", "dt", "steps_per_period",
           "refinements")


def one_task(R0, diam, L, pot, c, vectors, rattler, omega, amp, omega_max, delta_c):
    """All amplitudes of a few modes of one packing. vectors (k, N, 2); amp (k, D) [σ]."""
    t0 = time.perf_counter()
    keep = ~rattler
    modes = vectors[:, keep, :]
    k, D = amp.shape
    lanes = np.repeat(np.arange(k), D)

    def batch(sel):
        return run_batch(R0, diam, L, pot, c["contact"], modes[lanes[sel]], omega[lanes[sel]],
                         amp.ravel()[sel], c["oscillations"], omega_max,
                         integrator=c["integrator"], dt=c["dt"] or None,
                         phase_tol=c["phase_tol"], energy_tol=c["energy_tol"],
                         record=c["record"])

    escaped = np.zeros(k * D, bool)
    try:
        res = batch(np.arange(k * D))
    except LeftBasin:
        # some run left its basin (the perturbation melted the packing): run lanes one by
        # one and keep the others; the escaped ones are NaN and flagged (all of them may be)
        parts = []
        for b in range(k * D):
            try:
                parts.append(batch(np.array([b])))
            except LeftBasin:
                escaped[b] = True
                parts.append(None)
        ref = next((r for r in parts if r is not None), None)
        nc0 = ref["nc0"] if ref is not None else System(R0, diam, L, pot, c["contact"]).nc0
        res = {"nc0": nc0}
        for name in RESULTS:
            res[name] = np.array([np.nan if r is None else r[name][0] for r in parts])
        res["changed"] = np.array([True if r is None else r["changed"][0] for r in parts])
        if c["record"]:
            res["samples"] = [np.zeros((1, modes.shape[1], 2)) if r is None else
                              r["samples"][0] for r in parts]
            res["sample_dt"] = np.array([1.0 if r is None else r["sample_dt"][0]
                                         for r in parts])
    out = {name: np.asarray(res[name]).reshape(k, D) for name in RESULTS}
    out["escaped"] = escaped.reshape(k, D)
    out["nc0"] = res["nc0"]
    if c["record"]:
        for b, s in enumerate(res["samples"]):
            out[f"samples_{b // D}_{b % D}"] = s
        out["sample_dt"] = np.asarray(res["sample_dt"]).reshape(k, D)
    if c["bisect"]:
        # the bracket starts around 1.1 δ_c so that no bisection point sits on δ_c itself;
        # δ_c^a is the geometric centre of the final bracket [lo, hi] (hi/lo − 1 ≤ rtol)
        guess = 1.1 * delta_c if np.all(np.isfinite(delta_c)) else None
        bis = bisect_delta_c(R0, diam, L, pot, modes, omega, omega_max,
                             n_b=c["bisect_oscillations"], rtol=c["bisect_rtol"],
                             guess=guess, integrator=c["integrator"])
        out["delta_ca"] = np.sqrt(bis["lo"] * bis["delta_ca"])
    out["wall"] = time.perf_counter() - t0
    return out


def check_reach(vectors, amp, L, packing, modes):
    """Refuse (exit 2) amplitudes whose start R⁰ + δ ê_k moves a disk by L/4 or more.

    A one-sided run follows the contacts on a neighbour list built at R⁰ with a skin; it is
    valid while every disk stays within skin/2 of R⁰, and the skin is at most about half the
    box (``physics.nve``), so such a start cannot be run. vectors (k, N, 2), amp (k, D) [σ].
    """
    reach = np.sqrt((vectors * vectors).sum(axis=2)).max(axis=1)  # max_i |ê_k,i|
    move = amp * reach[:, None]
    if np.any(move >= 0.25 * L):
        k, d = np.unravel_index(int(np.argmax(move >= 0.25 * L)), move.shape)
        raise UsageError(f"perturb.delta: δ = {amp[k, d]:.3g} σ moves a disk of packing "
                         f"{packing} by {move[k, d]:.3g} σ along mode {modes[k]}, beyond a "
                         f"quarter of its box (L/4 = {0.25 * L:.3g} σ), the most a run can "
                         f"follow; use δ < {0.25 * L / reach[k]:.3g} σ for that mode")


def run(cfg, modes_path, out, deltac_path=None, force=False, quiet=False):
    """Run the stage; return the summary text."""
    t0 = time.perf_counter()
    g, meta = open_store(modes_path, "modes")
    c = cfg.as_dict()["perturb"]
    pot = potential_id(meta["config"]["pack"]["potential"])
    M = g["ok"].shape[0]
    packs = [p for p in pick_packings(c["packings"], M) if g["ok"][p]]
    if not packs:
        raise UsageError(f"{modes_path}: none of the chosen packings is mechanically stable")
    stored = g["mode"][...]
    want = parse_select(c["modes"])
    want = stored if want is None else want
    missing = np.setdiff1d(want, stored)
    if missing.size:
        raise UsageError(f"mode(s) {missing[:5].tolist()} are not in {modes_path} (it holds "
                         f"{stored.size} modes); rerun `modes` with them in modes.select")
    col = np.searchsorted(stored, want)
    present = g["present"][...][np.ix_(packs, col)]  # (P, K): the mode exists in the packing
    held = present.any(axis=0)
    if c["modes"] == "all":  # all the modes the chosen packings have, not the others' padding
        want, col, present, held = want[held], col[held], present[:, held], held[held]
    if not held.all():
        counts = np.unique(g["n_modes"][...][packs])
        have = f"{counts[0]}" if counts.size == 1 else f"{counts[0]} to {counts[-1]}"
        raise UsageError(f"mode(s) {want[~held][:5].tolist()} exist in none of the chosen "
                         f"packings (they have {have} modes)")
    kind, grid = delta_grid(c["delta"])
    inputs = [input_ref(modes_path, meta)]
    delta_c = None
    if deltac_path is not None or kind != "absolute" or c["bisect"]:
        if deltac_path is None:
            raise UsageError("this scene needs δ_c (a ratio/offset δ grid or bisect): "
                             "pass --deltac DELTAC.zarr")
        gd, md = open_store(deltac_path, "deltac")
        if md["inputs"][0]["id"] != meta["id"]:
            raise UsageError(f"{deltac_path} was computed from another modes store "
                             f"(id {md['inputs'][0]['id']}, not {meta['id']})")
        delta_c = gd["delta_c"][...][:, np.searchsorted(gd["mode"][...], want)]
        inputs.append(input_ref(deltac_path, md))
    P, K, D = len(packs), want.size, grid.size
    amp = np.empty((P, K, D))
    for a, p in enumerate(packs):
        if kind == "absolute":
            amp[a] = grid[None, :]
        else:
            dc = delta_c[p][:, None]
            amp[a] = dc * grid[None, :] if kind == "ratio" else dc + grid[None, :]
    amp[~present] = np.nan  # absent modes are not run
    bad = present[:, :, None] & ~(np.isfinite(amp) & (amp > 0))
    if bad.any():
        a, k, d = (int(i[0]) for i in np.nonzero(bad))
        raise UsageError(f"some amplitudes δ are not positive and finite (first: packing "
                         f"{packs[a]}, mode {want[k]}, δ = {amp[a, k, d]:g}; δ − δ_c ≤ 0, or "
                         "a mode whose contacts never change); adjust perturb.delta")
    omega_all = g["omega"][...]
    if c["dt"]:
        for p in packs:  # a step beyond the stability limit is refused, never run
            try:
                check_step(c["dt"], float(np.sqrt(g["lambda_max"][p])), c["integrator"])
            except ValueError as exc:
                raise UsageError(f"perturb.dt: {exc} (packing {p})") from None
    tasks, columns = [], {}
    vec = g["vectors"]
    for a, p in enumerate(packs):
        omega_max = float(np.sqrt(g["lambda_max"][p]))
        have = np.flatnonzero(present[a])
        for k0 in range(0, have.size, MODES_PER_TASK):
            ks = have[k0:k0 + MODES_PER_TASK]
            dc = delta_c[p][ks] if delta_c is not None else np.full(ks.size, np.nan)
            name = f"p{p}-k{ks[0]}"
            columns[name] = (a, ks)
            tasks.append((name, (
                g["positions"][p], g["diameters"][p], float(g["box"][p]), pot, c,
                np.stack([vec[p, col[k]] for k in ks]), g["rattler"][p],
                omega_all[p, col[ks]], amp[a, ks], omega_max, dc)))
    if c["contact"] == "one-sided":
        for name, args in tasks:
            check_reach(args[5], args[8], args[2], packs[columns[name][0]],
                        want[columns[name][1]])
    section = dict(c)
    config = {**meta["config"], "perturb": section}
    key = {"stage": "perturb", "inputs": [i["id"] for i in inputs],
           "config": {k: v for k, v in section.items() if k != "workers"}}
    with StoreWriter(out, "perturb", config, inputs, force=force) as w:
        ckpt = Checkpoint(out, fingerprint(key))
        run_tasks(one_task, tasks, ckpt, c["workers"], quiet, desc="perturb")
        res = {name: np.full((P, K, D), np.nan) for name in RESULTS}
        res["changed"] = np.zeros((P, K, D), bool)
        escaped = np.zeros((P, K, D), bool)
        nc0 = np.full(P, -1, np.int64)  # −1: none of the chosen modes exists in the packing
        delta_ca = np.full((P, K), np.nan)
        sample_dt = np.full((P, K, D), np.nan)
        walls = []
        traj = w.group.create_group("trajectories") if c["record"] else None
        for name, _ in tasks:
            a, kk = columns[name]
            r = ckpt.load(name)
            for n in RESULTS:
                res[n][a, kk] = r[n]
            nc0[a] = r["nc0"]
            escaped[a, kk] = r["escaped"]
            walls.append(r["wall"])
            if c["bisect"]:
                delta_ca[a, kk] = r["delta_ca"]
            if traj is not None:
                sample_dt[a, kk] = r["sample_dt"]
                for kl, k in enumerate(kk):
                    for d in range(D):
                        s = r[f"samples_{kl}_{d}"]
                        arr = traj.create_array(f"p{a}_k{k}_d{d}", shape=s.shape,
                                                dtype="f8", chunks=s.shape,
                                                dimension_names=["sample", "particle", "xy"])
                        arr[...] = s
        dims = ("packing", "mode", "delta")
        for n in RESULTS:
            w.array(n, res[n], dims, chunks=(1, K, D))
        w.array("delta_nc", nc0[:, None, None] - res["nc_mean"], dims, chunks=(1, K, D))
        w.array("amplitude", amp, dims, chunks=(1, K, D))
        w.array("delta", grid, ("delta",), chunks=(D,))
        w.array("mode", want.astype(np.int64), ("mode",), chunks=(K,))
        w.array("packing", np.asarray(packs, np.int64), ("packing",), chunks=(P,))
        w.array("nc0", nc0, ("packing",), chunks=(P,))
        w.array("omega", omega_all[np.ix_(packs, col)], ("packing", "mode"), chunks=(P, K))
        w.array("present", present, ("packing", "mode"), chunks=(P, K))
        reason = flag_reasons(res["energy_error"], c["energy_tol"], bool(c["dt"]), escaped)
        reason = np.where(present[:, :, None], reason, 0).astype(reason.dtype)  # absent: no run
        flag = reason != 0
        w.array("escaped", escaped, dims, chunks=(1, K, D))
        w.array("flag", flag, dims, chunks=(1, K, D))
        w.array("flag_reason", reason, dims, chunks=(1, K, D)).attrs["legend"] = {
            str(k): v for k, v in FLAG_REASONS.items()}
        w.array("omega_max", np.sqrt(g["lambda_max"][...][packs]), ("packing",), chunks=(P,))
        if c["record"]:  # what a spectrum needs: sampling steps and every harmonic line
            w.array("sample_dt", sample_dt, dims, chunks=(1, K, D))
            w.array("omega_harmonic", omega_all[packs], ("packing", "harmonic"),
                    chunks=(P, omega_all.shape[1]))
        if delta_c is not None:
            w.array("delta_c", delta_c[packs], ("packing", "mode"), chunks=(P, K))
        runs = int(present.sum()) * D
        metrics = {"runs": runs, "packings": P, "modes": K, "deltas": D,
                   "absent": int((~present).sum()),
                   "delta_kind": kind, "energy_error": worst(res["energy_error"].ravel()),
                   "flagged": int(flag.sum()), "changed": int(res["changed"].sum()),
                   "flag_reasons": {FLAG_REASONS[k].split(":")[0]: int((reason == k).sum())
                                    for k in FLAG_REASONS if k and (reason == k).any()},
                   "refined": int((res["refinements"] > 0).sum()),
                   "escaped": int(escaped.sum()),
                   "dt_min": -worst(-res["dt"].ravel()),
                   "wall_per_task_median": float(np.median(walls))}
        if c["bisect"]:
            err = delta_ca / delta_c[packs] - 1.0
            w.array("delta_ca", delta_ca, ("packing", "mode"), chunks=(P, K))
            w.array("delta_ca_error", err, ("packing", "mode"), chunks=(P, K))
            ae = np.abs(err[np.isfinite(err)])
            metrics.update(delta_ca_error_max=worst(ae),
                           delta_ca_error_median=float(np.median(ae)) if ae.size else np.nan,
                           delta_ca_error_quantiles=np.quantile(ae, [0.5, 0.9, 0.99]).tolist()
                           if ae.size else [])
        wall = time.perf_counter() - t0
        w.finish(metrics, wall, runtime=ckpt.runtime)
        ckpt.clear()
    why = ", ".join(f"{n} {k}" for k, n in metrics["flag_reasons"].items())
    flagged = (f" ({metrics['flagged']} FLAGGED above {c['energy_tol']:g}: {why})"
               if metrics["flagged"] else "")
    refined = f", step refined in {metrics['refined']}" if metrics["refined"] else ""
    skipped = (f", {metrics['absent']} absent (packing, mode) pairs skipped"
               if metrics["absent"] else "")
    line = (f"perturb: {runs} runs ({P} packings × {K} modes × {D} δ{skipped}), n = "
            f"{c['oscillations']}, {c['contact']}, {c['integrator']}; energy error "
            + (f"≤ {metrics['energy_error']:.1e}" if np.isfinite(metrics["energy_error"])
               else "n/a (no run finished)")
            + f"{flagged}{refined}; network changed in "
            f"{metrics['changed']}")
    if c["bisect"]:
        line += (f"; |δ_c^a/δ_c − 1| median {metrics['delta_ca_error_median']:.1e}, "
                 f"max {metrics['delta_ca_error_max']:.1e}")
    return line + f"; wall {wall:.2f} s → {out}"
