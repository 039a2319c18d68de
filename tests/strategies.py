"""Hypothesis strategies for random small scenes (used by ``tests/system/test_properties.py``).

A :class:`Scene` is everything a study chooses: the packings (N, Δφ, potential, ensemble size,
seed), the modes to compute, the deltac search, and the perturbation runs (packings, modes,
δ grid, run length, contact law, integrator, bisection, recording for a spectrum). Choices that
refer to what an upstream stage produced (which modes a packing has, how many packings there
are) are drawn *relative* to it and resolved once that store exists, so a scene never needs to
know the outcome of ``pack`` in advance and still reaches valid selections:

``p_modes``:    ``"all"`` | ``("pick", (f, …))`` fractions in [0, 1) into the stored modes |
                ``("span", f0, f1)`` a range 'a-b' of stored mode numbers |
                ``("beyond", j)`` the largest stored mode + j (not in the store: exit 2).
``p_packings``: ``"all"`` | ``("pick", (f, …))`` fractions into 0 … M−1 | ``("beyond", j)``
                index M − 1 + j (out of range: exit 2).
``delta``:      ``("list", (δ, …))`` [σ] | ``("range", from, to, num)`` [σ] |
                ``("ratio", (r, …))`` δ/δ_c | ``("offset", (o, …))`` δ − δ_c [σ].
``select``:     ``modes.select`` as given to the CLI (``"all"``, a list, ``"a-b"``); numbers may
                exceed the 2N′ − 2 modes a packing has (out of range on purpose).
"""

from dataclasses import dataclass, replace

from hypothesis import strategies as st

POTENTIALS = ("spring", "hertz", "rlj")
CONTACTS = ("one-sided", "two-sided")
INTEGRATORS = ("verlet", "bm4", "fr4")


@dataclass(frozen=True)
class Scene:
    """One random study (see the module docstring for the relative selections)."""

    N: int = 12
    dphi: float = 1e-5
    potential: str = "spring"
    packings: int = 1
    seed: int = 0
    select: object = "all"
    form: bool = True
    p_packings: object = "all"
    p_modes: object = ("pick", (0.0,))
    delta: tuple = ("list", (1e-9,))
    oscillations: int = 4
    contact: str = "one-sided"
    integrator: str = "verlet"
    bisect: bool = False
    use_deltac: bool = True
    record: bool = False
    window: str = "hann"
    tiny: float = 5e-3  # δ/δ_c of the two-sided harmonicity check


def scene(**kw):
    """A :class:`Scene` with the given fields (defaults otherwise): for ``@example``."""
    return replace(Scene(), **kw)


def log_uniform(lo, hi):
    """10**u for u uniform in [lo, hi], rounded to 3 significant digits (readable on a CLI)."""
    return st.floats(lo, hi).map(lambda u: float(f"{10.0**u:.3g}"))


fractions = st.floats(0.0, 1.0, exclude_max=True).map(lambda f: min(round(f, 3), 0.999))


@st.composite
def mode_selections(draw, n):
    """``modes.select`` for disks of N = n: all, a list or 'a-b' of numbers ≤ 2n − 2 (+8 at
    times: beyond what any packing of n disks has)."""
    hi = 2 * n - 2 + draw(st.sampled_from((0, 0, 0, 8)))
    kind = draw(st.sampled_from(("all", "all", "list", "range")))
    if kind == "all":
        return "all"
    if kind == "list":
        return sorted(draw(st.lists(st.integers(1, hi), min_size=1, max_size=5, unique=True)))
    a = draw(st.integers(1, hi))
    b = draw(st.integers(a, min(hi, a + 12)))
    return f"{a}-{b}"


@st.composite
def perturb_modes(draw, n):
    """Relative perturb.modes selection; 'all' only for small scenes (cost)."""
    kinds = ["pick", "pick", "pick", "span", "span", "beyond"] + (["all"] if n <= 16 else [])
    kind = draw(st.sampled_from(kinds))
    if kind == "all":
        return "all"
    if kind == "pick":
        return ("pick", tuple(draw(st.lists(fractions, min_size=1, max_size=3))))
    if kind == "span":
        f0 = draw(fractions)
        return ("span", f0, round(min(0.999, f0 + draw(st.floats(0.0, 0.15))), 3))
    return ("beyond", draw(st.integers(1, 3)))


@st.composite
def packing_selections(draw):
    """Relative perturb.packings selection: mostly all or a pick, at times out of range."""
    kind = draw(st.sampled_from(("all", "all", "all", "pick", "pick", "beyond")))
    if kind == "all":
        return "all"
    if kind == "pick":
        return ("pick", tuple(draw(st.lists(fractions, min_size=1, max_size=3))))
    return ("beyond", draw(st.integers(1, 2)))


delta_grids = st.one_of(
    st.lists(log_uniform(-12, -1), min_size=1, max_size=3).map(lambda v: ("list", tuple(v))),
    st.tuples(st.just("range"), log_uniform(-12, -1), log_uniform(-12, -1), st.integers(1, 3)),
    st.lists(st.one_of(st.just(0.5), log_uniform(-2, 1)), min_size=1, max_size=3).map(
        lambda v: ("ratio", tuple(v))
    ),
    st.lists(
        st.tuples(st.sampled_from((-1.0, 1.0)), log_uniform(-12, -2)).map(lambda t: t[0] * t[1]),
        min_size=1,
        max_size=3,
    ).map(lambda v: ("offset", tuple(v))),
)


@st.composite
def scenes(draw):
    """A random small :class:`Scene` (N 4–40, 1–4 packings, Δφ log-uniform in [1e-8, 1e-1])."""
    n = draw(st.integers(4, 40))
    delta = draw(delta_grids)
    p_modes = draw(perturb_modes(n))
    relative = delta[0] in ("ratio", "offset")
    bisect = p_modes != "all" and draw(st.sampled_from((False, False, False, True)))
    return Scene(
        N=n,
        dphi=draw(log_uniform(-8, -1)),
        potential=draw(st.sampled_from(POTENTIALS)),
        packings=draw(st.integers(1, 4)),
        seed=draw(st.integers(0, 10_000)),
        select=draw(mode_selections(n)),
        form=draw(st.booleans()),
        p_packings=draw(packing_selections()),
        p_modes=p_modes,
        delta=delta,
        oscillations=draw(st.integers(2, 10)),
        contact=draw(st.sampled_from(CONTACTS)),
        integrator=draw(st.sampled_from(INTEGRATORS)),
        bisect=bisect,
        use_deltac=relative or bisect or draw(st.booleans()),
        record=draw(st.booleans()),
        window=draw(st.sampled_from(("hann", "none"))),
        tiny=draw(st.sampled_from((5e-3, 1e-4, 1e-6))),
    )
