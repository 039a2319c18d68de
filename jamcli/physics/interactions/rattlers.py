"""Iterative rattler removal (2D): particles with fewer than 3 force-bearing contacts.

Removing a rattler can take a neighbour below 3 contacts, so removal repeats until no
particle of the remaining backbone has fewer than 3 contacts among the backbone.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def find_rattlers(n, pairs, in_contact, min_contacts=3):
    """(N,) bool rattler mask and the backbone contact count N_c.

    pairs (P, 4) pair entries; in_contact (P,) bool (force-bearing, r < σ_ij).
    A particle touching its own image counts that contact once per image pair.
    """
    rattler = np.zeros(n, dtype=np.bool_)
    z = np.zeros(n, dtype=np.int64)
    for p in range(pairs.shape[0]):
        if in_contact[p]:
            z[pairs[p, 0]] += 1
            z[pairs[p, 1]] += 1
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if not rattler[i] and z[i] < min_contacts:
                rattler[i] = True
                changed = True
                for p in range(pairs.shape[0]):
                    if in_contact[p]:
                        a = pairs[p, 0]
                        b = pairs[p, 1]
                        if a == i and b != i and not rattler[b]:
                            z[b] -= 1
                        elif b == i and a != i and not rattler[a]:
                            z[a] -= 1
    nc = 0
    for p in range(pairs.shape[0]):
        if in_contact[p] and not rattler[pairs[p, 0]] and not rattler[pairs[p, 1]]:
            nc += 1
    return rattler, nc
