from __future__ import annotations

import pytest
from hypothesis import settings

import learnheur

# Property tests: no per-example deadline anywhere (a first example that compiles a kernel, or a
# loaded CI machine, must not fail a correct test), and a failure prints the blob that replays it
# (``@reproduce_failure``), so a rare counterexample seen once in CI can be run again here.
settings.register_profile("learnheur", deadline=None, print_blob=True)
settings.load_profile("learnheur")


@pytest.fixture
def grid():
    return learnheur.make("GridWorld-v0")


def pytest_unconfigure(config):
    """Silence nanobind's leak report at interpreter exit, after the test run has reported.

    OMPL's bindings (nanobind) list every wrapper still alive when Python shuts down: planners and
    objectives that C++ and Python hold in a reference cycle (a Python objective subclass kept by a
    C++ ``shared_ptr``). The memory goes back with the process; the 40-line report after pytest's own
    summary only hides it. At exit (after pytest has restored its captured streams), stderr is pointed
    at /dev/null, only when ompl was imported; ``LEARNHEUR_SHOW_LEAKS=1`` keeps the report.
    """
    import atexit
    import os
    import sys

    def silence() -> None:
        sys.stderr.flush()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)

    if "ompl._ompl" in sys.modules and not os.environ.get("LEARNHEUR_SHOW_LEAKS"):
        atexit.register(silence)
