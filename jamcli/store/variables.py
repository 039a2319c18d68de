"""What every stored array means: CF ``long_name`` and ``units`` in reduced units, and which
arrays are coordinates, so a store opened with ``xarray.open_zarr`` explains itself.

Reduced units: lengths in σ (the small disk diameter), energies in ε (the potential's scale),
masses m = 1, so forces are ε/σ, frequencies √(ε/m)/σ, times σ√(m/ε); "1" is dimensionless
(counts, fractions, flags, indices). ``store.StoreWriter.finish`` attaches these attributes to
every array it wrote (an attribute the stage set itself, e.g. the δ grid's, is kept).
"""

SIGMA, EPS, FORCE, FREQ, TIME, ONE = (
    "sigma",
    "epsilon",
    "epsilon/sigma",
    "sqrt(epsilon/m)/sigma",
    "sigma*sqrt(m/epsilon)",
    "1",
)
LAMBDA = "epsilon/(m*sigma^2)"  # eigenvalue λ = ω²

#: array name → (long_name, units); "stage.name" overrides the name for one stage.
VARIABLES = {
    # packings (pack; copied into modes)
    "positions": ("disk centres R0 in [0, L) at the energy minimum", SIGMA),
    "diameters": ("disk diameters d_i (bidisperse: 1 and 1.4)", SIGMA),
    "box": ("side length L of the periodic square box", SIGMA),
    "phi": ("packing fraction phi", ONE),
    "phi_J": ("packing fraction phi_J at jamming", ONE),
    "seed": ("random seed of the packing", ONE),
    "energy": ("potential energy V at the minimum", EPS),
    "pressure": ("pressure p", "epsilon/sigma^2"),
    "max_force": ("largest net force on a disk at the minimum", FORCE),
    "n_contacts": ("contacts N_c between backbone disks", ONE),
    "n_backbone": ("backbone disks N' (rattlers removed)", ONE),
    "attempts": ("attempts the packing took (fresh random start each)", ONE),
    "ok": ("packing made: jammed at phi_J + dphi and force-balanced", ONE),
    # pack stores written by `jamcli import` (besides the arrays above)
    "pack.dphi": ("dphi = phi - phi_J estimated from the state: alpha V phi / (p A)", ONE),
    "dphi_trusted": ("the dphi estimate holds (force-balanced MS, dphi <= 1e-2)", ONE),
    "max_overlap": ("deepest overlap 1 - r_ij / sigma_ij of the packing", ONE),
    "moved": ("largest displacement of a disk by --polish (0 without)", SIGMA),
    "n_rattlers": ("rattlers (< 3 contacts, removed iteratively)", ONE),
    # modes
    "mode": ("mode number k (1-based, ascending omega_k)", ONE),
    "omega": ("eigenfrequency omega_k", FREQ),
    "eigenvalue": ("eigenvalue lambda_k = omega_k^2 of the dynamical matrix", LAMBDA),
    "vectors": ("unit eigenvector e_k (zero on rattlers)", ONE),
    "rattler": ("disk is a rattler (< 3 contacts, removed iteratively)", ONE),
    "present": ("mode k exists in the packing and was computed", ONE),
    "degenerate": ("mode k lies in a degenerate cluster (only the cluster's span is defined)", ONE),
    "n_modes": ("vibrational modes 2N' - 2 of the packing", ONE),
    "residual": ("eigen-residual max_k |D e_k - lambda_k e_k| / lambda_max", ONE),
    "orthonormality": ("orthonormality error max |W^T W - I| of the eigenvectors", ONE),
    "lambda_min": ("lowest eigenvalue lambda_1", LAMBDA),
    "lambda_max": ("largest eigenvalue lambda_max = omega_max^2", LAMBDA),
    "modes.ok": ("mechanically stable: no negative eigenvalue, no extra zero mode", ONE),
    # deltac
    "delta_break": ("amplitude along +-e_k at which an existing contact first breaks", SIGMA),
    "delta_form": ("amplitude along +-e_k at which a new contact first forms", SIGMA),
    "delta_c": ("critical amplitude delta_c: first change of the contact network", SIGMA),
    "delta_c2": ("second-order onset delta_c^(2): first change on the curved path", SIGMA),
    "energy_c": ("mode energy E_c = omega_k^2 delta_c^2 / 2 at delta_c", EPS),
    "event": (
        "first event at delta_c: 0 a contact breaks, 1 one forms, -1 none (codes attribute)",
        ONE,
    ),
    "sign": ("side of the first event: +1 along +e_k, -1 along -e_k, 0 none", ONE),
    "pair": ("disks (i, j) of the first event (-1: none)", ONE),
    "hist_edges": ("edges of the logarithmic delta_c bins", SIGMA),
    "hist_density": ("probability density P(delta_c) over the ensemble", "1/sigma"),
    "deltac.ok": ("mechanically stable (from the modes store)", ONE),
    # scaling (one row per (N, dphi) group)
    "N": ("number of disks N", ONE),
    "dphi": ("distance to jamming dphi = phi - phi_J", ONE),
    "mean_delta_c": ("ensemble mean <delta_c>", SIGMA),
    "se_delta_c": ("standard error of <delta_c> over packings", SIGMA),
    "E_star": ("E* = <omega_k^2 delta_c^2>", EPS),
    "se_E_star": ("standard error of E* over packings", EPS),
    "tail_slope": ("tail slope alpha of P(delta_c)", ONE),
    "packings": ("packings in the group", ONE),
    # perturb
    "packing": ("packing index in the modes store", ONE),
    "amplitude": ("amplitude delta of the start R0 + delta e_k", SIGMA),
    "A": ("harmonicity A_k^k (paper Eq. 4)", ONE),
    "nc_mean": ("time-averaged contact number <N_c>_t", ONE),
    "delta_nc": ("contacts lost on average, N_c0 - <N_c>_t", ONE),
    "nc0": ("contacts N_c0 at R0 (backbone)", ONE),
    "changed": ("the contact network changed during the run", ONE),
    "t_change": ("time of the first contact change, in periods T_k = 2 pi / omega_k", ONE),
    "energy_error": ("energy error max_t |E(t) - E0| / E0", ONE),
    "dt": ("time step", TIME),
    "steps_per_period": ("time steps per period T_k", ONE),
    "refinements": ("reruns at a finer automatic time step", ONE),
    "escaped": ("the run left its basin (displacements beyond half the box)", ONE),
    "flag": ("the run is flagged (reason in flag_reason)", ONE),
    "flag_reason": ("why the run is flagged (legend and codes attributes; 0 ok)", ONE),
    "omega_max": ("largest eigenfrequency omega_max of the packing", FREQ),
    "omega_harmonic": ("every harmonic eigenfrequency omega_i of the packing", FREQ),
    "sample_dt": ("time between recorded trajectory samples", TIME),
    "delta_ca": ("threshold delta_c^a from bisection of constant-energy runs", SIGMA),
    "delta_ca_error": ("relative difference delta_c^a / delta_c - 1", ONE),
    # perturb, thermal start (perturb.initial: thermal): one run per (packing, energy, repeat)
    "run": ("run index r = level * repeats + repeat", ONE),
    "run_level": ("index of the run's energy in the level grid", ONE),
    "run_repeat": ("repeat of the run (its random phases)", ONE),
    "perturb.energy": ("energy per backbone particle eps_p of the thermal start (harmonic)", EPS),
    "energy_start": ("simulated energy per backbone particle E0/N' at the start", EPS),
    "steps": ("time steps of the run", ONE),
    "sample_stride": ("time steps between the samples of the sums", ONE),
    "samples": ("samples in the sums", ONE),
    "sum_u": (
        "sum over samples of u = R - R0 on the backbone (x1, y1, x2, ...; zero-padded beyond 2N')",
        SIGMA,
    ),
    "sum_uu": ("sum over samples of u u^T (lower triangle; upper zero; zero-padded)", "sigma^2"),
    "sum_vv": ("sum over samples of v v^T (lower triangle; upper zero; zero-padded)", "epsilon/m"),
    "wall": ("wall time of the task", "s"),
    "perturb.E_star": ("E* = <omega_k^2 delta_c^2> of the packing (total energy)", EPS),
    "effective.E_star": ("E* = <omega_k^2 delta_c^2> of the packing (total energy)", EPS),
    # effective
    "effective.energy": ("energy per backbone particle eps_p of the thermal start", EPS),
    "omega_eff": ("effective frequency from K e = omega^2 C e (ascending)", FREQ),
    "overlap": ("best overlap max_j |e_k . e_eff,j|^2 of harmonic mode k", ONE),
    "participation": (
        "participation (sum_j O_kj)^2 / sum_j O_kj^2 of harmonic mode k over the effective modes",
        ONE,
    ),
    "frequency_error": ("omega_eff / omega_k - 1 (both ascending)", ONE),
    "mean_shift": ("largest mean displacement max_i |u_i mean| from R0", SIGMA),
    "eigen_residual": ("max_j |P(K - omega_j^2 C) e_j| / (|K|_F + omega_j^2 |C|_F)", ONE),
    "energy_ratio": ("total energy over E* of the packing, eps_p N' / E*", ONE),
    # spectrum
    "omega_grid": ("frequency grid omega of the packing's spectra (NaN beyond grid_size)", FREQ),
    "grid_size": ("frequencies in the packing's grid", ONE),
    "power": ("power spectrum |R(omega)|^2 of the displacements", "sigma^4*m/epsilon"),
    "fraction": ("fraction of the power within the window around omega_k", ONE),
    "line_contrast": ("median log10(line peak / power between lines), in decades", ONE),
    "onset": ("onset amplitude where the power fraction at omega_k first drops", SIGMA),
    "onset_over_delta_c": ("onset amplitude / delta_c", ONE),
    "line_slope": ("log-log slope of the line power against omega just above onset", ONE),
    "band_merge": ("amplitude where the lines merge into a continuous band", SIGMA),
    "parseval_defect": ("fraction of the run's power the frequency grid misses", ONE),
    "reference_onset_ratio": ("onset of the reference store / this onset", ONE),
}

#: Arrays that are coordinates though not named as their dimension (CF ``coordinates``):
#: attached to every array whose dimensions include theirs.
AUX_COORDS = ("seed", "amplitude", "omega_grid", "N", "dphi", "run_level", "run_repeat")

#: The perturb δ grid (``delta`` (D,)) by the kind of ``perturb.delta``.
DELTA_GRID = {
    "absolute": ("amplitude delta (the perturb.delta grid)", SIGMA),
    "ratio": ("amplitude grid delta / delta_c", ONE),
    "offset": ("amplitude grid delta - delta_c", SIGMA),
}


def attributes(stage, name):
    """{long_name, units} of array ``name`` in a ``stage`` store ({} if not described)."""
    v = VARIABLES.get(f"{stage}.{name}") or VARIABLES.get(name)
    return {"long_name": v[0], "units": v[1]} if v else {}


def delta_attributes(kind):
    """{long_name, units} of the δ grid of kind ``absolute``, ``ratio`` or ``offset``."""
    long_name, units = DELTA_GRID[kind]
    return {"long_name": long_name, "units": units}


def trajectory_attributes(sample_dt):
    """Attributes of a recorded run: u(t) [σ] of the backbone disks, every ``sample_dt``."""
    return {
        "long_name": "displacements u(t) = R(t) - R0 of the backbone disks (rattlers "
        "removed), sampled every sample_dt",
        "units": SIGMA,
        "sample_dt": float(sample_dt),
        "sample_dt_units": TIME,
    }
