"""A map-shaped model's forward pass over a window around start and goal (``LearnedHeuristic(window=)``).

Checked against the model run on the cropped inputs by hand, against the base bound outside the box,
against exact search for the eps guarantee, and through the per-box cache.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import learnheur
import learnheur.pretrained
from learnheur.heuristics import BoundedHeuristic, LearnedHeuristic

torch = pytest.importorskip("torch")

PRETRAINED = learnheur.pretrained.path("double-integrator-30")


def _problem(di, start_cell, goal_cell, seed=3):
    """A problem of ``di``'s sampled map with both ends moved to free cells near the given ones."""
    p = di.sample_problem(np.random.default_rng(seed))
    free = np.argwhere(~np.asarray(p.context["occupancy"], dtype=bool))

    def near(cell):
        r, c = free[np.argmin(np.abs(free - np.asarray(cell)).sum(axis=1))]
        return (int(r), int(c), 0, 0)

    return p.with_endpoints(near(start_cell), near(goal_cell))


def test_the_pass_covers_the_box_and_the_base_lies_outside():
    di = learnheur.make("DoubleIntegrator-v0", size=80, family="rooms", density=0.2)
    p = _problem(di, (10, 12), (30, 40))
    h = LearnedHeuristic(PRETRAINED, inflation=1.0, window=5)
    box = h.window_box(di, p)
    r0, r1, c0, c1 = box
    rows, cols = (p.start[0], p.goal[0]), (p.start[1], p.goal[1])
    assert r0 <= min(rows) - 5 or r0 == 0
    assert c0 <= min(cols) - 5 or c0 == 0
    assert r1 >= max(rows) + 6 and c1 >= max(cols) + 6
    assert all(v % 16 == 0 or v == 80 for v in box) and (r1 - r0, c1 - c0) != (80, 80)
    field = h.field(di, p)
    base = h.field_base(di, p)
    outside = np.ones(field.shape[1:], dtype=bool)
    outside[r0:r1, c0:c1] = False
    np.testing.assert_array_equal(field[:, outside], base[:, outside].astype(np.float64))
    ctx = {k: np.asarray(v)[None] for k, v in p.context.items()}
    x, b = (
        np.ascontiguousarray(a, dtype=np.float32) for a in di.field_inputs(ctx, di.states_to_array([p.goal]))
    )
    crop = (slice(None), slice(None), slice(r0, r1), slice(c0, c1))
    with torch.no_grad():
        by_hand = (
            h._run(torch.from_numpy(x[crop].copy()), torch.from_numpy(b[crop].copy()))[0].double().numpy()
        )
    np.testing.assert_array_equal(field[:, r0:r1, c0:c1], by_hand)
    assert h.forward_passes == 1
    whole = LearnedHeuristic(PRETRAINED, inflation=1.0, window=None).field(di, p)
    assert not np.array_equal(field[:, r0:r1, c0:c1], whole[:, r0:r1, c0:c1])  # the box changes the values


def test_a_box_as_large_as_the_map_is_the_whole_map_pass():
    di = learnheur.make("DoubleIntegrator-v0", size=40, family="random", density=0.2)
    p = _problem(di, (1, 1), (38, 38))
    wide = LearnedHeuristic(PRETRAINED, inflation=1.0, window=2)
    assert wide.window_box(di, p) is None
    whole = LearnedHeuristic(PRETRAINED, inflation=1.0, window=None)
    np.testing.assert_array_equal(wide.field(di, p), whole.field(di, p))
    assert whole.window_box(di, p) is None  # no window at all


def test_auto_takes_the_domains_hint():
    di = learnheur.make("DoubleIntegrator-v0", size=128, family="rooms", density=0.2)
    p = _problem(di, (70, 70), (90, 100))
    auto = LearnedHeuristic(PRETRAINED, inflation=1.0)
    assert auto.window == "auto" and di.specs.field_window == 32
    assert (
        auto.window_box(di, p)
        == LearnedHeuristic(PRETRAINED, window=32).window_box(di, p)
        == (32, 128, 32, 128)
    )
    grid = learnheur.make("GridWorld-v0", size=64)
    gh = LearnedHeuristic(learnheur.pretrained.path("gridworld-4"))
    q = grid.sample_problem(np.random.default_rng(0))
    assert grid.specs.field_window is None and gh.window_box(grid, q) is None
    with pytest.raises(ValueError, match="field_window"):
        learnheur.domain.DomainSpecs(field_window=-3)


def test_auto_takes_the_window_the_run_recorded(tmp_path):
    import json
    import shutil

    from learnheur.models import CheckpointError

    di = learnheur.make("DoubleIntegrator-v0", size=128, family="rooms", density=0.2)
    p = _problem(di, (70, 70), (90, 100))
    run = tmp_path / "run"
    shutil.copytree(PRETRAINED, run)
    record = json.loads((run / "heuristic.json").read_text())
    for window, box in [(None, None), (0, (64, 96, 64, 112)), (32, (32, 128, 32, 128))]:
        (run / "heuristic.json").write_text(json.dumps({**record, "window": window}))
        assert LearnedHeuristic(run, inflation=1.0).window_box(di, p) == box
        assert LearnedHeuristic(run, inflation=1.0, window=16).window_box(di, p) != box  # an argument wins
    # the shipped corridor model was validated on the whole map, and records it
    corridors = learnheur.pretrained.load("double-integrator-128-corridors")
    assert corridors.window == "auto" and corridors.window_box(di, p) is None
    for bad in (-1, "map", 2.5, True):
        (run / "heuristic.json").write_text(json.dumps({**record, "window": bad}))
        with pytest.raises(CheckpointError, match="window"):
            LearnedHeuristic(run)


def test_each_box_of_a_goal_is_cached_apart():
    di = learnheur.make("DoubleIntegrator-v0", size=96, family="random", density=0.2)
    a = _problem(di, (60, 60), (64, 66))
    b = a.with_endpoints(_problem(di, (62, 63), (64, 66)).start, a.goal)  # the same box
    far = a.with_endpoints(_problem(di, (5, 5), (64, 66)).start, a.goal)
    h = LearnedHeuristic(PRETRAINED, inflation=1.0, window=0)
    assert h.window_box(di, a) == h.window_box(di, b) != h.window_box(di, far)
    first = learnheur.astar(di, a, h, eps=2)
    learnheur.astar(di, b, h, eps=2)
    assert h.forward_passes == 1
    learnheur.astar(di, far, h, eps=2)
    assert h.forward_passes == 2
    again = learnheur.astar(di, a, h, eps=2)
    assert h.forward_passes == 2 and again.cost == first.cost and again.expanded == first.expanded
    # another factor shares the boxes' fields
    learnheur.astar(di, far, h.with_inflation(1.5), eps=2)
    assert h.forward_passes == 2


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    family=st.sampled_from(["random", "corridors", "rooms", "bugtraps"]),
    window=st.integers(0, 20),
    eps=st.sampled_from([1.0, 1.5, 2.0]),
    clip=st.sampled_from(["h_adm", "base"]),
    moving=st.booleans(),
)
def test_a_windowed_field_keeps_the_eps_bound_and_both_engines_agree(seed, family, window, eps, clip, moving):
    di = learnheur.make("DoubleIntegrator-v0", size=48, family=family, density=0.25)
    rng = np.random.default_rng(seed)
    p = di.sample_problem(rng)
    if moving:  # a goal to arrive at in motion: the base must count no steps to stop
        v = rng.integers(-2, 3, size=2)
        p = p.with_endpoints(p.start, (p.goal[0], p.goal[1], int(v[0]), int(v[1])))
    optimum = learnheur.astar(di, p).cost
    h = LearnedHeuristic(PRETRAINED, inflation=1.3, window=window, clip=clip)
    bounded = BoundedHeuristic(h, eps)
    a = learnheur.astar(di, p, bounded, engine="compiled")
    b = learnheur.astar(di, p, bounded, engine="python")
    assert a.cost <= eps * optimum + 1e-9
    assert (a.cost, a.expanded, a.path) == (b.cost, b.expanded, b.path)
    if eps == 1.0:
        assert a.cost == optimum


@pytest.mark.parametrize("bad", [-1, True, 2.5, "16", "whole"])
def test_a_bad_window_is_refused(bad):
    with pytest.raises(ValueError, match="window"):
        LearnedHeuristic(PRETRAINED, window=bad)


def test_the_window_is_in_the_name():
    assert LearnedHeuristic(PRETRAINED, inflation=1.0, window=32).name.endswith("-w32")


def test_a_window_on_a_grid_with_the_map_turns_keeps_the_bound():
    """gridworld-4 averages the field over the map's 8 turns; a box that is not square turns too."""
    grid = learnheur.make("GridWorld-v0", size=64)
    p = grid.problem(np.zeros((64, 64), bool), (3, 3), (20, 40))
    h = learnheur.pretrained.load("gridworld-4", window=4, inflation=1.0)
    assert h.symmetrize and h.window_box(grid, p) == (0, 32, 0, 48)
    r = learnheur.astar(grid, p, h, eps=2)
    assert r.cost == learnheur.astar(grid, p).cost == 17 + 37  # open ground: Manhattan is exact
    field = h.field(grid, p)
    np.testing.assert_array_equal(field[:, 32:, :], h.field_base(grid, p)[:, 32:, :])
