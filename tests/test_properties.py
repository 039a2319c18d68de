"""Property-based scenes: random small studies through every stage, with the invariants any
study must keep (issue 9, "a test layer that looks for the next bug").

Each example is a random :class:`strategies.Scene` run in-process through the CLI:
pack → modes → deltac → perturb (the scene's runs) → spectrum (when recorded), plus one
harmonicity run per scene (every packing, every mode, δ a fraction of δ_c),
and ``info`` (``info --check`` where the command has it) on every store written. Invariants:

- every command exits 0, or — only where the scene asks for something the stores cannot give
  (a mode or packing that is not there, δ − δ_c ≤ 0, a refused contact law) — exits 2; ``pack``
  may exit 1 when no packing succeeded. A failure is one line, never a traceback (nor a Python
  warning); nothing half-written is left beside the stores;
- every store opens, reads back whole and ``info --check``s clean; packings/modes of a row whose
  ``ok`` is true hold no NaN, and no unflagged perturbation run does;
- A_k^k = 1 ± 1e-3 for every real mode (not an ensemble's padding) of every MS packing in the
  harmonic limit, δ = 1e-5 δ_c (two-sided: 1e-5 or 1e-6 δ_c); and a finite A_k^k at δ = δ_c/2
  one-sided. (The issue asks 1 ± 1e-3 at δ_c/2; the smooth nonlinearity of the potentials
  alone moves A_k^k there by κ₃δ/(6ω²) — up to 0.35 for a soft rlj mode — see A_TOL.
  With ``deltac.form: false`` δ_c only bounds breaking, so only runs whose network stayed
  intact are held to these);
- every run's energy error is ≤ ``energy_tol``, or the run is flagged with a reason.

Profiles (registered in ``conftest.py``): ``ci`` (default; derandomized, no database, no
shrinking: a failure prints its scene as the CLI commands that reproduce it) and ``long``
(``--hypothesis-profile=long``, ≥ 2000 random examples, shrinking on). With the environment
variable ``JAMCLI_PROPS_SURVEY=FILE`` a run appends each failing example (scene, commands,
violations) to FILE as a JSON line instead of failing: a census of every distinct failure
over a long run rather than the first one.
"""

import dataclasses
import json
import math
import os
import re
import shlex
import shutil
import tempfile
import time
import traceback
import warnings
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from hypothesis import event as _event
from hypothesis import example, given, note
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context
from strategies import INTEGRATORS, Scene, scene, scenes

from jamcli.cli import main
from jamcli.config import delta_grid, parse_select
from jamcli.store.io import open_store

#: A_k^k = 1 ± A_TOL in the harmonic limit, checked at δ = A_SMALL δ_c. Below δ_c the smooth
#: nonlinearity of the potential (and the geometry) alone makes A_k^k − 1 grow linearly with δ,
#: to first order κ₃δ/(6ω_k²) (κ₃ = d³V/dδ³ along ê_k: the start at a turning point puts the
#: second-order response partly in mode k), so the bound is set by κ₃δ/ω², not by δ/δ_c: the
#: long profile found a soft mode (rlj, N = 23, Δφ = 6.5e-3, seed 462, packing 2, mode 1,
#: δ_c = 0.04σ) with A − 1 = 1.39e-3 at δ_c/500 and 1.39e-4 at δ_c/5000, the same for verlet
#: and bm4 and for n = 2 and 20 — physics, not the integrator. Hence A_SMALL = 1e-5, and at
#: δ = δ_c/2 only a finite A_k^k is required (Hertz there also drifts in phase, its frequency
#: depending on amplitude at first order: N = 6, Δφ = 1e-3, seed 15, n = 10, mode 4: A = 0.787
#: with the network intact).
A_TOL, A_SMALL = 1e-3, 1e-5
A_TOL_HALF = math.inf
WORKERS = 1  # the process pool's start-up would cost more than these small scenes
PY_WARNING = re.compile(r"\b\w+Warning: ")
LEFTOVER = re.compile(r"^\..*\.(tmp|old)-\d+$")
#: warning categories Python does not show a user by default
QUIET_WARNINGS = (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning)
_CHECK = {}


def event(text):
    """hypothesis.event, also callable outside a test (scripts reuse ``Study``)."""
    if currently_in_test_context():
        _event(text)


def info_has_check():
    """Whether ``jamcli info`` has a ``--check`` option (it reads every chunk)."""
    if "v" not in _CHECK:
        r = CliRunner().invoke(main, ["info", "--help"])
        _CHECK["v"] = "--check" in r.output
    return _CHECK["v"]


def yaml_value(v):
    """A --set value as the user would type it (YAML flow style)."""
    return (
        yaml.safe_dump(v, default_flow_style=True, width=1000).strip().removesuffix("...").strip()
    )


def sets(section, values):
    out = []
    for k, v in values.items():
        out += ["--set", f"{section}.{k}={yaml_value(v)}"]
    return out


def modes_count(g):
    """(M,) number of modes 2N′ − 2 of each packing of a pack/modes store (−1: none)."""
    nb = g["n_backbone"][...]
    return np.where(nb > 0, 2 * nb - 2, -1)


class UpstreamCache:
    """The pack, modes and deltac stores of recent scenes, for scenes that share them:
    hypothesis varies a scene's runs far more often than its packings. Each entry is a
    directory holding one store, with the commands and violations its making produced
    (replayed into every scene that reuses it); least recently used entries are dropped."""

    def __init__(self, size=64):
        self.size, self.entries, self.root = size, OrderedDict(), None

    def get(self, key):
        """(directory, record or None) for ``key``; the directory exists."""
        if self.root is None:
            self.root = tempfile.TemporaryDirectory(prefix="jamcli-props-cache-")
        if key in self.entries:
            self.entries.move_to_end(key)
            return self.entries[key]
        while len(self.entries) >= self.size:
            d, _ = self.entries.popitem(last=False)[1]
            shutil.rmtree(d, ignore_errors=True)
        d = Path(tempfile.mkdtemp(dir=self.root.name))
        self.entries[key] = (d, None)
        return d, None

    def put(self, key, record):
        self.entries[key] = (self.entries[key][0], record)


CACHE = UpstreamCache()


class Study:
    """Runs one scene in directory ``d``, recording commands and invariant violations."""

    def __init__(self, sc, d):
        self.sc, self.d = sc, Path(d)
        self.dirs = {}  # store name → directory (a cache entry for pack/modes/deltac)
        self.commands, self.violations, self.walls = [], [], []

    # ---------------------------------------------------------------- bookkeeping
    def display(self, text):
        """``text`` with every scratch directory shown as $D (stores keep their names)."""
        for d in (*self.dirs.values(), self.d):
            text = text.replace(str(d), "$D")
        return text

    def fail(self, msg):
        self.violations.append(self.display(msg))

    def path(self, name):
        return str(self.dirs.get(name, self.d) / name)

    def cached(self, name, stage, key, make):
        """The store ``name`` of upstream stage ``stage`` for cache ``key``: made by ``make()``
        (which returns its group or None) once, then reused with its commands and
        violations."""
        d, record = CACHE.get(key)
        self.dirs[name] = d
        if record is None:
            n0, v0 = len(self.commands), len(self.violations)
            made = make() is not None
            record = (self.commands[n0:], self.violations[v0:], made)
            CACHE.put(key, record)
            return open_store(self.path(name), stage)[0] if made else None
        self.commands += record[0]
        self.violations += record[1]
        event(f"{stage}: reused")
        return open_store(self.path(name), stage)[0] if record[2] else None

    def invoke(self, args, allowed, what):
        """Run ``jamcli args`` in-process; check exit code ∈ allowed and a clean failure.
        Returns the exit code, or None for an uncaught exception."""
        args = [str(a) for a in args]
        cmd = self.display("jamcli " + shlex.join(args))
        self.commands.append(cmd)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            t0 = time.perf_counter()
            r = CliRunner().invoke(main, args, catch_exceptions=True)
            self.walls.append((args[0], time.perf_counter() - t0))
        out = r.output
        shown = [w for w in caught if not issubclass(w.category, QUIET_WARNINGS)]
        if r.exception is not None and not isinstance(r.exception, SystemExit):
            tb = traceback.format_exception(*r.exc_info)
            where = "".join(tb[-3:]).strip()
            self.fail(
                f"{what}: uncaught {type(r.exception).__name__} (a traceback for the "
                f"user) in `{cmd}`:\n{where}"
            )
            event(f"{what}: traceback {type(r.exception).__name__}")
            return None
        code = r.exit_code
        event(f"{what}: exit {code}")
        if "Traceback" in out:
            self.fail(f"{what}: traceback in the output of `{cmd}`")
        if shown:
            w = shown[0]
            self.fail(
                f"{what}: a Python warning reaches the user in `{cmd}`: "
                f"{Path(w.filename).name}:{w.lineno}: {w.category.__name__}: {w.message}"
            )
        elif PY_WARNING.search(out):
            line = next(ln for ln in out.splitlines() if PY_WARNING.search(ln))
            self.fail(f"{what}: a Python warning reaches the user in `{cmd}`: {line.strip()}")
        if code not in allowed:
            self.fail(
                f"{what}: exit {code}, expected {sorted(allowed)}, in `{cmd}`: {out.strip()[-400:]}"
            )
        if code != 0:
            lines = [ln for ln in out.splitlines() if ln.strip()]
            if len(lines) != 1 or not lines[0].startswith("Error:"):
                self.fail(
                    f"{what}: exit {code} must print one 'Error:' line, got "
                    f"{len(lines)} in `{cmd}`: {out.strip()[:400]}"
                )
        if "-o" in args:
            self.leftovers(cmd, Path(args[args.index("-o") + 1]), partial_ok=code == 1)
        return code

    def leftovers(self, cmd, out, partial_ok=False):
        """Nothing half-written beside the output ``out`` of a command that returned."""
        for p in out.parent.iterdir():
            tmp = p.name.startswith(f".{out.name}.") and LEFTOVER.match(p.name)
            if tmp or (p.name == f"{out.name}.partial" and not partial_ok):
                self.fail(f"`{cmd}` left {p.name} behind")

    def store(self, name, stage):
        """Open a store just written; read every array whole; run info (--check)."""
        path = self.path(name)
        try:
            g, meta = open_store(path, stage)
            for _, a in g.arrays():
                a[...]
            if "trajectories" in list(g.group_keys()):
                for _, a in g["trajectories"].arrays():
                    a[...]
        except Exception as exc:  # noqa: BLE001 - any failure to read back is the finding
            self.fail(f"{stage} store does not read back: {type(exc).__name__}: {exc}")
            return None
        self.invoke(["info", path], {0}, f"info {stage}")
        if info_has_check():
            self.invoke(["info", "--check", path], {0}, f"info --check {stage}")
        return g

    def finite_rows(self, g, stage, names, rows, what="ok"):
        for n in names:
            if n not in g:
                continue
            a = g[n][...]
            bad = ~np.isfinite(a[rows]) if a.dtype.kind == "f" else np.zeros(1, bool)
            if bad.any():
                self.fail(
                    f"{stage}: NaN/inf in `{n}` of {what} row(s) "
                    f"{np.flatnonzero(rows)[np.any(bad.reshape(bad.shape[0], -1), 1)]}"
                )

    # ---------------------------------------------------------------- stages
    def pack(self):
        sc = self.sc
        cfg = {
            "N": sc.N,
            "dphi": sc.dphi,
            "potential": sc.potential,
            "packings": sc.packings,
            "seed": sc.seed,
            "workers": WORKERS,
        }
        code = self.invoke(
            ["pack", "-q", *sets("pack", cfg), "-o", self.path("pack.zarr")], {0, 1}, "pack"
        )
        if code != 0:
            return None
        g = self.store("pack.zarr", "pack")
        if g is None:
            return None
        ok = g["ok"][...]
        event(f"pack: {int((~ok).sum())} of {ok.size} packings failed")
        if not np.array_equal(g["seed"][...], np.arange(sc.seed, sc.seed + sc.packings)):
            self.fail(
                f"pack: seeds {g['seed'][...]} are not {sc.seed} … {sc.seed + sc.packings - 1}"
            )
        self.finite_rows(
            g,
            "pack",
            ("positions", "diameters", "box", "phi", "phi_J", "energy", "pressure", "max_force"),
            ok,
        )
        if ok.any():
            err = np.abs((g["phi"][...][ok] - g["phi_J"][...][ok]) / sc.dphi - 1.0)
            if not np.all(err <= 5e-2):
                self.fail(f"pack: |Δφ/target − 1| = {err.max():.3g} > 5e-2 in an ok packing")
        return g

    def modes(self, gp):
        sel = parse_select(self.sc.select)
        ok = gp["ok"][...]
        nm = modes_count(gp)[ok]
        if sel is None or sel.max() <= nm.min():
            allowed, why = {0}, ""
        elif sel.max() > nm.max():
            allowed, why = {2}, f" (mode {sel.max()} > {nm.max()} modes of every packing)"
        else:
            allowed, why = {0, 2}, ""
        code = self.invoke(
            [
                "modes",
                self.path("pack.zarr"),
                "-q",
                *sets("modes", {"select": self.sc.select, "workers": WORKERS}),
                "-o",
                self.path("modes.zarr"),
            ],
            allowed,
            "modes" + why,
        )
        if code != 0:
            return None
        g = self.store("modes.zarr", "modes")
        if g is None:
            return None
        ok_m = g["ok"][...]
        if np.any(ok_m & ~ok):
            self.fail("modes: a packing that failed in pack is ok in modes")
        nb_p, nb_m = gp["n_backbone"][...], g["n_backbone"][...]
        if not np.array_equal(nb_p[ok], nb_m[ok]):
            self.fail(f"modes: backbone sizes {nb_m[ok]} differ from pack's {nb_p[ok]}")
        omega, lam, mode = g["omega"][...], g["eigenvalue"][...], g["mode"][...]
        for m in np.flatnonzero(ok_m):
            real = mode <= g["n_modes"][m]
            w = omega[m, real]
            if not (np.all(np.isfinite(w) & (w > 0)) and np.all(np.isfinite(lam[m, real]))):
                self.fail(
                    f"modes: NaN or ω ≤ 0 among the real modes of ok packing {m}: "
                    f"modes {mode[real][~(np.isfinite(w) & (w > 0))]}"
                )
            elif np.any(np.diff(w) < 0):
                self.fail(f"modes: ω of packing {m} not ascending in k")
        self.finite_rows(g, "modes", ("residual", "orthonormality", "lambda_max"), ok_m)
        return g

    def deltac(self):
        code = self.invoke(
            [
                "deltac",
                self.path("modes.zarr"),
                "-q",
                *sets("deltac", {"form": self.sc.form, "workers": WORKERS}),
                "-o",
                self.path("deltac.zarr"),
            ],
            {0},
            "deltac",
        )
        if code != 0:
            return None
        g = self.store("deltac.zarr", "deltac")
        if g is None:
            return None
        gm = open_store(self.path("modes.zarr"), "modes")[0]
        mode, ok = gm["mode"][...], gm["ok"][...]
        dc, ec = g["delta_c"][...], g["energy_c"][...]
        for m in np.flatnonzero(ok):
            real = mode <= gm["n_modes"][m]
            bad = np.isnan(dc[m, real]) | np.isnan(ec[m, real]) | ~(dc[m, real] > 0)
            if bad.any():
                self.fail(
                    f"deltac: NaN or δ_c ≤ 0 for real modes {mode[real][bad]} of ok packing {m}"
                )
        return g

    def perturb_config(self, modes_spec, packings_spec, delta, contact, bisect=False, record=False):
        return {
            "packings": packings_spec,
            "modes": modes_spec,
            "delta": delta,
            "oscillations": self.sc.oscillations,
            "contact": contact,
            "integrator": self.sc.integrator,
            "bisect": bisect,
            "record": record,
            "workers": WORKERS,
        }

    def expect_perturb(self, gm, gd, c):
        """Allowed exit codes of a perturb run of config ``c``, and the real (p, k) cells."""
        M = gm["ok"].shape[0]
        stored, ok, nm = gm["mode"][...], gm["ok"][...], gm["n_modes"][...]
        pk = np.arange(M) if c["packings"] == "all" else np.unique(c["packings"])
        if pk.max() >= M:
            return {2}, " (packing index out of range)", None
        packs = pk[ok[pk]]
        if packs.size == 0:
            return {2}, " (no MS packing chosen)", None
        want = parse_select(c["modes"])
        want = stored if want is None else want
        if np.setdiff1d(want, stored).size:
            return {2}, " (modes not in the store)", None
        real = want[None, :] <= nm[packs][:, None]  # (P, K): not an ensemble's padding
        if c["modes"] == "all":  # `all`: the modes the chosen packings have
            want, real = want[real.any(axis=0)], real[:, real.any(axis=0)]
        elif not real.any(axis=0).all():
            return {2}, " (a chosen mode exists in none of the chosen packings)", None
        kind, grid = delta_grid(c["delta"])
        if kind != "absolute":
            dc = gd["delta_c"][...][packs][:, np.searchsorted(gd["mode"][...], want)]
            amp = dc[..., None] * grid if kind == "ratio" else dc[..., None] + grid
            amp = amp[real]
            if np.any(amp <= 0):
                return {2}, " (δ − δ_c ≤ 0 for a real mode)", real
            if not np.all(np.isfinite(amp)):
                return {0, 2}, " (δ_c not finite)", real
        if c["contact"] == "two-sided" and self.sc.potential != "spring":
            return {0, 2}, " (two-sided " + self.sc.potential + " may be refused)", real
        return {0}, "", real

    def perturb(self, name, gm, gd, c, what, may_fail=False):
        allowed, why, real = self.expect_perturb(gm, gd, c)
        if may_fail and allowed != {2}:  # a scene's own runs may fail on valid input (exit 1)
            allowed = allowed | {1}
        args = [
            "perturb",
            self.path("modes.zarr"),
            "-q",
            *sets("perturb", c),
            "-o",
            self.path(name),
        ]
        if gd is not None:
            args[2:2] = ["--deltac", self.path("deltac.zarr")]
        code = self.invoke(args, allowed, what + why)
        if code != 0:
            return None, real
        g = self.store(name, "perturb")
        if g is None:
            return None, real
        self.perturb_invariants(g, real, what)
        return g, real

    def perturb_invariants(self, g, real, what):
        tol = 1e-3  # perturb.energy_tol default (the scenes keep it)
        P, K, D = g["A"].shape
        cells = np.broadcast_to(real[..., None], (P, K, D))
        err, flag = g["energy_error"][...], g["flag"][...]
        escaped = g["escaped"][...]
        reason = escaped.copy()
        for n in g.array_keys():  # a reason array of any name (e.g. flag_reason)
            if "reason" in n and g[n].shape == (P, K, D):
                r = g[n][...]
                reason |= (r != "") if r.dtype.kind in "UOT" else (r != 0)
        bad = cells & ~(err <= tol) & ~(flag & reason)
        if bad.any():
            i = tuple(np.argwhere(bad)[0])
            self.fail(
                f"{what}: {int(bad.sum())} run(s) with energy error above {tol:g} "
                f"{'flagged without a reason' if flag[i] else 'NOT flagged'}, e.g. "
                f"packing {g['packing'][i[0]]} mode {g['mode'][i[1]]} δ = "
                f"{g['amplitude'][i]:.3g}: energy error {err[i]:.3g}"
            )
        unflagged = cells & ~flag
        for n in ("A", "nc_mean", "energy_error", "dt", "steps_per_period", "amplitude"):
            v = g[n][...]
            if np.any(unflagged & ~np.isfinite(v)):
                i = tuple(np.argwhere(unflagged & ~np.isfinite(v))[0])
                self.fail(
                    f"{what}: NaN `{n}` in an unflagged run: packing "
                    f"{g['packing'][i[0]]} mode {g['mode'][i[1]]} δ = "
                    f"{g['amplitude'][i]:.3g}"
                )

    def spectrum(self, real):
        code = self.invoke(
            [
                "spectrum",
                self.path("perturb.zarr"),
                *sets("spectrum", {"window": self.sc.window}),
                "-o",
                self.path("spectrum.zarr"),
            ],
            {0},
            "spectrum",
        )
        if code != 0:
            return
        g = self.store("spectrum.zarr", "spectrum")
        if g is None:
            return
        gp = open_store(self.path("perturb.zarr"), "perturb")[0]
        cells = np.broadcast_to(real[..., None], gp["A"].shape) & ~gp["escaped"][...]
        power, defect = g["power"][...], g["parseval_defect"][...]
        # each packing has its own grid of grid_size[a] frequencies; the rest is padding
        on_grid = np.arange(power.shape[-1]) < g["grid_size"][...][:, None, None, None]
        good = np.isfinite(power) & (power >= 0) | ~on_grid
        if np.any(cells & ~np.all(good, axis=-1)):
            self.fail("spectrum: NaN or negative power in a run of a real mode")
        if np.any(cells & ~np.isfinite(defect)):
            self.fail("spectrum: NaN Parseval defect in a run of a real mode")

    def harmonicity(self, gm, gd):
        """A_k^k for every real mode of every MS packing, δ relative to δ_c (see A_SMALL)."""
        sc = self.sc
        if gd is None:
            return
        one = sc.contact == "one-sided"
        ratios = [A_SMALL, 0.5] if one else [min(sc.tiny, A_SMALL)]
        c = self.perturb_config("all", "all", {"ratio": ratios}, sc.contact)
        g, real = self.perturb("harmonic.zarr", gm, gd, c, "perturb A-check")
        if g is None:
            return
        A, changed = g["A"][...], g["changed"][...]
        tols = [A_TOL, A_TOL_HALF] if one else [A_TOL]
        for d, (ratio, tol) in enumerate(zip(ratios, tols)):
            # with deltac.form false δ_c is the first *breaking* amplitude: a contact may form
            # below it, so only runs whose network stayed intact are held to harmonicity
            cells = real if sc.form else real & ~changed[..., d]
            bad = cells & ~(np.abs(A[..., d] - 1.0) <= tol)  # NaN is bad whatever tol
            if bad.any():
                a = A[..., d]
                p, k = np.argwhere(bad)[np.argmax(np.abs(a[bad] - 1.0))]
                self.fail(
                    f"A_k^k ≠ 1 ± {tol:g} at δ = {ratio:g} δ_c ({sc.contact}, "
                    f"{sc.integrator}, {sc.potential}) for {int(bad.sum())} of "
                    f"{int(cells.sum())} real modes; worst: packing {g['packing'][p]} "
                    f"mode {g['mode'][k]}: A = {a[p, k]:.6g}"
                )

    def run(self):
        sc = self.sc
        key = (sc.N, sc.dphi, sc.potential, sc.packings, sc.seed)
        gp = self.cached("pack.zarr", "pack", key, self.pack)
        if gp is None:
            return
        key += (yaml_value(sc.select),)
        gm = self.cached("modes.zarr", "modes", key, lambda: self.modes(gp))
        if gm is None:
            return
        gd = self.cached("deltac.zarr", "deltac", key + (sc.form,), self.deltac)
        stored = gm["mode"][...]
        if stored.size == 0:
            return
        needs_dc = sc.delta[0] in ("ratio", "offset") or sc.bisect
        if gd is not None or not needs_dc:  # without δ_c such a scene's runs cannot be made
            c = self.perturb_config(
                resolve_modes(sc.p_modes, stored),
                resolve_packings(sc.p_packings, gm["ok"].shape[0]),
                delta_value(sc.delta),
                sc.contact,
                sc.bisect,
                sc.record,
            )
            g, real = self.perturb(
                "perturb.zarr", gm, gd if sc.use_deltac else None, c, "perturb", may_fail=True
            )
            if g is not None and sc.record:
                self.spectrum(real)
        self.harmonicity(gm, gd)


def resolve_modes(spec, stored):
    """A relative perturb.modes selection (see ``strategies``) → the CLI value."""
    if spec == "all":
        return "all"
    kind = spec[0]
    if kind == "pick":
        return sorted({int(stored[int(f * stored.size)]) for f in spec[1]})
    if kind == "span":
        a, b = (int(stored[int(f * stored.size)]) for f in spec[1:])
        return f"{a}-{b}"
    return [int(stored.max()) + spec[1]]


def resolve_packings(spec, m):
    if spec == "all":
        return "all"
    if spec[0] == "pick":
        return sorted({int(f * m) for f in spec[1]})
    return [m - 1 + spec[1]]


def delta_value(spec):
    kind, vals = spec[0], spec[1:]
    if kind == "list":
        return list(vals[0])
    if kind == "range":
        return {"from": vals[0], "to": vals[1], "num": vals[2]}
    return {kind: list(vals[0])}


def report(study):
    lines = [f"scene: {study.sc}", "commands (D = a scratch directory):"]
    lines += [f"  {c}" for c in study.commands]
    lines += ["violations:"] + [f"  - {v}" for v in study.violations]
    return "\n".join(lines)


def check_scene(sc):
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="jamcli-props-") as d:
        study = Study(sc, d)
        study.run()
    note("\n".join(study.commands))
    survey = os.environ.get("JAMCLI_PROPS_SURVEY")
    if survey:  # one line per example (a count and the wall time of each)
        with open(survey + ".examples", "a", encoding="utf-8") as fh:
            fh.write(f"{time.perf_counter() - t0:.2f} {len(study.violations)} {sc}\n")
    if not study.violations:
        return
    if survey:
        with open(survey, "a", encoding="utf-8") as fh:
            fh.write(
                json.dumps(
                    {
                        "scene": dataclasses.asdict(sc),
                        "commands": study.commands,
                        "violations": study.violations,
                    }
                )
                + "\n"
            )
        return
    pytest.fail(report(study), pytrace=False)


@given(scenes())
@example(scene())  # the default single-packing scene
# found by the long profile: Hertz at δ_c/2 drifts in phase (A = 0.787 at n = 10, network intact);
# a soft rlj mode has A − 1 = 1.4e-3 at δ_c/500 (κ₃δ/6ω², linear in δ); `perturb.modes: all`
# with a packing chosen that lacks the store's top modes (it meant: the modes it has)
@example(
    scene(
        N=6,
        dphi=1e-3,
        potential="hertz",
        seed=15,
        form=False,
        p_modes="all",
        delta=("ratio", (0.5,)),
        oscillations=10,
    )
)
@example(
    scene(
        N=23,
        dphi=6.46e-3,
        potential="rlj",
        packings=3,
        seed=462,
        form=False,
        p_modes=("pick", (0.0,)),
        delta=("ratio", (0.5,)),
        oscillations=2,
    )
)
@example(
    scene(
        N=14,
        dphi=1e-2,
        packings=2,
        seed=3,
        form=False,
        p_packings=("pick", (0.0,)),
        p_modes="all",
        delta=("ratio", (0.5,)),
        oscillations=2,
    )
)
# found by the long profile on the merged code: a selection (41) only one packing has gave the
# other (ok) packing NaN eigen-residual/orthonormality
@example(
    scene(
        N=23,
        dphi=1e-3,
        packings=2,
        seed=0,
        select="41-41",
        form=False,
        p_modes=("pick", (0.0,)),
        delta=("list", (0.1,)),
        oscillations=2,
        bisect=True,
    )
)
@example(scene(packings=3, p_modes="all", delta=("list", (1e-9,)), oscillations=5))  # bug 1
@example(scene(packings=3, delta=("ratio", (0.5,))))  # bug 1 (ratio grid)
@example(scene(potential="hertz", seed=2, contact="two-sided", tiny=1e-6))  # bug 2
@example(scene(potential="rlj", seed=2, contact="two-sided", tiny=1e-6))  # bug 2
@example(scene(select="1-1000"))  # bug 6
# found by the long profile: two packings whose δ_c agree to one ulp gave zero-width histogram
# bins (0/0 warning from `deltac`)
@example(
    scene(
        N=4,
        dphi=0.0794,
        potential="rlj",
        packings=2,
        seed=4,
        select="1-1",
        form=False,
        p_modes=("pick", (0.0,)),
        delta=("list", (1e-12,)),
        oscillations=2,
        bisect=True,
    )
)
@example(
    scene(
        N=4,
        dphi=1e-3,
        packings=2,
        p_modes=("pick", (0.0, 0.5)),
        delta=("ratio", (0.5, 2.0)),
        oscillations=5,
        record=True,
    )
)  # spectrum warning
# found by the long profile: the automatic step of fr4 misses A_k^k = 1 ± 1e-3 on short runs
# (A − 1 has a term −(phase error per period)/4π that the old phase_tol rule did not bound;
# the matched step removes both: A = 1 to rounding)
@example(scene(N=11, dphi=1.16e-8, seed=423, integrator="fr4", oscillations=2))
# found by the long profile: an escaped run (record=true) crashes `spectrum` (1-sample
# placeholder trajectory); and when every run of a task escapes, `perturb` crashes
@example(
    scene(
        N=17,
        dphi=5.28e-5,
        potential="hertz",
        packings=3,
        seed=4188,
        select="13-16",
        p_packings=("pick", (0.0, 0.745)),
        p_modes=("pick", (0.0,)),
        delta=("range", 4.57e-5, 0.0076, 3),
        oscillations=5,
        integrator="bm4",
        use_deltac=False,
        record=True,
    )
)
@example(
    scene(
        N=17,
        dphi=5.28e-5,
        potential="hertz",
        seed=4188,
        select=[13],
        delta=("list", (0.0076,)),
        oscillations=5,
        integrator="bm4",
    )
)
@pytest.mark.slow
def test_scene(sc: Scene):
    check_scene(sc)


def harmonic_A(integrator, spp, n):
    """A_k^k of an exactly harmonic mode integrated at its matched step for spp steps per
    period, n periods: q_m = cos(mθ) with cos θ = tr M/2 of the integrator's one-step map
    (symmetric splittings keep M₁₁ = M₂₂, so q_m is exact), summed as ``physics.dynamics.nve`` does
    (trapezoid, mean removed), against c_m = cos(2π m/spp)."""
    from jamcli.physics.dynamics.integrators import harmonic_propagator, matched_x

    M = harmonic_propagator(float(matched_x(spp, integrator)), integrator)
    theta = np.arccos(0.5 * (M[0, 0] + M[1, 1]))
    m = np.arange(n * spp + 1)
    q, c = np.cos(m * theta), np.cos(2 * np.pi * m / spp)
    w = np.ones(m.size)
    w[0] = w[-1] = 0.5
    W = w.sum()
    return abs((w * q * c).sum() - (w * q).sum() * (w * c).sum() / W) / (w * c * c).sum()


@given(st.sampled_from(INTEGRATORS), st.integers(1, 200), st.floats(1.0, 100.0))
@example("fr4", 2, 1.17)  # found by test_scene: with dt = T/spp, A − 1 = −1.5e-3 (spp = 14)
def test_automatic_step_keeps_harmonic_A(integrator, n, ratio):
    """At the automatic step the excited harmonic mode's discrete orbit repeats every spp
    steps (the matched step), so A_k^k = 1 to rounding for any run length n and ω_max/ω_k,
    and the fastest mode stays within the energy target. (With dt = T/spp instead, A − 1
    had −Φ²/6 from the total phase error and a first-order −φ_T/4π from the error per
    period: ~1e-3 at spp = 14 for fr4.)"""
    from jamcli.physics.dynamics.integrators import harmonic_errors, matched_x
    from jamcli.physics.dynamics.nve import steps_per_period

    spp = int(steps_per_period(np.array([1.0]), ratio, integrator)[0])
    A = harmonic_A(integrator, spp, n)
    assert abs(A - 1) <= 1e-11, f"{integrator} n={n} ω_max/ω={ratio:.3g}: spp={spp}, A={A!r}"
    _, en, stable = harmonic_errors(np.array([matched_x(spp, integrator) * ratio]), integrator)
    assert stable[0] and en[0] <= 1e-2
