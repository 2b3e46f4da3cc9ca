"""The models shipped in learnheur/pretrained: each loads offline by name with its recorded calibration,
refuses a domain it was not made for, and reproduces its recorded expansions on a small fixed set."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("torch")

from oracles import shared_file  # noqa: E402

import learnheur  # noqa: E402
from learnheur import pretrained  # noqa: E402
from learnheur.data.generation import scenario_rng  # noqa: E402
from learnheur.models import CheckpointError  # noqa: E402

MP = dict(size=32, connectivity=8, diagonal_cost=1.0, corner_cutting=True)


def fixed_set(name: str):
    """The domain and problems ``check.json`` of model ``name`` was measured on."""
    check = json.loads((pretrained.path(name) / "check.json").read_text())
    if check["kind"] in ("random", "double-integrator", "highway"):
        kind = {"random": "GridWorld-v0", "double-integrator": "DoubleIntegrator-v0"}.get(check["kind"], "Highway-v0")
        domain = learnheur.make(kind, **check.get("params", {}))
        problems = [domain.sample_problem(scenario_rng(check["seed"], i)) for i in range(check["problems"])]
    else:
        domain = learnheur.make("GridWorld-v0", **MP)
        path = shared_file(f"mpd/{check['file']}")
        problems = domain.problems_from_mpd(path, "test", seed=check["seed"], starts=check["starts"])
        problems = problems[: check["problems"]]
    return domain, problems, check


@pytest.mark.parametrize("name", pretrained.names())
def test_a_shipped_model_reproduces_its_recorded_expansions(name):
    domain, problems, check = fixed_set(name)
    h = pretrained.load(name)
    assert h.inflation == check["factor"] and h.symmetrize == check["symmetrize"]
    assert h.clip == check.get("clip", "h_adm")
    base = [learnheur.astar(domain, p) for p in problems]
    mine = [learnheur.astar(domain, p, h, eps=check["eps"]) for p in problems]
    assert sum(b.expanded for b in base) == check["expanded_h_adm"]
    got = sum(r.expanded for r in mine)
    assert abs(got - check["expanded"]) <= 0.02 * check["expanded"], (got, check["expanded"])
    assert got < check["expanded_h_adm"]  # it helps on the maps it was made for
    assert all(r.cost <= check["eps"] * b.cost + 1e-9 for r, b in zip(mine, base))


def test_every_shipped_model_has_a_card_and_the_expected_names():
    assert pretrained.names() == [
        "double-integrator-128",
        "double-integrator-128-corridors",
        "double-integrator-30",
        "double-integrator-64",
        "gridworld-4",
        "gridworld-4-mixed",
        "highway-400",
        "mp-forest",
        "mp-gaps-and-forest",
        "mp-mazes",
        "mp-single-bugtrap",
    ]
    for name in pretrained.names():
        card = pretrained.card(name)
        assert "Guarantee" in card and "Licence" in card and "Measured" in card


def test_an_mp_model_refuses_the_4_connected_grid():
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(scenario_rng(1, 0))
    with pytest.raises(CheckpointError, match="connectivity"):
        learnheur.astar(grid, p, pretrained.load("mp-mazes"), eps=2)


def test_every_command_and_the_heuristic_take_a_shipped_models_name(tmp_path):
    """``pretrained:NAME`` names the shipped run folder wherever a checkpoint is read."""
    from learnheur.cli import main
    from learnheur.heuristics import LearnedHeuristic
    from learnheur.models.checkpoint import CheckpointError

    h = LearnedHeuristic("pretrained:gridworld-4")
    assert h.checkpoint == str(pretrained.path("gridworld-4")) and h.inflation == 1.3 and h.symmetrize
    args = ["evaluate", "--checkpoint", "pretrained:gridworld-4", "--scenarios", "2", "--no-oracle", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "e")]) == 0
    with pytest.raises(CheckpointError, match="no pretrained model 'nope'; learnheur ships .*gridworld-4"):
        LearnedHeuristic("pretrained:nope")
