"""Ensemble statistics of critical amplitudes: means, log-binned P(δ_c), power-law fits.

Plain numpy, no I/O. Inputs are arrays over packings (M) and modes (K), NaN where a packing has
fewer modes (ignored everywhere). Lengths in σ, energies in ε, ω in √(ε/m)/σ.

Errors. Modes of one packing are correlated, so the standard error of an ensemble mean is taken
over packings: se = std(per-packing means, ddof=1)/√M (M ≥ 2; with one packing the naive
std/√count over modes is returned and flagged by ``se_over='modes'``).

Fits (paper Fig. 3) are weighted linear least squares in logs,
    log⟨δ_c⟩ = c + a log Δφ − λ log N,      log E* = c + 2 log Δφ − β log N   (E* = ⟨ω² δ_c²⟩),
with σ_log = se/mean per point. Parameter covariances are (XᵀWX)⁻¹ scaled by the reduced χ²
(``scipy.optimize.curve_fit``'s default, absolute_sigma=False), so errors reflect the scatter
about the power law as well as the ensemble noise. The E* fit is also done with the Δφ
exponent free (``gamma``). Natural logs; exponents do not depend on the base.

The tables of docs/data/ (issue 25) use one set of helpers: ``sample_mean`` (mean, standard
error and a confidence interval over independent samples — packings, never modes — with
Student-t quantiles below ``T_BELOW`` samples), ``power_law_fit`` (weighted or unweighted, errors
scaled by √χ²_red only when it exceeds 1) and ``difference_test`` / ``welch_test`` (the
significance of a claimed difference: Welch's t with Welch–Satterthwaite degrees of freedom,
its two-sided p and the difference in σ).
"""

import math

import numpy as np
from scipy import stats

#: below this many independent samples an interval uses Student-t quantiles (normal above)
T_BELOW = 10
#: the confidence of a ±1σ normal interval, the default level of ``sample_mean``
ONE_SIGMA = math.erf(1.0 / math.sqrt(2.0))


def ensemble_mean(values):
    """Mean of finite entries of an (M, K) array, with its standard error.

    Returns dict(mean, se, n_packings, n_values, se_over ('packings' or 'modes')).
    """
    v = np.atleast_2d(np.asarray(values, dtype=np.float64))
    ok = np.isfinite(v)
    n = int(ok.sum())
    if n == 0:
        return dict(mean=np.nan, se=np.nan, n_packings=0, n_values=0, se_over="packings")
    mean = float(v[ok].mean())
    rows = ok.any(axis=1)
    per = np.array([v[i, ok[i]].mean() for i in np.flatnonzero(rows)])
    if per.size >= 2:
        se, over = float(per.std(ddof=1) / np.sqrt(per.size)), "packings"
    else:
        se = float(v[ok].std(ddof=1) / np.sqrt(n)) if n >= 2 else np.nan
        over = "modes"
    return dict(mean=mean, se=se, n_packings=int(per.size), n_values=n, se_over=over)


def ensemble_summary(delta_c, omega):
    """⟨δ_c⟩ [σ] and E* = ⟨ω² δ_c²⟩ [ε] with standard errors, from (M, K) arrays.

    Returns dict(mean_delta, se_delta, E_star, se_E, n_packings, n_values); infinite δ_c
    (a mode whose contacts never change) are excluded like NaN.
    """
    d = np.asarray(delta_c, dtype=np.float64)
    w = np.asarray(omega, dtype=np.float64)
    md = ensemble_mean(d)
    me = ensemble_mean(w**2 * d**2)
    return dict(
        mean_delta=md["mean"],
        se_delta=md["se"],
        E_star=me["mean"],
        se_E=me["se"],
        n_packings=md["n_packings"],
        n_values=md["n_values"],
    )


def log_histogram(values, bins=40, range=None):
    """P(δ) on logarithmic bins, normalised as a density in δ: Σ P_b Δδ_b = 1.

    values: any shape (non-finite and non-positive entries dropped); bins: number of bins or
    (B + 1,) edges; range: (lo, hi) for the edges (default: data min/max). Returns
    dict(edges (B+1,), centers (B,) geometric, density (B,), counts (B,) int, n).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v) & (v > 0.0)]
    if np.ndim(bins) == 0:
        if v.size == 0 and range is None:
            raise ValueError("no positive finite values to bin and no range given")
        lo, hi = (v.min(), v.max()) if range is None else range
        if hi <= lo * (1.0 + 1e-9):  # one value to rounding: bins of relative width ~1e-6/B
            lo, hi = lo * (1.0 - 1e-6), hi * (1.0 + 1e-6)
        edges = np.geomspace(lo, hi, int(bins) + 1)
    else:
        edges = np.asarray(bins, dtype=np.float64)
    widths = np.diff(edges)
    if not np.all(widths > 0.0):
        raise ValueError("histogram edges must increase strictly")
    counts, _ = np.histogram(v, bins=edges)
    density = counts / (max(v.size, 1) * widths)
    return dict(
        edges=edges,
        centers=np.sqrt(edges[:-1] * edges[1:]),
        density=density,
        counts=counts,
        n=int(v.size),
    )


def weighted_lstsq(X, y, sigma=None, scale="always"):
    """Weighted linear least squares y ≈ X p.

    X (n, q); y (n,); sigma (n,) standard errors of y (None: equal weights). ``scale``:
    "always" multiplies the covariance (XᵀWX)⁻¹ by the reduced χ² (curve_fit's
    absolute_sigma=False; the only sensible choice without sigma), "above1" only when
    χ²_red > 1 (the errors of sigma are trusted when the points scatter less than they say).
    Returns dict(params (q,), cov (q, q), errors (q,), chi2, dof, chi2_red, scaled (bool)).
    With n = q the fit is exact and the errors are NaN.
    """
    if scale not in ("always", "above1"):
        raise ValueError(f"scale must be 'always' or 'above1', not {scale!r}")
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n, q = X.shape
    if n < q:
        raise ValueError(f"{n} points cannot fix {q} parameters")
    s = np.ones(n) if sigma is None else np.asarray(sigma, dtype=np.float64)
    if np.any(~np.isfinite(s)) or np.any(s <= 0):
        s = np.ones(n)  # unusable errors: fall back to equal weights
    A = X / s[:, None]
    b = y / s
    params, *_ = np.linalg.lstsq(A, b, rcond=None)
    r = b - A @ params
    chi2 = float(r @ r)
    dof = n - q
    chi2_red = chi2 / dof if dof > 0 else np.nan
    factor = chi2_red if scale == "always" or sigma is None else max(chi2_red, 1.0)
    cov = np.linalg.pinv(A.T @ A) * (factor if dof > 0 else np.nan)
    return dict(
        params=params,
        cov=cov,
        errors=np.sqrt(np.abs(np.diag(cov))),
        chi2=chi2,
        dof=dof,
        chi2_red=chi2_red,
        scaled=bool(dof > 0 and factor != 1.0),
    )


def sample_mean(values, confidence=ONE_SIGMA):
    """Mean of independent samples (e.g. one value per packing) with its standard error and a
    two-sided confidence interval.

    values (n,) (non-finite entries dropped). se = std(ddof=1)/√n; the interval is mean ±
    q·se with q the Student-t quantile of n − 1 degrees of freedom when n < ``T_BELOW``, the
    normal one otherwise (at the default confidence, 68.27 %, q = 1 for large n: the ±se).
    Returns dict(mean, se, n, dof, q, lo, hi, interval ('t' or 'normal'); NaN se and bounds
    for n < 2).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    n = int(v.size)
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), not {confidence}")
    mean = float(v.mean()) if n else math.nan
    if n < 2:
        return dict(
            mean=mean,
            se=math.nan,
            n=n,
            dof=n - 1,
            q=math.nan,
            lo=math.nan,
            hi=math.nan,
            interval="t",
        )
    se = float(v.std(ddof=1) / math.sqrt(n))
    p = 0.5 * (1.0 + confidence)
    kind = "t" if n < T_BELOW else "normal"
    q = float(stats.t.ppf(p, n - 1) if kind == "t" else stats.norm.ppf(p))
    return dict(
        mean=mean, se=se, n=n, dof=n - 1, q=q, lo=mean - q * se, hi=mean + q * se, interval=kind
    )


def packing_means(values):
    """(M,) mean over the finite entries of each row of an (M, K) packings × modes array:
    the independent samples of an ensemble (rows with no finite entry dropped)."""
    v = np.atleast_2d(np.asarray(values, dtype=np.float64))
    ok = np.isfinite(v)
    rows = ok.any(axis=1)
    return np.array([v[i, ok[i]].mean() for i in np.flatnonzero(rows)])


def power_law_fit(x, y, se=None):
    """Fit y = A x^p, i.e. log y = log A + p log x, by least squares in logs.

    x, y (n,) positive (other points dropped); se (n,) standard errors of y (None:
    unweighted). Weighted: σ_log = se/y, and the errors are scaled by √χ²_red when χ²_red > 1
    (the points scatter more than their errors allow) and left alone otherwise. Unweighted:
    the residual scatter sets the errors (ordinary least squares, as scipy.stats.linregress).
    Returns dict(p, p_err, A, log_A, log_A_err, chi2_red, dof, n, scaled, weighted).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    weighted = se is not None
    s = np.broadcast_to(np.asarray(np.nan if se is None else se, np.float64), y.shape).ravel()
    ok = np.isfinite(x) & (x > 0) & np.isfinite(y) & (y > 0)
    if weighted:
        ok &= np.isfinite(s) & (s > 0)
    if ok.sum() < 2 or np.ptp(np.log(x[ok])) == 0:
        raise ValueError("a power law needs two points at different x")
    lx = np.log(x[ok])
    f = weighted_lstsq(
        np.column_stack([np.ones_like(lx), lx]),
        np.log(y[ok]),
        s[ok] / y[ok] if weighted else None,
        scale="above1",
    )
    return dict(
        p=float(f["params"][1]),
        p_err=float(f["errors"][1]),
        A=float(np.exp(f["params"][0])),
        log_A=float(f["params"][0]),
        log_A_err=float(f["errors"][0]),
        chi2_red=float(f["chi2_red"]),
        dof=int(f["dof"]),
        n=int(ok.sum()),
        scaled=f["scaled"],
        weighted=weighted,
    )


def difference_test(a, se_a, dof_a, b, se_b, dof_b):
    """Significance of a − b from two estimates with standard errors and degrees of freedom
    (sample sizes − 1, or fit dofs; inf for a known σ): Welch's t = (a − b)/√(se_a² + se_b²)
    with Welch–Satterthwaite ν = (se_a² + se_b²)² / (se_a⁴/ν_a + se_b⁴/ν_b).

    Returns dict(diff, se, sigma (|a − b| in units of se), t, dof, p (two-sided, Student-t
    of ν)).
    """
    va, vb = float(se_a) ** 2, float(se_b) ** 2
    se = math.sqrt(va + vb)
    diff = float(a) - float(b)
    if not (se > 0 and math.isfinite(se)):
        return dict(diff=diff, se=se, sigma=math.nan, t=math.nan, dof=math.nan, p=math.nan)
    den = (va * va / dof_a if va else 0.0) + (vb * vb / dof_b if vb else 0.0)
    nu = (va + vb) ** 2 / den if den > 0 else math.inf
    t = diff / se
    p = float(2.0 * (stats.t.sf(abs(t), nu) if math.isfinite(nu) else stats.norm.sf(abs(t))))
    return dict(diff=diff, se=se, sigma=abs(t), t=t, dof=nu, p=p)


def welch_test(x, y):
    """Welch's two-sample t test on independent samples x (n,), y (m,) (non-finite dropped):
    ``difference_test`` of the two sample means with their standard errors, dofs n − 1, m − 1.
    The same t and p as scipy.stats.ttest_ind(x, y, equal_var=False)."""
    mx, my = sample_mean(x), sample_mean(y)
    return difference_test(mx["mean"], mx["se"], mx["dof"], my["mean"], my["se"], my["dof"])


def _points(mean, se, N, dphi):
    mean = np.asarray(mean, dtype=np.float64).ravel()
    se = np.broadcast_to(
        np.asarray(np.nan if se is None else se, dtype=np.float64), mean.shape
    ).ravel()
    N = np.broadcast_to(np.asarray(N, dtype=np.float64), mean.shape).ravel()
    dphi = np.broadcast_to(np.asarray(dphi, dtype=np.float64), mean.shape).ravel()
    ok = np.isfinite(mean) & (mean > 0)
    sig = se[ok] / mean[ok]
    return np.log(mean[ok]), sig, np.log(N[ok]), np.log(dphi[ok])


def fit_delta_scaling(mean, se, N, dphi):
    """Fit log⟨δ_c⟩ = c + a log Δφ − λ log N (one point per ensemble).

    mean, se (P,) ⟨δ_c⟩ and its standard error [σ]; N, dphi (P,) labels. Returns dict(a,
    a_err, lam, lam_err, c, c_err, cov (3, 3) for (c, a, λ), chi2_red, n_points). If all points
    share one N (or one Δφ) that exponent is not fitted (NaN).
    """
    y, sig, lN, ld = _points(mean, se, N, dphi)
    cols, names = [np.ones_like(y)], ["c"]
    if np.ptp(ld) > 0:
        cols.append(ld)
        names.append("a")
    if np.ptp(lN) > 0:
        cols.append(-lN)
        names.append("lam")
    f = weighted_lstsq(np.column_stack(cols), y, sig)
    out = dict(
        a=np.nan,
        a_err=np.nan,
        lam=np.nan,
        lam_err=np.nan,
        chi2_red=f["chi2_red"],
        n_points=int(y.size),
    )
    cov = np.full((3, 3), np.nan)
    idx = [["c", "a", "lam"].index(m) for m in names]
    cov[np.ix_(idx, idx)] = f["cov"]
    for k, m in enumerate(names):
        out[m] = float(f["params"][k])
        out[m + "_err"] = float(f["errors"][k])
    out["cov"] = cov
    return out


def fit_energy_scaling(E, se, N, dphi):
    """Fit E* = ⟨ω² δ_c²⟩ ∝ Δφ² N^(−β) (Δφ exponent fixed at 2), and with it free.

    E, se (P,) [ε]; N, dphi (P,). Returns dict(beta, beta_err, c, c_err, chi2_red, and the
    free fit log E* = c + γ log Δφ − β log N: gamma, gamma_err, beta_free, beta_free_err,
    chi2_red_free, n_points).
    """
    y, sig, lN, ld = _points(E, se, N, dphi)
    out = dict(n_points=int(y.size))
    if np.ptp(lN) > 0:
        f = weighted_lstsq(np.column_stack([np.ones_like(y), -lN]), y - 2.0 * ld, sig)
        out.update(
            c=float(f["params"][0]),
            c_err=float(f["errors"][0]),
            beta=float(f["params"][1]),
            beta_err=float(f["errors"][1]),
            chi2_red=f["chi2_red"],
        )
    else:
        out.update(c=np.nan, c_err=np.nan, beta=np.nan, beta_err=np.nan, chi2_red=np.nan)
    if np.ptp(lN) > 0 and np.ptp(ld) > 0 and y.size >= 3:
        f = weighted_lstsq(np.column_stack([np.ones_like(y), ld, -lN]), y, sig)
        out.update(
            gamma=float(f["params"][1]),
            gamma_err=float(f["errors"][1]),
            beta_free=float(f["params"][2]),
            beta_free_err=float(f["errors"][2]),
            chi2_red_free=f["chi2_red"],
        )
    else:
        out.update(
            gamma=np.nan,
            gamma_err=np.nan,
            beta_free=np.nan,
            beta_free_err=np.nan,
            chi2_red_free=np.nan,
        )
    return out


def tail_slope(values, bins=40, lower_quantile=0.5, upper_quantile=0.995, min_count=5):
    """Slope α of log P(δ) vs log δ over the upper part of the distribution.

    Bins (log-spaced over the data) whose centres lie between the given quantiles of the values
    and that hold at least ``min_count`` entries; weighted by Poisson errors σ_logP = 1/√count.
    The paper quotes P(δ_c) ∼ δ_c^α with α ≈ 2 (large Δφ) or 1.5 (small); the sign returned is
    that of the fitted slope. Returns dict(alpha, alpha_err, n_bins, lo, hi).
    """
    h = log_histogram(values, bins=bins)
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v) & (v > 0)]
    lo, hi = np.quantile(v, [lower_quantile, upper_quantile])
    m = (h["centers"] >= lo) & (h["centers"] <= hi) & (h["counts"] >= min_count)
    out = dict(alpha=np.nan, alpha_err=np.nan, n_bins=int(m.sum()), lo=float(lo), hi=float(hi))
    if m.sum() < 3:
        return out
    x = np.log(h["centers"][m])
    f = weighted_lstsq(
        np.column_stack([np.ones_like(x), x]),
        np.log(h["density"][m]),
        1.0 / np.sqrt(h["counts"][m]),
    )
    out.update(alpha=float(f["params"][1]), alpha_err=float(f["errors"][1]))
    return out


def delta_star(offsets, mean_a, level):
    """δ* − δ_c (paper Fig. 2c inset): the first offset (D,) [σ] where the mode average ⟨A⟩
    (D,) falls below ``level``, interpolated linearly in log offset; NaN if it never does."""
    below = np.flatnonzero(mean_a < level)
    if below.size == 0:
        return np.nan
    i = below[0]
    if i == 0:
        return offsets[0]
    x0, x1 = np.log(offsets[i - 1]), np.log(offsets[i])
    y0, y1 = mean_a[i - 1], mean_a[i]
    return float(np.exp(x0 + (level - y0) * (x1 - x0) / (y1 - y0)))


def bootstrap_delta_star_se(offsets, A, level, reps=400, seed=0):
    """Standard error of ``delta_star`` from resampling the modes (rows of A (K, D)) with
    replacement ``reps`` times (seeded)."""
    rng = np.random.default_rng(seed)
    K = A.shape[0]
    vals = [
        delta_star(offsets, np.nanmean(A[rng.integers(0, K, K)], axis=0), level)
        for _ in range(reps)
    ]
    vals = np.asarray(vals)
    vals = vals[np.isfinite(vals)]
    return float(np.std(vals, ddof=1)) if vals.size > 1 else np.nan
