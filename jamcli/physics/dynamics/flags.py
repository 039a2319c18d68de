"""Why a run is flagged: the ``flag_reason`` codes of the perturb and effective stores.

The codes are stored as int8 (``flag_reason``), with two attributes beside them: ``legend``
{code: text} and ``codes`` {name: code} (``stages.common.write_flags``). Their values are
fixed: a store written by any version reads the same.
"""

from enum import IntEnum

import numpy as np

#: times a run missing energy_tol is rerun at a finer automatic step (``refined_steps``).
REFINE = 3


class FlagReason(IntEnum):
    """``flag_reason`` of a run; 0 = not flagged. ``SINGULAR`` is the effective stage's own."""

    OK = 0
    FIXED_STEP = 1
    UNRESOLVED = 2
    ESCAPED = 3
    NO_ENERGY_SCALE = 4
    SINGULAR = 5


#: the legend of a constant-energy run's reasons (perturb stores, mode and thermal starts)
FLAG_REASONS = {
    FlagReason.OK: "ok",
    FlagReason.FIXED_STEP: "fixed step: energy error above energy_tol at the user's perturb.dt",
    FlagReason.UNRESOLVED: "unresolved: energy error still above energy_tol after the automatic "
    f"step was refined {REFINE} times",
    FlagReason.ESCAPED: "escaped: the displacements left the box's half (the perturbation "
    "melted the packing)",
    FlagReason.NO_ENERGY_SCALE: "no energy scale: E₀ ≤ 0 (the start is not above R⁰ in energy)",
}
#: the effective stage's legend: the runs' reasons and a singular covariance
EFFECTIVE_REASONS = {
    **FLAG_REASONS,
    FlagReason.SINGULAR: "singular: the displacement covariance C is singular (run too "
    "short for the time-bandwidth count)",
}


def flag_reasons(energy_error, energy_tol, fixed_step, escaped=None):
    """(…) int8 ``FlagReason`` codes from energy errors, the tolerance, whether the user fixed
    the step, and an optional ``escaped`` mask. inf = E₀ ≤ 0; NaN counts as a miss."""
    err = np.asarray(energy_error, float)
    miss = FlagReason.FIXED_STEP if fixed_step else FlagReason.UNRESOLVED
    out = np.where(err <= energy_tol, FlagReason.OK, miss).astype(np.int8)
    out[np.isposinf(err)] = FlagReason.NO_ENERGY_SCALE
    if escaped is not None:
        out[np.asarray(escaped, bool)] = FlagReason.ESCAPED
    return out
