"""Power spectra of perturbation trajectories and the numbers that summarise them (paper Fig. 1).

Units: ε, σ, unit masses m; time √(m/ε)σ, angular frequency ω in √(ε/m)/σ.

Definition (paper, Results): for the recorded backbone displacements u(t) = R(t) − R⁰ [σ],

    |R(ω)|² = Σ_c |∫₀^T e^{iωt} ΔR_c(t) dt|²,   ΔR = u − ⟨u⟩_t,   T = n T_k,

summed over all 2N′ coordinates c; units σ² (σ√(m/ε))² = σ⁴ m/ε. From S samples u_m = u(m Δt),
T = (S − 1) Δt, the integral is the trapezoid rule R_c(ω) = Δt Σ_m w_m ΔR_{c,m} e^{iω m Δt}
(w = ½ at both ends, 1 inside) and ⟨u⟩_t the trapezoid mean — the same quadrature as A_k^k in
``nve`` (with a taper, w includes it and ⟨u⟩_t is the taper-weighted mean). It is evaluated
*exactly* on the grid (no FFT interpolation): a chirp-z transform for a uniform grid, a direct
sum otherwise. For a real signal |R(−ω)| = |R(ω)|, so grids are ω ≥ 0.

A window of length T resolves two lines only if they are ≳ 2π/T apart (Rayleigh: the first zero
of the window's sinc). ``frequency_grid`` says whether the run resolves neighbouring harmonic
eigenfrequencies ω_i; the quantifiers turn Fig. 1 into numbers:

* ``power_fraction_at``: the fraction of the power within ±halfwidth of the excited ω_k
  (≈ 1 in the harmonic regime, δ < δ_c);
* ``onset_amplitude``: the first δ at which that fraction drops (compare with δ_c);
* ``line_power_slope``: log-log slope of the line heights |R(ω_i)|² against ω_i (paper: ≈ −2,
  "similar to equipartition", just above onset);
* ``line_contrast`` / ``band_merge_amplitude``: how far the lines stand above the power between
  them, and the δ at which they merge into a continuous band.
"""

import numpy as np

#: two harmonic eigenfrequencies closer than this (relative to ω_max) count as one (degenerate).
DEGENERATE_RTOL = 1e-9
#: complex entries per block of the direct Fourier sum (bounds its memory, ~64 MB).
_BLOCK = 1 << 22


# --------------------------------------------------------------------------------------------
# grid and spectrum
# --------------------------------------------------------------------------------------------


def frequency_grid(omega_harmonic, t_total, omega_max, oversample=4, top=1.2):
    """Uniform grid ω_f = f Δω from 0 to ≥ ``top`` · ω_max with Δω = (2π/T)/oversample.

    omega_harmonic (K,) the harmonic eigenfrequencies ω_i [√(ε/m)/σ] (any order, NaN ignored);
    t_total T [σ√(m/ε)] the length of the recorded signal; omega_max the largest ω_i.

    Returns ``(omega (F,), info)``; info is a JSON-ready dict: ``spacing`` Δω, ``resolution``
    2π/T, ``min_gap`` the smallest gap between distinct neighbouring ω_i (gaps below
    ``DEGENERATE_RTOL`` ω_max are degeneracies, not gaps; inf with < 2 distinct ω_i),
    ``closest_pair`` the two frequencies of that gap, ``n_unresolved`` how many neighbouring
    gaps are < 2π/T, ``resolved`` (bool, min_gap ≥ 2π/T), and ``t_needed`` = 2π/min_gap, the
    run length that would resolve every neighbouring pair.
    """
    t_total, omega_max = float(t_total), float(omega_max)
    if not (np.isfinite(t_total) and t_total > 0):
        raise ValueError(f"t_total must be a positive time, got {t_total}")
    if not (np.isfinite(omega_max) and omega_max > 0):
        raise ValueError(f"omega_max must be a positive frequency, got {omega_max}")
    if oversample < 1:
        raise ValueError(f"oversample must be >= 1 (grid points per 2π/T), got {oversample}")
    res = 2.0 * np.pi / t_total
    d_omega = res / oversample
    n = int(np.ceil(top * omega_max / d_omega - 1e-9)) + 1
    omega = d_omega * np.arange(n)
    w = np.sort(np.asarray(omega_harmonic, float).ravel())
    w = w[np.isfinite(w)]
    gaps = np.diff(w)
    distinct = gaps > DEGENERATE_RTOL * omega_max
    if distinct.any():
        g = np.where(distinct, gaps, np.inf)
        i = int(np.argmin(g))
        min_gap, pair = float(g[i]), [float(w[i]), float(w[i + 1])]
    else:
        min_gap, pair = float("inf"), []
    n_unres = int(np.sum(distinct & (gaps < res)))
    info = dict(
        spacing=float(d_omega),
        resolution=float(res),
        min_gap=min_gap,
        closest_pair=pair,
        n_unresolved=n_unres,
        resolved=bool(min_gap >= res),
        t_needed=float(2.0 * np.pi / min_gap) if np.isfinite(min_gap) else 0.0,
    )
    return omega, info


def _as_signal(samples):
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    elif x.ndim == 3:
        if x.shape[2] != 2:
            raise ValueError(f"samples (S, N', 2) must have last axis 2, got shape {x.shape}")
        x = x.reshape(x.shape[0], -1)
    elif x.ndim != 2:
        raise ValueError(f"samples must be (S,), (S, 2N') or (S, N', 2), got shape {x.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"need at least 2 samples in time, got {x.shape[0]}")
    if not np.all(np.isfinite(x)):
        raise ValueError("samples contain NaN or inf")
    return x


def _uniform_step(omega):
    if omega.size < 3:
        return None
    d = np.diff(omega)
    step = (omega[-1] - omega[0]) / (omega.size - 1)
    if step > 0 and np.all(np.abs(d - step) <= 1e-9 * max(step, abs(omega[-1]))):
        return float(step)
    return None


def _chirp_z(xw, theta0, dtheta, F):
    """(F, C) X_f = Σ_m xw_m e^{i(θ₀ + f Δθ) m} by Bluestein's chirp-z (f m = (f² + m² − (f−m)²)/2).

    Chirp phases are evaluated directly as Δθ k²/2 (k² exact in float64), so the error is
    ~ε·Δθ k² ≲ 1e-10 rad even for 10⁶ samples; columns are blocked to bound memory.
    """
    import scipy.fft as sfft

    S, C = xw.shape
    m = np.arange(S, dtype=float)
    pre = np.exp(1j * (theta0 * m + 0.5 * dtheta * m * m))
    n = sfft.next_fast_len(S + F - 1)
    k = np.arange(-(S - 1), F, dtype=float)
    kern = np.zeros(n, complex)
    ck = np.exp(-0.5j * dtheta * k * k)
    kern[:F] = ck[S - 1 :]
    if S > 1:
        kern[n - (S - 1) :] = ck[: S - 1]
    kern = sfft.fft(kern)
    post = np.exp(0.5j * dtheta * np.arange(F, dtype=float) ** 2)
    out = np.empty((F, C), complex)
    cb = max(1, _BLOCK // n)
    for c in range(0, C, cb):
        a = sfft.fft(xw[:, c : c + cb] * pre[:, None], n, axis=0, workers=-1)
        a *= kern[:, None]
        out[:, c : c + cb] = sfft.ifft(a, axis=0, workers=-1)[:F] * post[:, None]
    return out


def _weighted_signal(samples, sample_dt, window=None):
    """(S, C) Δt w_m ΔR_{c,m}: trapezoid weights (× the taper), the mean under those same
    weights subtracted, so that R(ω = 0) = Σ_m Δt w_m ΔR_m vanishes (to rounding)."""
    x = _as_signal(samples)
    dt = float(sample_dt)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"sample_dt must be a positive time, got {sample_dt}")
    S = x.shape[0]
    w = np.ones(S)
    w[0] = w[-1] = 0.5
    if window == "hann":
        w = w * 2.0 * np.sin(np.pi * np.arange(S) / (S - 1)) ** 2
    elif window is not None:
        raise ValueError(f"window must be None or 'hann', got {window!r}")
    x = x - (w @ x) / w.sum()
    return x * (w * dt)[:, None]


def parseval_total(samples, sample_dt, window=None):
    """∫₀^{π/Δt} |R(ω)|² dω [σ⁴ m/ε · √(ε/m)/σ] of the sampled signal, exactly: π/Δt Σ|Δt w x|².

    The discrete Parseval identity; the power a grid up to ω_top captures, divided by this,
    measures what the grid misses (power above ω_top, or a grid too coarse for the lines).
    """
    xw = _weighted_signal(samples, sample_dt, window)
    return float(np.pi / float(sample_dt) * np.sum(xw * xw))


def fourier_transform(samples, sample_dt, omega_grid, method="auto", window=None):
    """(F, C) complex R_c(ω_f) = Δt Σ_m w_m ΔR_{c,m} e^{iω_f t_m} [σ²√(m/ε)], trapezoid rule.

    samples (S,), (S, 2N′) or (S, N′, 2) displacements u [σ] at t_m = m Δt (``sample_dt`` Δt);
    the time mean is subtracted (below). ``method``: ``"czt"`` (uniform grid only, Bluestein
    chirp-z transform, O((S + F) log(S + F)) per coordinate), ``"direct"`` (blocked matrix
    product, any grid, O(S F C)), or ``"auto"`` (czt when the grid is uniform).

    ``window``: None (the paper's plain integral over [0, T]) or ``"hann"``: ΔR(t) times
    2 sin²(πt/T), a mean-one taper (a line's peak height is unchanged) that trades a 2× wider
    line (main lobe ±4π/T) for leakage falling as (ω − ω_k)⁻⁶ instead of ⁻²: it makes the
    quantifiers sharp. The subtracted mean is the mean under the weights of the transform
    (the trapezoid mean, or with the taper its taper-weighted mean), so |R(0)|² = 0: a mean
    removed under other weights leaves a constant row at ω = 0 (with hann, ~1e-6 of the peak).
    """
    xw = _weighted_signal(samples, sample_dt, window)
    dt = float(sample_dt)
    om = np.atleast_1d(np.asarray(omega_grid, float))
    if om.ndim != 1 or not np.all(np.isfinite(om)):
        raise ValueError(f"omega_grid must be a finite 1-D array, got shape {om.shape}")
    S = xw.shape[0]
    step = _uniform_step(om)
    if method == "auto":
        method = "czt" if step is not None else "direct"
    if method == "czt":
        if step is None:
            raise ValueError("method 'czt' needs a uniform omega_grid; use 'direct'")
        return _chirp_z(xw, om[0] * dt, step * dt, om.size)
    if method != "direct":
        raise ValueError(f"method must be 'auto', 'czt' or 'direct', got {method!r}")
    t = dt * np.arange(S)
    out = np.empty((om.size, xw.shape[1]), complex)
    nb = max(1, _BLOCK // S)
    for a in range(0, om.size, nb):
        ph = np.outer(om[a : a + nb], t)
        out[a : a + nb] = np.exp(1j * ph) @ xw
    return out


def power_spectrum(samples, sample_dt, omega_grid, method="auto", window=None):
    """(F,) |R(ω)|² = Σ_c |R_c(ω)|² [σ⁴ m/ε] on ``omega_grid`` (see ``fourier_transform``).

    samples (S, N′, 2) or (S, 2N′) (or (S,)) displacements u(t) [σ] sampled every
    ``sample_dt`` [σ√(m/ε)], as ``nve.run_batch(record=True)`` returns them. Exact for the
    trapezoid-rule integral of the sampled signal; meaningful up to the Nyquist frequency π/Δt.
    ``window="hann"`` tapers the signal first (see ``fourier_transform``; for the quantifiers).
    """
    R = fourier_transform(samples, sample_dt, omega_grid, method, window)
    return (R.real**2 + R.imag**2).sum(axis=1)


# --------------------------------------------------------------------------------------------
# quantifiers
# --------------------------------------------------------------------------------------------


def _last_axis(axis, values, axis_name, name):
    """(axis (n,), values (..., n)) as float arrays; ValueError naming both if the last axis of
    ``values`` is not len(axis)."""
    x = np.asarray(axis, float)
    v = np.asarray(values, float)
    if x.ndim != 1 or v.shape[-1:] != x.shape:
        raise ValueError(
            f"{name} (..., {axis_name[0]}) must end with len({axis_name[1]}) = {x.size}, "
            f"got {name} {v.shape} and {axis_name[1]} {x.shape}"
        )
    return x, v


def _grid_power(omega_grid, power):
    return _last_axis(omega_grid, power, ("F", "omega_grid"), "power")


def _trapz_weights(om):
    w = np.zeros_like(om)
    d = np.diff(om)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w


def power_fraction_at(omega_grid, power, omega_k, halfwidth):
    """Fraction of the power within |ω − ω_k| ≤ halfwidth: ∫_{window} P dω / ∫_grid P dω.

    omega_grid (F,), power (..., F) → (...) in [0, 1] (NaN where the total power is 0).
    A pure cosine over T puts a fraction ≈ 1 − 2/(π T halfwidth) of the plain spectrum within
    the window (sinc² tails: 0.99 needs halfwidth ≈ 10 · 2π/T), but > 0.999 of a
    ``window="hann"`` spectrum already at halfwidth = 3 · 2π/T. Keep halfwidth below the gap to
    the nearest other harmonic line, or spreading into that line will not show.
    """
    om, P = _grid_power(omega_grid, power)
    w = _trapz_weights(om)
    total = P @ w
    inside = P @ (w * (np.abs(om - float(omega_k)) <= float(halfwidth)))
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(total > 0, inside / np.where(total > 0, total, 1.0), np.nan)
    return frac[()] if frac.ndim == 0 else frac


def _by_delta(delta, values, name):
    """(δ ascending (D,), values (R, D) in that order, leading shape) from delta (D,) and
    values (..., D); ValueError naming ``name`` if the last axis is not len(delta)."""
    d, v = _last_axis(delta, values, ("D", "delta"), name)
    order = np.argsort(d, kind="stable")
    return d[order], v[..., order].reshape(-1, d.size), v.shape[:-1]


def onset_amplitude(delta, fraction, drop=0.1):
    """First δ [σ] (ascending) at which ``fraction`` falls > ``drop`` below its small-δ value.

    delta (D,), fraction (..., D) → (...) float; the small-δ value is the fraction at the
    smallest δ with a finite fraction. NaN if the fraction never drops (or is all NaN). The
    onset lies in (previous δ, returned δ]: the resolution is the δ sweep's.
    """
    d, flat, shape = _by_delta(delta, fraction, "fraction")
    out = np.full(flat.shape[0], np.nan)
    for r, row in enumerate(flat):
        ok = np.flatnonzero(np.isfinite(row))
        if ok.size == 0:
            continue
        base = row[ok[0]]
        below = ok[row[ok] < base - drop]
        if below.size:
            out[r] = d[below[0]]
    out = out.reshape(shape)
    return float(out) if out.ndim == 0 else out


def _line_peaks(om, P, lines, halfwidth):
    """(L,) max of P within ±halfwidth of each line (NaN if the window holds no grid point)."""
    peaks = np.full(lines.size, np.nan)
    lo = np.searchsorted(om, lines - halfwidth, side="left")
    hi = np.searchsorted(om, lines + halfwidth, side="right")
    for i, (a, b) in enumerate(zip(lo, hi)):
        if b > a:
            peaks[i] = P[a:b].max()
    return peaks


def _lines(om, omega_harmonic, halfwidth):
    w = np.sort(np.asarray(omega_harmonic, float).ravel())
    w = w[np.isfinite(w) & (w > 0) & (w - halfwidth >= om[0]) & (w + halfwidth <= om[-1])]
    return w


def line_power_slope(omega_grid, power, omega_harmonic, halfwidth, exclude=None):
    """(slope, standard error, n_lines) of a least-squares fit log P_i = a + s log ω_i.

    P_i is the peak |R|² within ±halfwidth of each harmonic line ω_i (lines whose window leaves
    the grid, or with P_i ≤ 0, are skipped); lines within halfwidth of any ``exclude``
    frequency (typically the excited ω_k, scalar or array) are left out. power (F,) for one
    spectrum. Equipartition over the lines (energy ω_i² a_i²/2 equal) gives s = −2, as the
    paper finds just above onset. (NaN, NaN, n) with fewer than 3 usable lines.
    """
    om, P = _grid_power(omega_grid, power)
    if P.ndim != 1:
        raise ValueError(f"line_power_slope takes one spectrum (F,), got power {P.shape}")
    lines = _lines(om, omega_harmonic, halfwidth)
    if exclude is not None:
        ex = np.atleast_1d(np.asarray(exclude, float))
        lines = lines[np.all(np.abs(lines[:, None] - ex[None, :]) > halfwidth, axis=1)]
    peaks = _line_peaks(om, P, lines, halfwidth)
    ok = np.isfinite(peaks) & (peaks > 0)
    n = int(ok.sum())
    if n < 3:
        return float("nan"), float("nan"), n
    x, y = np.log(lines[ok]), np.log(peaks[ok])
    xm = x - x.mean()
    sxx = float(xm @ xm)
    if sxx == 0:
        return float("nan"), float("nan"), n
    s = float(xm @ (y - y.mean()) / sxx)
    r = y - y.mean() - s * xm
    se = float(np.sqrt((r @ r) / (n - 2) / sxx))
    return s, se, n


def line_contrast(omega_grid, power, omega_harmonic, halfwidth):
    """Median over neighbouring line pairs of log₁₀(line peak / power between lines) [decades].

    For each pair of neighbouring harmonic lines (ω_i, ω_{i+1}) more than 2·halfwidth apart:
    c_i = ½ (log₁₀ P_i + log₁₀ P_{i+1}) − log₁₀ median{P(ω) : ω_i + hw < ω < ω_{i+1} − hw},
    with P_i the peak within ±hw of ω_i. Discrete populated lines give several decades; a
    continuous band (lines lost) gives ≈ 0. Below onset only ω_k carries power, the other
    "lines" are window leakage, and the contrast is also small — see ``band_merge_amplitude``.
    power (..., F) → (...) (NaN where no pair of lines qualifies).
    """
    om, P = _grid_power(omega_grid, power)
    lines = _lines(om, omega_harmonic, halfwidth)
    flat = P.reshape(-1, om.size)
    out = np.full(flat.shape[0], np.nan)
    a = np.searchsorted(om, lines[:-1] + halfwidth, side="right")
    b = np.searchsorted(om, lines[1:] - halfwidth, side="left")
    use = (np.diff(lines) > 2 * halfwidth) & (b > a)
    with np.errstate(divide="ignore", invalid="ignore"):
        for r, row in enumerate(flat):
            peaks = np.log10(_line_peaks(om, row, lines, halfwidth))
            c = []
            for i in np.flatnonzero(use):
                between = np.median(row[a[i] : b[i]])
                c.append(0.5 * (peaks[i] + peaks[i + 1]) - np.log10(between))
            c = np.asarray(c)
            c = c[np.isfinite(c)]
            if c.size:
                out[r] = np.median(c)
    out = out.reshape(P.shape[:-1])
    return float(out) if out.ndim == 0 else out


def band_merge_amplitude(delta, contrasts, threshold=1.0, after=None):
    """δ [σ] where the discrete lines merge into a continuous band (NaN if they never do).

    delta (D,), contrasts (..., D) from ``line_contrast`` [decades] → (...): the first δ,
    beyond the δ of maximum contrast (or beyond ``after``, e.g. the onset amplitude, if
    given), at which the contrast falls below ``threshold``. NaN also when the contrast never
    exceeds ``threshold`` (lines never stood out).
    """
    d, flat, shape = _by_delta(delta, contrasts, "contrasts")
    out = np.full(flat.shape[0], np.nan)
    for r, row in enumerate(flat):
        fin = np.isfinite(row)
        if not fin.any() or np.nanmax(row) < threshold:
            continue
        if after is None:  # strictly beyond the maximum
            first = int(np.nanargmax(np.where(fin, row, -np.inf))) + 1
        else:  # from the first δ ≥ after
            first = int(np.searchsorted(d, float(after), side="left"))
        idx = np.flatnonzero(fin & (np.arange(d.size) >= first) & (row < threshold))
        if idx.size:
            out[r] = d[idx[0]]
    out = out.reshape(shape)
    return float(out) if out.ndim == 0 else out
