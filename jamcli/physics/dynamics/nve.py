"""Constant-energy dynamics of perturbations along normal modes, with on-the-fly observables.

Units: ε, σ, unit masses m; time √(m/ε)σ. The backbone, its pair tables and the force and
energy kernels are ``physics.dynamics.system``; this module integrates lanes of them and drives
runs.

Batching. ``B`` trajectories of one packing (different modes and/or amplitudes) advance together
with the batch as the innermost, contiguous axis: arrays are (N′, 2, B), so the pair loop is a
SIMD loop over trajectories sharing one pair list. All lanes share the number of steps per
period ``spp``; lane b has its own step, the matched step dt_b = ``matched_step``(ω_b, spp)
(Verlet: 2 sin(π/spp)/ω_b, T_b/spp less (π/spp)²/6), at which the integrator's discrete orbit
of a harmonic mode b repeats every spp steps exactly: every lane runs a whole number of its own
mode's periods, and cos(2π m/spp) — the excited mode's discrete motion, with no phase error
however long the run — is one table for all lanes. Lanes are grouped by ``spp`` (modes of
similar ω) by ``run_batch``. The integrators and the step choice are
``physics.dynamics.integrators``;
δ_c^a by bisection is ``physics.dynamics.onset``.

Observables per lane, from exact running sums over the M + 1 = n·spp + 1 grid times
t_m = m dt_b with trapezoid weights w_m (½ at both ends):

* A_k^k (paper Eq. 4, at the excited mode's discrete frequency): q_m = u_m·ê_b,
  c_m = cos(2π m/spp),
  A = |Σ w q c − (Σ w q)(Σ w c)/Σ w| / (δ Σ w c²), i.e. ΔR = R − ⟨R⟩_t expanded algebraically;
* ⟨N_c⟩_t (overlapping backbone pairs, r < σ_ij) and the first step at which any contact of R⁰
  broke or any new one formed (``t_change`` in periods T_b; NaN if never);
* energy error max_m |E_m − E₀| / E₀ over steps m ≡ 0 mod ``energy_every`` (default
  ``energy_stride``: ≥ 32 samples per period of the excited mode and ≥ 8 per period of the
  fastest), E₀ = V_sim(δ ê) > 0 the energy the perturbation put in (inf if E₀ ≤ 0);
* optionally u_m at every ``stride``-th step (samples for the power spectrum).

Step control (``run_batch``): the automatic step is the ``steps_per_period`` harmonic guess for
``energy_tol`` (the fastest mode's energy error; the excited mode's phase needs nothing); a lane
whose measured energy error still misses it (contact changes feed the fast modes and the one-sided
force has a kink) is rerun at the spp its measured error asks for (``refined_steps``: ×
(err/tol)^½ with a margin, at least ×1.25), ≤ ``REFINE`` times. Measured
(``benchmarks/step_refine.py``): splitting steps at contact crossings instead changes the error
little at N = 58 for up to 3× the force evaluations, so refinement it is. Runs that still miss, or
whose step the user fixed, carry a ``flag_reason``.
"""

import functools
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from .flags import FLAG_REASONS, REFINE, FlagReason, flag_reasons  # noqa: F401  (re-exported)
from .integrators import (  # noqa: F401  (check_step, harmonic_*: re-exported for callers)
    INTEGRATORS,
    check_step,
    energy_stride,
    fewest_steps,
    harmonic_errors,
    harmonic_propagator,
    matched_step,
    record_stride,
    refined_steps,
    stability_limit,
    steps_per_period,
)
from .system import (  # noqa: F401  (System, CONTACTS, …: the names callers use)
    CONTACTS,
    ONE_SIDED,
    TWO_SIDED,
    LeftBasin,
    System,
    Tables,
    add_kinetic,
    kernel_energy,
    kernel_forces,
    lane_energy,
    lane_forces,
    lane_forces_energy,
    start_skin,
)

#: the lane loop is SIMD in blocks of PAD (LLVM vectorises it 4 × 4 wide, then 4 wide); of the
#: r = B mod PAD lanes left over, whole fours run as vectors and the last r mod 4 scalar, at
#: ≈ 2× a vector lane's cost (measured: docs/benchmarks.md §9, "Padding a group of lanes").
#: So a group is padded up to a multiple of PAD exactly when r > PAD_ABOVE and r is not a
#: multiple of 4 (r = 9, 10, 11, 13, 14, 15); results are the same bit for bit either way
#: (padding lanes repeat lane 0 and are dropped).
PAD = 16
PAD_ABOVE = 8


def lane_count(nb):
    """Lanes the kernel runs for ``nb`` trajectories: nb, or nb rounded up to a multiple of
    ``PAD`` when r = nb mod PAD > ``PAD_ABOVE`` and r mod 4 ≠ 0 (see ``PAD``)."""
    r = nb % PAD
    return nb + PAD - r if r > PAD_ABOVE and r % 4 else nb


#: step plan of one group: drifts (S,), kicks (S+1,), dt (B,) [time], n_steps, spp,
#: cos_tab (spp,), energy_every, half_skin2 = (skin/2)² [σ²] (0: no check), rec_stride
#: (0: no recording), stop_early (bool), rec_v (bool: record v too, recorded steps observed).
Plan = namedtuple(
    "Plan",
    "drifts kicks dt n_steps spp cos_tab energy_every half_skin2 rec_stride stop_early rec_v",
)
#: what ``_integrate`` fills per lane: sums (B, 6) = Σw qc, Σw q, Σw c, Σw c², Σw N_c, Σw;
#: first, skin_bad (B,) int64 step of the first contact change / skin violation (−1: none);
#: emax (B,) max |E − E₀|/E₀; e0 (B,) E₀ [ε].
Observed = namedtuple("Observed", "sums first skin_bad emax e0")


@njit(cache=True, nogil=True, error_model="numpy")
def _measure(u, e, q, umax):
    """q (B,) = u·ê per lane, umax (B,) = max_i |u_i|² [σ²]."""
    B = u.shape[2]
    q[:] = 0.0
    umax[:] = 0.0
    for i in range(u.shape[0]):
        for k in range(2):
            for b in range(B):
                q[b] += e[i, k, b] * u[i, k, b]
        for b in range(B):
            d = u[i, 0, b] * u[i, 0, b] + u[i, 1, b] * u[i, 1, b]
            umax[b] = d if d > umax[b] else umax[b]


@njit(cache=True, nogil=True, error_model="numpy")
def _observe(m, pl, nc0, q, brk, frm, umax, obs):
    """Add grid time t_m to the running sums; note the first contact change / skin violation."""
    w = 0.5 if (m == 0 or m == pl.n_steps) else 1.0
    c = pl.cos_tab[m % pl.spp]
    sums = obs.sums
    for b in range(q.shape[0]):
        sums[b, 0] += w * q[b] * c
        sums[b, 1] += w * q[b]
        sums[b, 2] += w * c
        sums[b, 3] += w * c * c
        sums[b, 4] += w * (nc0 - brk[b] + frm[b])
        sums[b, 5] += w
        if obs.first[b] < 0 and brk[b] + frm[b] > 0.0:
            obs.first[b] = m
        if pl.half_skin2 > 0.0 and obs.skin_bad[b] < 0 and umax[b] > pl.half_skin2:
            obs.skin_bad[b] = m


@njit(cache=True, nogil=True, error_model="numpy")
def _kick_drift(v, u, f, hk, hd):
    """v += hk f, then u += hd v, per lane (hk, hd (B,) the kick and drift times)."""
    if u.shape[2] == 1:  # one trajectory: one flat loop over the 2N′ coordinates
        vv, uu, ff = v.reshape(-1), u.reshape(-1), f.reshape(-1)
        a, c = hk[0], hd[0]
        for x in range(uu.shape[0]):
            vv[x] += a * ff[x]
            uu[x] += c * vv[x]
        return
    for i in range(u.shape[0]):
        for k in range(2):
            vv = v[i, k]
            uu = u[i, k]
            ff = f[i, k]
            for b in range(u.shape[2]):
                vv[b] += hk[b] * ff[b]
                uu[b] += hd[b] * vv[b]


@njit(cache=True, nogil=True, error_model="numpy")
def _last_drift(v, u, f, hk, hd, e, q, umax):
    """``_kick_drift`` then ``_measure`` (the last drift of a step); one trajectory in one pass
    over the disks (the same operations in the same order: bit for bit the two passes)."""
    if u.shape[2] > 1:
        _kick_drift(v, u, f, hk, hd)
        _measure(u, e, q, umax)
        return
    a, c = hk[0], hd[0]
    q0 = 0.0
    m0 = 0.0
    for i in range(u.shape[0]):
        v[i, 0, 0] += a * f[i, 0, 0]
        u[i, 0, 0] += c * v[i, 0, 0]
        v[i, 1, 0] += a * f[i, 1, 0]
        u[i, 1, 0] += c * v[i, 1, 0]
        q0 += e[i, 0, 0] * u[i, 0, 0]
        q0 += e[i, 1, 0] * u[i, 1, 0]
        d = u[i, 0, 0] * u[i, 0, 0] + u[i, 1, 0] * u[i, 1, 0]
        m0 = d if d > m0 else m0
    q[0] = q0
    umax[0] = m0


@njit(cache=True, nogil=True, error_model="numpy")
def _kick(v, f, hk):
    """v += hk f per lane."""
    if v.shape[2] == 1:
        vv, ff = v.reshape(-1), f.reshape(-1)
        a = hk[0]
        for x in range(vv.shape[0]):
            vv[x] += a * ff[x]
        return
    for i in range(v.shape[0]):
        for k in range(2):
            vv = v[i, k]
            ff = f[i, k]
            for b in range(v.shape[2]):
                vv[b] += hk[b] * ff[b]


@njit(cache=True, nogil=True, error_model="numpy")
def _all_changed(first):
    for b in range(first.shape[0]):
        if first[b] < 0:
            return False
    return True


@functools.cache
def _integrator(kernel, pot, one):
    """``_integrate`` compiled for one kernel id, potential id and lane width (``one``: a single
    lane) only: they are constants of this closure, so numba prunes the other branches of the
    force and energy passes before it types them (a spring scene compiles no Hertz and no
    two-sided code), and its cache keys the closure by them."""
    kernel, pot, one = int(kernel), int(pot), bool(one)

    @njit(cache=True, nogil=True, error_model="numpy")
    def integrate(tab, pl, u, v, e, rec, recv, obs):
        return _integrate(tab, pl, u, v, e, rec, recv, obs, kernel, pot, one)

    return integrate


@njit(cache=True, inline="always")
def _integrate(tab, pl, u, v, e, rec, recv, obs, kernel, pot, one):
    """Advance all lanes pl.n_steps from (u, v) (in place); fill ``obs``; return steps done.

    tab ``Tables`` of kernel ``kernel``, potential ``pot`` (ids; ``one``: one lane), pl
    ``Plan``, obs ``Observed``; u, v, e (N′, 2, B) displacement [σ],
    velocity, unit mode vector; rec, recv (n_s, N′, 2, B): u (and, if pl.rec_v, v) at every
    pl.rec_stride-th step if pl.rec_stride > 0. The last kick of a step is deferred into the
    next step's first kick except where v is observed (energy, recorded v) or returned (end,
    early stop). At an energy step the step's last force pass also sums V_sim
    (``lane_forces_energy``); K is added after the closing kick (E₀: ``lane_energy``).
    """
    B = u.shape[2]
    S = pl.drifts.shape[0]
    drifts, kicks, dt = pl.drifts, pl.kicks, pl.dt
    f = np.empty_like(u)
    brk = np.zeros(B)
    frm = np.zeros(B)
    en = np.empty(B)
    hk = np.empty(B)
    hd = np.empty(B)
    q = np.zeros(B)
    umax = np.zeros(B)
    _measure(u, e, q, umax)
    kernel_forces(tab, u, f, brk, frm, brk, False, kernel, pot, one)
    kernel_energy(tab, u, v, obs.e0, kernel, pot, one)
    obs.first[:] = -1
    obs.skin_bad[:] = -1
    obs.emax[:] = 0.0
    obs.sums[:] = 0.0
    m = 0
    pending = False
    while True:
        _observe(m, pl, tab.nc0, q, brk, frm, umax, obs)
        if m > 0 and m % pl.energy_every == 0:  # en = V_sim of this u (the step's last force)
            add_kinetic(v, en)
            for b in range(B):
                d = abs(en[b] - obs.e0[b])
                obs.emax[b] = d if d > obs.emax[b] else obs.emax[b]
        if pl.rec_stride > 0 and m % pl.rec_stride == 0:
            rec[m // pl.rec_stride] = u
            if pl.rec_v:
                recv[m // pl.rec_stride] = v
        if m == pl.n_steps or (pl.stop_early and _all_changed(obs.first)):
            break
        # one step K₀ D₀ K₁ … D_{S−1} K_S
        for s in range(S):
            kc = kicks[s] + (kicks[S] if (s == 0 and pending) else 0.0)
            for b in range(B):
                hk[b] = kc * dt[b]
                hd[b] = drifts[s] * dt[b]
            if s == S - 1:
                _last_drift(v, u, f, hk, hd, e, q, umax)
            else:
                _kick_drift(v, u, f, hk, hd)
            brk[:] = 0.0
            frm[:] = 0.0
            if s == S - 1 and (m + 1) % pl.energy_every == 0:
                kernel_forces(tab, u, f, brk, frm, en, True, kernel, pot, one)
            else:
                kernel_forces(tab, u, f, brk, frm, brk, False, kernel, pot, one)
        m += 1
        pending = not (
            m % pl.energy_every == 0
            or m == pl.n_steps
            or pl.stop_early
            or (pl.rec_v and m % pl.rec_stride == 0)
        )
        if not pending:
            for b in range(B):
                hk[b] = kicks[S] * dt[b]
            _kick(v, f, hk)
    for b in range(B):  # E₀ ≤ 0 (the start is not above R⁰): no scale, reported as inf
        obs.emax[b] = obs.emax[b] / obs.e0[b] if obs.e0[b] > 0.0 else np.inf
    return m


# --------------------------------------------------------------------------------------------
# Python driver
# --------------------------------------------------------------------------------------------

#: what a run asks of every group: periods n, ω_max [1/time], integrator name, record (bool),
#: stop_early (bool), energy_every (None: ``energy_stride``), oversample of the recording,
#: record_v (bool: record v with u), rec_stride (None: ``record_stride``; else steps).
Settings = namedtuple(
    "Settings",
    "n_periods omega_max integrator record stop_early energy_every oversample record_v rec_stride",
    defaults=(False, None),
)


def _plan(omega, spp, cfg, half_skin2, dt=None):
    """``Plan`` of one group of lanes at a common spp under ``Settings``: dt_b the matched step
    of lane b (``matched_step``), or the given (B,) steps ``dt``."""
    drifts, kicks = (np.asarray(c, float) for c in INTEGRATORS[cfg.integrator])
    dt = np.ascontiguousarray(
        matched_step(omega, spp, cfg.integrator) if dt is None else dt, dtype=float
    )
    every = cfg.energy_every
    if every is None:
        every = energy_stride(spp, float(np.max(dt)) * cfg.omega_max)
    stride = (
        0
        if not cfg.record
        else int(cfg.rec_stride)
        if cfg.rec_stride
        else record_stride(cfg.omega_max, dt, cfg.oversample)
    )
    return Plan(
        drifts,
        kicks,
        dt,
        int(cfg.n_periods * spp),
        int(spp),
        np.cos(2.0 * np.pi * np.arange(spp) / spp),
        int(every),
        float(half_skin2),
        stride,
        bool(cfg.stop_early),
        bool(cfg.record and cfg.record_v),
    )


def integrate_batch(
    system,
    modes,
    omega,
    delta,
    n_periods,
    spp,
    omega_max,
    integrator="verlet",
    record=False,
    stop_early=False,
    energy_every=None,
    oversample=2.0,
    start=None,
    record_v=False,
    rec_stride=None,
    dt=None,
):
    """Integrate B trajectories of one ``System`` at a common ``spp`` steps per period.

    Lane b starts at u = δ_b ê_b, v = 0 and takes the matched step dt_b = ``matched_step``(ω_b,
    spp) (the harmonic mode b's discrete period is spp steps) for n_periods·spp steps (no step
    refinement and no skin retry: ``run_batch`` adds those). modes (B, 2N′) or (B, N′, 2)
    backbone vectors, omega (B,) [1/time], delta (B,) [σ]; omega_max [1/time] sets the default
    energy sampling (``energy_stride``) and the recording rate. Returns a dict of (B,) arrays
    ``A`` (paper Eq. 4; NaN after an early stop), ``nc_mean``, ``changed``, ``t_change``
    [periods], ``energy_error``, ``energy_start`` [ε], ``skin_bad`` (the motion exceeded skin/2:
    the result is void), ``dt``, ``steps_per_period``, ``steps``; the final state ``u``, ``v``
    (B, N′, 2) [σ], [σ/time]; with ``record`` also ``samples`` (B, n_s, N′, 2) and ``sample_dt``
    (B,).

    ``start`` = (u0, v0), each (B, N′, 2) [σ], [σ/time], starts lane b there instead (A is
    then still measured against δ_b ê_b, E₀ is the energy of the start). ``record_v`` also
    records v at the recorded steps (``velocities``, like ``samples``; those steps then end
    with their full kick, so v is synchronous with u). ``rec_stride`` fixes the recording
    stride in steps (default ``record_stride``). ``dt`` (B,) [time] fixes the lanes' steps
    instead (a start that is not one mode: ω_b and spp then only set the length and the grid).
    """
    omega = np.asarray(omega, float)
    cfg = Settings(
        n_periods,
        omega_max,
        integrator,
        record,
        stop_early,
        energy_every,
        oversample,
        record_v,
        rec_stride,
    )
    return _group(
        system,
        system.modes_layout(modes),
        omega,
        np.broadcast_to(np.asarray(delta, float), omega.shape),
        int(spp),
        cfg,
        start,
        None if dt is None else np.broadcast_to(np.asarray(dt, float), omega.shape),
    )


def _lanes(x, idx):
    """(B, N′, 2) per-trajectory states → (N′, 2, B′) C-contiguous lanes x[idx]."""
    return np.ascontiguousarray(np.transpose(np.asarray(x, float)[idx], (1, 2, 0)))


def _group(system, modes, omega, delta, spp, cfg, start=None, dt=None):
    """``integrate_batch`` on unit modes (B, N′, 2) as ``System.modes_layout`` returns them."""
    record = cfg.record
    nb = len(omega)
    idx = np.concatenate([np.arange(nb), np.zeros(lane_count(nb) - nb, np.int64)])
    omega, delta = omega[idx], delta[idx]
    B = len(idx)
    half_skin2 = (0.5 * system.skin) ** 2 if system.law == ONE_SIDED else 0.0
    pl = _plan(omega, spp, cfg, half_skin2, None if dt is None else dt[idx])
    e = _lanes(modes, idx)  # (N′, 2, B)
    if start is None:
        u = np.ascontiguousarray(e * delta[None, None, :])
        v = np.zeros_like(u)
    else:
        u, v = _lanes(start[0], idx), _lanes(start[1], idx)
    n_rec = pl.n_steps // pl.rec_stride + 1 if record else 0
    rec = np.zeros((n_rec, system.n, 2, B)) if record else np.zeros((1, 1, 1, 1))
    recv = np.zeros((n_rec, system.n, 2, B)) if pl.rec_v else np.zeros((1, 1, 1, 1))
    obs = Observed(
        np.zeros((B, 6)), np.empty(B, np.int64), np.empty(B, np.int64), np.empty(B), np.empty(B)
    )
    tab = system.tables
    done = _integrator(tab.kernel, tab.pot, B == 1)(tab, pl, u, v, e, rec, recv, obs)
    s, first = obs.sums[:nb], obs.first[:nb]
    full = done == pl.n_steps
    out = dict(
        A=(
            np.abs(s[:, 0] - s[:, 1] * s[:, 2] / s[:, 5]) / (delta[:nb] * s[:, 3])
            if full
            else np.full(nb, np.nan)
        ),
        nc_mean=s[:, 4] / s[:, 5] if full else np.full(nb, np.nan),
        changed=first >= 0,
        t_change=np.where(first >= 0, first / spp, np.nan),
        energy_error=obs.emax[:nb],
        energy_start=obs.e0[:nb],
        skin_bad=obs.skin_bad[:nb] >= 0,
        dt=pl.dt[:nb],
        steps_per_period=np.full(nb, spp),
        steps=np.full(nb, done),
        u=np.transpose(u, (2, 0, 1))[:nb].copy(),
        v=np.transpose(v, (2, 0, 1))[:nb].copy(),
    )
    if record:
        out["samples"] = np.ascontiguousarray(np.transpose(rec, (3, 0, 1, 2))[:nb])
        out["sample_dt"] = pl.dt[:nb] * pl.rec_stride
    if pl.rec_v:
        out["velocities"] = np.ascontiguousarray(np.transpose(recv, (3, 0, 1, 2))[:nb])
    return out


def _scatter(out, idx, part):
    """out[key][idx] = part[key] for every per-lane result (lists of samples included)."""
    for key, val in part.items():
        if key == "samples":
            for a, b in enumerate(idx):
                out[key][b] = val[a]
        elif key in out and isinstance(val, np.ndarray):
            out[key][idx] = val


def _lane_spp(omega_k, omega_max, integrator, dt, spp, energy_tol):
    """(B,) int64 steps per period: given, from a step dt (the fewest whose matched step is
    ≤ dt), or automatic (``steps_per_period``)."""
    if spp is not None:
        return np.broadcast_to(np.asarray(spp, np.int64), omega_k.shape).copy()
    if dt is not None:
        check_step(dt, omega_max, integrator)
        return fewest_steps(omega_k, dt, integrator)
    return steps_per_period(
        omega_k, omega_max, integrator, 1e-2 if energy_tol is None else energy_tol
    )


@dataclass(frozen=True)
class RunOptions:
    """How ``run_batch`` runs its lanes (every field but the first two has a default).

    n_periods: run length n in periods T_b = 2π/ω_b of each lane's mode.
    omega_max: the largest backbone frequency [1/time]: the step bound and the sampling rate.
    integrator: a name of ``INTEGRATORS``.
    dt: a fixed step [time] (each lane takes the fewest spp whose matched step is ≤ dt), or
    spp: fixed steps per period (int or (B,)); neither (default): automatic, first
    ``steps_per_period`` for ``energy_tol`` (the harmonic bound on the fastest mode), then
    every lane whose measured energy error misses ``energy_tol`` (contact changes are not
    harmonic) is rerun at the finer spp its error asks for (``refined_steps``), up to
    ``refine`` times.
    energy_tol: the energy error a run must meet (None: no refinement, no flags).
    refine: most refinements of the automatic step (``REFINE``).
    record: keep u(t) samples (for a power spectrum) every ``record_stride`` step at
    ``oversample`` × Nyquist of omega_max.
    lanes: trajectories per SIMD group (grouped by descending spp).
    stop_early: end a group once every lane has seen a contact change (A, nc_mean NaN).
    energy_every: steps between energy samples (None: ``energy_stride``).
    """

    n_periods: float
    omega_max: float
    integrator: str = "verlet"
    dt: float | None = None
    spp: int | np.ndarray | None = None
    energy_tol: float | None = None
    refine: int = REFINE
    record: bool = False
    oversample: float = 2.0
    lanes: int = 32
    stop_early: bool = False
    energy_every: int | None = None


def run_batch(system, modes, omega_k, delta, options):
    """Run B perturbation trajectories R(0) = R⁰ + δ_b ê_b, v(0) = 0, for n periods T_b.

    system a ``System`` (its skin is the first neighbour list's, ``start_skin`` is the usual
    choice); modes (B, 2N′) or (B, N′, 2) backbone eigenvectors (ordering of ``System``),
    omega_k (B,) their frequencies [1/time], delta (B,) amplitudes [σ]; options a
    ``RunOptions``. Every lane takes the matched step of its spp (``matched_step``). Raises
    ValueError if any lane's ω_max dt_b is beyond the integrator's stability limit.

    Lanes are grouped ``options.lanes`` at a time by descending spp (each group takes the
    largest spp of its members). Lanes whose motion exceeds skin/2 are rerun from scratch on
    ``System.widened`` (twice the skin, at most L/2; ``LeftBasin`` beyond).

    Returns dict of (B,) arrays in input order: ``A`` (Eq. 4), ``nc_mean`` ⟨N_c⟩_t, ``changed``
    bool, ``t_change`` [periods] (NaN if unchanged), ``energy_error`` max_t|E − E₀|/E₀ with
    E₀ > 0 the energy put in (relative to R⁰; inf if E₀ ≤ 0), sampled every ``energy_every``
    steps (default ``energy_stride``), ``energy_start`` E₀ [ε], ``dt``, ``steps_per_period``,
    ``steps``, ``steps_total`` (steps over every attempt), ``refinements`` (reruns),
    ``flag_reason`` int8 (``FlagReason``; all 0 when ``energy_tol`` is None); plus ``nc0``,
    ``n_backbone``; with ``record`` also ``samples`` list of (n_s, N′, 2) displacement samples u(t)
    = R − R⁰ (subtract the time mean for ΔR) and ``sample_dt`` (B,).
    """
    o = options
    delta = np.atleast_1d(np.asarray(delta, float))
    omega_k = np.atleast_1d(np.asarray(omega_k, float))
    B = len(omega_k)
    delta = np.broadcast_to(delta, (B,)).copy()
    modes = system.modes_layout(modes)
    if len(modes) != B:
        raise ValueError(f"{len(modes)} modes but {B} frequencies")
    auto = o.spp is None and o.dt is None
    spp = _lane_spp(omega_k, o.omega_max, o.integrator, o.dt, o.spp, o.energy_tol)
    check_step(matched_step(omega_k, spp, o.integrator), o.omega_max, o.integrator)
    cfg = Settings(
        o.n_periods, o.omega_max, o.integrator, o.record, o.stop_early, o.energy_every, o.oversample
    )
    out = _run_lanes(system, modes, omega_k, delta, spp, cfg, o.lanes)
    out["refinements"] = np.zeros(B, np.int64)
    out["steps_total"] = out["steps"].astype(np.int64)
    if o.energy_tol is None:
        out["flag_reason"] = np.zeros(B, np.int8)
        return out
    for _ in range(o.refine if auto else 0):
        bad = np.flatnonzero(
            ~(out["energy_error"] <= o.energy_tol) & ~np.isposinf(out["energy_error"])
        )
        if bad.size == 0:
            break
        spp[bad] = refined_steps(spp[bad], out["energy_error"][bad], o.energy_tol)
        _scatter(
            out,
            bad,
            _run_lanes(system, modes[bad], omega_k[bad], delta[bad], spp[bad], cfg, o.lanes),
        )
        out["steps_total"][bad] += out["steps"][bad]
        out["refinements"][bad] += 1
    out["flag_reason"] = flag_reasons(out["energy_error"], o.energy_tol, not auto)
    return out


#: per-lane results of ``integrate_batch`` that ``run_batch`` returns
_RESULTS = (
    "A",
    "nc_mean",
    "changed",
    "t_change",
    "energy_error",
    "energy_start",
    "skin_bad",
    "dt",
    "steps_per_period",
    "steps",
    "sample_dt",
)


def _run_lanes(sysm, modes, omega_k, delta, spp, cfg, lanes):
    """``run_batch`` at given (B,) spp: group the lanes, run, gather, rerun skin violators."""
    B = len(omega_k)
    order = np.argsort(-spp, kind="stable")
    out = {}
    for a in range(0, B, lanes):
        g = order[a : a + lanes]
        r = _group(sysm, modes[g], omega_k[g], delta[g], int(spp[g].max()), cfg)
        for key in _RESULTS:
            if key in r:
                out.setdefault(key, np.empty(B, r[key].dtype))[g] = r[key]
        if cfg.record:
            out.setdefault("samples", [None] * B)
            for a_, b in enumerate(g):
                out["samples"][b] = r["samples"][a_]
    bad = np.flatnonzero(out["skin_bad"])
    if bad.size and sysm.law == ONE_SIDED:
        wide = sysm.widened()
        _scatter(
            out, bad, _run_lanes(wide, modes[bad], omega_k[bad], delta[bad], spp[bad], cfg, lanes)
        )
    del out["skin_bad"]
    out["nc0"] = sysm.nc0
    out["n_backbone"] = sysm.n
    return out
