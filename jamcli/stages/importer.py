"""`jamcli import`: packings from a file (LAMMPS, GSD, extended XYZ, CSV, NPZ) into a `pack`
store, so that every later stage (modes, deltac, perturb, …) reads it unchanged.

The file is read by ``jamcli.formats`` (frames in the file's units) and mapped to σ (by default
the smallest diameter; ``unit`` file lengths per σ otherwise). Several frames form an ensemble:
packing m of the store is the m-th chosen frame, its ``seed`` the frame's index in the file.
Refused before anything is written (one line, exit 2): what ``formats`` refuses (tilted box,
3D data, open boundaries, NaN, truncation, …), a rectangular box (Lx ≠ Ly: the kernels take
square boxes for now, rectangular ones are a later step), frames of different N, and two disks
whose centres are closer than half their contact distance (a duplicate, or a wrong diameter or
unit).

Per packing (one task each), for the named potential: the largest net force max|F_i|, the
overlapping pairs and the deepest overlap 1 − r_ij/σ_ij, rattlers (< 3 contacts, iteratively),
and mechanical stability from the lowest modes of the backbone's dynamical matrix
(``normal_modes``: a negative eigenvalue or an extra zero mode is not MS). ``ok`` is true only
for a force-balanced (max|F| ≤ ``ftol``) MS packing; otherwise ``metrics.failures`` says why.
``polish`` first relaxes the packing at fixed box (fixed φ) with pack's minimisers — FIRE, then
Newton on the backbone — and reports how far the disks moved.

Δφ = φ − φ_J is estimated from the state itself by the work relation that ``pack`` uses to find
φ_J (``physics.packing.protocol``): on a fixed contact network near jamming V ∝ (φ − φ_J)^α
(α = 2 spring/rlj, 5/2 Hertz) and dV/dφ = p A/φ, so Δφ ≈ α V φ/(p A). It is exact to first
order in Δφ: trusted (``dphi_trusted``) for a force-balanced MS packing with Δφ ≤
``DPHI_TRUSTED`` (relative error ≲ 3Δφ); it is not trusted far above jamming, where the network
changed between φ_J and φ, nor for a packing that is not force-balanced or not MS.
"""

import math
import re
import time
from dataclasses import asdict, dataclass, field
from types import SimpleNamespace

import numpy as np

from ..errors import UsageError
from ..physics.harmonic.eigen import normal_modes
from ..physics.interactions.forces import pressure
from ..physics.interactions.neighbors import build_pairs
from ..physics.interactions.potentials import EXPONENT, STIFFNESS, potential_id
from ..physics.interactions.rattlers import find_rattlers
from ..physics.packing.fire import CONVERGED, fire, max_stiffness, newton_polish, state
from ..physics.packing.settings import Protocol
from .runner import Stage, Task

#: Largest Δφ estimate called trusted: the work relation's relative error is O(Δφ)
#: (≲ 3Δφ on a fixed network, the bound ``pack`` uses to see a rearrangement), ≲ 3 % here.
DPHI_TRUSTED = 1e-2
#: Centres closer than this fraction of σ_ij: a duplicate or wrong units, refused.
DEEP_OVERLAP = 0.5
#: Lowest modes examined for mechanical stability (a negative or extra zero one among them).
MS_MODES = 8
SCALARS = (
    "phi",
    "phi_J",
    "energy",
    "pressure",
    "max_force",
    "dphi",
    "max_overlap",
    "moved",
)
INTS = ("n_contacts", "n_backbone", "n_rattlers")


@dataclass(frozen=True)
class Settings:
    """What ``jamcli import`` was asked: the file and its mapping, the potential, the checks."""

    source: str
    sha256: str
    format: str
    frames: list = field(default_factory=list)
    sigma_in_file_units: float = 1.0
    unit_chosen_as: str = "smallest diameter"
    type_diameters: dict = field(default_factory=dict)
    potential: str = "spring"
    polish: bool = False
    ftol: float = 1e-11
    zero_tol: float = 1e-12
    workers: int = 0

    @property
    def raw(self):
        return {k: v for k, v in asdict(self).items() if k != "workers"}


def max_overlap(pos, L, diam, pairs):
    """(largest 1 − r_ij/σ_ij over the pair entries, its (i, j)); (0, (−1, −1)) if none."""
    if not len(pairs):
        return 0.0, (-1, -1)
    i, j = pairs[:, 0], pairs[:, 1]
    d = pos[j] - pos[i] + pairs[:, 2:4] * L
    u = 1.0 - np.sqrt((d * d).sum(1)) / (0.5 * (diam[i] + diam[j]))
    p = int(np.argmax(u))
    return float(u[p]), (int(i[p]), int(j[p]))


def relax(pos, L, diam, pot, ftol, proto=None):
    """Relax ``pos`` (N, 2, in place) at fixed box L with pack's minimisers: FIRE to
    ``proto.fire_ftol`` (time step from the stiffest contact), then Newton to ``ftol``.
    Returns (max |F| reached, FIRE steps, reason ('' or why it failed))."""
    proto = proto or Protocol()
    k = max_stiffness(pos, L, diam, build_pairs(pos, L, diam, 0.0), pot)
    dt = 0.5 / math.sqrt(max(k, STIFFNESS[pot] / 16.0))
    status, steps, e, _, fm = fire(
        pos,
        L,
        diam,
        pot,
        np.ones(len(diam), np.bool_),
        ftol=max(proto.fire_ftol, ftol),
        etol=1e-30,
        max_steps=proto.max_fire_steps,
        dt_max=dt,
        skin=proto.skin,
    )
    if status != CONVERGED:
        why = (
            "the energy vanishes at this φ: unjammed"
            if e <= 1e-30 * len(diam)
            else f"FIRE did not converge in {steps} steps (max|F| {fm:.2e})"
        )
        return fm, steps, f"polish failed: {why}"
    if fm > ftol:
        fm, _, _ = newton_polish(pos, L, diam, pot, ftol, dt_max=dt)
    return fm, steps, ""


def check_packing(pos, L, diam, pot, polish, ftol, zero_tol):
    """The checks of one imported packing (module docstring) as a dict of scalars, its
    (possibly polished) positions in [0, L), and ``reason`` ('' if it is a force-balanced MS
    packing)."""
    t0 = time.perf_counter()
    pos = np.array(pos, dtype=np.float64)
    diam = np.ascontiguousarray(diam, dtype=np.float64)
    reason, moved, fire_steps = "", 0.0, 0
    if polish:
        start = pos.copy()
        _, fire_steps, reason = relax(pos, L, diam, pot, ftol)
        moved = float(np.sqrt(((pos - start) ** 2).sum(1)).max())
        pos -= np.floor(pos / L) * L
        pos[pos >= L] = 0.0
    e, w, f, pairs, touching = state(pos, L, diam, pot)
    fm = float(np.sqrt((f**2).sum(1)).max())
    p = pressure(w, L)
    rattler, nc = find_rattlers(len(diam), pairs, touching)
    nb = int((~rattler).sum())
    u, _ = max_overlap(pos, L, diam, pairs)
    modes = normal_modes(pos, L, diam, pot, select=np.arange(1, MS_MODES + 1), zero_tol=zero_tol)
    phi = float(np.pi * np.sum(diam**2) / 4.0 / L**2)
    dphi = EXPONENT[pot] * e * phi / (p * L * L) if e > 0 and p > 0 else math.nan
    if not reason and fm > ftol:
        reason = f"not force-balanced: max|F| = {fm:.2e} > {ftol:.1e} ε/σ" + (
            "" if polish else " (--polish relaxes it)"
        )
    if not reason and not modes["ok"]:
        reason = modes["reason"]
    trusted = bool(not reason and math.isfinite(dphi) and dphi <= DPHI_TRUSTED)
    note = (
        ""
        if trusted
        else "no estimate: no energy or pressure (unjammed)"
        if not math.isfinite(dphi)
        else "not force-balanced MS"
        if reason
        else f"Δφ > {DPHI_TRUSTED:g}: first order in Δφ only"
    )
    return dict(
        positions=pos,
        phi=phi,
        phi_J=phi - dphi,
        energy=e,
        pressure=p,
        max_force=fm,
        dphi=dphi,
        dphi_trusted=trusted,
        dphi_note=note,
        max_overlap=u,
        moved=moved,
        n_contacts=int(nc),
        n_backbone=nb,
        n_rattlers=len(diam) - nb,
        lambda_min=modes["lambda_min"],
        fire_steps=fire_steps,
        reason=reason,
        wall=time.perf_counter() - t0,
    )


def refuse_layout(rec):
    """Refuse what the kernels cannot take yet, or what cannot be a packing: rectangular
    boxes, frames of different N, and centres closer than DEEP_OVERLAP σ_ij (in σ)."""
    ns = sorted({fr.n for fr in rec.frames})
    if len(ns) > 1:
        raise UsageError(
            f"{rec.source}: holds frames of {', '.join(map(str, ns))} particles; an ensemble "
            "needs the same N in every packing: choose frames of one N (--frames)"
        )
    for k, fr in enumerate(rec.frames):
        lx, ly = fr.box
        if lx != ly:
            raise UsageError(
                f"{rec.source}: frame {k} has a rectangular box {lx:g} × {ly:g}; jamcli's "
                "kernels take square periodic boxes only for now (rectangular boxes are a "
                "later step)"
            )
        pairs = build_pairs(fr.positions, float(lx), fr.diameters, 0.0)
        u, (i, j) = max_overlap(fr.positions, float(lx), fr.diameters, pairs)
        if u > DEEP_OVERLAP:
            raise UsageError(
                f"{rec.source}: disks {i + 1} and {j + 1} of frame {k} overlap by "
                f"{u:.0%} of their contact distance (centres {(1 - u):.3g} σ_ij apart): a "
                "duplicate, or wrong diameters or length unit?"
            )


class Import(Stage):
    """Tasks: one packing each. Error: max|F| and the MS check of each packing."""

    name = "pack"
    fixed = ("workers",)

    def __init__(self, settings, rec, out, force=False, quiet=False):
        super().__init__(SimpleNamespace(pack=settings), out, force, quiet)
        self.rec = rec

    task_function = "check_packing"

    def config(self):
        """A `pack` section as downstream stages read it (N, potential, dphi: the median
        trusted estimate, set in ``reduce``), with the import's provenance as ``imported``."""
        c, frames = self.c, self.rec.frames
        return {
            "pack": {
                "N": frames[0].n,
                "dphi": None,
                "potential": c.potential,
                "packings": len(frames),
                "seed": 0,
                "sizes": "imported",
                "imported": c.raw,
            }
        }

    def prepare(self):
        refuse_layout(self.rec)
        pot, c = potential_id(self.c.potential), self.c
        return [
            Task(
                f"frame-{k}",
                (fr.positions, float(fr.box[0]), fr.diameters, pot, c.polish, c.ftol, c.zero_tol),
                m,
            )
            for m, (k, fr) in enumerate(zip(c.frames, self.rec.frames))
        ]

    def reduce(self, w, results):
        rs = [r for _, r in results]
        frames = self.rec.frames
        M, N = len(rs), frames[0].n
        ok = np.array([r["reason"] == "" for r in rs])
        w.array(
            "positions",
            np.stack([r["positions"] for r in rs]),
            ("packing", "particle", "xy"),
            chunks=(1, N, 2),
        )
        w.array("diameters", np.stack([fr.diameters for fr in frames]), ("packing", "particle"))
        w.array("box", np.array([fr.box[0] for fr in frames]), ("packing",), chunks=(M,))
        for k in SCALARS:
            w.array(k, np.array([float(r[k]) for r in rs]), ("packing",), chunks=(M,))
        for k in INTS:
            w.array(k, np.array([r[k] for r in rs], np.int64), ("packing",), chunks=(M,))
        w.array("seed", np.asarray(self.c.frames, np.int64), ("packing",), chunks=(M,))
        w.array("ok", ok, ("packing",), chunks=(M,))
        trusted = np.array([r["dphi_trusted"] for r in rs])
        w.array("dphi_trusted", trusted, ("packing",), chunks=(M,))
        dphi = np.array([r["dphi"] for r in rs])
        pick = dphi[trusted] if trusted.any() else dphi[np.isfinite(dphi)]
        w.config["pack"]["dphi"] = float(np.median(pick)) if pick.size else None
        self.rs = rs
        return {
            "packings": M,
            "ok": int(ok.sum()),
            "failures": {str(m): r["reason"] for m, r in enumerate(rs) if r["reason"]},
            "source": self.rec.mapping(),
            "max_force": max(r["max_force"] for r in rs),
            "max_overlap": max(r["max_overlap"] for r in rs),
            "rattlers_max": max(r["n_rattlers"] for r in rs),
            "dphi_estimate": "alpha V phi / (p A): the work relation on a fixed contact network",
            "dphi_trusted": int(trusted.sum()),
            "dphi_notes": {str(m): r["dphi_note"] for m, r in enumerate(rs) if r["dphi_note"]},
            "polish_moved_max": max(r["moved"] for r in rs) if self.c.polish else None,
            "wall_per_packing_median": float(np.median([r["wall"] for r in rs])),
        }

    def summary(self, m, wall):
        c, rs, M, ok = self.c, self.rs, m["packings"], m["ok"]
        unit = f"σ = {c.sigma_in_file_units:g} file units ({c.unit_chosen_as})"
        dphi = np.array([r["dphi"] for r in rs])
        fin = dphi[np.isfinite(dphi)]
        est = (
            "no Δφ estimate (unjammed)"
            if not fin.size
            else f"Δφ ≈ {fin[0]:.3g}"
            if M == 1
            else f"Δφ ≈ {fin.min():.3g} … {fin.max():.3g}"
        )
        trust = (
            "trusted"
            if m["dphi_trusted"] == M
            else f"NOT trusted: {next(iter(m['dphi_notes'].values()))}"
            if M == 1
            else f"{m['dphi_trusted']}/{M} trusted"
        )
        bad = ""
        if M - ok:
            first = next(iter(m["failures"].items()))
            bad = f", {M - ok} NOT MS (packing {first[0]}: {first[1]}; see jamcli info)"
        moved = f"; polish moved ≤ {m['polish_moved_max']:.2e} σ" if c.polish else ""
        return (
            f"import: {ok}/{M} packings MS (N={rs[0]['positions'].shape[0]}, {c.potential}, "
            f"{c.format}, {unit}){bad}; max|F|={m['max_force']:.1e} ε/σ, overlaps ≤ "
            f"{m['max_overlap']:.2e} σ_ij, rattlers ≤ {m['rattlers_max']}; {est} "
            f"({trust}){moved}; wall {wall:.2f} s → {self.out}"
        )


def parse_frames(spec, count, path):
    """Frame indices (0-based, in file order) of ``spec``: 'all', 'last', or a comma list of
    indices (negative from the end) and ranges 'a-b'; refused if out of range."""
    if spec in (None, "all"):
        return list(range(count))
    if spec == "last":
        return [count - 1]
    out = []
    for part in str(spec).split(","):
        m = re.fullmatch(r"\s*(-?\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if m is None:
            raise UsageError(
                f"--frames {spec!r}: give all, last, or indices and ranges like 0,3,5-9"
            )
        a = int(m[1])
        out.extend(range(a, int(m[2]) + 1) if m[2] is not None else [a])
    got = []
    for k in out:
        if not -count <= k < count:
            raise UsageError(
                f"{path}: has {count} frame(s), no frame {k}; choose frames in 0 … {count - 1}"
            )
        got.append(k % count)
    if len(set(got)) < len(got):
        raise UsageError(f"--frames {spec!r} names a frame twice; give each frame once")
    return got


def run(
    path,
    out,
    format=None,
    frames=None,
    type_diameters=None,
    box=None,
    unit=None,
    potential="spring",
    polish=False,
    ftol=1e-11,
    workers=0,
    force=False,
    quiet=False,
):
    """Import the packings of the file at ``path`` into the `pack` store ``out``; return the
    summary line (options: see ``jamcli import --help``)."""
    from .. import formats

    fmt = formats.format_of(path, format)
    options = {}
    if type_diameters:
        options["type_diameters"] = dict(type_diameters)
    if box is not None:
        options["box"] = box
    rec = formats.read(path, fmt, **options)
    chosen = parse_frames(frames, len(rec.frames), path)
    rec.frames = [rec.frames[k] for k in chosen]
    rec = formats.in_sigma(rec, unit)
    settings = Settings(
        source=str(rec.source or path),
        sha256=rec.sha256,
        format=fmt,
        frames=chosen,
        sigma_in_file_units=rec.scale,
        unit_chosen_as=rec.unit,
        type_diameters={str(k): float(v) for k, v in (type_diameters or {}).items()},
        potential=potential,
        polish=polish,
        ftol=ftol,
        workers=workers,
    )
    return Import(settings, rec, out, force, quiet).run()
