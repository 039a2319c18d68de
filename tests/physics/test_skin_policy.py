"""The one skin-retry policy (``System.widened``) of the perturb and thermal runs.

A one-sided run's pair table is built at R⁰ with a skin; it is valid while every disk stays
within skin/2 of R⁰. A run that violates it restarts from scratch with twice the skin while
that is at most L/2 (minimum image: a pair's separation may then change by less than L/2),
else ``LeftBasin``.
"""

import numpy as np
import pytest
import reference

from jamcli.physics import api


def _packing(packings, n=12):
    p = packings.ms(n, 1e-5, api.SPRING, seeds=(0,))
    return p["positions"], p["box"], p["diameters"]


def test_widened_doubles_while_within_half_the_box(packings):
    R0, L, d = _packing(packings)
    s = api.System(R0, L, d, api.SPRING, "one-sided", 0.1)
    skins = [s.skin]
    while True:
        try:
            s = s.widened()
        except api.LeftBasin:
            break
        skins.append(s.skin)
    k = int(np.floor(np.log2(0.5 * L / 0.1)))  # doublings with 0.1·2^k ≤ L/2
    assert skins == [0.1 * 2.0**i for i in range(k + 1)]
    assert skins[-1] <= 0.5 * L < 2 * skins[-1]
    with pytest.raises(api.LeftBasin):
        api.System(R0, L, d, api.SPRING, "two-sided").widened()


@pytest.mark.parametrize("which", ["start", "largest"])
def test_table_holds_every_contact_within_half_skin(packings, which):
    # brute force over images: with every |u_i| < skin/2 no touching pair is missing from the
    # table built at R⁰, also at the largest skin the policy builds (L/2, several images)
    R0, L, d = _packing(packings)
    skin = 0.1 if which == "start" else 0.5 * L
    pairs = api.build_pairs(R0, L, d, skin)
    rng = np.random.default_rng(1)
    i, j = pairs[:, 0], pairs[:, 1]
    s = 0.5 * (d[i] + d[j])
    for _ in range(20):
        r = rng.uniform(0, 0.5 * skin * 0.999, len(R0)) * np.sqrt(rng.uniform(size=len(R0)))
        a = rng.uniform(0, 2 * np.pi, len(R0))
        u = np.column_stack([r * np.cos(a), r * np.sin(a)])
        x = R0 + u
        sep = x[j] - x[i] + pairs[:, 2:4] * L
        in_table = int((np.hypot(*sep.T) < s).sum())
        brute = len(reference.contacts(x, d, L, images=2)[0])
        assert in_table == brute


def test_displacement_beyond_quarter_box_left_basin(packings):
    # a start that moves a disk by more than L/4 violates every skin ≤ L/2 at step 0
    R0, L, d = _packing(packings)
    sysm = api.System(R0, L, d, api.SPRING, "one-sided", 0.1)
    H, _ = api.hessian_csr(R0, L, d, api.build_pairs(R0, L, d, 0.0), api.SPRING, sysm.keep)
    w2, V = np.linalg.eigh(H.toarray())
    w, e = np.sqrt(w2[-1:]), V[:, -1:].T
    reach = float(np.hypot(*e.reshape(-1, 2).T).max())
    opts = api.RunOptions(1, float(w[0]))
    with pytest.raises(api.LeftBasin):
        api.run_batch(sysm, e, w, 0.26 * L / reach, opts)
    # a small start on the largest list the policy builds runs normally
    r = api.run_batch(api.System(R0, L, d, api.SPRING, "one-sided", 0.5 * L), e, w, 1e-3, opts)
    assert np.isfinite(r["A"]).all()


def test_thermal_retry_restarts_from_scratch(packings):
    # a thermal run whose tiny skin is outgrown ends on a widened system and is the same, bit
    # for bit, as the run started on that system
    R0, L, d = _packing(packings)
    sysm = api.System(R0, L, d, api.SPRING, "one-sided", 1e-7)
    H, _ = api.hessian_csr(R0, L, d, api.build_pairs(R0, L, d, 0.0), api.SPRING, sysm.keep)
    w2, V = np.linalg.eigh(H.toarray())
    w, V = np.sqrt(w2[2:]), np.ascontiguousarray(V[:, 2:].T)
    mom, info = api.thermal_moments(sysm, V, w, 1e-9, 2, 0)
    assert info["skin"] > 1e-7 and info["skin"] in [1e-7 * 2.0**k for k in range(40)]
    wide = api.System(R0, L, d, api.SPRING, "one-sided", info["skin"])
    mom2, info2 = api.thermal_moments(wide, V, w, 1e-9, 2, 0)
    assert info2["skin"] == info["skin"]
    assert np.array_equal(mom.sum_uu, mom2.sum_uu) and np.array_equal(mom.sum_vv, mom2.sum_vv)
