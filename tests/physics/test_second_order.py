"""Second-order path and δ_c^(2) (``breaking.second_order_*``) against independent truth:
finite differences of brute-force forces, and a plain-numpy velocity Verlet of the one-sided
spring packing (fixed pair list, float64), not jamcli's integrator."""

import numpy as np
import pytest
import reference

from jamcli.physics.harmonic.delta_c import (
    critical_amplitudes,
    exact_separations,
    force_curvature,
    second_order_delta_c,
    second_order_path,
    second_order_weights,
)
from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.physics.interactions.neighbors import build_pairs
from jamcli.physics.interactions.potentials import SPRING


def _setup(packings, n=58, dphi=1e-2):
    p = packings.ms(n, dphi)
    pos, L, diam = p["positions"], p["box"], p["diameters"]
    m = normal_modes(pos, L, diam, SPRING)
    assert m["ok"], m["reason"]
    return pos, L, diam, m


def _contacts(pos, L, diam, active):
    cp = build_pairs(pos, L, diam, 1e-9)
    _, _, c = exact_separations(pos, L, diam, cp)
    return cp[(c < 0) & active[cp[:, 0]] & active[cp[:, 1]] & (cp[:, 0] != cp[:, 1])]


def test_weights_exact_at_resonance():
    t = np.linspace(0.0, 30.0, 7)
    w = 0.7
    near = second_order_weights(np.array([2 * w * (1 + 1e-9)]), w, t)[0]
    at = second_order_weights(np.array([2 * w]), w, t)[0]
    limit = 2 * np.sin(w * t) ** 2 / (2 * w) ** 2 + t * np.sin(2 * w * t) / (4 * w)
    assert np.allclose(at, limit, rtol=1e-12, atol=1e-14)
    assert np.allclose(near, at, rtol=1e-6, atol=1e-12)


def test_force_curvature_matches_finite_differences(packings):
    pos, L, diam, m = _setup(packings)
    keep = ~m["rattler"]
    cp = _contacts(pos, L, diam, keep)

    def F(x):
        f = np.zeros_like(x)
        f[keep] = reference.forces(x[keep], diam[keep], L, SPRING)
        return f

    dc = critical_amplitudes(pos, L, diam, m["vectors"], rattler=m["rattler"])["delta_c"]
    for k in (0, 20, 60, 100):
        e = m["vectors"][k]
        h = min(1e-5, dc[k] / 10)
        fd = (F(pos + h * e) + F(pos - h * e) - 2 * F(pos)) / h**2
        q = force_curvature(pos, L, diam, e, cp)
        assert np.abs(fd - q).max() <= 1e-5 * np.abs(q).max(), k


def _verlet(pos, L, diam, pairs, u0, omega_k, n_periods, spp=2000, every=10):
    """Plain velocity Verlet of one-sided springs on a fixed pair list, from rest at u0, force
    at R⁰ subtracted. Returns times, displacements (T, N, 2), and whether a pair crossed
    contact (its overlap state changed)."""
    i, j = pairs[:, 0], pairs[:, 1]
    r0 = pos[j] - pos[i] + pairs[:, 2:4] * L
    s = 0.5 * (diam[i] + diam[j])
    c0 = np.hypot(*r0.T) < s

    def force(u):
        r = r0 + u[j] - u[i]
        d = np.hypot(*r.T)
        mag = np.where(d < s, (1 - d / s) / s, 0.0)  # −V′ ≥ 0: repulsion
        fj = (mag / d)[:, None] * r
        f = np.zeros_like(u)
        np.add.at(f, j, fj)
        np.add.at(f, i, -fj)
        return f, (d < s) != c0

    f0, _ = force(np.zeros_like(u0))
    dt = 2 * np.pi / omega_k / spp
    u, v = u0.copy(), np.zeros_like(u0)
    f = force(u)[0] - f0
    ts, us, changed = [0.0], [u.copy()], False
    for n in range(int(n_periods * spp)):
        v += 0.5 * dt * f
        u += dt * v
        fu, ch = force(u)
        changed |= bool(ch.any())
        f = fu - f0
        v += 0.5 * dt * f
        if (n + 1) % every == 0:
            ts.append((n + 1) * dt)
            us.append(u.copy())
    return np.array(ts), np.array(us), changed, dt


@pytest.mark.slow
def test_second_order_path_matches_integration(packings):
    """u(t) − δ ê cos ω̃t = δ² w(t) + O(δ³): along the breaking contact, the integrated
    second-order part agrees with w(t) and the residual shrinks ∝ δ."""
    pos, L, diam, m = _setup(packings)
    keep = ~m["rattler"]
    k = 40
    e, wk = m["vectors"][k], m["omega"][k]
    res = critical_amplitudes(pos, L, diam, e[None], rattler=m["rattler"])
    near = build_pairs(pos, L, diam, 0.05)
    near = near[keep[near[:, 0]] & keep[near[:, 1]] & (near[:, 0] != near[:, 1])]
    pr = [p for p in near if {p[0], p[1]} == set(res["pair"][0])][:1]
    errs = []
    for frac in (0.2, 0.4):
        delta = frac * res["delta_c"][0]
        ts, us, changed, dt = _verlet(pos, L, diam, near, delta * e, wk, 2)
        assert not changed
        wt = np.arccos(1 - (wk * dt) ** 2 / 2) / dt  # Verlet's own frequency of the mode
        du = us - delta * e[None] * np.cos(wt * ts)[:, None, None]
        rw, _ = second_order_path(pos, L, diam, m["vectors"], m["omega"], k, np.array(pr), ts)
        p = pr[0]
        r0 = pos[p[1]] - pos[p[0]] + p[2:4] * L
        num = ((du[:, p[1]] - du[:, p[0]]) * r0).sum(-1) / delta**2
        errs.append(np.abs(num - rw[0]).max() / np.abs(rw[0]).max())
    assert errs[1] < 0.05
    assert 1.3 < errs[1] / errs[0] < 3.0  # third order: the residual doubles with δ


@pytest.mark.slow
def test_second_order_delta_c_brackets_the_dynamics(packings):
    """The mode whose straight-line δ_c is missed most: the plain integrator changes the
    network within 2 periods just above δ_c^(2) and not just below, although both lie below
    the straight-line δ_c."""
    pos, L, diam, m = _setup(packings)
    keep = ~m["rattler"]
    V, w = m["vectors"], m["omega"]
    near = build_pairs(pos, L, diam, 0.05)
    near = near[keep[near[:, 0]] & keep[near[:, 1]] & (near[:, 0] != near[:, 1])]
    dc = critical_amplitudes(pos, L, diam, V, rattler=m["rattler"])["delta_c"]
    best = None
    for k in np.argsort(dc)[-30:]:  # the largest δ_c carry the largest shifts
        r = second_order_delta_c(pos, L, diam, V, w, k, n_b=2)
        shift = 1 - r["delta_c2"] / r["delta_c1"]
        if best is None or shift > best[1]:
            best = (k, shift, r)
    k, shift, r = best
    assert shift > 5e-4, f"no mode with a visible first-order miss (largest {shift:.1e})"
    tol = max(0.15 * shift, 2e-4)
    for f, want in ((1 - tol, False), (1 + tol, True)):
        delta = r["delta_c2"] * f
        assert delta < r["delta_c1"]
        changed = _verlet(pos, L, diam, near, delta * V[k], w[k], 2, spp=4000, every=4000)[2]
        assert changed == want, (k, shift, f)
