"""Scene configuration: defaults in one place, YAML loading, ``--set`` overrides, validation.

A scene is a mapping with one section per stage (``pack:``, ``modes:``, …). Precedence:
built-in defaults < YAML file < ``--set section.key=value`` (value parsed as YAML). Every
problem is reported at once with its key path; unknown keys name the closest valid key.
Stages receive a frozen ``Config``: one typed, parsed, frozen section per stage
(``cfg.perturb.delta`` is a ``DeltaGrid``, ``cfg.modes.select`` an index array or None for all),
and each section's ``raw`` values as the scene gave them (the store's provenance). The names
of choices come from the physics registries.
"""

import difflib
import math
from dataclasses import dataclass, field, make_dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
import yaml

from .errors import ConfigError
from .physics.dynamics.integrators import INTEGRATORS
from .physics.harmonic.choice import (
    AUTO_SPARSE_FRACTION,
    AUTO_SPARSE_MODES,
    SOLVERS,
    Selection,
)
from .physics.names import CONTACTS, POTENTIALS
from .physics.packing.settings import Protocol
from .stages.registry import sections as stage_sections

_P = Protocol()


#: Allowed forms of the keys that are not numbers.
FORMS = {
    "bool": "true or false",
    "str": "a string",
    "select": "all, a list of mode numbers ≥ 1 like [1, 6, 40], or a range like '1-10'",
    "spectrum": "all, a list of mode numbers ≥ 1 like [1, 6, 40], a range like '1-10', "
    "{lowest: K} (K ≥ 1: modes 1 … K and the rest of mode K's degenerate cluster) or "
    "{window: [ω_lo, ω_hi]} (0 ≤ ω_lo < ω_hi [√(ε/m)/σ]: every mode with ω in it, edge "
    "clusters whole)",
    "packings": "all, or a list of packing indices ≥ 0 like [0, 2]",
    "delta": "a list of amplitudes > 0 [σ], {from, to, num}, {ratio: [...]} (δ/δ_c > 0) or "
    "{offset: [...]} (δ − δ_c [σ])",
    "energy": "a list of energies per backbone particle > 0 [ε], {from, to, num} (log range) "
    "or {ratio: [...]} (E/E* > 0, E* of the packing from --deltac)",
    "sizes": "bidisperse, a list of diameters > 0 [σ] (N of them, or k values in equal shares), "
    "{file: PATH} (N diameters, one a line), {dist: uniform, width: w} (d in [1, 1 + w], "
    "0 < w ≤ 4) or {dist: lognormal, width: s} (ln d normal, median 1, 0 < s ≤ 1)",
}

#: Largest widths of the named size distributions (``pack.sizes``): uniform d ∈ [1, 1 + w]
#: up to 1:5; log-normal up to s = 1 (the middle 95 % of diameters span a factor e^{3.9} ≈ 50).
SIZE_WIDTH_MAX = {"uniform": 4.0, "lognormal": 1.0}

#: Largest Δφ: the paper's range ends at 1e-1, and that is as far as the packer reliably goes
#: (measured: docs/benchmarks.md §9, "The packer's reach in Δφ"). φ = φ_J + Δφ ≈ 0.93–0.94
#: there (φ_J ≈ 0.83–0.84), past hexagonal close packing 0.9069: soft disks overlap by ~5 % of
#: σ, far from the jamming point.
DPHI_MAX = 0.1
#: Smallest Δφ: the low end of the range the README promises, the smallest the packer is tested at
#: (tests/physics/test_pack_physics.py, test_pack_potentials.py: Δφ within 5 % of the target at 1e-8
#: for every potential). Below it nothing is tested, and far below it the packer's energy
#: and force scales (∝ Δφ², Δφ) underflow: Δφ = 1e-300 ended in a traceback.
DPHI_MIN = 1e-8


@dataclass(frozen=True)
class Key:
    """One configuration key: default, type, allowed range/choices and a one-line doc."""

    default: object
    kind: str  # int | float | str | bool, or a form of FORMS: select | packings | delta | energy
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()

    def range_text(self):
        """The allowed values as a user would write them."""
        if self.choices:
            return "one of " + ", ".join(map(str, self.choices))
        if self.kind in FORMS:
            return FORMS[self.kind]
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"


#: The keys of each stage's config section (``stages.registry`` says which stages have one).
KEYS = {
    "pack": {
        "N": Key(
            12,
            "int",
            "number of disks (bidisperse: N/3 of diameter 1.4σ, the rest σ)",
            lo=4,
            hi=100000,
        ),
        "sizes": Key(
            "bidisperse",
            "sizes",
            "disk diameters: bidisperse (1:1.4, the paper's), a list, a file, or a "
            "distribution drawn per packing from its seed",
        ),
        "dphi": Key(
            1e-5,
            "float",
            "compression above jamming Δφ = φ − φ_J (1e-8 to 0.1: "
            "the range where packings are tested to come out MS; φ ≈ φ_J + Δφ ≈ 0.94 "
            "at 0.1)",
            lo=DPHI_MIN,
            hi=DPHI_MAX,
        ),
        "potential": Key("spring", "str", "pair potential", choices=tuple(POTENTIALS)),
        "packings": Key(1, "int", "ensemble size M (seeds seed … seed+M−1)", lo=1, hi=1_000_000),
        "seed": Key(0, "int", "seed of the first packing", lo=0, hi=2**63 - 1),
        "phi_init": Key(
            _P.phi_init, "float", "packing fraction of the random initial state", lo=0.05, hi=0.83
        ),
        "dphi_step": Key(_P.dphi_step, "float", "initial compression step in φ", lo=1e-6, hi=0.1),
        "dphi_ref": Key(
            _P.dphi_ref,
            "float",
            "Δφ at which φ_J is measured (then compress to dphi)",
            lo=1e-9,
            hi=1e-3,
        ),
        "dphi_rtol": Key(
            _P.dphi_rtol, "float", "relative tolerance on the achieved Δφ", lo=1e-8, hi=1e-2
        ),
        "fire_ftol": Key(
            _P.fire_ftol, "float", "FIRE stops at this largest force [ε/σ]", lo=1e-16, hi=1e-3
        ),
        "ftol": Key(
            _P.ftol, "float", "Newton polish target for the largest force [ε/σ]", lo=1e-17, hi=1e-6
        ),
        "max_fire_steps": Key(
            _P.max_fire_steps, "int", "FIRE step limit per minimisation", lo=100, hi=10**9
        ),
        "max_attempts": Key(
            _P.max_attempts,
            "int",
            "attempts per packing: a failed one restarts "
            "from a new random state derived from (seed, attempt)",
            lo=1,
            hi=100,
        ),
        "workers": Key(0, "int", "worker processes (0: one per core)", lo=0, hi=1024),
    },
    "modes": {
        "select": Key(
            "all",
            "spectrum",
            "modes k (1-based, ascending ω) to compute and store: all, a list [1, 6, 40], a "
            "range '1-10', the lowest K {lowest: K} or a frequency window "
            "{window: [ω_lo, ω_hi]} (mode numbers exact by inertia counts; degenerate "
            "clusters whole)",
        ),
        "solver": Key(
            "auto",
            "str",
            "eigensolver: dense (LAPACK, all modes or a list), sparse (shift-invert Lanczos, "
            "{lowest: K} or {window}; O(N) memory), auto (sparse for lowest/window from "
            f"{AUTO_SPARSE_MODES} backbone modes on and K ≤ {AUTO_SPARSE_FRACTION:g} of them, "
            "else dense)",
            choices=SOLVERS,
        ),
        "zero_tol": Key(
            1e-12, "float", "|λ| ≤ zero_tol·λ_max counts as a zero mode (not MS)", lo=1e-16, hi=1e-3
        ),
        "workers": Key(0, "int", "worker processes (0: one per core)", lo=0, hi=1024),
    },
    "deltac": {
        "form": Key(True, "bool", "also find the first new contact (not only breaking ones)"),
        "bins": Key(24, "int", "log bins of P(δ_c)", lo=4, hi=1000),
        "second_order": Key(
            False,
            "bool",
            "also δ_c^(2): the onset on the second-order path "
            "over 2 periods (springs; needs all modes; ~0.2 s per mode at "
            "N = 60)",
        ),
        "workers": Key(0, "int", "worker processes (0: one per core)", lo=0, hi=1024),
    },
    "perturb": {
        "packings": Key(
            "all", "packings", "packings (0-based indices into the store): all or a list"
        ),
        "modes": Key("all", "select", "modes k to perturb (1-based): all, a list or 'a-b'"),
        "delta": Key(
            [1e-9],
            "delta",
            "amplitudes δ [σ]: a list, {from, to, num} (log range), "
            "{ratio: [...]} (δ/δ_c) or {offset: [...]} (δ − δ_c [σ])",
        ),
        "oscillations": Key(100, "int", "run length n in periods T_k = 2π/ω_k", lo=1, hi=10**7),
        "contact": Key("one-sided", "str", "contact law", choices=tuple(CONTACTS)),
        "integrator": Key(
            "verlet",
            "str",
            "velocity Verlet or a 4th-order symplectic "
            "composition (bm4 Blanes–Moan, fr4 Forest–Ruth)",
            choices=tuple(INTEGRATORS),
        ),
        "dt": Key(
            0.0,
            "float",
            "time step [σ√(m/ε)]; 0 chooses it from energy_tol (refined "
            "where a run misses it); every run takes its mode's matched step, whose "
            "discrete period is a whole number of steps (no phase error)",
            lo=0.0,
            hi=10.0,
        ),
        "bisect": Key(
            False,
            "bool",
            "measure δ_c^a by bisection (the network changes within bisect_oscillations)",
        ),
        "bisect_oscillations": Key(
            2, "int", "n_b: oscillations a change must occur within", lo=1, hi=10**6
        ),
        "bisect_rtol": Key(1e-4, "float", "relative tolerance of the bisection", lo=1e-12, hi=0.1),
        "record": Key(
            False,
            "bool",
            "record ΔR(t) samples for a power spectrum (`jamcli run` sets it for a "
            "scene with a spectrum section; a lone `jamcli perturb` needs it set)",
        ),
        "initial": Key(
            "mode",
            "str",
            "start of a run: mode (R⁰ + δ ê_k, at rest) or thermal "
            "(every mode at equal energy, random phases: for `effective`)",
            choices=("mode", "thermal"),
        ),
        "energy": Key(
            [1e-8],
            "energy",
            "thermal: energy per backbone particle ε_p [ε]: a "
            "list, {from, to, num} (log range) or {ratio: [...]} (E/E*, E* = "
            "⟨ω_k² δ_c²⟩ of the packing from --deltac, total: ε_p = ratio E*/N′)",
        ),
        "repeats": Key(
            1, "int", "thermal: runs (random phases) per packing and energy", lo=1, hi=10**4
        ),
        "energy_tol": Key(
            1e-3, "float", "flag runs whose max|E(t) − E₀|/E₀ exceeds this", lo=1e-14, hi=1.0
        ),
        "workers": Key(0, "int", "worker processes (0: one per core)", lo=0, hi=1024),
    },
    "effective": {
        "workers": Key(0, "int", "worker processes (0: one per core)", lo=0, hi=1024),
    },
    "spectrum": {
        "window": Key(
            "hann",
            "str",
            "taper of ΔR(t) before the transform: hann (line heights "
            "kept, leakage ∝ Δω⁻⁶) or none (the paper's plain integral)",
            choices=("hann", "none"),
        ),
        "oversample": Key(4, "int", "grid points per resolution 2π/(n T_k)", lo=1, hi=64),
        "drop": Key(
            0.1,
            "float",
            "onset: the power fraction at ω_k falls this far below its small-δ value",
            lo=1e-4,
            hi=0.9,
        ),
        "contrast": Key(
            1.0,
            "float",
            "lines count as merged into a band below this peak-to-valley contrast [decades]",
            lo=0.01,
            hi=10.0,
        ),
    },
}


def _schema():
    """The sections of ``KEYS`` in the registry's order; refuses (at import) a stage section
    without keys or keys of a section no stage reads."""
    wanted = stage_sections()
    if set(wanted) != set(KEYS):
        raise ValueError(
            f"config.KEYS has sections {sorted(KEYS)}, the stage registry {sorted(wanted)}"
        )
    return {sec: KEYS[sec] for sec in wanted}


#: Every key of every section: default, type, range and meaning (the one place they live).
SCHEMA = _schema()


class DeltaGrid(NamedTuple):
    """A grid of starts, values (D,) float64, read-only: the amplitudes of ``perturb.delta``
    (kind ``absolute``: δ [σ], ``ratio``: δ/δ_c, ``offset``: δ − δ_c [σ]) or the thermal
    energies of ``perturb.energy`` (kind ``absolute``: ε_p per backbone particle [ε],
    ``ratio``: E/E* of the packing; never ``offset``). ``amplitudes`` is for an amplitude
    grid only."""

    kind: str
    values: np.ndarray

    def amplitudes(self, delta_c):
        """δ [σ] of modes with critical amplitudes ``delta_c`` (K,) [σ]: (K, D)."""
        delta_c = np.asarray(delta_c, float)[:, None]
        if self.kind == "absolute":
            return np.broadcast_to(self.values, (delta_c.shape[0], self.values.size)).copy()
        return delta_c * self.values if self.kind == "ratio" else delta_c + self.values


def _frozen(a):
    """``a`` as a read-only array (None stays None): a parsed value nobody can change."""
    if a is not None:
        a.setflags(write=False)
    return a


def _section_class(sec, keys):
    """Frozen dataclass of one section: a typed attribute per key, ``raw`` the values as
    the scene gave them (defaults filled in; what a store records as its config)."""
    fields_ = [(k, object) for k in keys]
    fields_.append(("raw", MappingProxyType, field(repr=False, compare=False)))
    fields_.append(("name", str, field(default=sec, repr=False)))
    cls = make_dataclass(
        f"{sec.capitalize()}Section",
        fields_,
        frozen=True,
        eq=False,
        namespace={"__reduce__": _reduce_section},
    )
    cls.__module__ = __name__  # picklable: a section may go to worker processes
    globals()[cls.__name__] = cls
    return cls


def _reduce_section(self):
    values = {k: getattr(self, k) for k in SCHEMA[self.name]}
    return _make_section, (self.name, values, dict(self.raw))


def _make_section(sec, values, raw):
    return SECTIONS[sec](**values, raw=MappingProxyType(raw))


class Config:
    """A validated, frozen scene: one typed section per stage, ``cfg.pack.N``."""

    def __init__(self, raw, parsed):
        self._sections = MappingProxyType(
            {sec: SECTIONS[sec](**parsed[sec], raw=MappingProxyType(dict(raw[sec]))) for sec in raw}
        )

    def __getattr__(self, name):
        try:
            return self.__dict__["_sections"][name]
        except KeyError:
            raise AttributeError(name) from None

    def as_dict(self):
        """The scene as written (``raw`` of every section), for ``jamcli config``."""
        return {k: dict(v.raw) for k, v in self._sections.items()}


#: keys that existed once, and why they went: the message a scene still naming one gets.
REMOVED = {
    "perturb.phase_tol": "perturb.phase_tol is gone: every run now takes its mode's matched "
    "step (the excited mode's discrete period is a whole number of steps, "
    "so its phase error is zero at any run length); delete the key",
}


def defaults():
    """The built-in default scene as a plain dict."""
    return {sec: {k: key.default for k, key in keys.items()} for sec, keys in SCHEMA.items()}


def _closest(word, options):
    m = difflib.get_close_matches(word, list(options), n=1, cutoff=0.5)
    return f" (did you mean '{m[0]}'?)" if m else ""


def _coerce(path, key, value, problems):
    """Check one value against its Key; return (the value as stored, its parsed form), or
    None (problem recorded). Only selections and δ grids have a parsed form of their own."""
    if key.kind in PARSERS:
        try:
            return value, PARSERS[key.kind](value)
        except ValueError as exc:
            problems.append(f"{path}: {value!r} {exc}")
            return None
    value = _scalar(path, key, value, problems)
    return None if value is None else (value, value)


def _scalar(path, key, value, problems):
    """Check one bool, str or number against its Key; the coerced value or None."""
    kind = key.kind
    bad = f"{path}: {value!r} is not {{}}; allowed {key.range_text()}"
    if kind == "bool":
        if isinstance(value, bool):
            return value
        problems.append(bad.format("a boolean"))
        return None
    if kind == "str":
        if not isinstance(value, str) or (key.choices and value not in key.choices):
            problems.append(
                f"{path}: {value!r} is not allowed; must be {key.range_text()}"
                + (_closest(value, key.choices) if isinstance(value, str) else "")
            )
            return None
        return value
    if isinstance(value, bool):
        problems.append(bad.format("a number"))
        return None
    if kind == "int":
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int):
            problems.append(bad.format("an integer"))
            return None
    else:
        if isinstance(value, str):  # YAML 1.1 reads 1e-5 (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                problems.append(bad.format("a number"))
                return None
        if not isinstance(value, int | float) or not math.isfinite(value):
            problems.append(bad.format("a finite number"))
            return None
        value = float(value)
    lo_bad = key.lo is not None and (value <= key.lo if key.lo_open else value < key.lo)
    hi_bad = key.hi is not None and (value >= key.hi if key.hi_open else value > key.hi)
    if lo_bad or hi_bad:
        problems.append(f"{path}: {value!r} is out of range; allowed {key.range_text()}")
        return None
    return value


def _no_repeats(values, what):
    """The sorted int64 array of ``values``; ValueError naming a value given twice."""
    a, counts = np.unique(np.asarray(values, np.int64), return_counts=True)
    if np.any(counts > 1):
        twice = ", ".join(map(str, a[counts > 1]))
        raise ValueError(f"names {what} {twice} more than once; give each {what} once")
    return a


def parse_select(value):
    """Mode selection → None (all modes) or a sorted array of 1-based mode numbers.

    Accepts ``all``, a list of positive integers, or an inclusive range string ``"a-b"``.
    """
    if value == "all":
        return None
    if isinstance(value, str) and "-" in value:
        a, _, b = value.partition("-")
        try:
            a, b = int(a), int(b)
        except ValueError:
            raise ValueError("is not a range 'a-b' of mode numbers") from None
        if not 1 <= a <= b:
            raise ValueError("must be a range 'a-b' with 1 <= a <= b")
        return _frozen(np.arange(a, b + 1))
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if (
        isinstance(value, list)
        and value
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value)
    ):
        return _frozen(_no_repeats(value, "mode"))
    raise ValueError(
        "is not a mode selection: use all, a list of mode numbers >= 1 "
        "(e.g. [1, 6, 40]) or a range like '1-10'"
    )


def parse_spectrum(value):
    """``modes.select`` → ``Selection``: all, a list or range (``parse_select``), {lowest: K}
    or {window: [ω_lo, ω_hi]} [√(ε/m)/σ]."""
    if isinstance(value, dict):
        if set(value) == {"lowest"}:
            K = value["lowest"]
            if isinstance(K, bool) or not isinstance(K, int) or K < 1:
                raise ValueError("needs lowest: K with K an integer ≥ 1")
            return Selection("lowest", lowest=int(K))
        if set(value) == {"window"}:
            w = value["window"]
            try:
                lo, hi = (float(x) for x in w)
            except (TypeError, ValueError):
                lo = hi = math.nan
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
                raise ValueError(
                    "needs window: [ω_lo, ω_hi] with 0 ≤ ω_lo < ω_hi, finite [√(ε/m)/σ]"
                )
            return Selection("window", window=(lo, hi))
        raise ValueError(
            "is not a mode selection: a mapping is {lowest: K} or {window: [ω_lo, ω_hi]}"
            + _closest(str(next(iter(value), "")), ("lowest", "window"))
        )
    modes = parse_select(value)
    return Selection("all") if modes is None else Selection("list", tuple(int(k) for k in modes))


def parse_packings(value):
    """Packing selection → None (all packings) or a sorted array of 0-based indices."""
    if value == "all":
        return None
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if (
        isinstance(value, list)
        and value
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value)
    ):
        return _frozen(_no_repeats(value, "packing"))
    raise ValueError("is not a packing selection: use all or a list of indices >= 0")


def _positive_floats(seq):
    try:
        vals = [float(v) for v in seq]
    except (TypeError, ValueError):
        return None
    return vals if vals and all(math.isfinite(v) and v > 0 for v in vals) else None


def _check_delta(value, what="amplitudes", unit="σ", ratio="δ/δ_c", offset=True):
    """'' if ``value`` is a grid (list, {from, to, num}, {ratio}, with ``offset`` {offset}) of
    ``what`` [``unit``], else what is wrong with it."""
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        value = [value]
    if isinstance(value, list):
        return "" if _positive_floats(value) else f"must hold positive {what} [{unit}]"
    if isinstance(value, dict):
        keys = set(value)
        if keys == {"from", "to", "num"}:
            lo_hi = _positive_floats([value["from"], value["to"]])
            num = value["num"]
            if not lo_hi or not isinstance(num, int) or num < 1:
                return f"needs from > 0, to > 0 [{unit}] and an integer num >= 1"
            return ""
        if keys == {"ratio"}:
            return (
                ""
                if _positive_floats(np.atleast_1d(value["ratio"]).tolist())
                else f"ratio must hold positive numbers {ratio}"
            )
        forms = ("from", "to", "num", "ratio") + (("offset",) if offset else ())
        if keys == {"offset"} and offset:
            try:
                vals = [float(v) for v in np.atleast_1d(value["offset"])]
            except (TypeError, ValueError):
                vals = []
            return (
                ""
                if vals and all(math.isfinite(v) for v in vals)
                else "offset must hold numbers δ − δ_c [σ]"
            )
        return (
            "has unknown keys: use {from, to, num}, {ratio: [...]}"
            + (" or {offset: [...]}" if offset else "")
            + _closest(next(iter(keys - set(forms)), ""), forms)
        )
    return f"is not a list or grid of {what}"


def delta_grid(value):
    """Amplitude grid → ``DeltaGrid`` (kind 'absolute' [σ], 'ratio' (δ/δ_c) or 'offset' [σ],
    values); ValueError naming the problem for a value that is not a grid."""
    msg = _check_delta(value)
    if msg:
        raise ValueError(msg)
    if isinstance(value, dict):
        if "ratio" in value:
            kind, values = "ratio", np.atleast_1d(np.asarray(value["ratio"], float))
        elif "offset" in value:
            kind, values = "offset", np.atleast_1d(np.asarray(value["offset"], float))
        else:
            kind, values = (
                "absolute",
                np.geomspace(float(value["from"]), float(value["to"]), int(value["num"])),
            )
    else:
        kind, values = "absolute", np.atleast_1d(np.asarray(value, float))
    return DeltaGrid(kind, _frozen(np.array(values, float)))


def energy_grid(value):
    """Thermal energy grid → ``DeltaGrid`` of kind 'absolute' (ε_p per backbone particle [ε])
    or 'ratio' (E/E*); ValueError naming the problem (an offset has no meaning here)."""
    msg = _check_delta(value, "energies per particle", "ε", "E/E*", offset=False)
    if msg:
        raise ValueError(msg)
    return delta_grid(value)


class Sizes(NamedTuple):
    """The size distribution of ``pack.sizes``: kind ``bidisperse`` (the paper's 1:1.4),
    ``list`` (``values`` (k,) diameters [σ], read-only; k = N, or k values in equal shares),
    ``uniform`` or ``lognormal`` (``width``: see ``FORMS['sizes']``; drawn per packing)."""

    kind: str
    values: np.ndarray | None = None
    width: float = 0.0


def _diameter_list(values, what):
    vals = _positive_floats(values) if isinstance(values, list | tuple | np.ndarray) else None
    if not vals:
        raise ValueError(f"{what} must hold diameters > 0 [σ]")
    return Sizes("list", _frozen(np.array(vals, float)))


def parse_sizes(value):
    """``pack.sizes`` → ``Sizes``; ValueError naming the problem."""
    if value == "bidisperse":
        return Sizes("bidisperse")
    if isinstance(value, list):
        return _diameter_list(value, "the list")
    if isinstance(value, dict) and set(value) == {"file"}:
        path = value["file"]
        try:
            vals = np.loadtxt(str(path), dtype=float, ndmin=1, comments="#")
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot be read as diameters, one a line ({exc})") from None
        return _diameter_list(vals.ravel().tolist(), f"file {path}")
    if isinstance(value, dict) and set(value) == {"dist", "width"}:
        dist, width = value["dist"], value["width"]
        if dist not in SIZE_WIDTH_MAX:
            raise ValueError(
                f"dist must be one of {', '.join(SIZE_WIDTH_MAX)}"
                + (_closest(dist, SIZE_WIDTH_MAX) if isinstance(dist, str) else "")
            )
        ok = isinstance(width, int | float) and not isinstance(width, bool)
        if not ok or not 0 < width <= SIZE_WIDTH_MAX[dist]:
            raise ValueError(f"width must be a number in (0, {SIZE_WIDTH_MAX[dist]:g}] for {dist}")
        return Sizes(dist, None, float(width))
    raise ValueError(f"is not a size distribution: use {FORMS['sizes']}")


#: Parsers of the keys whose values have a form of their own (ValueError if malformed).
PARSERS = {
    "sizes": parse_sizes,
    "select": parse_select,
    "spectrum": parse_spectrum,
    "packings": parse_packings,
    "delta": delta_grid,
    "energy": energy_grid,
}


def parse_set(item):
    """Split ``section.key=value`` (value parsed as YAML) into (["section", "key"], value)."""
    if "=" not in item:
        raise ConfigError([f"--set {item!r}: expected section.key=value"])
    path, raw = item.split("=", 1)
    try:
        value = yaml_value(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(
            [f"--set {path}: cannot parse value {raw!r}: {_yaml_problem(exc)}"]
        ) from None
    parts = path.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError([f"--set {path!r}: expected section.key (e.g. pack.N)"])
    return parts, value


class _DuplicateKey(yaml.YAMLError):
    def __init__(self, key, line, first):
        super().__init__(
            f"duplicate key '{key}' on line {line} (first on line {first}); "
            "each key may appear once"
        )


class _Loader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key that appears twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    if key in seen:
                        raise _DuplicateKey(key, line, seen[key])
                    seen[key] = line
                except TypeError:  # an unhashable key: the base loader explains it
                    continue
        return super().construct_mapping(node, deep=deep)


def _yaml_problem(exc):
    """A one-line description of a YAML error (its problem and where)."""
    if isinstance(exc, _DuplicateKey):
        return str(exc)
    mark = getattr(exc, "problem_mark", None)
    what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{what} (line {mark.line + 1}, column {mark.column + 1})" if mark else what


def yaml_value(text):
    """Parse YAML text (a file's or a --set value) with the duplicate-refusing loader."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader


def read_yaml(path):
    """Load a YAML scene file into a dict (empty file → {})."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise ConfigError([f"cannot read config {path}: {exc.strerror}"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(
            [
                f"{path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line "
                f"{line}); save it as UTF-8"
            ]
        ) from None
    try:
        data = yaml_value(text)
    except yaml.YAMLError as exc:
        raise ConfigError([f"{path} is not valid YAML: {_yaml_problem(exc)}"]) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(
            [f"{path}: top level must be a mapping of sections ({', '.join(SCHEMA)})"]
        )
    return data


def validate(data, sections=None):
    """Merge ``data`` over the defaults and validate; return a frozen ``Config``.

    ``sections`` limits the result to the named sections (others must still be valid).
    """
    problems = []
    merged = defaults()
    parsed = {
        sec: {k: _coerce(f"{sec}.{k}", key, key.default, [])[1] for k, key in keys.items()}
        for sec, keys in SCHEMA.items()
    }
    for sec, body in data.items():
        if sec not in SCHEMA:
            problems.append(
                f"unknown section '{sec}'{_closest(str(sec), SCHEMA)}; "
                f"sections are {', '.join(SCHEMA)}"
            )
            continue
        if body is None:
            continue
        if not isinstance(body, dict):
            problems.append(f"{sec}: must be a mapping of keys, got {body!r}")
            continue
        for k, v in body.items():
            keys = SCHEMA[sec]
            if k not in keys:
                problems.append(
                    REMOVED.get(f"{sec}.{k}") or f"unknown key '{sec}.{k}'{_closest(str(k), keys)}"
                )
                continue
            val = _coerce(f"{sec}.{k}", keys[k], v, problems)
            if val is not None:
                merged[sec][k], parsed[sec][k] = val
    for sec, check in CHECKS.items():
        if not any(p.startswith(sec) for p in problems):
            check(merged[sec], problems)
    if problems:
        raise ConfigError(problems)
    if sections is not None:
        merged = {s: merged[s] for s in sections}
    return Config(merged, parsed)


def load(path=None, sets=(), sections=None):
    """Defaults < YAML file at ``path`` < ``sets`` (``section.key=value`` strings)."""
    data = read_yaml(path) if path else {}
    for item in sets:
        (sec, key), value = parse_set(item)
        if not isinstance(data.get(sec), dict):
            data[sec] = {}
        data[sec][key] = value
    return validate(data, sections)


def _check_pack(sec, problems):
    last = sec["seed"] + sec["packings"] - 1
    if last > SCHEMA["pack"]["seed"].hi:
        problems.append(
            f"pack.seed: {sec['seed']} + pack.packings {sec['packings']} − 1 = "
            f"{last} exceeds the largest seed 2^63 − 1; lower pack.seed"
        )
    sizes = parse_sizes(sec["sizes"])
    if sizes.kind == "list" and sec["N"] % sizes.values.size:
        k = sizes.values.size
        problems.append(
            f"pack.sizes: {k} diameters do not split N = {sec['N']} disks into equal shares; "
            f"give N diameters or a number of values that divides N"
        )
    if sec["ftol"] > sec["fire_ftol"]:
        problems.append(
            f"pack.ftol: {sec['ftol']:g} must not exceed pack.fire_ftol {sec['fire_ftol']:g}"
        )


#: perturb keys that mean something only for one kind of start (``perturb.initial``)
MODE_ONLY = ("modes", "delta", "bisect", "bisect_oscillations", "bisect_rtol", "record")
THERMAL_ONLY = ("energy", "repeats")


def _check_perturb(sec, problems):
    """Refuse a key set away from its default that the chosen ``initial`` does not read."""
    thermal = sec["initial"] == "thermal"
    for k in MODE_ONLY if thermal else THERMAL_ONLY:
        key = SCHEMA["perturb"].get(k)
        if key is not None and sec[k] != key.default:
            problems.append(
                f"perturb.{k}: {sec[k]!r} is not read by a {sec['initial']} start "
                + (
                    "(thermal runs excite every mode at perturb.energy, sampled at a stride "
                    "set by ω_max: leave it out)"
                    if thermal
                    else "(it is for perturb.initial: thermal)"
                )
            )


def _check_modes(sec, problems):
    """The sparse solver computes the lowest K or a window, nothing else."""
    kind = parse_spectrum(sec["select"]).kind
    if sec["solver"] == "sparse" and kind not in ("lowest", "window"):
        problems.append(
            f"modes.solver: sparse computes modes.select {{lowest: K}} or {{window: [ω_lo, "
            f"ω_hi]}}, not {sec['select']!r}: use modes.solver dense (or auto)"
        )


CHECKS = {"pack": _check_pack, "modes": _check_modes, "perturb": _check_perturb}

#: The frozen section classes, one per stage section (``PackSection``, ``ModesSection``, …).
SECTIONS = {sec: _section_class(sec, keys) for sec, keys in SCHEMA.items()}
