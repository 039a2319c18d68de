"""Figures of the paper (Schreck, Bertrand, O'Hern & Shattuck, PRL 2011) from plain arrays
(``figures.stores`` reads a store and calls these).

Every function takes numpy arrays (never stores), checks their shapes (ValueError naming the
argument), and returns a ``matplotlib.figure.Figure`` drawn on the Agg canvas (no pyplot, no
display needed); ``save`` writes it in the format its file suffix names (PNG, PDF, SVG, …).
Units: lengths σ (small diameter), energies ε, frequencies √(ε/m)/σ, time σ√(m/ε).

matplotlib comes from the ``plot`` extra: ``pip install 'jamcli[plot]'``.
"""

from pathlib import Path

import numpy as np

_HINT = "jamcli's figures need matplotlib: pip install 'jamcli[plot]'"

#: unit strings used in axis labels (mathtext).
U_LEN = r"$\sigma$"
U_OMEGA = r"$\sqrt{\varepsilon/m}\,/\sigma$"
U_E = r"$\varepsilon$"


def _mpl():
    """(Figure, FigureCanvasAgg) classes, or an ImportError telling the user what to install."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(_HINT) from exc
    return Figure, FigureCanvasAgg


def _figure(w, h):
    Figure, Canvas = _mpl()
    fig = Figure(figsize=(w, h), layout="constrained")
    Canvas(fig)
    return fig


def _arr(name, x, ndim=None, shape=None, finite=False):
    a = np.asarray(x, dtype=float)
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {a.shape}")
    if shape is not None:
        want = tuple(shape)
        if a.shape != want:
            raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def file_format(path):
    """The savefig format the suffix of ``path`` names (``pdf`` for ``fig.pdf``); ValueError
    listing the supported suffixes for any other (``pgf`` is left out: it needs LaTeX)."""
    _, Canvas = _mpl()
    known = sorted(set(Canvas.get_supported_filetypes()) - {"pgf"})
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in known:
        what = f"suffix .{suffix} names no figure format" if suffix else "no suffix"
        raise ValueError(f"{path}: {what}; use one of {', '.join('.' + k for k in known)}")
    return suffix


def save(fig, path, dpi=120):
    """Write ``fig`` to ``path`` in the format its suffix names (``file_format``), bitmaps at
    ``dpi``; returns the path."""
    fig.savefig(path, dpi=dpi, format=file_format(path), bbox_inches="tight", pad_inches=0.05)
    return path


# --------------------------------------------------------------------------------------------
# Fig. 1a: the packing
# --------------------------------------------------------------------------------------------


def packing_figure(positions, diameters, L, rattler=None, mode=None, title=None, arrow_length=None):
    """Disks to scale in the periodic box (Fig. 1a), optionally a mode as arrows.

    positions (N, 2) [σ], diameters (N,) [σ], L box side [σ]; rattler (N,) bool drawn grey and
    hatched; mode (N, 2) a displacement field (e.g. an eigenvector ê_k) drawn as arrows from
    the disk centres, scaled so the longest is ``arrow_length`` (default 0.8 σ). Disks that
    cross the boundary are drawn with their periodic images, clipped to the box.
    """
    pos = _arr("positions", positions, 2, finite=True)
    if pos.shape[1] != 2:
        raise ValueError(f"positions must be (N, 2), got shape {pos.shape}")
    n = pos.shape[0]
    d = _arr("diameters", diameters, shape=(n,), finite=True)
    L = float(L)
    if not (np.isfinite(L) and L > 0):
        raise ValueError(f"L must be a positive box side, got {L}")
    rat = np.zeros(n, bool) if rattler is None else np.asarray(rattler, bool)
    if rat.shape != (n,):
        raise ValueError(f"rattler must have shape ({n},), got {rat.shape}")
    if mode is not None:
        mode = _arr("mode", mode, shape=(n, 2), finite=True)
    from matplotlib.patches import Circle, Patch, Rectangle

    fig = _figure(5.2, 5.4)
    ax = fig.add_subplot()
    pos = np.mod(pos, L)
    small = d <= np.median(d) if np.ptp(d) > 0 else np.ones(n, bool)
    box = Rectangle((0, 0), L, L, fill=False, lw=1.5, ec="black", zorder=5)
    ax.add_patch(box)
    for i in range(n):
        r = 0.5 * d[i]
        sx = [0.0] + ([L] if pos[i, 0] - r < 0 else []) + ([-L] if pos[i, 0] + r > L else [])
        sy = [0.0] + ([L] if pos[i, 1] - r < 0 else []) + ([-L] if pos[i, 1] + r > L else [])
        for ox in sx:
            for oy in sy:
                if rat[i]:
                    kw = dict(fc="0.85", ec="0.45", hatch="///", lw=0.8, ls="--")
                else:
                    kw = dict(fc="#9ecae1" if small[i] else "#fdae6b", ec="black", lw=0.8)
                c = ax.add_patch(Circle((pos[i, 0] + ox, pos[i, 1] + oy), r, zorder=2, **kw))
                c.set_clip_path(box.get_path(), box.get_transform())
    handles = [
        Patch(fc="#9ecae1", ec="black", label=f"σ = {d.min():.3g}"),
        Patch(fc="#fdae6b", ec="black", label=f"σ = {d.max():.3g}"),
    ]
    if np.ptp(d) == 0:
        handles = handles[:1]
    if rat.any():
        handles.append(Patch(fc="0.85", ec="0.45", hatch="///", label=f"rattler ({rat.sum()})"))
    if mode is not None:
        norm = np.sqrt((mode**2).sum(1))
        big = float(norm.max())
        if big > 0:
            s = (0.8 if arrow_length is None else float(arrow_length)) / big
            ax.quiver(
                pos[:, 0],
                pos[:, 1],
                s * mode[:, 0],
                s * mode[:, 1],
                angles="xy",
                scale_units="xy",
                scale=1.0,
                color="#d62728",
                width=0.006,
                zorder=6,
            )
            from matplotlib.lines import Line2D

            handles.append(
                Line2D(
                    [],
                    [],
                    color="#d62728",
                    marker=r"$\rightarrow$",
                    ls="",
                    markersize=14,
                    label="mode (∝ displacement)",
                )
            )
    ax.set_xlim(-0.02 * L, 1.02 * L)
    ax.set_ylim(-0.02 * L, 1.02 * L)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [{U_LEN}]")
    ax.set_ylabel(f"y [{U_LEN}]")
    ax.set_title(title or f"N = {n}, L = {L:.4g}σ")
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.1),
        ncol=4,
        frameon=False,
        fontsize=8,
    )
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 1b/c: the spectrum map
# --------------------------------------------------------------------------------------------


def _edges(c, log=False):
    c = np.log10(c) if log else np.asarray(c, float)
    if c.size == 1:
        e = np.array([c[0] - 0.5, c[0] + 0.5])
    else:
        mid = 0.5 * (c[1:] + c[:-1])
        e = np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])
    return e


def spectrum_map_figure(
    delta,
    omega_grid,
    power,
    omega_harmonic,
    omega_k=None,
    delta_c=None,
    normalize="max",
    decades=12.0,
    title=None,
):
    """log₁₀|R(ω)|² as an intensity map over (log₁₀ δ, ω) (Fig. 1b/c).

    delta (D,) amplitudes [σ] (> 0), omega_grid (F,) [√(ε/m)/σ], power (D, F) |R(ω)|²
    [σ⁴ m/ε]; omega_harmonic (K,) harmonic ω_i drawn as thin horizontal lines, ``omega_k``
    the excited one (highlighted), ``delta_c`` a vertical dashed line. ``normalize``:
    ``"max"`` (each δ column divided by its maximum, so colour shows the shape of the
    spectrum, not the trivial δ² growth), ``"delta2"`` (divided by δ²) or None. The colour
    range spans ``decades`` below the maximum.
    """
    dl = _arr("delta", delta, 1, finite=True)
    om = _arr("omega_grid", omega_grid, 1, finite=True)
    P = _arr("power", power, 2)
    if P.shape != (dl.size, om.size):
        raise ValueError(
            f"power must have shape (len(delta), len(omega_grid)) = "
            f"{(dl.size, om.size)}, got {P.shape}"
        )
    if np.any(dl <= 0):
        raise ValueError("delta must be positive (the map is over log10 delta)")
    wh = _arr("omega_harmonic", omega_harmonic, 1)
    order = np.argsort(dl)
    dl, P = dl[order], P[order]
    P = np.where(np.isfinite(P) & (P > 0), P, np.nan)
    label = r"$\log_{10}|R(\omega)|^2$ [$\sigma^4 m/\varepsilon$]"
    if normalize == "max":
        P = P / np.nanmax(P, axis=1, keepdims=True)
        label = r"$\log_{10}\,|R(\omega)|^2 / \max_\omega |R|^2$"
    elif normalize == "delta2":
        P = P / dl[:, None] ** 2
        label = r"$\log_{10}\,|R(\omega)|^2/\delta^2$ [$\sigma^2 m/\varepsilon$]"
    elif normalize is not None:
        raise ValueError(f"normalize must be 'max', 'delta2' or None, got {normalize!r}")
    with np.errstate(divide="ignore", invalid="ignore"):
        Z = np.log10(P)
    vmax = float(np.nanmax(Z)) if np.isfinite(Z).any() else 0.0
    fig = _figure(6.4, 4.6)
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(
        _edges(dl, log=True),
        _edges(om),
        Z.T,
        cmap="inferno",
        vmin=vmax - float(decades),
        vmax=vmax,
        shading="flat",
        rasterized=True,
    )
    cb = fig.colorbar(mesh, ax=ax, pad=0.02)
    cb.set_label(label)
    for w in wh[np.isfinite(wh)]:
        ax.axhline(w, color="white", lw=0.5, alpha=0.55)
    if omega_k is not None:
        ax.axhline(
            float(omega_k),
            color="#00e5ff",
            lw=1.4,
            ls="--",
            label=rf"excited $\omega_k$ = {float(omega_k):.4g}",
        )
    if delta_c is not None and np.isfinite(delta_c) and delta_c > 0:
        ax.axvline(
            np.log10(float(delta_c)),
            color="#7CFC00",
            lw=1.4,
            ls="--",
            label=rf"$\delta_c$ = {float(delta_c):.3g}σ",
        )
    if omega_k is not None or delta_c is not None:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    ax.set_ylim(om[0], om[-1])
    ax.set_xlabel(rf"$\log_{{10}}\,\delta$ [$\delta$ in {U_LEN}]")
    ax.set_ylabel(rf"$\omega$ [{U_OMEGA}]")
    ax.set_title(title or "power spectrum (lines: harmonic $\\omega_i$)")
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 2: harmonicity
# --------------------------------------------------------------------------------------------

_COLORS = [
    "#1f77b4",
    "#d62728",
    "#2ca02c",
    "#9467bd",
    "#ff7f0e",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#7f7f7f",
    "#bcbd22",
]


def harmonicity_figure(delta, A, dNc, modes, delta_ca=None, title=None):
    """A_k^k (solid, left axis) and ΔN_c = N_c⁰ − ⟨N_c⟩_t (dashed, right axis) against δ (Fig. 2a).

    delta (D,) [σ] > 0; A (K, D) harmonicity of Eq. 4; dNc (K, D); modes (K,) mode numbers
    (legend); delta_ca None, a scalar or (K,) measured onsets δ_c^a drawn as dot-dashed
    vertical lines in the colour of their mode.
    """
    dl = _arr("delta", delta, 1, finite=True)
    md = np.asarray(modes).ravel()
    K = md.size
    A = _arr("A", A, shape=(K, dl.size))
    dN = _arr("dNc", dNc, shape=(K, dl.size))
    if np.any(dl <= 0):
        raise ValueError("delta must be positive (log axis)")
    dca = None
    if delta_ca is not None:
        dca = (
            np.broadcast_to(np.asarray(delta_ca, float), (K,))
            if np.ndim(delta_ca) == 0
            else _arr("delta_ca", delta_ca, shape=(K,))
        )
    o = np.argsort(dl)
    fig = _figure(6.4, 4.4)
    ax = fig.add_subplot()
    ax2 = ax.twinx()
    for i in range(K):
        c = _COLORS[i % len(_COLORS)]
        ax.plot(dl[o], A[i, o], "-", color=c, lw=1.8, marker="o", ms=3, label=f"k = {md[i]}")
        ax2.plot(dl[o], dN[i, o], "--", color=c, lw=1.3)
        if dca is not None and np.isfinite(dca[i]) and dca[i] > 0:
            ax.axvline(dca[i], color=c, ls="-.", lw=1.0, alpha=0.8)
    ax.set_xscale("log")
    ax.set_ylim(-0.05, 1.1)
    ax.set_xlabel(rf"$\delta$ [{U_LEN}]")
    ax.set_ylabel(r"$A_k^k$ (solid)")
    ax2.set_ylabel(r"$\Delta N_c = N_c^0 - \langle N_c\rangle_t$ (dashed)")
    lo = min(0.0, float(np.nanmin(dN))) if np.isfinite(dN).any() else 0.0
    hi = max(1.0, float(np.nanmax(dN))) if np.isfinite(dN).any() else 1.0
    ax2.set_ylim(lo - 0.05 * (hi - lo), hi + 0.1 * (hi - lo))
    ax.legend(loc="center left", fontsize=8, title="mode", title_fontsize=8)
    ax.set_title(title or r"harmonicity $A_k^k$ and lost contacts $\Delta N_c$")
    return fig


def _whole_decades(ax, lo, hi, axis="x"):
    """Log ``axis`` of ``ax`` from the decade at or below ``lo`` to the one at or above ``hi``:
    at least two labelled decades, and no labels on the minor ticks (whose labels, e.g.
    2×10⁻³ 3×10⁻³ 4×10⁻³ on an axis shorter than a decade, overlap)."""
    from matplotlib.ticker import NullFormatter

    lo, hi = 10.0 ** np.floor(np.log10(lo)), 10.0 ** np.ceil(np.log10(hi))
    if hi <= lo:
        hi = 10 * lo
    getattr(ax, f"set_{axis}scale")("log")
    getattr(ax, f"set_{axis}lim")(lo, hi)
    getattr(ax, f"{axis}axis").set_minor_formatter(NullFormatter())


def deltac_comparison_figure(delta_c, delta_ca, note=None, title=None):
    """Measured δ_c^a against predicted δ_c (log-log, identity line) and |δ_c^a/δ_c − 1| (Fig. 2b).

    delta_c, delta_ca [σ] of the same shape (flattened: one point per mode); pairs with a
    non-finite or non-positive value are skipped. ``note`` titles the right panel (the
    caller's statistics of the error: this function computes none).
    """
    dc = _arr("delta_c", delta_c).ravel()
    da = _arr("delta_ca", delta_ca, shape=np.shape(delta_c)).ravel()
    ok = np.isfinite(dc) & np.isfinite(da) & (dc > 0) & (da > 0)
    if not ok.any():
        raise ValueError("no pair (delta_c, delta_ca) with both finite and positive")
    dc, da = dc[ok], da[ok]
    fig = _figure(9.0, 4.0)
    a1, a2 = fig.subplots(1, 2)
    lo, hi = min(dc.min(), da.min()) / 2, max(dc.max(), da.max()) * 2
    a1.plot([lo / 10, hi * 10], [lo / 10, hi * 10], "k-", lw=1, label=r"$\delta_c^a = \delta_c$")
    a1.plot(dc, da, "o", mfc="none", mec="#1f77b4", ms=6, label=f"modes ({dc.size})")
    _whole_decades(a1, lo, hi, "x")
    _whole_decades(a1, lo, hi, "y")
    a1.set_aspect("equal")
    a1.set_xlabel(rf"predicted $\delta_c$ [{U_LEN}]")
    a1.set_ylabel(rf"measured $\delta_c^a$ [{U_LEN}]")
    a1.legend(fontsize=8, loc="upper left")
    rel = np.abs(da / dc - 1.0)
    floor = 1e-16
    shown = np.maximum(rel, floor)
    a2.plot(dc, shown, "s", mfc="none", mec="#d62728", ms=5)
    a2.axhline(1e-3, color="k", ls="--", lw=1, label="paper bound $10^{-3}$")
    _whole_decades(a2, lo, hi, "x")
    _whole_decades(a2, min(shown.min(), 1e-3) / 2, max(shown.max(), 1e-3) * 2, "y")
    a2.set_xlabel(rf"predicted $\delta_c$ [{U_LEN}]")
    a2.set_ylabel(r"$|\delta_c^a/\delta_c - 1|$")
    a2.legend(fontsize=8)
    if note:
        a2.set_title(note, fontsize=9)
    fig.suptitle(title or "onset of nonharmonicity = first broken contact")
    return fig


def harmonicity_offset_figure(offsets, A, n_values, title=None):
    """A_k^k against δ − δ_c(k) for each k (points) and ⟨A_k^k⟩_k (lines) for several n (Fig. 2c).

    offsets (D,) or (K, D) δ − δ_c(k) [σ] (shared by all modes, or per mode); A (n_runs, K, D);
    n_values (n_runs,) numbers of oscillations. The x axis is logarithmic when all offsets
    are positive, symmetric-log otherwise.
    """
    Aa = _arr("A", A, 3)
    R, K, D = Aa.shape
    nv = np.asarray(n_values).ravel()
    if nv.size != R:
        raise ValueError(f"n_values must have {R} entries (one per run of A), got {nv.size}")
    off = _arr("offsets", offsets)
    if off.shape == (D,):
        off = np.broadcast_to(off, (K, D))
    elif off.shape != (K, D):
        raise ValueError(f"offsets must have shape ({D},) or ({K}, {D}), got {off.shape}")
    markers, styles = ["o", "s", "^", "D", "v"], ["-", "--", "-.", ":", (0, (5, 1))]
    fig = _figure(6.4, 4.4)
    ax = fig.add_subplot()
    fin = off[np.isfinite(off)]
    pos = fin.size and np.all(fin > 0)
    for r in range(R):
        c = _COLORS[r % len(_COLORS)]
        ax.plot(
            off.ravel(), Aa[r].ravel(), markers[r % 5], mfc="none", mec=c, ms=4, alpha=0.35, ls=""
        )
        if off.shape[0] and np.allclose(off, off[0], equal_nan=True):
            x = off[0]
        else:
            x = np.nanmedian(off, axis=0)
        with np.errstate(invalid="ignore"):
            mean = np.nanmean(np.where(np.isfinite(Aa[r]), Aa[r], np.nan), axis=0)
        o = np.argsort(x)
        ax.plot(
            x[o],
            mean[o],
            ls=styles[r % 5],
            color=c,
            lw=2.0,
            marker=markers[r % 5],
            ms=5,
            label=f"n = {nv[r]:g}",
        )
    if pos:
        ax.set_xscale("log")
    else:
        small = np.min(np.abs(fin[fin != 0])) if np.any(fin != 0) else 1.0
        ax.set_xscale("symlog", linthresh=small)
    ax.set_ylim(-0.05, 1.1)
    ax.set_xlabel(rf"$\delta - \delta_c(k)$ [{U_LEN}]")
    ax.set_ylabel(r"$A_k^k$ (points), $\langle A_k^k\rangle_k$ (lines)")
    ax.legend(fontsize=8, title="oscillations", title_fontsize=8)
    ax.set_title(title or f"decay of harmonicity above the first broken contact ({K} modes)")
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 3: statistics of δ_c
# --------------------------------------------------------------------------------------------

_DPHI_STYLE = ["-", ":", "-.", "--", (0, (1, 3)), (0, (5, 1))]
_DPHI_MARK = ["x", "+", "^", "D", "s", "o", "v", "<"]


def _ref_line(ax, x, slope, y_at, label, ls="-"):
    """Line of ``slope`` through (geometric mean of x, y_at), over the range of x."""
    x = np.asarray(x, float)
    x0 = np.exp(np.mean(np.log(x)))
    xs = np.array([x.min(), x.max()])
    ax.plot(xs, y_at * (xs / x0) ** slope, color="k", lw=1.2, ls=ls, label=label)


def _groups(groups, keys):
    if isinstance(groups, dict):
        groups = [groups]
    groups = list(groups)
    if not groups:
        raise ValueError("groups is empty: pass a list of dicts")
    for i, g in enumerate(groups):
        missing = [k for k in keys if k not in g]
        if missing:
            raise ValueError(f"groups[{i}] lacks key(s) {missing}; each needs {list(keys)}")
    return groups


def deltac_distribution_figure(groups, ref_slopes=(-1.5, -2.0), bins_per_decade=5, title=None):
    """P(δ_c) Δφ/N against δ_c N/Δφ on log-log axes (Fig. 3a), one curve per (N, Δφ).

    groups: list of dicts {``N``, ``dphi``, ``delta_c`` (any shape, flattened; NaN dropped)}.
    The density of x = δ_c N/Δφ is exactly P(δ_c) Δφ/N, histogrammed in log-spaced bins.
    Colour encodes N, line style Δφ. ``ref_slopes`` are drawn as solid black guides: the
    paper quotes "slope 1.5 and 2" for the decaying tail, drawn here as −1.5 and −2.
    """
    groups = _groups(groups, ("N", "dphi", "delta_c"))
    Ns = sorted({int(g["N"]) for g in groups})
    dps = sorted({float(g["dphi"]) for g in groups}, reverse=True)
    fig = _figure(6.4, 4.6)
    ax = fig.add_subplot()
    allx, ally = [], []
    for g in groups:
        dc = np.asarray(g["delta_c"], float).ravel()
        dc = dc[np.isfinite(dc) & (dc > 0)]
        if dc.size < 2:
            continue
        x = dc * int(g["N"]) / float(g["dphi"])
        lo, hi = np.log10(x.min()), np.log10(x.max())
        nb = max(3, int(np.ceil((hi - lo) * bins_per_decade)))
        edges = np.logspace(lo, hi + 1e-9, nb + 1)
        h, e = np.histogram(x, bins=edges, density=True)
        c = np.sqrt(e[1:] * e[:-1])
        keep = h > 0
        ax.plot(
            c[keep],
            h[keep],
            color=_COLORS[Ns.index(int(g["N"])) % len(_COLORS)],
            ls=_DPHI_STYLE[dps.index(float(g["dphi"])) % len(_DPHI_STYLE)],
            lw=1.6,
            marker="o",
            ms=3,
        )
        allx.append(c[keep])
        ally.append(h[keep])
    if not allx:
        raise ValueError("no group has at least 2 finite positive delta_c values")
    from matplotlib.lines import Line2D

    ax.set_xscale("log")
    ax.set_yscale("log")
    X, Y = np.concatenate(allx), np.concatenate(ally)
    tail = X >= np.median(X)
    for s, ls in zip(ref_slopes, ["-", "--"]):
        _ref_line(ax, X[tail], s, 3 * np.exp(np.mean(np.log(Y[tail]))), f"slope {s:g}", ls=ls)
    handles = [
        Line2D([], [], color=_COLORS[i % len(_COLORS)], lw=2, label=f"N = {n}")
        for i, n in enumerate(Ns)
    ]
    handles += [
        Line2D(
            [],
            [],
            color="0.3",
            ls=_DPHI_STYLE[i % len(_DPHI_STYLE)],
            label=rf"$\Delta\phi$ = {d:.0e}",
        )
        for i, d in enumerate(dps)
    ]
    handles += [
        Line2D([], [], color="k", ls=ls, label=f"slope {s:g}")
        for s, ls in zip(ref_slopes, ["-", "--"])
    ]
    ax.legend(handles=handles, fontsize=7, ncol=2, loc="lower left")
    ax.set_xlabel(r"$\delta_c N/\Delta\phi$ [$\sigma$]")
    ax.set_ylabel(r"$P(\delta_c)\,\Delta\phi/N$ [$1/\sigma$]")
    ax.set_title(title or r"distribution of the critical amplitude $\delta_c(k)$")
    return fig


def deltac_scaling_figure(groups_mean, ref_slopes=(-1.0, -0.5), e_slope=-1.7, title=None):
    """⟨δ_c⟩ against N per Δφ (Fig. 3a inset) and E*/Δφ² against N (Fig. 3b), two panels.

    groups_mean: list of dicts {``N``, ``dphi``, ``delta_c_mean`` [σ], optional
    ``delta_c_err``, ``E_star`` [ε] (⟨(ω_k δ_c(k))²⟩ or however the caller defines it),
    ``E_star_err``}. Markers encode Δφ as in the paper; guides: ⟨δ_c⟩ ∝ N^{ref_slopes}
    (paper λ between 1 and 0.5) and E* ∝ N^{e_slope} (paper −1.7).
    """
    groups = _groups(groups_mean, ("N", "dphi", "delta_c_mean"))
    dps = sorted({float(g["dphi"]) for g in groups}, reverse=True)
    has_e = any("E_star" in g for g in groups)
    fig = _figure(10.0 if has_e else 5.6, 4.4)
    axes = fig.subplots(1, 2 if has_e else 1)
    axes = np.atleast_1d(axes)
    ax = axes[0]
    for j, dp in enumerate(dps):
        sel = sorted((g for g in groups if float(g["dphi"]) == dp), key=lambda g: g["N"])
        N = np.array([g["N"] for g in sel], float)
        m = np.array([g["delta_c_mean"] for g in sel], float)
        err = np.array([g.get("delta_c_err", np.nan) for g in sel], float)
        kw = dict(
            marker=_DPHI_MARK[j % len(_DPHI_MARK)],
            color=_COLORS[j % len(_COLORS)],
            ls="-",
            lw=0.8,
            ms=6,
            mfc="none",
            label=rf"$\Delta\phi$ = {dp:.0e}",
        )
        ax.errorbar(N, m, yerr=np.where(np.isfinite(err), err, 0), capsize=2, **kw)
        if has_e:
            E = np.array([g.get("E_star", np.nan) for g in sel], float) / dp**2
            Ee = np.array([g.get("E_star_err", np.nan) for g in sel], float) / dp**2
            axes[1].errorbar(N, E, yerr=np.where(np.isfinite(Ee), Ee, 0), capsize=2, **kw)
    allN = np.array([g["N"] for g in groups], float)
    allm = np.array([g["delta_c_mean"] for g in groups], float)
    okm = np.isfinite(allm) & (allm > 0)
    for s, ls in zip(ref_slopes, ["-", "--"]):
        if okm.any():
            _ref_line(ax, allN, s, 0.5 * np.exp(np.mean(np.log(allm[okm]))), f"slope {s:g}", ls=ls)
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    Nticks = sorted({int(g["N"]) for g in groups})
    for a in axes:
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("N")
        if len(Nticks) <= 10:
            a.xaxis.set_major_locator(FixedLocator(Nticks))
            a.xaxis.set_major_formatter(ScalarFormatter())
            a.xaxis.set_minor_formatter(NullFormatter())
    ax.set_ylabel(rf"$\langle\delta_c\rangle_k$ [{U_LEN}]")
    ax.legend(fontsize=7, ncol=2, loc="best")
    ax.set_title(r"mean critical amplitude")
    if has_e:
        E = np.array([g.get("E_star", np.nan) for g in groups], float)
        E = E / np.array([float(g["dphi"]) for g in groups]) ** 2
        ok = np.isfinite(E) & (E > 0)
        if ok.any():
            _ref_line(
                axes[1],
                allN[ok],
                e_slope,
                0.5 * np.exp(np.mean(np.log(E[ok]))),
                f"slope {e_slope:g}",
            )
        axes[1].set_ylabel(rf"$E^*/\Delta\phi^2$ [{U_E}]")
        axes[1].legend(fontsize=7, ncol=2)
        axes[1].set_title(
            r"deformation energy $E^* = \langle\omega_k^2\delta_c^2\rangle$"
            r" $= 2\langle E_c\rangle$"
        )
    if title:
        fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------------------------
# Past the paper: effective modes of thermal runs (issue 14)
# --------------------------------------------------------------------------------------------
def effective_figure(
    omega, omega_eff, levels, x, overlap_median, overlap_lo, overlap_hi, xlabel, shown, title=None
):
    """Effective against harmonic modes, in three panels.

    (a) ω_eff against ω_k of one packing at the energies ``shown`` (indices into levels);
    (b) the median best overlap (over packings, repeats and modes) against x (E/E* or ε_p)
    with its spread over runs [overlap_lo, overlap_hi]; (c) the density of states of ω_eff
    at the shown energies beside the harmonic one. omega (K,) [√(ε/m)/σ] harmonic of the
    packing, omega_eff (L, K) its effective frequencies at each level (one repeat; NaN rows
    skipped), levels (L,) labels; x, overlap_* (L,); shown: indices into L.
    """
    om = _arr("omega", omega, 1)
    L = np.asarray(levels).size
    oe = _arr("omega_eff", omega_eff, shape=(L, om.size))
    xs = _arr("x", x, shape=(L,))
    med, lo, hi = (
        _arr(n, v, shape=(L,))
        for n, v in (
            ("overlap_median", overlap_median),
            ("overlap_lo", overlap_lo),
            ("overlap_hi", overlap_hi),
        )
    )
    fig = _figure(13.0, 4.2)
    ax1, ax2, ax3 = fig.subplots(1, 3)
    good = np.isfinite(om)
    top = float(np.nanmax(om)) * 1.05
    ax1.plot([0, top], [0, top], "k-", lw=0.8, label=r"$\omega_{\rm eff} = \omega_k$")
    bins = np.linspace(0.0, top, 25)
    ax3.hist(
        om[good], bins=bins, density=True, histtype="stepfilled", color="0.8", label="harmonic"
    )
    for j, i in enumerate(shown):
        if not np.isfinite(oe[i]).any():
            continue
        c = _COLORS[j % len(_COLORS)]
        lab = f"{np.asarray(levels)[i]:.3g}"
        ax1.plot(om[good], oe[i][good], "o", ms=3, color=c, label=lab)
        ax3.hist(
            oe[i][np.isfinite(oe[i])],
            bins=bins,
            density=True,
            histtype="step",
            color=c,
            lw=1.5,
            label=lab,
        )
    ax1.set_xlabel(rf"$\omega_k$ [{U_OMEGA}]")
    ax1.set_ylabel(rf"$\omega_{{\rm eff}}$ [{U_OMEGA}]")
    ax1.legend(fontsize=7, title=xlabel, title_fontsize=7)
    ax1.set_title("(a) effective against harmonic frequencies", fontsize=9)
    ok = np.isfinite(med) & (xs > 0)
    ax2.fill_between(xs[ok], lo[ok], hi[ok], color="C0", alpha=0.25, lw=0)
    ax2.plot(xs[ok], med[ok], "o-", color="C0")
    ax2.axhline(1.0, color="k", lw=0.6)
    ax2.set_xscale("log")
    ax2.set_ylim(0.0, 1.05)
    ax2.set_xlabel(xlabel)
    ax2.set_ylabel(r"median best overlap $\max_j |\hat e_k\cdot\hat e_{\rm eff,j}|^2$")
    ax2.set_title("(b) do the effective modes match the harmonic ones?", fontsize=9)
    ax3.set_xlabel(rf"$\omega$ [{U_OMEGA}]")
    ax3.set_ylabel(r"$D(\omega)$")
    ax3.legend(fontsize=7, title=xlabel, title_fontsize=7)
    ax3.set_title("(c) density of states", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
