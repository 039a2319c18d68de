"""Critical amplitudes against an independent brute force and exact edge cases."""

import math
from fractions import Fraction

import numpy as np
import pytest
import reference

from jamcli.physics.harmonic.delta_c import ContactEvent, critical_amplitudes, event_root
from jamcli.physics.harmonic.eigen import normal_modes
from jamcli.physics.interactions.potentials import SPRING

LD = np.longdouble


def brute_delta_break(pos, diam, L, vectors, backbone):
    """Smallest |δ| at which any contact among the backbone opens along ±ê_k, by bisection on
    "every original contact still overlaps at R⁰ + δ e and at R⁰ − δ e" (monotone in δ since
    each contact's overlap set is an interval around 0). Plain numpy, all images (via
    ``reference.contacts``), extended precision. Returns (K,) [σ] (inf: nothing ever opens)."""
    i, j, d, s = reference.contacts(pos, diam, L)
    keep = backbone[i] & backbone[j] & (i != j)
    i, j, d, s = i[keep], j[keep], d[keep], s[keep]
    v = vectors.astype(LD)
    e = v[:, j] - v[:, i]  # (K, C, 2)
    s2 = s * s

    def intact(delta):
        out = np.ones(delta.shape, dtype=bool)
        for sg in (1, -1):
            x = d[None] + (sg * delta)[:, None, None] * e
            out &= np.all((x * x).sum(-1) < s2[None], axis=1)
        return out

    k = vectors.shape[0]
    lo = np.zeros(k, dtype=LD)
    hi = np.full(k, LD(1e-14))
    for _ in range(80):  # bracket
        grow = intact(hi)
        if not grow.any():
            break
        lo = np.where(grow, hi, lo)
        hi = np.where(grow, 2 * hi, hi)
    never = intact(hi)
    for _ in range(200):
        mid = (lo + hi) / 2
        ok = intact(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
        if np.all(hi - lo <= 1e-17 * hi):
            break
    out = ((lo + hi) / 2).astype(np.float64)
    out[never] = np.inf
    return out


def brute_delta_c(pos, diam, L, vectors, backbone, margin=0.2):
    """Smallest |δ| at which the contact *set* changes (a contact opens or a new one closes)
    along ±ê_k: bisection on "every candidate pair (all images, gap < margin) keeps its
    contact state". Plain numpy, extended precision; valid while δ_c < margin/2."""
    pos = np.asarray(pos, dtype=np.float64)
    n = len(pos)
    iu, ju = np.triu_indices(n, k=1)
    I, J, D = [], [], []
    m = int(np.ceil((diam.max() + margin) / L)) + 1
    for nx in range(-m, m + 1):
        for ny in range(-m, m + 1):
            d = pos[ju] - pos[iu] + np.array([nx, ny]) * L
            s = 0.5 * (diam[iu] + diam[ju])
            near = np.hypot(d[:, 0], d[:, 1]) < s + margin
            I.append(iu[near])
            J.append(ju[near])
            D.append(
                pos[ju[near]].astype(LD)
                - pos[iu[near]].astype(LD)
                + np.array([nx, ny], dtype=LD) * LD(L)
            )
    i, j, d = np.concatenate(I), np.concatenate(J), np.concatenate(D)
    keep = backbone[i] & backbone[j]
    i, j, d = i[keep], j[keep], d[keep]
    s2 = ((diam[i].astype(LD) + diam[j].astype(LD)) / 2) ** 2
    state0 = (d * d).sum(1) < s2
    e = vectors.astype(LD)[:, j] - vectors.astype(LD)[:, i]

    def same(delta):
        out = np.ones(delta.shape, dtype=bool)
        for sg in (1, -1):
            x = d[None] + (sg * delta)[:, None, None] * e
            out &= np.all(((x * x).sum(-1) < s2[None]) == state0[None], axis=1)
        return out

    k = vectors.shape[0]
    lo = np.zeros(k, dtype=LD)
    hi = np.full(k, LD(1e-14))
    for _ in range(60):
        grow = same(hi) & (hi < margin / 2)
        if not grow.any():
            break
        lo = np.where(grow, hi, lo)
        hi = np.where(grow, 2 * hi, hi)
    for _ in range(200):
        mid = (lo + hi) / 2
        ok = same(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
        if np.all(hi - lo <= 1e-17 * hi):
            break
    return ((lo + hi) / 2).astype(np.float64)


@pytest.mark.parametrize("dphi", [1e-7, 1e-2])
def test_delta_break_matches_brute_force(packings, dphi):
    p = packings.ms(58, dphi)
    pos, L, diam = p["positions"], p["box"], p["diameters"]
    m = normal_modes(pos, L, diam, SPRING)
    assert m["ok"], m["reason"]
    res = critical_amplitudes(pos, L, diam, m["vectors"], m["omega"], m["rattler"])
    ref = brute_delta_break(pos, diam, L, m["vectors"], ~m["rattler"])
    assert res["n_contacts"] == m["n_contacts"]
    rel = np.abs(res["delta_break"] / ref - 1.0)
    assert rel.max() <= 1e-9, f"worst relative error {rel.max():.2e} (mode {rel.argmax() + 1})"
    # delta_c (breaking or forming, whichever first) against the contact-set bisection
    dc = res["delta_c"]
    ref_c = brute_delta_c(pos, diam, L, m["vectors"], ~m["rattler"])
    rel_c = np.abs(dc / ref_c - 1.0)
    assert rel_c.max() <= 1e-9, f"delta_c worst relative error {rel_c.max():.2e}"
    assert np.all(dc == np.minimum(res["delta_break"], res["delta_form"]))
    assert np.all(res["reach"] >= dc)
    np.testing.assert_allclose(res["energy_c"], 0.5 * m["omega"] ** 2 * dc**2, rtol=1e-15)
    assert set(np.unique(res["event"])) <= {ContactEvent.BREAK, ContactEvent.FORM}
    assert np.all(np.abs(res["sign"]) == 1)
    # the reported break is of a real contact on the reported side
    for k in range(0, dc.size, 7):
        a, b = res["break_pair"][k]
        assert a != b and not m["rattler"][a] and not m["rattler"][b]


def _fr(x):
    return Fraction(float(x))


def _two_disks(dx, dy, va, vb, L=10.0):
    """Disks of diameter 1 at (2, 2) and (2 + dx, 2 + dy); one mode (va, vb)."""
    pos = np.array([[2.0, 2.0], [2.0 + dx, 2.0 + dy]])
    diam = np.ones(2)
    vec = np.array([[va, vb]], dtype=np.float64)
    return critical_amplitudes(pos, L, diam, vec, omega=np.array([1.0]), rattler=np.zeros(2, bool))


def _exact_root(R, e, sigma=1.0):
    """Smallest |δ| of |R + δe|² = σ² for a contact (c < 0): exact rationals from the float64
    inputs, √disc by an integer square root at 1e-40, so the result is exact in float64."""
    R = [_fr(x) for x in R]
    e = [_fr(x) for x in e]
    a = e[0] ** 2 + e[1] ** 2
    b = e[0] * R[0] + e[1] * R[1]
    c = R[0] ** 2 + R[1] ** 2 - _fr(sigma) ** 2
    disc = b * b - a * c
    scale = 10**40
    sq = Fraction(math.isqrt(int(disc * scale**2)), scale)
    return float(abs(c) / (abs(b) + sq))


def test_tiny_overlap_radial():
    c = 1.0 / np.sqrt(2.0)
    for ov in (2.0**-40, 1e-12, 3.7e-12):  # overlap ≈ 1e-12 σ
        res = _two_disks(1.0 - ov, 0.0, [-c, 0.0], [c, 0.0])
        R = (2.0 + (1.0 - ov)) - 2.0  # the separation the kernel sees (exact: Sterbenz)
        ref = _exact_root([R, 0.0], [2 * c, 0.0])
        assert res["delta_break"][0] == pytest.approx(ref, rel=1e-15)
        assert res["event"][0] == ContactEvent.BREAK and res["sign"][0] == 1
        assert tuple(res["pair"][0]) == (0, 1)


def test_tiny_overlap_oblique_beats_eq3():
    """σ_ij = 1.2, overlap 1e-12, random directions of R and e: we keep ~15 digits; the
    paper's Eq. 3 in float64 loses ~4 of them."""
    rng = np.random.default_rng(5)
    pos0 = np.array([2.0, 2.0])
    diam = np.array([1.0, 1.4])
    ours, eq3 = [], []
    for _ in range(20):
        th, ph = rng.uniform(0, 2 * np.pi, 2)
        pj = pos0 + (1.2 - 1e-12) * np.array([np.cos(th), np.sin(th)])
        R = pj - pos0
        vi = 0.6 * np.array([np.cos(ph), np.sin(ph)])
        vj = -0.3 * vi
        vec = np.array([[vi, vj]])
        res = critical_amplitudes(np.array([pos0, pj]), 10.0, diam, vec, rattler=np.zeros(2, bool))
        e = vj - vi
        ref = _exact_root(R, e, sigma=1.2)
        ours.append(abs(res["delta_break"][0] / ref - 1.0))
        a, b, cc = e @ e, e @ R, R @ R - 1.2**2
        eq3.append(abs(abs(b) / a * (np.sqrt(1.0 - cc * a / b**2) - 1.0) / ref - 1.0))
    assert max(ours) <= 1e-14, max(ours)
    assert max(eq3) > 1e-8, max(eq3)


def test_tangential_b_zero():
    h = 2.0**-40
    c = 1.0 / np.sqrt(2.0)
    res = _two_disks(1.0 - h, 0.0, [0.0, -c], [0.0, c])
    ref = _exact_root([1.0 - h, 0.0], [0.0, 2 * c])
    assert res["delta_break"][0] == pytest.approx(ref, rel=1e-15)
    assert ref == pytest.approx(np.sqrt(2 * h) / (2 * c), rel=1e-11)


def test_zero_relative_displacement_never_breaks():
    c = 1.0 / np.sqrt(2.0)
    res = _two_disks(0.999, 0.0, [c, 0.0], [c, 0.0])
    assert np.isinf(res["delta_break"][0]) and np.isinf(res["delta_c"][0])
    assert res["event"][0] == -1 and res["sign"][0] == 0
    assert tuple(res["pair"][0]) == (-1, -1)
    assert event_root(0.0, 0.0, -1e-3) == (np.inf, 0)


def test_event_root_cases():
    # contact, b > 0 / b < 0 / b = 0: the small root on the side of sign(b)
    assert event_root(1.0, 1.0, -1e-12)[1] == 1
    assert event_root(1.0, -1.0, -1e-12)[1] == -1
    d, s = event_root(4.0, 0.0, -1e-12)
    assert d == pytest.approx(np.sqrt(1e-12 / 4.0), rel=1e-15) and s == 1
    # gap: forms only when approaching and b² ≥ a c
    assert event_root(1.0, -1.0, 1e-6) == (
        pytest.approx(1e-6 / (1 + np.sqrt(1 - 1e-6)), rel=1e-15),
        1,
    )
    d, s = event_root(1.0, 1.0, 1e-6)  # approaching along −δ
    assert d == pytest.approx(1e-6 / (1 + np.sqrt(1 - 1e-6)), rel=1e-15) and s == -1
    assert event_root(1.0, 0.0, 1e-6)[0] == np.inf  # tangential: distance only grows
    assert event_root(1.0, -1e-4, 1e-6)[0] == np.inf  # grazing miss: b² < ac
    assert event_root(1.0, 1e-4, 1e-6)[0] == np.inf


def test_forming_comes_first():
    """A–B overlap by 1e-3; C sits 1e-6 above B. Mode 0 pulls A away and pushes C down:
    C touches B (δ ≈ 1.4e-6) long before A–B opens (δ ≈ 1.4e-3). Mode 1 is its opposite:
    C recedes and A is pushed into B, so nothing happens along −δ... and at +δ A–B still opens
    only on the other side; mode 2 moves C up only (no break, C recedes): nothing within reach."""
    g, ov = 1e-6, 1e-3
    pos = np.array([[2.0, 2.0], [3.0 - ov, 2.0], [3.0 - ov, 3.0 + g]])
    diam = np.ones(3)
    c = 1.0 / np.sqrt(2.0)
    vec = np.zeros((3, 3, 2))
    vec[0, 0] = [-c, 0.0]
    vec[0, 2] = [0.0, -c]
    vec[1] = -vec[0]
    vec[2, 2] = [1.0, 0.0]
    res = critical_amplitudes(pos, 10.0, diam, vec, rattler=np.zeros(3, bool))
    R_bc = [0.0, (3.0 + g) - 2.0]
    R_ab = [(3.0 - ov) - 2.0, 0.0]
    form = float(_fr(R_bc[1] - 1.0) / _fr(c))  # straight approach: δ = gap / |e|
    brk = _exact_root(R_ab, [c, 0.0])
    assert res["delta_form"][0] == pytest.approx(form, rel=1e-9)
    assert res["delta_break"][0] == pytest.approx(brk, rel=1e-14)
    assert res["event"][0] == ContactEvent.FORM and res["sign"][0] == 1
    assert sorted(res["pair"][0]) == [1, 2]
    assert res["delta_c"][0] == res["delta_form"][0]
    # the mirrored mode: same amplitudes, opposite side
    assert res["delta_form"][1] == res["delta_form"][0] and res["sign"][1] == -1
    assert res["event"][1] == ContactEvent.FORM
    # C sliding alone: no contact changes within the reach, nothing reported
    assert np.isinf(res["delta_break"][2]) and np.isinf(res["delta_form"][2])
    assert res["reach"][2] >= 5.0 - 1e-12


def test_statistics_recover_synthetic_exponents():
    """The deltac statistics on synthetic ensembles with known exponents (a = 1, λ = 0.7,
    β = 1.7, Pareto tail −2.5)."""
    from jamcli.physics.analysis import statistics as st

    rng = np.random.default_rng(0)
    rows = []
    for n in (30, 60, 120, 240, 480):
        for dphi in (1e-7, 1e-5, 1e-3):
            d = dphi / n**0.7 * rng.lognormal(0.0, 1.0, size=(10, 50))
            w = rng.uniform(0.5, 2.0, size=(10, 50)) * n**-0.15
            d[0, -3:] = np.nan  # a packing with fewer modes
            s = st.ensemble_summary(d, w)
            rows.append((n, dphi, s["mean_delta"], s["se_delta"], s["E_star"], s["se_E"]))
    n, dphi, m, se, e, see = np.array(rows).T
    f = st.fit_delta_scaling(m, se, n, dphi)
    assert abs(f["a"] - 1.0) < 4 * f["a_err"] + 0.02 and abs(f["lam"] - 0.7) < 4 * f["lam_err"]
    g = st.fit_energy_scaling(e, see, n, dphi)
    assert abs(g["beta"] - 1.7) < 4 * g["beta_err"] and abs(g["gamma"] - 2.0) < 4 * g["gamma_err"]
    x = rng.pareto(1.5, 100_000) + 1.0
    h = st.log_histogram(x, bins=30)
    assert (h["density"] * np.diff(h["edges"])).sum() == pytest.approx(1.0, rel=1e-12)
    t = st.tail_slope(x, upper_quantile=0.99)
    assert abs(t["alpha"] + 2.5) < 0.05
    one = st.ensemble_mean(np.array([[1.0, 2.0, 3.0, np.inf]]))
    assert one["mean"] == 2.0 and one["se_over"] == "modes"


@pytest.mark.parametrize(
    "values", [[0.15633867228235654, 0.15633867228235657], [2.0, 2.0], [1e-300, 1e-300]]
)
def test_log_histogram_of_values_equal_to_rounding(values):
    """Values one ulp apart (identical packings) still give finite bins that hold them all."""
    import warnings

    from jamcli.physics.analysis import statistics as st

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        h = st.log_histogram(np.array(values), bins=24)
    assert np.all(np.diff(h["edges"]) > 0) and h["counts"].sum() == len(values)
    assert np.all(np.isfinite(h["density"]))
    assert (h["density"] * np.diff(h["edges"])).sum() == pytest.approx(1.0, rel=1e-9)
    with pytest.raises(ValueError, match="increase"):
        st.log_histogram(np.array(values), bins=np.array([1.0, 1.0, 2.0]))
