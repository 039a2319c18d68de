"""Tunable knobs of the physics, with their defaults (the single place defaults live; the
config schema reads them from here). Plain dataclasses: importing this never loads numba."""

from dataclasses import dataclass


@dataclass(frozen=True)
class Protocol:
    """Knobs of the jamming protocol (lengths in σ, energies in ε, forces in ε/σ)."""

    phi_init: float = 0.80
    dphi_step: float = 2e-3
    dphi_ref: float = 1e-6
    dphi_rtol: float = 1e-4
    fire_ftol: float = 1e-11
    ftol: float = 1e-14
    jam_factor: float = 1e-3
    frel_coarse: float = 1e-4
    coarse_window: float = 0.05
    jump_factor: float = 20.0
    compress_factor: float = 3.1622776601683795
    max_restarts: int = 5
    max_unstable: int = 12
    max_attempts: int = 4
    max_fire_steps: int = 2_000_000
    max_cycles: int = 400
    skin: float = 0.3
