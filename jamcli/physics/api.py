"""The public physics surface: the one import path into ``jamcli.physics`` from outside it.

Scripts, examples and benchmarks import physics from here only; the stages import from here
what it covers (so a benchmark measures the code the pipeline runs). Units: ε, σ, unit masses
m; time √(m/ε)σ, frequencies its inverse. One argument order everywhere: positions (N, 2) [σ],
box side L [σ], diameters (N,) [σ], then the potential id. Names, by sub-package:

* interactions — ``SPRING``, ``HERTZ``, ``RLJ``, ``POTENTIALS`` {name: id}, ``potential_id``;
  ``build_pairs(pos, L, diam, skin)`` the periodic neighbour list (P, 4) of (i, j, sx, sy);
  ``contact_mask``, ``find_rattlers``, ``hessian_csr(pos, L, diam, pairs, pot, keep)``;
* packing — ``make_packing(n, dphi, pot, seed, proto)`` a jammed packing at Δφ above jamming
  (``Protocol`` its settings, ``PackingFailed``); ``minimise_packing`` FIRE relaxation of
  given positions (``FireStatus``); ``newton_polish`` Newton steps to a force tolerance;
  ``pair_state(pos, L, diam, pot)`` energy, virial, forces, pairs and contacts;
* harmonic — ``normal_modes`` (dense), ``sparse_modes``, ``backbone_hessian``,
  ``lambda_max_estimate``, ``reduced_matrix``; thresholds ``critical_amplitudes`` (paper
  Eq. 3, ``ContactEvent``) and ``second_order_delta_c`` / ``second_order_projection`` /
  ``second_order_weights``;
* dynamics — ``System(R0, L, diam, pot, contact, skin)`` the backbone and its pair tables
  (``CONTACTS``, ``ONE_SIDED``, ``TWO_SIDED``; ``start_skin``; ``System.widened`` the one
  skin-retry policy, ``LeftBasin`` beyond it); ``run_batch(system, modes, omega, delta,
  options)`` the perturb stage's driver (step choice, refinement, skin retries) with
  ``RunOptions``; ``integrate_batch`` one SIMD group at a fixed step; ``lane_forces`` /
  ``lane_energy`` the kernels on (N′, 2, B) lanes, ``lane_count``, ``PAD``; the step choice
  ``INTEGRATORS``, ``steps_per_period``, ``check_step``, ``energy_stride``,
  ``refine_factor``; flags ``FlagReason``, ``FLAG_REASONS``, ``EFFECTIVE_REASONS``,
  ``flag_reasons``, ``REFINE``; δ_c^a by ``bisect_delta_c`` (``linear_delta_c`` its guess,
  ``root_residual`` the check of an analytic δ_c); thermal runs ``effective_run``,
  ``thermal_moments``, ``moments_modes``, ``discrete_frequency``, ``min_periods``;
* analysis — ``ensemble_mean``, ``weighted_lstsq``, ``fit_delta_scaling``,
  ``fit_energy_scaling``, ``tail_slope``, ``delta_star``, ``bootstrap_delta_star_se``; the
  tables' statistics over packings: ``sample_mean`` (Student-t below 10 samples),
  ``power_law_fit`` (errors scaled by √χ²_red above 1), ``difference_test``, ``welch_test``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .analysis.statistics import (
    bootstrap_delta_star_se,
    delta_star,
    difference_test,
    ensemble_mean,
    fit_delta_scaling,
    fit_energy_scaling,
    power_law_fit,
    sample_mean,
    tail_slope,
    weighted_lstsq,
    welch_test,
)
from .dynamics.flags import EFFECTIVE_REASONS, FLAG_REASONS, REFINE, FlagReason, flag_reasons
from .dynamics.integrators import (
    INTEGRATORS,
    check_step,
    energy_stride,
    refine_factor,
    steps_per_period,
)
from .dynamics.nve import (
    PAD,
    RunOptions,
    integrate_batch,
    lane_count,
    lane_energy,
    lane_forces,
    run_batch,
)
from .dynamics.onset import bisect_delta_c, linear_delta_c, root_residual
from .dynamics.system import (
    CONTACTS,
    ONE_SIDED,
    TWO_SIDED,
    LeftBasin,
    System,
    start_skin,
)
from .dynamics.thermal import (
    discrete_frequency,
    effective_run,
    min_periods,
    moments_modes,
    thermal_moments,
)
from .harmonic.delta_c import (
    ContactEvent,
    critical_amplitudes,
    second_order_delta_c,
    second_order_projection,
    second_order_weights,
)
from .harmonic.eigen import normal_modes, reduced_matrix
from .harmonic.sparse_eigen import backbone_hessian, lambda_max_estimate, sparse_modes
from .interactions.forces import contact_mask
from .interactions.hessian import hessian_csr
from .interactions.neighbors import build_pairs
from .interactions.potentials import HERTZ, POTENTIALS, RLJ, SPRING, potential_id
from .interactions.rattlers import find_rattlers
from .packing.fire import FireStatus, fire, newton_polish
from .packing.fire import state as pair_state
from .packing.protocol import PackingFailed, make_packing
from .packing.settings import Protocol

__all__ = [
    "CONTACTS",
    "EFFECTIVE_REASONS",
    "FLAG_REASONS",
    "HERTZ",
    "INTEGRATORS",
    "ONE_SIDED",
    "PAD",
    "POTENTIALS",
    "REFINE",
    "RLJ",
    "SPRING",
    "TWO_SIDED",
    "ContactEvent",
    "FireStatus",
    "FlagReason",
    "LeftBasin",
    "PackingFailed",
    "Protocol",
    "RunOptions",
    "System",
    "backbone_hessian",
    "bisect_delta_c",
    "bootstrap_delta_star_se",
    "build_pairs",
    "check_step",
    "contact_mask",
    "critical_amplitudes",
    "delta_star",
    "discrete_frequency",
    "effective_run",
    "energy_stride",
    "ensemble_mean",
    "find_rattlers",
    "fit_delta_scaling",
    "fit_energy_scaling",
    "flag_reasons",
    "hessian_csr",
    "integrate_batch",
    "lambda_max_estimate",
    "lane_count",
    "lane_energy",
    "lane_forces",
    "linear_delta_c",
    "make_packing",
    "min_periods",
    "minimise_packing",
    "moments_modes",
    "newton_polish",
    "normal_modes",
    "pair_state",
    "potential_id",
    "reduced_matrix",
    "refine_factor",
    "root_residual",
    "run_batch",
    "second_order_delta_c",
    "second_order_projection",
    "second_order_weights",
    "sparse_modes",
    "start_skin",
    "steps_per_period",
    "tail_slope",
    "thermal_moments",
    "weighted_lstsq",
    "welch_test",
    "sample_mean",
    "power_law_fit",
    "difference_test",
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
    list skin. Returns dict ``positions`` (N, 2) [σ], ``converged`` bool (max_force < ftol),
    ``steps``, ``energy`` V [ε], ``virial`` W [ε] and ``max_force`` [ε/σ] at the end, and
    ``status`` the ``FireStatus`` FIRE ended with (CONVERGED, ZERO_ENERGY: the energy per
    particle fell to 0, an unjammed state, or MAX_STEPS).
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
        status=FireStatus(int(status)),
    )
