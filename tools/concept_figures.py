"""The figures of the docs' concept pages that no example makes: ``make docs-figures``.

* ``docs/figures/concept-deltac.png`` — the pair overlaps σ_ij − r_ij along R⁰ + s ê_k for a
  mode whose first event is a broken contact and one whose first event is a new contact, from
  a packing made here with the CLI (N = 32, Δφ = 10⁻², springs);
* ``docs/figures/concept-matched-step.png`` — velocity Verlet on a harmonic mode: the phase
  error after m periods of spp steps at dt = T/spp against the matched step
  dt = 2 sin(π/spp)/ω (jamcli's ``integrators.matched_step``).

The other concept pages use figures the examples write (``examples/Makefile``: ``onset``,
``fig2``, ``fig3``, ``convention``, ``effective-threshold``). Runs in about a minute.
"""

import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import zarr  # noqa: E402

from jamcli.physics.dynamics.integrators import matched_step  # noqa: E402

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"
JAMCLI = Path(sys.executable).with_name("jamcli")


def _run(*args):
    subprocess.run([str(JAMCLI), *map(str, args)], check=True, capture_output=True)


def deltac_figure(out):
    """Overlaps of the backbone pairs along ±ê_k for a break-first and a form-first mode."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _run("pack", "--set", "pack.N=32", "--set", "pack.dphi=1e-2", "--set", "pack.packings=3",
             "--set", "pack.workers=1", "-q", "-o", d / "pack.zarr")  # fmt: skip
        _run("modes", d / "pack.zarr", "--set", "modes.workers=1", "-q", "-o", d / "modes.zarr")
        _run("deltac", d / "modes.zarr", "--set", "deltac.workers=1", "-q", "-o", d / "dc.zarr")
        pack, modes, dc = (
            zarr.open_group(d / n, mode="r") for n in ("pack.zarr", "modes.zarr", "dc.zarr")
        )
        event = dc["event"][...]
        present = dc["present"][...]
        form = np.argwhere((event == 1) & present)
        p = int(form[0][0]) if len(form) else 0
        ks = [int(np.argmax((event[p] == 0) & present[p]))]  # lowest break-first mode
        ks += [int(k) for k in np.flatnonzero((event[p] == 1) & present[p])[:1]]
        pos = pack["positions"][p]
        diam = pack["diameters"][p]
        L = float(pack["box"][p])
        vec = modes["vectors"][p]
        ratt = modes["rattler"][p]
        dcs = dc["delta_c"][p]
        event_pair = dc["pair"][p]
    keep = np.flatnonzero(~ratt)
    i, j = np.triu_indices(len(keep), 1)
    i, j = keep[i], keep[j]
    sig = (diam[i] + diam[j]) / 2
    r0 = pos[j] - pos[i]
    r0 -= L * np.round(r0 / L)
    near = np.linalg.norm(r0, axis=1) < 1.15 * sig
    i, j, sig, r0 = i[near], j[near], sig[near], r0[near]
    contact = np.linalg.norm(r0, axis=1) < sig

    fig, axes = plt.subplots(1, len(ks), figsize=(5 * len(ks), 3.8), layout="constrained")
    for ax, k in zip(np.atleast_1d(axes), ks):
        s = np.linspace(-2.5, 2.5, 801) * dcs[k]
        e = vec[k][j] - vec[k][i]
        h = sig[None, :] - np.linalg.norm(r0[None] + s[:, None, None] * e[None], axis=2)
        x = s / dcs[k]
        ax.plot(x, h[:, contact], color="tab:blue", lw=0.8)
        ax.plot(x, h[:, ~contact], color="tab:orange", lw=0.8)
        ax.axhline(0, color="k", lw=0.6)
        for v in (-1, 1):
            ax.axvline(v, color="grey", ls="--", lw=0.8)
        a, b = sorted(int(q) for q in event_pair[k])
        hit = np.flatnonzero((np.minimum(i, j) == a) & (np.maximum(i, j) == b))
        ax.plot(x, h[:, hit], color="tab:red", lw=2, label=f"pair ({a}, {b}): the first event")
        span = 3 * np.abs(h[len(s) // 2, hit]).max()
        ax.legend(loc="upper right", fontsize=8)
        ax.set(
            ylim=(-span, span),
            xlabel="s / δ_c   (R = R⁰ + s ê_k)",
            ylabel="overlap σ_ij − r_ij [σ]",
            title=f"packing {p}, mode {k + 1}: first event a "
            + ("new contact" if event[p, k] == 1 else "broken contact"),
        )
    for ax in np.atleast_1d(axes):
        ax.plot([], [], color="tab:blue", label="contacts of R⁰")
        ax.plot([], [], color="tab:orange", label="near non-contacts")
        ax.legend(loc="lower left", fontsize=8)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def matched_step_figure(out, spp=16, periods=2000):
    """Verlet's phase error at dt = T/spp against the matched step, per period."""
    omega = 1.0
    fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
    for label, dt in (
        (f"dt = T/spp (spp = {spp})", 2 * np.pi / (spp * omega)),
        ("matched step dt = 2 sin(π/spp)/ω", float(matched_step(omega, spp))),
    ):
        x, v = 1.0, 0.0
        err = []
        for _ in range(periods):
            for _ in range(spp):  # velocity Verlet on x'' = −ω² x
                v -= 0.5 * dt * omega**2 * x
                x += dt * v
                v -= 0.5 * dt * omega**2 * x
            err.append(abs(x - 1.0))
        m = np.arange(1, periods + 1)
        ax.loglog(m, np.maximum(err, 1e-17), label=label)
    ax.set(
        xlabel="periods of spp steps, m",
        ylabel="|x(m·spp·dt) − x(0)| / δ",
        title="velocity Verlet on one harmonic mode",
        ylim=(1e-17, 10),
    )
    ax.legend(fontsize=8)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main():
    FIGURES.mkdir(parents=True, exist_ok=True)
    deltac_figure(FIGURES / "concept-deltac.png")
    matched_step_figure(FIGURES / "concept-matched-step.png")
    print(f"wrote {FIGURES}/concept-deltac.png, concept-matched-step.png")


if __name__ == "__main__":
    main()
