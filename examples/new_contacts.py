"""New contacts first: their fraction per (N, Δφ), and one case checked by brute force.

Usage:
  python new_contacts.py fractions DELTAC.zarr …
  python new_contacts.py check MODES.zarr DELTAC.zarr [--packing p] [--mode k]

`fractions` prints, per group, the modes whose first event is a new contact (`event` = 1) and
their fraction, with a binomial-over-packings standard error (the fraction per packing, its
spread over packings / √M). `check` takes one such mode (the first in the store, or the one
given) and redoes it without jamcli's root formula: every pair of backbone disks (minimum
image, every pair that can change before 2 δ_break, found among all N′(N′−1)/2 pairs; long
double), the contact set scanned along the event's side on a geometric grid of δ and the first
change bisected to 1e-15; separately the first δ at which
one of the original contacts opens (forming ignored). It prints the pair, its gap at R⁰,
δ_form and δ_break from both, and their relative differences.
"""

import click
import numpy as np
from fig3_groups import load_groups

from jamcli.store.io import open_store, seeds_of


@click.group()
def main():
    pass


@main.command()
@click.argument("stores", nargs=-1, required=True, type=click.Path(exists=True))
def fractions(stores):
    """Fraction of modes whose first event is a new contact, per (N, Δφ)."""
    click.echo(
        f"{'potential':>9} {'N':>5} {'Δφ':>7} {'M':>4} {'modes':>7} {'form':>6} "
        f"{'fraction':>9} {'± se':>7} {'packings with one':>18}"
    )
    for (pot, N, dp), g in load_groups(stores).items():
        ev = g["event"]
        have = np.isfinite(g["delta_c"])
        per = np.array(
            [
                (ev[m] == 1).sum() / max(have[m].sum(), 1)
                for m in range(ev.shape[0])
                if have[m].any()
            ]
        )
        n_form = int((ev == 1).sum())
        se = per.std(ddof=1) / np.sqrt(per.size) if per.size > 1 else float("nan")
        click.echo(
            f"{pot:>9} {N:>5} {dp:>7.0e} {per.size:>4} {int(have.sum()):>7} "
            f"{n_form:>6} {n_form / have.sum():>9.4f} {se:>7.4f} "
            f"{int((per > 0).sum()):>11} of {per.size}"
        )


def _pairs_within(pos, L, active, diam, reach):
    """All backbone pairs (minimum image) whose gap at R⁰ is below ``reach`` [σ], (P, 2): since
    |e_j − e_i| ≤ √2 for unit ê, no other pair can touch or open before δ = reach/√2."""
    idx = np.flatnonzero(active)
    out = []
    for a in range(idx.size - 1):  # row by row: O(N′) memory
        b = idx[a + 1 :]
        d = pos[b] - pos[idx[a]]
        d -= np.round(d / L) * L
        gap = np.hypot(d[:, 0], d[:, 1]) - 0.5 * (diam[idx[a]] + diam[b])
        out.extend((idx[a], j) for j in b[np.abs(gap) < reach])
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def _state(pos, L, diam, e, pairs, delta):
    """Gaps |R_ij| − σ_ij [σ] (P,) of ``pairs`` at R⁰ + δ e, minimum image, long double."""
    i, j = pairs[:, 0], pairs[:, 1]
    ld = np.longdouble
    d = (pos[j].astype(ld) - pos[i].astype(ld)) + ld(delta) * (e[j].astype(ld) - e[i].astype(ld))
    d -= np.round(d / ld(L)) * ld(L)
    s = (diam[i].astype(ld) + diam[j].astype(ld)) / 2
    return np.sqrt((d * d).sum(axis=1)) - s


def _first_change(pos, L, diam, e, active, sign, which, hi):
    """Smallest δ > 0 (on side ``sign``) where the contact set changes: ``which`` = 'any'
    (a contact breaks or a new one forms) or 'break' (one of the R⁰ contacts opens).
    Every backbone pair that could change before ``hi`` is scanned (gap < √2 hi at R⁰, found
    over all N′(N′−1)/2 pairs). Returns (δ, pair (i, j), gap of that pair at R⁰); (inf, None,
    NaN) if nothing changes up to ``hi``."""
    pairs = _pairs_within(pos, L, active, diam, np.sqrt(2.0) * hi * (1 + 1e-9) + 1e-12)
    g0 = _state(pos, L, diam, e, pairs, 0.0)
    c0 = g0 < 0

    def changed(d):
        c = _state(pos, L, diam, sign * e, pairs, d) < 0
        return (c != c0) if which == "any" else (c0 & ~c)

    grid = np.geomspace(hi * 1e-4, hi, 400)
    k = next((n for n, d in enumerate(grid) if changed(d).any()), None)
    if k is None:  # nothing changes on this side up to hi
        return np.inf, None, np.nan
    lo, up = (grid[k - 1] if k else 0.0), grid[k]
    while up - lo > 1e-15 * up:
        mid = 0.5 * (lo + up)
        lo, up = (lo, mid) if changed(mid).any() else (mid, up)
    p = np.flatnonzero(changed(up))[0]
    return up, tuple(int(v) for v in pairs[p]), float(g0[p])


@main.command()
@click.argument("modes_store", type=click.Path(exists=True))
@click.argument("deltac_store", type=click.Path(exists=True))
@click.option("--packing", type=int, default=None, help="Packing index (default: first case).")
@click.option("--mode", "mode", type=int, default=None, help="Mode k, 1-based (default: first).")
def check(modes_store, deltac_store, packing, mode):
    """Brute-force check of one new-contact-first mode."""
    gm, mm = open_store(modes_store, "modes")
    gd, _ = open_store(deltac_store, "deltac")
    ev = gd["event"][...]
    ks = gd["mode"][...]
    if packing is None or mode is None:
        m, kk = map(int, np.argwhere(ev == 1)[0])
    else:
        m, kk = packing, int(np.searchsorted(ks, mode))
    if ev[m, kk] != 1:
        raise click.ClickException(
            f"packing {m}, mode {ks[kk]}: event {ev[m, kk]}, not a new contact first"
        )
    pos, L, diam = gm["positions"][m], float(gm["box"][m]), gm["diameters"][m]
    e = gm["vectors"][m, kk]
    active = ~gm["rattler"][m]
    sign = int(gd["sign"][m, kk])
    d_form, d_break = float(gd["delta_form"][m, kk]), float(gd["delta_break"][m, kk])
    pair = tuple(int(v) for v in gd["pair"][m, kk])
    bf, bpair, gap = _first_change(pos, L, diam, e, active, sign, "any", 2.0 * d_break)
    bb_pos = _first_change(pos, L, diam, e, active, 1, "break", 2.0 * d_break)
    bb_neg = _first_change(pos, L, diam, e, active, -1, "break", 2.0 * d_break)
    bb = min(bb_pos, bb_neg, key=lambda t: t[0])
    click.echo(
        f"packing {m} (seed {int(seeds_of(gm, mm)[m])}), mode k = {int(ks[kk])}, side "
        f"{sign:+d}, N = {gm['positions'].shape[1]}, ω_k = {float(gm['omega'][m, kk]):.6g}"
    )
    click.echo(
        f"  jamcli: new contact {pair} forms at δ_form = {d_form:.15e} σ; first contact "
        f"breaks at δ_break = {d_break:.15e} σ (ratio {d_break / d_form:.4g})"
    )
    click.echo(
        f"  brute force: first change of the contact set at {bf:.15e} σ, pair {bpair}, "
        f"gap at R⁰ {gap:.6e} σ ({'new contact' if gap > 0 else 'contact breaking'})"
    )
    click.echo(f"  brute force: first R⁰ contact to open at {bb[0]:.15e} σ, pair {bb[1]}")
    click.echo(
        f"  |δ_form/brute − 1| = {abs(d_form / bf - 1):.2e}, |δ_break/brute − 1| = "
        f"{abs(d_break / bb[0] - 1):.2e}, same pair: {set(pair) == set(bpair)}; "
        f"δ_form < δ_break: {d_form < d_break} (brute: {bf < bb[0]})"
    )


if __name__ == "__main__":
    main()
