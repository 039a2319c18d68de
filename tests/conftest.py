"""Shared fixtures: a session-wide cache of packings so each one is made once per test run;
and the hypothesis profiles of the property layer (``tests/system/test_properties.py``)."""

import os
import signal
import sys
from pathlib import Path

import pytest

# The suite sends SIGINT to jamcli processes it starts and expects exit 130: a shell that runs
# it in the background without job control (`make test &` in a script, some CI runners) starts
# it with SIGINT ignored, and that inherited SIG_IGN would pass to every child (Python then
# installs no KeyboardInterrupt handler, as POSIX intends for background jobs). Tests start
# their processes with Ctrl-C as a terminal would deliver it.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# tests/{unit,physics,system}/ import the shared helpers at tests/ (reference, processes,
# strategies) by their plain module names
sys.path.insert(0, str(Path(__file__).resolve().parent))
from hypothesis import HealthCheck, Phase, settings

_SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
# ci (default): the same examples on every run, no example database, no deadline (a scene takes
# ~1 s, more while numba loads its cache) and no shrinking, so a failure is reported at once
# with the CLI commands of its scene; sized to keep the layer near a minute on 2 shared cores.
settings.register_profile(
    "ci",
    max_examples=40,
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=_SLOW_OK,
    phases=[Phase.explicit, Phase.generate],
)
# long (--hypothesis-profile=long): random, ≥ 2000 examples, shrinking on: it finds more.
# JAMCLI_LONG_EXAMPLES splits a long run over processes (each with its own --hypothesis-seed).
settings.register_profile(
    "long",
    max_examples=int(os.environ.get("JAMCLI_LONG_EXAMPLES", 2000)),
    deadline=None,
    print_blob=True,
    suppress_health_check=_SLOW_OK,
)
settings.load_profile("ci")

_PACKINGS = {}


class PackingFactory:
    """``get(n, dphi, pot=0, seed=0)`` → the ``make_packing`` dict, made once per session.

    An exception (``PackingFailed`` or a kernel error) is cached too and re-raised on every
    request, so one bad packing fails every test that needs it without being retried.
    """

    def get(self, n, dphi, pot=0, seed=0):
        from jamcli.physics.packing.protocol import make_packing

        key = (int(n), float(dphi), int(pot), int(seed))
        if key not in _PACKINGS:
            try:
                _PACKINGS[key] = make_packing(*key)
            except Exception as exc:  # PackingFailed, or a kernel bug: fail every user once
                _PACKINGS[key] = exc
        res = _PACKINGS[key]
        if isinstance(res, Exception):
            raise res
        return res

    def ms(self, n, dphi, pot=0, seeds=(0, 1, 2, 3)):
        """The first seed's packing that ``pack`` made successfully (its failures are the
        business of the pack tests; the others need *an* MS packing at each N, Δφ, potential)."""
        from jamcli.physics.packing.protocol import PackingFailed

        errors = []
        for seed in seeds:
            try:
                p = self.get(n, dphi, pot, seed)
            except PackingFailed as exc:
                errors.append(f"seed {seed}: {exc}")
                continue
            if "reason" not in p:
                return p
            errors.append(f"seed {seed}: {p['reason']}")
        pytest.fail(f"no packing N={n} dphi={dphi} pot={pot}: " + "; ".join(errors))


@pytest.fixture(scope="session")
def packings():
    """Session-scoped :class:`PackingFactory` (in-memory cache keyed by (N, Δφ, pot, seed))."""
    return PackingFactory()
