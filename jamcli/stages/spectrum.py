"""`spectrum` stage: power spectra |R(ω)|² of recorded perturbation runs, and what Fig. 1 shows.

|R(ω)|² = Σ_coordinates |∫₀^{nT_k} e^{iωt} ΔR(t) dt|² (ΔR = R − ⟨R⟩_t), on one frequency grid
fine enough to separate neighbouring harmonic eigenfrequencies (the run length is reported
when it cannot). By default ΔR is tapered (Hann, mean one: line heights unchanged, leakage
∝ Δω⁻⁶ instead of Δω⁻²) so that the quantifiers are sharp; ``window: none`` gives the paper's
plain integral. Quantified per (packing, mode): the fraction of power at ω_k against δ, the
onset amplitude where it first drops (against δ_c), the log-log slope of the power on the
harmonic lines just above onset (the paper: ~ω⁻²), and the δ where the lines merge into a
continuous band. The stage's error is the discrete-Parseval defect: the fraction of each run's
power (∫₀^{π/Δt}|R|²dω, exact) that the grid up to 1.2 ω_max does not capture.

Each packing has its own grid (``omega_grid`` (P, F), its first ``grid_size[a]`` entries;
NaN beyond), set by its own harmonic lines, longest run and ω_max only, so a packing's
spectrum does not depend on the ensemble it is in. Absent modes (``present`` false, see
``stages.modes``) have no runs: their power and quantifiers are NaN.
"""

import numpy as np

from ..errors import UsageError
from ..physics.analysis import spectra as sp
from ..store.io import trajectory_name
from .common import worst
from .runner import Stage


def _halfwidth(omega_k, harmonic, resolution):
    """Window around ω_k: 3 resolutions, at most half the gap to the nearest other line."""
    other = harmonic[np.abs(harmonic - omega_k) > 1e-9 * harmonic.max()]
    gap = np.min(np.abs(other - omega_k)) if other.size else np.inf
    return min(3.0 * resolution, 0.5 * gap)


def _median(x):
    """Median of the finite entries (NaN if none): onsets that exist, present modes only."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def _one_mode(samples, sdt, amp, omega_k, t_total, om, h, window, c, usable=None):
    """Spectra of the D runs of one (packing, mode) on grid ``om`` and what they show.

    samples: D arrays (n_s, N′, 2) of u(t); sdt, amp (D,); omega_k, t_total (nT_k) scalars;
    h the packing's harmonic lines; usable (D,) bool: runs with a trajectory (an escaped run
    has none: its entries are NaN and it takes no part in onset, slope or band). Returns
    power (D, F), fraction, line_contrast, defect (D,) and onset, line_slope, band_merge
    (scalars, NaN where there is none).
    """
    D = len(samples)
    use = np.ones(D, bool) if usable is None else np.asarray(usable, bool)
    pw = np.full((D, om.size), np.nan)
    defect = np.full(D, np.nan)
    frac = np.full(D, np.nan)
    contrast = np.full(D, np.nan)
    out = {
        "power": pw,
        "fraction": frac,
        "line_contrast": contrast,
        "defect": defect,
        "onset": np.nan,
        "line_slope": np.nan,
        "band_merge": np.nan,
    }
    idx = np.flatnonzero(use)
    if idx.size == 0:
        return out
    for d in idx:
        s = samples[d]
        pw[d] = sp.power_spectrum(s, sdt[d], om, window=window)
        tot = sp.parseval_total(s, sdt[d], window=window)
        got = np.trapezoid(pw[d], om) if hasattr(np, "trapezoid") else np.trapz(pw[d], om)
        defect[d] = abs(1.0 - got / tot) if tot > 0 else 0.0
    a, p = amp[idx], pw[idx]
    res = 2 * np.pi / t_total
    order = np.argsort(a)
    frac[idx] = sp.power_fraction_at(om, p, omega_k, _halfwidth(omega_k, h, res))
    onset = sp.onset_amplitude(a[order], frac[idx][order], c.drop)
    gaps = np.diff(np.unique(np.round(h, 12)))
    hw_lines = min(3.0 * res, 0.5 * gaps.min()) if gaps.size else 3.0 * res
    contrast[idx] = sp.line_contrast(om, p, h, hw_lines)
    found = np.isfinite(onset)
    out["band_merge"] = sp.band_merge_amplitude(
        a, contrast[idx], c.contrast, after=onset if found else None
    )
    if found:
        d0 = int(np.flatnonzero(a >= onset)[0])
        out["line_slope"] = sp.line_power_slope(om, p[d0], h, hw_lines, exclude=omega_k)[0]
    out["onset"] = onset
    return out


def _grids(lines, t_total, omax, present, oversample):
    """Each packing's frequency grid (its own lines, longest run and ω_max), the grids'
    infos, and per present (packing, mode) whether its own run resolves the lines."""
    grids, infos, resolved = [], [], []
    for a in range(present.shape[0]):
        if not present[a].any():  # none of the perturbed modes exists in this packing
            grids.append(np.zeros(0))
            continue
        gr, inf = sp.frequency_grid(
            lines[a], np.max(t_total[a, present[a]]), omax[a], oversample=oversample
        )
        grids.append(gr)
        infos.append(inf)
        for k in np.flatnonzero(present[a]):
            resolved.append(
                (a, k, sp.frequency_grid(lines[a], t_total[a, k], omax[a], oversample=1)[1])
            )
    return grids, infos, resolved


class Spectrum(Stage):
    """No tasks (the spectra take seconds). Error: the discrete-Parseval defect."""

    name = "spectrum"

    def prepare(self, perturb_path, reference=None):
        g, meta = self.open(perturb_path, "perturb")
        if "trajectories" not in list(g.group_keys()):
            raise UsageError(
                f"{perturb_path} holds no trajectories: rerun perturb with "
                "--set perturb.record=true (`jamcli run` sets it for a scene with a "
                "spectrum section)"
            )
        self.g, c = g, self.c
        amp = g["amplitude"][...]
        P, K, D = amp.shape
        present = g["present"][...]
        omega = g["omega"][...]
        harm = g["omega_harmonic"][...]
        t_total = meta["config"]["perturb"]["oscillations"] * 2 * np.pi / omega  # NaN: absent
        lines = [harm[a][np.isfinite(harm[a])] for a in range(P)]
        grids, self.infos, resolved = _grids(
            lines, t_total, g["omega_max"][...], present, c.oversample
        )
        self.F = F = max(gr.size for gr in grids)
        self.grid = np.full((P, F), np.nan)
        for a, gr in enumerate(grids):
            self.grid[a, : gr.size] = gr
        self.q = self._spectra(amp, omega, t_total, grids, lines)
        self.ref_ratio = self._reference(reference)
        self.unresolved = [
            f"packing {a} mode {int(g['mode'][k])}: run {t_total[a, k]:.3g}, needs "
            f"{i['t_needed']:.3g} σ√(m/ε)"
            for a, k, i in resolved
            if not i["resolved"]
        ]
        self.amp, self.present, self.omega, self.harm = amp, present, omega, harm
        self.grid_size = np.array([gr.size for gr in grids], np.int64)
        return None

    def _spectra(self, amp, omega, t_total, grids, lines):
        """Power (P, K, D, F) and the quantifiers of every present (packing, mode)."""
        g, c = self.g, self.c
        window = None if c.window == "none" else c.window
        P, K, D = amp.shape
        present = g["present"][...]
        self.escaped = escaped = g["escaped"][...] & present[:, :, None]  # no trajectory
        sdt, traj = g["sample_dt"][...], g["trajectories"]
        pnum, mode = g["packing"][...], g["mode"][...]
        q = {n: np.full((P, K, D), np.nan) for n in ("fraction", "line_contrast", "defect")}
        q.update({n: np.full((P, K), np.nan) for n in ("onset", "line_slope", "band_merge")})
        q["power"] = np.full((P, K, D, self.F), np.nan)
        for a in range(P):
            for k in np.flatnonzero(present[a]):
                samples = [traj[trajectory_name(pnum[a], mode[k], d)][...] for d in range(D)]
                r = _one_mode(
                    samples,
                    sdt[a, k],
                    amp[a, k],
                    omega[a, k],
                    t_total[a, k],
                    grids[a],
                    lines[a],
                    window,
                    c,
                    usable=~escaped[a, k],
                )
                q["power"][a, k, :, : grids[a].size] = r.pop("power")
                for name, v in r.items():
                    q[name][a, k] = v
        return q

    def _reference(self, reference):
        """Onset of the ``reference`` spectrum store over this one's (P, K), or None."""
        if reference is None:
            return None
        rg, _ = self.open(reference, "spectrum")
        onset = self.q["onset"]
        if rg["onset"].shape != onset.shape:
            raise UsageError(
                f"{reference} has onsets of shape {rg['onset'].shape}, "
                f"this run {onset.shape}: compare runs of the same modes"
            )
        return rg["onset"][...] / onset

    def reduce(self, w, results):
        g, q, present, ref_ratio = self.g, self.q, self.present, self.ref_ratio
        P, K, D = self.amp.shape
        onset, defect = q["onset"], q["defect"]
        has_dc = "delta_c" in list(g.array_keys())
        self.ratio_dc = ratio_dc = onset / g["delta_c"][...] if has_dc else None
        dims = ("packing", "mode", "delta")
        w.array("omega_grid", self.grid, ("packing", "frequency"), chunks=(1, self.F))
        w.array("grid_size", self.grid_size, ("packing",))
        w.array("power", q["power"], dims + ("frequency",), chunks=(1, 1, D, self.F))
        w.array("present", present, ("packing", "mode"), chunks=present.shape)
        w.array("omega_harmonic", self.harm, ("packing", "harmonic"), chunks=self.harm.shape)
        w.array("omega", self.omega, ("packing", "mode"), chunks=self.omega.shape)
        w.array("mode", g["mode"][...], ("mode",), chunks=(K,))
        for n in ("packing", "seed", "delta"):  # the perturb store's coordinates
            w.array(n, g[n][...], g[n].metadata.dimension_names, attrs=g[n].attrs.asdict())
        w.array("amplitude", self.amp, dims, chunks=(1, K, D))
        w.array("fraction", q["fraction"], dims, chunks=(1, K, D))
        w.array("line_contrast", q["line_contrast"], dims, chunks=(1, K, D))
        for name in ("onset", "line_slope", "band_merge"):
            w.array(name, q[name], ("packing", "mode"), chunks=onset.shape)
        w.array("parseval_defect", defect, dims, chunks=(1, K, D))
        if has_dc:
            w.array("delta_c", g["delta_c"][...], ("packing", "mode"), chunks=onset.shape)
            w.array("onset_over_delta_c", ratio_dc, ("packing", "mode"), chunks=onset.shape)
        if ref_ratio is not None:
            w.array("reference_onset_ratio", ref_ratio, ("packing", "mode"), chunks=onset.shape)
        w.array("escaped", self.escaped, dims, chunks=(1, K, D))
        metrics = {
            "runs": int(present.sum()) * D,
            "escaped": int(self.escaped.sum()),
            "grid_points": int(self.F),
            "grid_spacing": max(inf["spacing"] for inf in self.infos),
            "resolved": not self.unresolved,
            "unresolved": self.unresolved[:20],
            "parseval_defect": worst(defect[present].ravel()),
            "onset_median": _median(onset),
            "line_slope_median": _median(q["line_slope"]),
        }
        if has_dc:
            metrics["onset_over_delta_c"] = ratio_dc[present].tolist()[:50]
        if ref_ratio is not None:
            metrics["reference_onset_ratio"] = ref_ratio[present].tolist()[:50]
        return metrics

    def summary(self, m, wall):
        parts = [
            f"spectrum: {m['runs']} runs on ≤ {self.F} frequencies (Δω ≤ {m['grid_spacing']:.2e})"
        ]
        if self.unresolved:
            parts.append(
                f"RUN TOO SHORT to resolve neighbouring lines for "
                f"{len(self.unresolved)} mode(s) ({self.unresolved[0]})"
            )
        if m["escaped"]:
            parts.append(f"{m['escaped']} escaped run(s) skipped (no trajectory)")
        if np.isfinite(m["onset_median"]):
            parts.append(
                f"onset δ = {m['onset_median']:.3g} σ"
                + (f" = {_median(self.ratio_dc):.3g} δ_c" if self.ratio_dc is not None else "")
            )
        elif m["escaped"] < m["runs"]:
            parts.append("no onset within the δ grid (the power stays at ω_k)")
        if self.ref_ratio is not None and np.isfinite(_median(self.ref_ratio)):
            parts.append(f"reference/this onset = {_median(self.ref_ratio):.3g}")
        if np.isfinite(m["line_slope_median"]):
            parts.append(f"line slope {m['line_slope_median']:.2f}")
        if np.isfinite(m["parseval_defect"]):
            parts.append(f"Parseval defect ≤ {m['parseval_defect']:.1e}")
        return "; ".join(parts) + f"; wall {wall:.2f} s → {self.out}"


def run(cfg, perturb_path, out, reference=None, force=False, quiet=False):
    """Spectra of every recorded run in the perturb store; return the summary text (no
    progress bar to silence: ``quiet`` is accepted like every stage's)."""
    return Spectrum(cfg, out, force).run(perturb_path, reference)
