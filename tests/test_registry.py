"""The registry: ids, make, conflicts, and plugins found through the entry-point group."""

from __future__ import annotations

import importlib
import subprocess
import sys
import textwrap
import warnings
import zipfile

import pytest

import learnheur
from learnheur import registry
from learnheur.registry import PluginWarning, RegistryError


@pytest.fixture
def clean_registry():
    saved = dict(registry._registry)
    yield
    registry._registry.clear()
    registry._registry.update(saved)
    registry._reset_plugins_for_tests()


def test_grid_world_is_found_through_its_entry_point():
    s = registry.spec("GridWorld-v0")
    assert s.plugin == "gridworld"  # registered by the plugin hook, not by learnheur itself
    assert s.target == "learnheur_gridworld.domain:GridWorld"


def test_import_learnheur_reads_no_entry_point_and_no_torch():
    code = (
        "import sys, learnheur, learnheur.registry as r; "
        "assert not r._plugins_loaded; "
        "assert 'learnheur_gridworld' not in sys.modules and 'torch' not in sys.modules; print('ok')"
    )
    assert (
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.strip()
        == "ok"
    )


def test_register_make_and_overrides(clean_registry):
    learnheur.register("Tiny-v1", entry_point="learnheur_gridworld.domain:GridWorld", size=5)
    assert "Tiny-v1" in learnheur.list_domains()
    d = learnheur.make("Tiny-v1", density=0.1)
    assert d.id == "Tiny-v1" and d.size == (5, 5) and d.density == 0.1


def test_same_target_twice_is_a_no_op_and_a_different_one_is_an_error(clean_registry):
    learnheur.register("Tiny-v1", entry_point="learnheur_gridworld.domain:GridWorld", size=5)
    learnheur.register("Tiny-v1", entry_point="learnheur_gridworld.domain:GridWorld", size=5)
    with pytest.raises(RegistryError, match="already registered"):
        learnheur.register("Tiny-v1", entry_point="learnheur_gridworld.domain:GridWorld", size=6)
    with pytest.raises(RegistryError, match="already registered"):
        learnheur.register("GridWorld-v0", entry_point="somewhere:Else")


@pytest.mark.parametrize("bad", ["GridWorld", "gridworld-v", "-v0", "Grid World-v0", 3])
def test_ids_must_be_versioned(bad):
    with pytest.raises(RegistryError, match="Name-vN"):
        learnheur.register(bad, entry_point="x:y")


def test_make_errors_name_the_problem(clean_registry):
    with pytest.raises(RegistryError, match="unknown domain 'Nope-v0'.*GridWorld-v0"):
        learnheur.make("Nope-v0")
    with pytest.raises(RegistryError, match="takes no parameter 'sise'"):
        learnheur.make("GridWorld-v0", sise=3)
    learnheur.register("Missing-v0", entry_point="no_such_module_xyz:Thing")
    with pytest.raises(RegistryError, match="cannot load entry point 'no_such_module_xyz:Thing'"):
        learnheur.make("Missing-v0")
    learnheur.register("NotADomain-v0", entry_point=dict)
    with pytest.raises(RegistryError, match="not a learnheur Domain"):
        learnheur.make("NotADomain-v0")


PLUGIN = textwrap.dedent(
    '''
    import learnheur
    from learnheur.domain import Domain, DomainSpecs, Problem

    class Line(Domain):
        """States 0..n-1 on a line, unit moves."""
        specs = DomainSpecs(reversible=True, consistent_lower_bound=True)

        def __init__(self, n=10):
            self.n = n

        def params(self):
            return {"n": self.n}

        def sample_problem(self, rng):
            a, b = (int(v) for v in rng.choice(self.n, size=2, replace=False))
            return Problem(a, b)

        def successors(self, problem, s):
            return [(t, 1.0) for t in (s - 1, s + 1) if 0 <= t < self.n]

        predecessors = successors

        def lower_bound(self, problem, s, t):
            return float(abs(s - t))

        def states_to_array(self, states):
            import numpy as np
            return np.asarray(states, dtype=float).reshape(-1, 1)

        def array_to_states(self, a):
            return [int(v) for v in a[:, 0]]

    def register_domains():
        learnheur.register("Line-v0", entry_point=Line, n=12)
    '''
)


def _wheel(tmp_path, name, module_source, hook):
    whl = tmp_path / f"{name}-0.1-py3-none-any.whl"
    di = f"{name}-0.1.dist-info"
    with zipfile.ZipFile(whl, "w") as z:
        z.writestr(f"{name}/__init__.py", module_source)
        z.writestr(f"{di}/METADATA", f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
        z.writestr(
            f"{di}/WHEEL", "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
        )
        z.writestr(f"{di}/entry_points.txt", f"[learnheur.domains]\n{name} = {name}:{hook}\n")
        z.writestr(f"{di}/RECORD", "")
    return whl


def test_a_pip_installed_plugin_is_found_and_a_broken_one_only_warns(tmp_path, monkeypatch, clean_registry):
    good = _wheel(tmp_path, "lhtoyplugin", PLUGIN, "register_domains")
    bad = _wheel(
        tmp_path, "lhbrokenplugin", "raise ImportError('missing dependency: frobnicate')\n", "register"
    )
    site = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-index",
            "--no-deps",
            "--target",
            str(site),
            str(good),
            str(bad),
        ],
        check=True,
    )
    monkeypatch.syspath_prepend(str(site))
    importlib.invalidate_caches()
    registry._reset_plugins_for_tests()
    with pytest.warns(PluginWarning, match="lhbrokenplugin.*frobnicate"):
        ids = learnheur.list_domains()
    assert "Line-v0" in ids and "GridWorld-v0" in ids
    line = learnheur.make("Line-v0")
    assert line.n == 12
    from learnheur.testing import check_domain

    check_domain(line)
    res = learnheur.astar(line, line.sample_problem(__import__("numpy").random.default_rng(0)))
    assert res.found and res.cost == len(res.path) - 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        learnheur.list_domains()  # discovery runs once: no second warning
