"""CommonRoad scenarios on the Highway-v0 lattice: the pinned packages, the mapping, and the
drivability checker's verdict on every trajectory the lattice accepts.

The shared scenarios (``../shared/data/commonroad/``) are always present in CI; the driving extra is
part of the test install."""

from __future__ import annotations

import importlib.metadata
import re
import warnings

import numpy as np
import pytest
import tomllib
from learnheur_driving import commonroad as cr
from learnheur_driving.highway import GOAL
from oracles import REPO, shared_file

import learnheur
from learnheur.heuristics import ZeroHeuristic
from learnheur.search import best_first

DATA = shared_file("commonroad/USA_US101-4_1_T-1.xml").parent
#: Every shared file with a planning problem (DEU_Starnberg holds a road only).
WITH_PROBLEM = [
    "ARG_Carcarana-4_5_T-1",
    "DEU_A9-3_1_T-1",
    "FRA_Anglet-1_1_T-1",
    "USA_Lanker-1_1_T-1",
    "USA_Peach-4_8_T-1",
    "USA_US101-3_3_T-1",
    "USA_US101-4_1_T-1",
    "ZAM_Tutorial-1_1_T-1",
    "ZAM_Tutorial-1_2_T-1",
]


@pytest.fixture(scope="module")
def loaded():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {name: cr.load_scenario(DATA / f"{name}.xml") for name in WITH_PROBLEM}


def test_the_pinned_pair_is_installed_and_imports_together():
    extra = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"][
        "driving"
    ]
    pins = dict(re.fullmatch(r"([\w-]+)==([\w.]+)", x).groups() for x in extra)
    assert pins == {"commonroad-io": "2024.3", "commonroad-drivability-checker": "2025.4.0"}
    for name, version in pins.items():
        assert importlib.metadata.version(name) == version
    # the import that fails beside commonroad-io 2026.1
    from commonroad_dc.collision.collision_detection.pycrcc_collision_dispatch import create_collision_checker

    assert callable(create_collision_checker)


def test_every_shared_file_is_covered():
    assert sorted(p.stem for p in DATA.glob("*.xml")) == sorted([*WITH_PROBLEM, "DEU_Starnberg-1_1_T-1"])


def test_the_frame_maps_back_and_forth():
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 5.0], [30.0, 15.0]])
    frame = cr.Frame.from_polyline(xy)
    s = np.linspace(1.0, 30.0, 40)
    d = np.linspace(-2.0, 2.0, 40)
    pts, _ = frame.to_xy(s, d)
    s2, d2 = frame.to_sd(pts)
    assert np.allclose(s2, s, atol=0.05) and np.allclose(d2, d, atol=0.05)


@pytest.mark.parametrize("name", WITH_PROBLEM)
def test_every_scenario_is_solved_or_proven_unsolvable_on_the_lattice(loaded, name):
    """A* on the lattice finds a trajectory the drivability checker accepts (no collision, on the
    road, goal reached, orientation included), or exhausts the lattice."""
    ls = loaded[name]
    r = learnheur.astar(ls.domain, ls.problem)
    if not r.found:
        assert r.status == "unreachable"  # the search exhausted every state
        assert name == "USA_Peach-4_8_T-1"  # the one scenario the 0.5 m margin closes (see below)
        return
    states = cr.to_trajectory(ls, r.path)
    assert states[0].time_step == ls.planning_problem.initial_state.time_step
    assert np.allclose(states[0].position, ls.planning_problem.initial_state.position)
    report = cr.check_trajectory(ls, states)
    assert report.accepted, report
    # optimal on the lattice: the cost of an exhaustive Dijkstra search
    assert r.cost == pytest.approx(learnheur.astar(ls.domain, ls.problem, ZeroHeuristic()).cost)


def test_the_tight_left_turn_opens_without_margins():
    """USA_Peach: with the default margins no lattice trajectory exists (the follower closes in
    while oncoming cars cross the turn); without margins one does, and the checker accepts it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ls = cr.load_scenario(DATA / "USA_Peach-4_8_T-1.xml", margin=0.0, lateral_margin=0.0)
    r = learnheur.astar(ls.domain, ls.problem)
    assert r.found
    assert cr.check_trajectory(ls, cr.to_trajectory(ls, r.path)).accepted


@pytest.mark.parametrize("margins", ["default", "none"])
@pytest.mark.parametrize("name", WITH_PROBLEM)
def test_the_checker_accepts_every_random_lattice_trajectory(loaded, name, margins):
    """The lattice never accepts what the checker rejects: random walks over valid moves, from the
    start until no move is left, are collision-free and on the road for the drivability checker,
    with the default safety margins and without any."""
    if margins == "default":
        ls = loaded[name]
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ls = cr.load_scenario(DATA / f"{name}.xml", margin=0.0, lateral_margin=0.0)
    rng = np.random.default_rng(0 if margins == "default" else 1)
    for _ in range(4):
        path = [ls.problem.start]
        while True:
            succ = [s for s, _ in ls.domain.successors(ls.problem, path[-1])]
            if not succ:
                break
            nxt = succ[int(rng.integers(len(succ)))]
            path.append(nxt)
            if nxt == GOAL:
                break
        if len(path) < 2:
            continue
        report = cr.check_trajectory(ls, cr.to_trajectory(ls, path))
        assert report.collision_free and report.on_road, (path, report)


def test_compiled_engine_equals_python_on_a_real_scenario(loaded):
    from learnheur.search import compiled

    if not compiled.available():
        pytest.skip("numba is not installed")
    ls = loaded["USA_US101-4_1_T-1"]
    for direction in ("forward", "backward"):
        a = best_first(ls.domain, ls.problem, direction=direction, engine="python")
        b = best_first(ls.domain, ls.problem, direction=direction, engine="compiled")
        assert (a.path, a.cost, a.expanded) == (b.path, b.cost, b.expanded)


def test_the_solution_file_reads_back(loaded, tmp_path):
    from commonroad.common.solution import CommonRoadSolutionReader

    ls = loaded["USA_US101-4_1_T-1"]
    states = cr.to_trajectory(ls, learnheur.astar(ls.domain, ls.problem).path)
    path = cr.write_solution(ls, states, tmp_path)
    sol = CommonRoadSolutionReader.open(str(path))
    (pps,) = sol.planning_problem_solutions
    assert pps.planning_problem_id == ls.planning_problem.planning_problem_id
    got = pps.trajectory.state_list
    assert len(got) == len(states)
    assert np.allclose([s.position for s in got], [s.position for s in states])


def test_bad_files_name_the_problem(tmp_path):
    with pytest.raises(cr.CommonRoadError, match="no planning problem"):
        cr.load_scenario(DATA / "DEU_Starnberg-1_1_T-1.xml")
    with pytest.raises(cr.CommonRoadError, match="no planning problem 7 "):
        cr.load_scenario(DATA / "ZAM_Tutorial-1_1_T-1.xml", planning_problem=7)
    broken = tmp_path / "broken.xml"
    broken.write_text("<commonRoad>")
    with pytest.raises(cr.CommonRoadError, match="broken.xml: not a readable CommonRoad file"):
        cr.load_scenario(broken)
    with pytest.raises(cr.CommonRoadError, match="no such file"):
        cr.load_scenario(tmp_path / "missing.xml")


def test_a_procedural_twin_has_the_scenarios_lattice_and_encoder(loaded):
    ls = loaded["USA_US101-4_1_T-1"]
    twin = cr.procedural_twin(ls)
    assert twin.id == ls.domain.id == "Highway-v0"
    assert twin.field_encoder_info() == ls.domain.field_encoder_info()
    assert (twin.lanes, twin.goal_distance, twin.horizon) == (
        ls.domain.lanes,
        ls.domain.goal_distance,
        ls.domain.horizon,
    )
    p = twin.sample_problem(np.random.default_rng(0))
    assert learnheur.astar(twin, p).found and "substep_occupancy" not in p.context
