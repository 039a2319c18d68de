"""One thermal run on the backbone and its effective modes (the physics of ``effective``).

Units: ε, σ, unit masses m; time √(m/ε)σ, frequencies ω in its inverse.

``effective_run`` starts a ``System`` at ``effective.thermal_start`` — all 2N′ − 2 harmonic
modes with equal harmonic energy and random phases, total harmonic energy E = ε_p N′ for an
energy ε_p per backbone particle — integrates it at constant energy (``nve.integrate_batch``
from that state, one lane) and feeds the (u, v) samples, taken every ``record_stride`` steps
(≥ ``oversample`` × Nyquist of ω_max), to ``effective.Moments`` in segments of at most
``segment_samples`` samples, so the trajectory is never stored. The moments give C, K and the
effective modes K ê = ω² C ê, their overlaps with the harmonic modes and the mean shift.

Accuracy (exactly harmonic dynamics, e.g. two-sided springs at small energy): the averaging
error of C and K over a run of n periods of the slowest mode falls like 1/n (deterministic,
quasi-periodic motion; near-degenerate pairs mix until T ≫ 1/Δω), and on top of it the
integrator is a floor: a symmetric splitting keeps each mode on an invariant ellipse of its
one-step map M (z = (ω q, p)), −M₁₀ (ωq)² + M₀₁ p² = const, so the sampled run gives
⟨p²⟩/⟨q²⟩ = ω² (−M₁₀/M₀₁), i.e. ω_eff = ``discrete_frequency`` (Verlet: ω √(1 − (ω dt)²/4),
a relative shift −(ω dt)²/8 exactly as predicted, whatever the run length).

The step is chosen from ω_max alone (every mode is excited): the smallest even number of steps
per period of the fastest mode meeting ``energy_tol`` (Verlet: relative energy fluctuation
(ω_max dt)²/4), checked by ``check_step``; the energy error reported is max |E − E₀|/E₀ over
every sample of the run, E₀ the simulated energy of the start (≈ the harmonic E at small ε_p).

Memory and time (measured, one core): the sums are 2 × 8 D² bytes (D = 2N′); the peak of a
run, in the covariances and the eigen solve, is ≈ 12 × 8 D² bytes (21 MB at N′ = 237),
1.3 GB at N = 1920 (D = 3668), so 24 GB holds one run up to D ≈ 15 800 (N ≈ 8000) or ≈ 18
runs at N = 1920 at once; a segment adds ≈ 6 × 8 D ``segment_samples`` bytes. Per sample
the syrk pair costs 10 µs at D = 474 and 2.2 ms at D = 3668 (∝ D²), the MD 24 steps of
36 µs at N′ = 237 (∝ N′); the generalised eigen solve 0.15 s and 63 s (∝ D³).
"""

import math
import time

import numpy as np

from ..analysis.effective_modes import (
    Moments,
    effective_modes,
    generalised_residual,
    mean_shift,
    overlaps,
    thermal_start,
)
from .integrators import (
    check_step,
    harmonic_errors,
    harmonic_propagator,
    record_stride,
    smallest_even,
)
from .nve import integrate_batch
from .system import lane_energy

#: most samples one segment holds (memory bound of a run besides the (2N′)² moments)
SEGMENT_SAMPLES = 1024


def discrete_frequency(omega, dt, integrator="verlet"):
    """ω_eff = ω √(−M₁₀/M₀₁) [1/time] that an exactly harmonic mode of frequency ``omega``
    shows in ⟨p²⟩/⟨q²⟩ when integrated at step ``dt`` (M = ``harmonic_propagator``(ω dt));
    Verlet: ω √(1 − (ω dt)²/4). NaN where the step is unstable."""
    x = np.asarray(omega, float) * dt
    M = harmonic_propagator(x, integrator)
    with np.errstate(invalid="ignore"):
        return np.asarray(omega, float) * np.sqrt(-M[..., 1, 0] / M[..., 0, 1])


def min_periods(omega):
    """Run length [periods of the slowest mode] below which C cannot be full rank: a signal
    of band Δω = ω_max − ω_min over a time T has ≈ T Δω/π independent degrees of freedom
    (Slepian–Landau–Pollak), so T ≥ π (K + 1)/Δω for K = ``len(omega)`` modes. C is
    reliably invertible, and the 1/n law holds, only well above it (≳ 10×)."""
    omega = np.asarray(omega, float)
    w_min, w_max = float(omega.min()), float(omega.max())
    return np.pi * (omega.size + 1) / (w_max - w_min) * w_min / (2.0 * np.pi)


def thermal_step(omega_max, integrator="verlet", energy_tol=1e-3):
    """Step dt [time] = T_max / spp, spp the smallest even number of steps per period of the
    fastest mode (T_max = 2π/ω_max) whose harmonic energy fluctuation is ≤ energy_tol."""
    spp = smallest_even(
        lambda n: bool(
            harmonic_errors(np.array([2.0 * np.pi / n]), integrator)[1][0] <= energy_tol
        ),
        2,
    )
    return 2.0 * np.pi / omega_max / spp


def _segment(system, e, state, dt, steps, stride, omega_max, integrator):
    """Advance one lane ``steps`` steps from state (u, v) (N′, 2), recording every ``stride``.

    Returns (U, V) (S, N′, 2) samples at steps 0, stride, …, steps − stride, the final state,
    and the segment's integrate_batch result. The lane's ω is set so that dt_b = dt·stride/stride
    is the same in every segment, and the step is fixed to dt (bit-identical trajectories
    whatever the segment length).
    """
    r = integrate_batch(
        system,
        e,
        [2.0 * np.pi / (dt * stride)],
        [1.0],
        steps // stride,
        stride,
        omega_max,
        integrator,
        record=True,
        energy_every=2**62,
        start=(state[0][None], state[1][None]),
        record_v=True,
        rec_stride=stride,
        dt=[dt],
    )
    return r["samples"][0][:-1], r["velocities"][0][:-1], (r["u"][0], r["v"][0]), r


def _energies(system, U, V):
    """(S,) energies [ε] of samples U, V (S, N′, 2) with the kernel's exact energy."""
    out = np.empty(len(U))
    lane_energy(
        system.tables,
        np.ascontiguousarray(np.moveaxis(U, 0, -1)),
        np.ascontiguousarray(np.moveaxis(V, 0, -1)),
        out,
    )
    return out


def _integrate_run(system, start, dt, n_steps, stride, omega_max, integrator, segment_samples):
    """Integrate n_steps from ``start`` in segments; (Moments, E₀, max|E − E₀|/E₀, changed,
    skin_bad). Samples are every ``stride`` steps; n_steps is a multiple of stride."""
    mom = Moments(2 * system.n)
    e = start[0][None] if np.any(start[0]) else start[1][None]  # any unit lane vector
    seg = stride * max(1, int(segment_samples))
    state, done, e0, err, changed = start, 0, None, 0.0, False
    while done < n_steps:
        steps = min(seg, n_steps - done)
        U, V, state, r = _segment(system, e, state, dt, steps, stride, omega_max, integrator)
        if r["skin_bad"][0]:
            return mom, e0, err, changed, True
        if e0 is None:
            e0 = float(r["energy_start"][0])
        en = _energies(system, U, V)
        err = max(err, float(np.max(np.abs(en - e0))) / e0)
        changed |= bool(r["changed"][0])
        mom.add(U.reshape(len(U), -1), V.reshape(len(V), -1))
        done += steps
    return mom, e0, err, changed, False


def thermal_moments(
    system,
    modes,
    omega,
    energy,
    n_periods,
    seed,
    integrator="verlet",
    dt=None,
    energy_tol=1e-3,
    oversample=2.0,
    segment_samples=SEGMENT_SAMPLES,
):
    """The running sums of one thermal run (``effective_run`` up to, not including, C, K).

    Arguments as ``effective_run``; ``seed`` anything ``numpy.random.default_rng`` takes (an
    int, or a sequence of ints such as (packing seed, energy index, repeat)). Returns
    (``effective.Moments`` (D = 2N′), dict): ``energy_error``, ``energy_start`` E₀ [ε],
    ``energy_harmonic`` ε_p N′ [ε], ``changed``, ``steps``, ``stride`` (steps between
    samples), ``dt``, ``sample_dt``, ``periods``, ``skin`` [σ] and ``system`` (the one run,
    its skin possibly grown, ``System.widened``). Raises ``system.LeftBasin`` for a run that
    melts the packing.
    """
    modes = system.modes_layout(modes)
    omega = np.asarray(omega, float)
    if len(modes) != 2 * system.n - 2 or omega.shape != (len(modes),):
        raise ValueError(
            f"need all {2 * system.n - 2} backbone modes and frequencies, got "
            f"{len(modes)} modes, {omega.shape} frequencies"
        )
    w_min, w_max = float(omega.min()), float(omega.max())
    flat = modes.reshape(len(modes), -1)
    u0, v0 = thermal_start(flat, omega, energy * system.n, np.random.default_rng(seed))
    start = (u0.reshape(-1, 2), v0.reshape(-1, 2))
    dt = thermal_step(w_max, integrator, energy_tol) if dt is None else float(dt)
    check_step(dt, w_max, integrator)
    stride = record_stride(w_max, dt, oversample)
    n_steps = stride * math.ceil(n_periods * 2.0 * np.pi / w_min / dt / stride)
    while True:  # a run whose motion exceeded skin/2 restarts on ``System.widened``
        mom, e0, err, changed, bad = _integrate_run(
            system, start, dt, n_steps, stride, w_max, integrator, segment_samples
        )
        if not bad:
            break
        system = system.widened()
    return mom, dict(
        energy_error=err,
        energy_start=e0,
        energy_harmonic=energy * system.n,
        changed=changed,
        steps=n_steps,
        stride=stride,
        dt=dt,
        sample_dt=dt * stride,
        periods=n_steps * dt * w_min / (2.0 * np.pi),
        skin=system.skin,
        system=system,
    )


def moments_modes(mom, harmonic, omega, duration):
    """Effective modes of a run's ``Moments`` against its harmonic modes.

    harmonic (K, D) unit backbone modes, omega (K,) their frequencies, duration T [time] of
    the run (to explain a singular C). Returns dict ``omega_eff`` (K,) ascending, ``vectors``
    (K, D), ``overlap``, ``participation`` (K,) (``effective.overlaps``), ``mean_shift`` [σ],
    ``residual`` (``effective.generalised_residual``).
    Raises ValueError if C is singular, naming the time-bandwidth count of the run.
    """
    omega = np.asarray(omega, float)
    w_min, w_max = float(omega.min()), float(omega.max())
    ubar, C, K = mom.covariances()
    try:
        w_eff, vecs = effective_modes(C, K)
    except ValueError as exc:
        raise ValueError(
            f"{exc}; a run of T = {duration:.4g} spans only about "
            f"T Δω/π = {duration * (w_max - w_min) / np.pi:.0f} independent "
            f"directions of the {len(omega)} (time-bandwidth count): run "
            f"≫ {min_periods(omega):.3g} periods of the slowest mode"
        ) from None
    best, part = overlaps(harmonic, vecs)
    return dict(
        omega_eff=w_eff,
        vectors=vecs,
        overlap=best,
        participation=part,
        mean_shift=mean_shift(ubar),
        residual=generalised_residual(C, K, w_eff, vecs),
    )


def effective_run(system, modes, omega, energy, n_periods, seed, **options):
    """One thermal run of ``system`` and its effective modes (``options``: the keywords of
    ``thermal_moments``: integrator, dt, energy_tol, oversample, segment_samples).

    system ``System``; modes (2N′−2, 2N′) or (2N′−2, N′, 2) harmonic backbone modes (ordering
    of ``System``), omega (2N′−2,) their frequencies [1/time]; energy ε_p > 0 per backbone
    particle [ε] (total harmonic energy ε_p N′, equal per mode, ``thermal_start``); n_periods
    the run length in periods of the slowest mode 2π/ω_min; seed of the phases; dt None (the
    ``thermal_step`` for ``energy_tol``) or a step [time]. A one-sided run whose motion
    exceeds skin/2 restarts from scratch on ``System.widened`` (``LeftBasin`` when even skin
    L/2 is exceeded).

    Returns dict: ``omega_eff`` (2N′−2,) ascending, ``overlap`` and ``participation``
    (2N′−2,) of each harmonic mode (``effective.overlaps``), ``mean_shift`` [σ],
    ``energy_error`` max |E − E₀|/E₀ over all samples, ``energy_start`` E₀ [ε],
    ``energy_harmonic`` ε_p N′ [ε], ``changed`` (a contact of R⁰ broke or formed),
    ``samples``, ``steps``, ``dt``, ``sample_dt``, ``periods`` (run length / 2π·ω_min),
    ``skin`` [σ], ``wall`` [s].
    """
    t0 = time.perf_counter()
    mom, info = thermal_moments(system, modes, omega, energy, n_periods, seed, **options)
    system = info.pop("system")
    info.pop("stride")
    flat = system.modes_layout(modes).reshape(len(omega), -1)
    res = moments_modes(mom, flat, omega, info["steps"] * info["dt"])
    res.pop("vectors")
    return dict(**res, samples=mom.count, **info, wall=time.perf_counter() - t0)
