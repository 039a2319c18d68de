"""``neighbors.build_pairs`` against a brute-force enumeration of every image pair."""

import itertools

import numpy as np
import pytest

from jamcli.physics.interactions.neighbors import build_pairs


def brute_pairs(pos, diam, L, skin):
    """Set of (i, j, sx, sy), i ≤ j, of every image pair closer than σ_ij + skin (each
    unordered pair of images once: for i = j only the images with (sx, sy) > (0, 0))."""
    n = len(pos)
    m = int(np.ceil((diam.max() + skin) / L)) + 1
    out = set()
    for i in range(n):
        for j in range(i, n):
            c = 0.5 * (diam[i] + diam[j]) + skin
            b = -np.round((pos[j] - pos[i]) / L)
            for ax, ay in itertools.product(range(-m, m + 1), repeat=2):
                sx, sy = int(b[0]) + ax, int(b[1]) + ay
                if i == j and not (sx > 0 or (sx == 0 and sy > 0)):
                    continue
                d = pos[j] - pos[i] + np.array([sx, sy]) * L
                if d @ d < c * c:
                    out.add((i, j, sx, sy))
    return out


def canonical(pairs):
    """The pair entries as a set of (i, j, sx, sy) with i ≤ j (an entry (j, i, s) is (i, j, −s))."""
    out = set()
    for i, j, sx, sy in pairs.tolist():
        out.add((i, j, sx, sy) if i <= j else (j, i, -sx, -sy))
    return out


@pytest.mark.parametrize(
    "n, phi, skin",
    [
        (6, 0.8, 0.3),
        (12, 0.85, 0.0),
        (60, 0.85, 0.3),
        (200, 0.9, 0.1),
        (200, 0.5, 1.0),
        (120, 0.95, 2.5),
    ],
)
def test_build_pairs_is_brute_force(n, phi, skin):
    """Every image pair within σ_ij + skin exactly once, for unwrapped positions (random image
    offsets), disks at exactly 0 and L, the exhaustive small-box search and the cell list, and
    a skin so large that the pair buffer (8 N entries) has to grow."""
    rng = np.random.default_rng(n + int(10 * skin))
    diam = np.where(np.arange(n) < n // 3, 1.4, 1.0)
    L = np.sqrt(np.pi * np.sum(diam**2) / 4 / phi)
    pos = rng.uniform(0, L, (n, 2)) + rng.integers(-3, 4, (n, 2)) * L
    pos[:3] = [[0.0, 0.0], [L, 0.5 * L], [-1e-17, L - 1e-15]]
    pairs = build_pairs(pos, L, diam, skin)
    got = canonical(pairs)
    assert len(got) == len(pairs)  # no entry twice
    assert got == brute_pairs(pos, diam, L, skin)
    if skin == 2.5:
        assert len(pairs) > 8 * n  # the buffer grew
