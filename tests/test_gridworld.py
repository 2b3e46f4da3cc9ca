"""The grid world plugin: its parameters, its map readers on real data, and its errors."""

from __future__ import annotations

import numpy as np
import pytest
from oracles import bfs_distances, shared_file

import learnheur
from learnheur.explore import BackwardDijkstra
from learnheur_gridworld import MapFormatError, load_movingai_map, load_movingai_scen, load_mpd


def test_defaults_are_the_papers():
    g = learnheur.make("GridWorld-v0")
    assert (g.size, g.density, g.connectivity) == ((30, 30), 0.33, 4)
    occ = np.stack([g.sample_problem(np.random.default_rng(i)).context["occupancy"] for i in range(300)])
    assert occ.mean() == pytest.approx(0.33, abs=0.01)


def test_sampled_problems_are_free_connected_and_deterministic():
    g = learnheur.make("GridWorld-v0", size=(13, 29), density=0.45)
    for i in range(100):
        p = g.sample_problem(np.random.default_rng(i))
        occ = p.context["occupancy"]
        assert occ.shape == (13, 29) and not occ[p.start] and not occ[p.goal] and p.start != p.goal
        assert p.goal in bfs_distances(occ, p.start)
        q = g.sample_problem(np.random.default_rng(i))
        assert (q.start, q.goal) == (p.start, p.goal) and np.array_equal(q.context["occupancy"], occ)


def test_eight_connected_moves_do_not_cut_corners():
    g = learnheur.make("GridWorld-v0", connectivity=8)
    occ = np.array([[0, 1], [0, 0]], bool)
    p = g.problem(occ, (0, 0), (1, 1))
    assert dict(g.successors(p, (0, 0))) == {(1, 0): 1.0}
    assert learnheur.astar(g, p).cost == 2.0
    cut = learnheur.make("GridWorld-v0", connectivity=8, corner_cutting=True)
    assert dict(cut.successors(cut.problem(occ, (0, 0), (1, 1)), (0, 0))) == {(1, 0): 1.0, (1, 1): 2**0.5}


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(connectivity=6), "connectivity must be 4 or 8"),
        (dict(density=1.0), "density must be in"),
        (dict(size=(1, 1)), "room for a start and a goal"),
        (dict(size="big"), "size must be"),
        (dict(diagonal_cost=1.0), "only applies to connectivity 8"),
        (dict(connectivity=8, diagonal_cost=-1.0), "positive"),
    ],
)
def test_impossible_parameters_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        learnheur.make("GridWorld-v0", **kwargs)


@pytest.mark.parametrize(
    "occupancy, message",
    [
        (np.zeros(5, bool), "2-D"),
        (np.zeros((0, 3), bool), "non-empty"),
        (np.full((3, 3), 0.5), "boolean"),
        ([["a", "b"]], "boolean"),
    ],
)
def test_malformed_occupancy(grid, occupancy, message):
    with pytest.raises(ValueError, match=message):
        grid.problem(occupancy, (0, 0), (0, 1))


def test_occupancy_accepts_zero_one_ints_and_start_as_list(grid):
    p = grid.problem([[0, 0], [1, 0]], [0, 0], np.array([1, 1]))
    assert p.start == (0, 0) and p.goal == (1, 1) and p.context["occupancy"].dtype == bool
    with pytest.raises(ValueError, match=r"start must be a \(row, col\) pair"):
        grid.problem([[0, 0]], (0, 0.5), (0, 1))


def test_encoder_channels(grid):
    p = grid.problem(np.eye(4, dtype=bool)[::-1], (0, 0), (3, 3))
    x = grid.encode(p, [(0, 0), (1, 0)])
    assert x.shape == (2, 3, 4, 4) and x.dtype == np.float32
    assert (x[:, 0] == p.context["occupancy"]).all()
    assert x[0, 1, 0, 0] == 1 and x[1, 1, 1, 0] == 1 and x[:, 1].sum() == 2
    assert (x[:, 2].reshape(2, -1).argmax(1) == 15).all()


def test_movingai_map_and_scen_on_real_data():
    path = shared_file("movingai/dao/den312d.map")
    occ = load_movingai_map(path)
    assert occ.shape == (81, 65) and occ.dtype == bool and 0 < occ.mean() < 1
    queries = load_movingai_scen(str(path) + ".scen")
    assert len(queries) > 100 and queries[0].map_name.endswith("den312d.map")
    assert all(not occ[q.start] and not occ[q.goal] for q in queries)


def test_movingai_queries_four_connected_against_bfs():
    g = learnheur.make("GridWorld-v0")
    problems = g.problems_from_scen(shared_file("movingai/dao/den312d.map.scen"))
    for p in problems[::40]:
        dist = bfs_distances(p.context["occupancy"], p.start)
        assert learnheur.astar(g, p).cost == dist[p.goal]


def test_movingai_octile_lengths_match_the_files_reference():
    """The .scen files' optimal lengths are 8-connected octile without corner cutting: our model's."""
    g = learnheur.make("GridWorld-v0", connectivity=8)
    for rel in ("movingai/mapf/random-32-32-20-random-1.scen", "movingai/mapf/maze-32-32-2-random-1.scen"):
        scen = shared_file(rel)
        problems = g.problems_from_scen(scen)
        queries = load_movingai_scen(scen)
        for p, q in list(zip(problems, queries))[::25]:
            assert learnheur.astar(g, p).cost == pytest.approx(q.optimal_length, abs=1e-6)


@pytest.mark.parametrize("name", ["mazes", "forest", "single_bugtrap", "gaps_and_forest"])
def test_mpd_distances_match_the_datasets_own(name):
    """MP's stored distances: 8-connected, every move costs 1, corners may be cut."""
    path = shared_file(f"mpd/{name}_032_moore_c8.npz")
    occ, goals = load_mpd(path, "test")
    with np.load(path) as z:
        reference = -z["arr_11"][:, 0]
    g = learnheur.make("GridWorld-v0", connectivity=8, diagonal_cost=1.0, corner_cutting=True)
    for i in range(0, 100, 20):
        goal = tuple(int(v) for v in goals[i])
        x = BackwardDijkstra().explore(g, g.problem(occ[i], goal, goal))
        ours = np.full(occ[i].shape, 1024.0)  # MP marks unreachable cells with 1024
        for s, c in zip(x.states, x.cost_to_go):
            ours[s] = c
        np.testing.assert_array_equal(ours[~occ[i]], reference[i][~occ[i]])


def test_mpd_problems_follow_neural_astars_bands_of_the_stored_distances():
    """Neural A*'s protocol, checked against the dataset's own stored cost-to-go (not our search)."""
    path = shared_file("mpd/mazes_032_moore_c8.npz")
    g = learnheur.make("GridWorld-v0", size=32, connectivity=8, diagonal_cost=1.0, corner_cutting=True)
    occ, goals = load_mpd(path, "val")
    with np.load(path) as z:
        stored = -z["arr_7"][:, 0]  # val distances, stored negated; 1024 = unreachable
    problems = g.problems_from_mpd(path, "val", starts=2, seed=5)
    assert len(problems) == 6 * len(occ)  # every val map has a free goal and all three bands
    for k, p in enumerate(problems):
        m = k // 6
        d = stored[m]
        assert p.goal == tuple(int(v) for v in goals[m]) and np.array_equal(p.context["occupancy"], occ[m])
        dmax = d[(d < 1024) & ~occ[m]].max()
        lo, hi = ((0.85, 1.0), (0.70, 0.85), (0.55, 0.70))[(k % 6) // 2]
        # Neural A*'s edges: int() of the negated thresholds (truncation toward zero).
        assert int(-hi * dmax) <= -d[p.start] < int(-lo * dmax)
    assert problems[0].cache is problems[5].cache and problems[0].cache is not problems[6].cache
    again = g.problems_from_mpd(path, "val", starts=2, seed=5)
    assert [(p.start, p.goal) for p in again] == [(p.start, p.goal) for p in problems]
    rand = g.problems_from_mpd(path, "val", protocol="random", starts=4, seed=5)
    assert len(rand) == 4 * len(occ)
    for k in range(0, len(rand), 4):
        starts = {p.start for p in rand[k : k + 4]}
        assert len(starts) == 4 and all(stored[k // 4][s] < 1024 and s != rand[k].goal for s in starts)
    with pytest.raises(ValueError, match="protocol"):
        g.problems_from_mpd(path, protocol="hard")
    with pytest.raises(ValueError, match="starts"):
        g.problems_from_mpd(path, starts=0)
    with pytest.raises(ValueError, match="32x32 maps, but this domain is"):
        learnheur.make("GridWorld-v0").problems_from_mpd(path)


def test_domain_on_a_map_file_samples_on_that_map():
    path = shared_file("mpd/forest_032_moore_c8.npz")
    g = learnheur.make("GridWorld-v0", map_file=str(path), map_split="val")
    maps, _ = load_mpd(path, "val")
    p = g.sample_problem(np.random.default_rng(0))
    assert g.size == (32, 32) and any(np.array_equal(p.context["occupancy"], m) for m in maps)


def test_a_domain_without_crop_has_the_params_it_had_before_the_option():
    # datasets, checkpoints and calibrations record params(); a new option must not change them
    assert "crop" not in learnheur.make("GridWorld-v0").params()
    assert "crop_region" not in learnheur.make("GridWorld-v0", connectivity=8).params()


def test_crops_are_windows_of_the_map_inside_the_region():
    path = shared_file("movingai/dao/den312d.map")
    occ = load_movingai_map(path)
    region = (5, 0, 60, 40)
    g = learnheur.make("GridWorld-v0", map_file=str(path), crop=(16, 24), crop_region=region)
    assert g.size == (16, 24) and g.params()["crop"] == [16, 24] and g.params()["crop_region"] == list(region)
    for i in range(30):
        p = g.sample_problem(np.random.default_rng(i))
        win = p.context["occupancy"]
        assert win.shape == (16, 24) and not win[p.start] and not win[p.goal]
        assert p.goal in bfs_distances(win, p.start)  # connected inside the window itself
        where = [
            (r, c)
            for r in range(region[0], region[2] - 16 + 1)
            for c in range(region[1], region[3] - 24 + 1)
            if np.array_equal(occ[r : r + 16, c : c + 24], win)
        ]
        assert where, "the window is not a window of the map's region"
    # the same domain is made again from its params (datasets and checkpoints record them)
    again = learnheur.make("GridWorld-v0", **g.params())
    q = again.sample_problem(np.random.default_rng(3))
    assert np.array_equal(
        q.context["occupancy"], g.sample_problem(np.random.default_rng(3)).context["occupancy"]
    )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"crop": 8}, "crop needs map_file"),
        ({"crop": 100}, "does not fit"),
        ({"crop": 8, "crop_region": (0, 0, 4, 60)}, "does not fit"),
        ({"crop": 8, "crop_region": (0, 0, 90, 60)}, "not a non-empty window of the 81x65 map"),
        ({"crop": 8, "crop_region": (0, 0, 9)}, "must be"),
        ({"crop_region": (0, 0, 9, 9)}, "only applies with crop"),
        ({"crop": 0}, "crop: size must leave room"),
    ],
)
def test_bad_crops_are_refused(kwargs, message):
    if "needs map_file" not in message:
        kwargs = {"map_file": str(shared_file("movingai/dao/den312d.map")), **kwargs}
    with pytest.raises(ValueError, match=message):
        learnheur.make("GridWorld-v0", **kwargs)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "no 'map' line"),
        ("type octile\nheight 2\nmap\n..\n..\n", "lacks 'width'"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n", "height 2 but the map has 1 rows"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "row 1 has 2 cells"),
        ("type octile\nheight two\nwidth 2\nmap\n..\n..\n", "must be integers"),
        ("hello world again\nmap\n", "expected a header line"),
    ],
)
def test_malformed_map_files(tmp_path, text, message):
    f = tmp_path / "bad.map"
    f.write_text(text)
    with pytest.raises(MapFormatError, match=message):
        load_movingai_map(f)


def test_malformed_scen_and_npz(tmp_path):
    f = tmp_path / "bad.scen"
    f.write_text("version 1\n0\tx.map\t2\t2\t0\t0\n")
    with pytest.raises(MapFormatError, match="expected 9 fields"):
        load_movingai_scen(f)
    z = tmp_path / "bad.npz"
    np.savez(z, a=np.zeros(3))
    with pytest.raises(MapFormatError, match="not an MP-dataset"):
        load_mpd(z)
    with pytest.raises(ValueError, match="split"):
        load_mpd(z, "dev")
    with pytest.raises(MapFormatError, match="unknown map format"):
        learnheur.make("GridWorld-v0", map_file=str(tmp_path / "x.png"))
