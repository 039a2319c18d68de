"""The one registry of stages: what each stage reads, writes and needs, read by every part of
jamcli that names stages — the commands (``cli``), the chain of ``jamcli run``, the store's
schema versions (``store.io``), the config sections (``config.SCHEMA``), ``jamcli merge`` and
the stage runner (``runner.Stage.carries``).

Adding a stage takes its module ``stages/<name>.py`` (a ``runner.Stage`` and
``run(cfg, *stores, out, force, quiet, **inputs)``), one ``StageSpec`` in ``STAGES``, its
config section in ``config.KEYS`` and its arrays in ``store/variables.py``. The order of
``STAGES`` is the order of the commands, of the config sections and of ``jamcli run``'s chain;
a stage comes after every stage it reads.

This module imports nothing heavy (no numba, no zarr, no config): ``jamcli --help`` reads it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from ..errors import UsageError


@dataclass(frozen=True)
class Input:
    """An optional input store of a stage, given by an option: ``keyword`` of the stage's
    ``run``, the ``stage`` whose store it is, the command's ``flag`` and its ``help``.
    ``jamcli run`` passes the chain's store of ``stage`` when the scene has it."""

    keyword: str
    stage: str
    flag: str
    help: str


@dataclass(frozen=True)
class Need:
    """An optional input a config makes necessary: the ``stage`` whose store is needed, ``why``
    (what in the config asks for it) and ``what`` it supplies (e.g. δ_c)."""

    stage: str
    why: str
    what: str


def _never(section: Any) -> Need | None:
    return None


def _accepts(cfg: Any) -> str | None:
    return None


@dataclass(frozen=True)
class StageSpec:
    """One stage.

    ``name``: the command, the module ``stages/<name>.py`` and the store's ``stage``;
    ``help``: the command's help (its config keys are appended from ``config.SCHEMA``);
    ``upstream``: the stages whose stores are its positional inputs (the first one's config is
    carried into its store); ``many``: it takes any number of stores of its one upstream;
    ``inputs``: its optional input stores; ``section``: its config section (None: it reads
    no config and is not chained by ``jamcli run``); ``schema``: its store's layout version
    (bump it when arrays or their meaning change) and ``schema_note`` what that version
    changed; ``carries``: the upstream config sections its store records (None: all of its
    first input's); ``mergeable``: its stores are one row per packing and ``jamcli merge``
    joins their shards; ``tasks``: it runs tasks (so takes ``--scheduler``);
    ``needs(section)``: the optional input its parsed config section makes necessary;
    ``refuses(cfg)``: why a scene (the whole ``config.Config``) cannot chain it, or None;
    ``sets``: ``--set`` items ``jamcli run`` adds to a scene that holds the stage.
    """

    name: str
    help: str
    schema: int
    upstream: tuple[str, ...] = ()
    many: bool = False
    inputs: tuple[Input, ...] = ()
    section: str | None = None
    schema_note: str = ""
    carries: tuple[str, ...] | None = None
    mergeable: bool = False
    tasks: bool = True
    needs: Callable[[Any], Need | None] = _never
    refuses: Callable[[Any], str | None] = _accepts
    sets: tuple[str, ...] = ()

    @property
    def reads(self) -> tuple[str, ...]:
        """The config sections its command reads (the others need only be valid)."""
        return (self.section,) if self.section else ()


def thermal_start(perturb: Mapping[str, Any]) -> bool:
    """Whether a ``perturb`` section (as a scene gives it, or as a store records it) starts
    its runs thermally (``initial: thermal``) rather than from a mode."""
    return perturb.get("initial", "mode") == "thermal"


def perturb_needs(c: Any) -> Need | None:
    """The deltac store a parsed ``perturb`` section needs: δ_c for a ratio/offset δ grid or
    bisect (mode starts), E* for a ``{ratio: [...]}`` energy grid (thermal starts)."""
    if thermal_start(c.raw):
        return (
            Need("deltac", "a {ratio: [...]} energy grid", "E*")
            if c.energy.kind == "ratio"
            else None
        )
    if c.bisect or c.delta.kind != "absolute":
        return Need("deltac", "bisect" if c.bisect else f"a {c.delta.kind} δ grid", "δ_c")
    return None


def _effective_refuses(cfg: Any) -> str | None:
    if thermal_start(cfg.perturb.raw):
        return None
    return "`effective` needs thermal runs; set perturb.initial: thermal"


def _spectrum_refuses(cfg: Any) -> str | None:
    if not thermal_start(cfg.perturb.raw):
        return None
    return (
        "`spectrum` needs recorded trajectories, which thermal runs (perturb.initial: "
        "thermal) do not keep; drop `spectrum:`"
    )


_SPECS = (
    StageSpec(
        "pack",
        """Make MS bidisperse disk packings at φ = φ_J + Δφ.""",
        schema=1,
        section="pack",
        mergeable=True,
    ),
    StageSpec(
        "modes",
        """Eigenfrequencies ω_k [√(ε/m)/σ] and unit eigenmodes ê_k of the packings in PACK_STORE.

        Rattlers (< 3 contacts) are removed iteratively; the dynamical matrix is the analytic
        Hessian [ε/σ²] (unit masses) with the two translations projected out.
        """,
        schema=2,
        upstream=("pack",),
        section="modes",
        carries=("pack",),
        mergeable=True,
    ),
    StageSpec(
        "deltac",
        """Critical amplitudes δ_c(k) [σ] of the modes in MODES_STORE, and their statistics.

        δ_break: first existing contact to break along ±ê_k (Eq. 3, cancellation-free);
        δ_form: first new contact to form; δ_c the smaller; energy_c = ½ω_k²δ_c² [ε].
        """,
        schema=2,
        upstream=("modes",),
        section="deltac",
    ),
    StageSpec(
        "scaling",
        """Fit ⟨δ_c⟩ ∝ Δφ^a N^-λ and E* = ⟨ω²δ_c²⟩ ∝ Δφ² N^-β over DELTAC_STORES.

        Stores are grouped by (N, Δφ) from their provenance (a packing given twice is refused);
        prints a table and the fits with their uncertainties. An exponent is fitted only where
        the groups vary in its variable (a, γ: ≥ 2 values of Δφ; λ, β: ≥ 2 values of N).
        """,
        schema=1,
        upstream=("deltac",),
        many=True,
        tasks=False,
    ),
    StageSpec(
        "perturb",
        """Constant-energy runs from R⁰ + δ ê_k [σ]: harmonicity A_k^k, contact changes, δ_c^a.

        Time in σ√(m/ε). With perturb.initial: thermal, every mode at equal energy and random
        phases instead (perturb.energy, perturb.repeats); the store then holds the running
        sums that `jamcli effective` reads.
        """,
        schema=3,
        schema_note="trajectories are named by packing and mode number",
        upstream=("modes",),
        inputs=(
            Input(
                "deltac_path",
                "deltac",
                "--deltac",
                "deltac store of MODES_STORE: needed for δ grids relative to δ_c and bisect.",
            ),
        ),
        section="perturb",
        needs=perturb_needs,
    ),
    StageSpec(
        "effective",
        """Effective modes K ê = ω² C ê [√(ε/m)/σ] of the thermal runs in PERTURB_STORE.

        Per run: C = ⟨(u − ū)(u − ū)ᵀ⟩ and K = ⟨v vᵀ⟩ on the backbone (translations removed),
        ω_eff, the best overlap |ê_k · ê_eff|² and participation of each harmonic mode k, and
        the mean shift max|ū − R⁰| [σ]. Needs a perturb store made with perturb.initial: thermal.
        """,
        schema=1,
        upstream=("perturb",),
        section="effective",
        refuses=_effective_refuses,
    ),
    StageSpec(
        "spectrum",
        """Power spectra |R(ω)|² [σ⁴m/ε] of the runs recorded in PERTURB_STORE, ω in √(ε/m)/σ.

        The spectra take seconds and draw no progress bar; -q is accepted like every stage's.
        """,
        schema=3,
        schema_note="the frequency axis is `frequency`, from a perturb store of schema 3",
        upstream=("perturb",),
        inputs=(
            Input(
                "reference",
                "spectrum",
                "--reference",
                "Another spectrum store of the same modes (e.g. two-sided contacts): "
                "stores the ratio of its onset amplitude to this one's.",
            ),
        ),
        section="spectrum",
        tasks=False,
        refuses=_spectrum_refuses,
        sets=("perturb.record=true",),
    ),
)

#: Every stage by name, in the order of the commands, the config sections and the chain.
STAGES: Mapping[str, StageSpec] = MappingProxyType({s.name: s for s in _SPECS})


def _check(specs: Iterable[StageSpec]) -> None:
    """Refuse (at import) a registry whose stage reads one not registered before it."""
    seen: set[str] = set()
    for s in specs:
        later = [u for u in (*s.upstream, *(i.stage for i in s.inputs)) if u not in seen]
        if [u for u in later if u != s.name]:  # a stage may read its own kind (a reference)
            raise ValueError(f"stage {s.name} reads {later}, not registered before it")
        seen.add(s.name)


_check(_SPECS)


def sections() -> tuple[str, ...]:
    """The config sections, one per stage that reads config, in registry order."""
    return tuple(s.section for s in STAGES.values() if s.section)


def pipeline() -> tuple[StageSpec, ...]:
    """The stages ``jamcli run`` can chain (those with a config section), in chain order."""
    return tuple(s for s in STAGES.values() if s.section)


def mergeable() -> tuple[str, ...]:
    """The stages whose shards ``jamcli merge`` joins."""
    return tuple(s.name for s in STAGES.values() if s.mergeable)


def chain(scene: str, wanted: set[str], cfg: Any) -> tuple[StageSpec, ...]:
    """The stages of a scene holding sections ``wanted`` (its validated config ``cfg``), in
    chain order; refuses (``UsageError``) a scene whose stages cannot run in a chain."""
    specs = pipeline()
    if not wanted:
        raise UsageError(f"{scene} names no stage ({', '.join(s.name for s in specs)})")
    stages = tuple(s for s in specs if s.name in wanted)
    for s in stages:
        for up in s.upstream:
            if up not in wanted:
                raise UsageError(
                    f"{scene}: `{s.name}` needs `{up}`, which the scene has no section for; "
                    f"add `{up}:` (an empty section takes the defaults)"
                )
    for s in stages:
        why = s.refuses(cfg)
        if why:
            raise UsageError(f"{scene}: {why}")
    for s in stages:
        need = s.needs(getattr(cfg, s.section or s.name))
        if need is not None and need.stage not in wanted:
            raise UsageError(
                f"{scene}: `{s.name}` with {need.why} needs {need.what} from `{need.stage}`, "
                f"which the scene has no section for; add `{need.stage}:`"
            )
    return stages
