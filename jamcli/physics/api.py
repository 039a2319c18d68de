"""The public physics surface for scripts and benchmarks: make, relax, perturb, bisect.

Units: ε, σ, unit masses m; time √(m/ε)σ. Everything here is also used by the stages, so a
benchmark measures the code the pipeline runs. Names:

* ``make_packing(n, dphi, pot, seed)`` — a jammed packing at Δφ above jamming (``protocol``);
* ``minimise_packing(pos, L, diam, pot, ftol)`` — FIRE relaxation of given positions;
* ``System(R0, diam, L, pot, contact)`` — the backbone and its pair tables (``backbone``);
* ``integrate_batch(system, modes, omega, delta, n_periods, spp, omega_max)`` — one SIMD group
  of constant-energy trajectories at a fixed step, returning observables and the final state;
* ``run_batch(...)`` — the perturb stage's driver (step choice, refinement, skin retries);
* ``lane_forces`` / ``lane_energy`` — the force and energy kernels on (N′, 2, B) lanes;
* ``steps_per_period``, ``check_step``, ``INTEGRATORS`` — the integrators' step choice;
* ``bisect_delta_c``, ``linear_delta_c``, ``root_residual`` — thresholds δ_c;
* ``effective_run(system, modes, omega, energy, n_periods, seed)`` — one thermal run (equal
  energy in every mode, random phases) and its effective modes K ê = ω² C ê.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .dynamics.integrators import INTEGRATORS, check_step, steps_per_period
from .dynamics.nve import PAD, integrate_batch, lane_count, lane_energy, lane_forces, run_batch
from .dynamics.onset import bisect_delta_c, linear_delta_c, root_residual
from .dynamics.system import System
from .dynamics.thermal import effective_run
from .packing.fire import fire
from .packing.protocol import make_packing

__all__ = [
    "INTEGRATORS",
    "PAD",
    "System",
    "bisect_delta_c",
    "check_step",
    "effective_run",
    "integrate_batch",
    "lane_count",
    "lane_energy",
    "lane_forces",
    "linear_delta_c",
    "make_packing",
    "minimise_packing",
    "root_residual",
    "run_batch",
    "steps_per_period",
]


def minimise_packing(
    pos: ArrayLike,
    L: float,
    diam: ArrayLike,
    pot: int,
    ftol: float,
    max_steps: int = 10**7,
    dt_max: float = 0.5,
    skin: float = 0.3,
) -> dict[str, Any]:
    """Relax disks by FIRE 2.0 until the largest force |F_i| < ``ftol`` [ε/σ].

    pos (N, 2) float64 [σ] (not modified), L box side [σ], diam (N,) [σ], pot potential id;
    every disk is mobile; ``dt_max`` [√(m/ε)σ] caps FIRE's step, ``skin`` [σ] is its neighbour
    list skin. Returns dict ``positions`` (N, 2) [σ], ``converged`` bool, ``steps``,
    ``energy`` V [ε], ``virial`` W [ε] and ``max_force`` [ε/σ] at the end.
    """
    x = np.array(pos, dtype=float, order="C")
    status, steps, V, W, fmax = fire(
        x,
        float(L),
        np.ascontiguousarray(diam, float),
        int(pot),
        np.ones(len(x), np.bool_),
        float(ftol),
        0.0,
        int(max_steps),
        float(dt_max),
        float(skin),
    )
    return dict(
        positions=x,
        converged=bool(fmax < ftol),
        steps=int(steps),
        energy=float(V),
        virial=float(W),
        max_force=float(fmax),
        status=int(status),
    )
