"""Plain-numpy brute-force references for periodic disk packings (kernels are checked on these).

Written independently of ``jamcli.physics``: every pair (i < j) is tried over all periodic
images n ∈ {−K … K}² with K large enough for the smallest boxes (N = 12 boxes are ~3.9σ, so a
pair can touch through two images at once), plus the self-images of each disk. Candidates are
found in float64, then every quantity is evaluated in ``np.longdouble`` (80-bit on x86-64), so
for the float64 positions given the reference is accurate to ~1e-18 relative: the difference of
two float64 coordinates is exact in extended precision, and overlaps are formed as (σ_ij − r)
with no cancellation.

Potentials (ε = 1, u = 1 − r/σ_ij, all zero for r ≥ σ_ij):
  spring (0): V = u²/2;   hertz (1): V = (2/5) u^{5/2};   rlj (2): V = (σ_ij/r)¹² − 2(σ_ij/r)⁶ + 1.

Conventions: F_i = −∂V_total/∂r_i (ε/σ); p = (1/(2L²)) Σ_contacts −r V′(r) (ε/σ², 2D virial);
a contact is an (i, j, image) with r < σ_ij, counted once.
"""

import math

import numpy as np

LD = np.longdouble
SPRING, HERTZ, RLJ = 0, 1, 2
NAMES = {"spring": SPRING, "hertz": HERTZ, "rlj": RLJ}


def pair_v_dv(pot, r, s):
    """(V, dV/dr) in ε and ε/σ for arrays r (distance) and s (contact distance σ_ij), r < s."""
    r = np.asarray(r, dtype=LD)
    s = np.asarray(s, dtype=LD)
    h = s - r  # overlap length, > 0
    u = h / s
    if pot == SPRING:
        return u * u / 2, -u / s
    if pot == HERTZ:
        return LD(2) / 5 * u**2 * np.sqrt(u), -(u * np.sqrt(u)) / s
    if pot == RLJ:
        # w = (s/r)^6 − 1 = (s^6 − r^6)/r^6 = h (s^5 + s^4 r + … + r^5) / r^6, no cancellation
        w = h * sum(s ** (5 - k) * r**k for k in range(6)) / r**6
        x6 = 1 + w
        # V = x¹² − 2x⁶ + 1 = (x⁶ − 1)²;  V′ = −12 x⁶ (x⁶ − 1)/r
        return w * w, -12 * x6 * w / r
    raise ValueError(f"unknown potential id {pot}")


def contacts(pos, diam, L, images=None):
    """All overlapping (i, j, image) triples, images n ∈ {−K … K}² (K = ``images``).

    With |r_j − r_i| < L per axis, |d + nL| > (|n| − 1) L, so K = ⌈σ_max/L⌉ (the default)
    already covers every image that can touch.

    Returns (i, j, d, s): (C,) int arrays i ≤ j, (C, 2) longdouble separation
    d = r_j + n L − r_i, and (C,) contact distances σ_ij. Self-images (i == j, n ≠ 0) appear
    once per ±n pair.
    """
    pos = np.asarray(pos, dtype=np.float64)
    diam = np.asarray(diam, dtype=np.float64)
    n = len(pos)
    L = float(L)
    if pos.size and (pos.min() < 0 or pos.max() >= L):
        pos = np.mod(pos, L)
    smax = float(diam.max())
    K = int(math.ceil(smax / L)) if images is None else int(images)
    sig = 0.5 * (diam[:, None] + diam[None, :])
    d0 = pos[None, :, :] - pos[:, None, :]  # (N, N, 2): r_j − r_i
    iu, ju = np.triu_indices(n, k=0)
    out_i, out_j, out_n = [], [], []
    for nx in range(-K, K + 1):
        for ny in range(-K, K + 1):
            if nx == 0 and ny == 0:
                mask = ju > iu
            else:
                # i == j: keep one of each ±n pair (the lexicographically positive one)
                mask = (ju > iu) | ((ju == iu) & ((nx, ny) > (0, 0)))
            ii, jj = iu[mask], ju[mask]
            dx = d0[ii, jj, 0] + nx * L
            dy = d0[ii, jj, 1] + ny * L
            # generous float64 pre-filter; the exact test is done in extended precision below
            cand = dx * dx + dy * dy < (sig[ii, jj] * (1 + 1e-9)) ** 2
            out_i.append(ii[cand])
            out_j.append(jj[cand])
            out_n.append(np.tile([nx, ny], (int(cand.sum()), 1)))
    i = np.concatenate(out_i)
    j = np.concatenate(out_j)
    nn = np.concatenate(out_n).astype(LD)
    p = pos.astype(LD)
    d = p[j] - p[i] + nn * LD(L)
    r = np.sqrt((d * d).sum(1))
    s = (diam[i].astype(LD) + diam[j].astype(LD)) / 2
    keep = r < s
    return i[keep], j[keep], d[keep], s[keep]


def evaluate(pos, diam, L, pot, images=None):
    """Brute-force state: dict with energy V (ε), forces (N, 2) (ε/σ), pressure (ε/σ²),
    max_force (largest |F_i|), and the contact list (i, j) as (C, 2) int array."""
    n = len(pos)
    i, j, d, s = contacts(pos, diam, L, images)
    r = np.sqrt((d * d).sum(1))
    v, dv = pair_v_dv(pot, r, s)
    f = np.zeros((n, 2), dtype=LD)
    fij = (dv / r)[:, None] * d  # force on i from j (d points from i to j, V′ < 0 repels)
    np.add.at(f, i, fij)
    np.add.at(f, j, -fij)  # self-images: cancels exactly, as it should
    energy = v.sum()
    press = (-(r * dv)).sum() / (2 * LD(L) ** 2)
    fmag = np.sqrt((f * f).sum(1))
    return {
        "energy": float(energy),
        "forces": f.astype(np.float64),
        "pressure": float(press),
        "max_force": float(fmag.max()) if n else 0.0,
        "contacts": np.stack([i, j], axis=1),
    }


def energy(pos, diam, L, pot):
    """Total potential energy V (ε)."""
    return evaluate(pos, diam, L, pot)["energy"]


def forces(pos, diam, L, pot):
    """(N, 2) forces −∂V/∂r_i (ε/σ)."""
    return evaluate(pos, diam, L, pot)["forces"]


def pressure(pos, diam, L, pot):
    """Virial pressure p = (1/(2L²)) Σ −r V′(r) (ε/σ²)."""
    return evaluate(pos, diam, L, pot)["pressure"]


def remove_rattlers(n, pairs, zmin=3):
    """Iteratively drop disks with fewer than ``zmin`` contacts among the remaining ones.

    ``pairs`` (C, 2): one row per contact (periodic-image duplicates count separately;
    self-image rows are ignored). Returns (backbone mask (N,), N′, N_c among the backbone).
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    alive = np.ones(n, dtype=bool)
    while True:
        live = alive[pairs[:, 0]] & alive[pairs[:, 1]]
        z = np.bincount(pairs[live].ravel(), minlength=n)
        drop = alive & (z < zmin)
        if not drop.any():
            return alive, int(alive.sum()), int(live.sum())
        alive &= ~drop


def packing_fraction(diam, L):
    """φ = Σ π σ_i²/4 / L²."""
    return float(np.pi * np.sum(np.asarray(diam, dtype=np.float64) ** 2) / 4 / L**2)
