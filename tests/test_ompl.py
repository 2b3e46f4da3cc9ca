"""The OMPL integration: planners call the field, admissible values stay admissible, nothing crashes."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("ompl")

import learnheur  # noqa: E402
from learnheur.data.generation import scenario_rng  # noqa: E402
from learnheur.heuristics import ZeroHeuristic  # noqa: E402
from learnheur.heuristics.learned import OracleHeuristic  # noqa: E402
from learnheur.integrations import ompl as lo  # noqa: E402
from learnheur.search.astar import best_first  # noqa: E402

pytestmark = pytest.mark.ompl
lo.seed(20261213)  # OMPL takes one seed per process, before its first sample


@pytest.fixture(scope="module")
def grid():
    return learnheur.make("GridWorld-v0")


@pytest.fixture(scope="module")
def calibrated(grid):
    held_out = [grid.sample_problem(scenario_rng(5000, i)) for i in range(4)]
    return lo.GridCostToGo.calibrate(grid, OracleHeuristic(), held_out)


def test_calibration_holds_on_cells_it_never_saw(grid, calibrated):
    """The margin comes from 4 calibration problems; fresh problems' cells stay below the reference
    (the promise is a rate, at most 1 / (n + 1) per fresh cell; the exact grid cost meets it here)."""
    info = calibrated.calibration
    assert info["overestimated_fraction"] == 0.0  # by construction on the calibration cells
    assert 0 < calibrated.scale < 1.5 and calibrated.offset >= 0
    over = cells = 0
    for i in range(4):
        p = grid.sample_problem(scenario_rng(5100, i))  # never seen by the calibration
        lower, _ = calibrated.fields(grid, p)
        ref = lo.reference_field(p.context["occupancy"], (p.goal[0] + 0.5, p.goal[1] + 0.5)).at_cells(4)
        ok = np.isfinite(ref) & np.isfinite(lower.values)
        over += int(np.sum(lower.values[ok] > ref[ok] + 1e-9))
        cells += int(ok.sum())
    assert cells > 1000 and over <= cells / (info["cells"] + 1) * 10


def test_a_heuristic_of_another_grid_domain_serves_the_world(grid, calibrated):
    """An octile-grid heuristic evaluated in its own domain: closer to the continuous cost, smaller margin."""
    octile = learnheur.make("GridWorld-v0", connectivity=8)
    held_out = [grid.sample_problem(scenario_rng(5000, i)) for i in range(4)]
    ctg = lo.GridCostToGo.calibrate(grid, OracleHeuristic(), held_out, heuristic_domain=octile)
    assert ctg.domain is octile and ctg.calibration["overestimated_fraction"] == 0.0
    assert ctg.scale > calibrated.scale  # the 4-connected oracle must be deflated more
    p = grid.sample_problem(scenario_rng(6200, 0))
    p8 = octile.problem(p.context["occupancy"], p.start, p.goal)
    exact8 = best_first(octile, p8, ZeroHeuristic(), direction="backward", prolong=float("inf")).g
    values = ctg.cell_values(grid, p)
    for cell, g in list(exact8.items())[:200]:
        assert values[cell] == pytest.approx(g)
    res = lo.plan_with_ompl(grid, p, "BITstar", ctg, time=1.0, record=True)
    assert res.solved and res.heuristic_calls > 0


def test_queries_sharing_a_map_cache_get_their_own_goal_in_another_domain(grid):
    # Problems made with with_endpoints share one cache; the heuristic domain's copy of a problem is
    # cached there too, so it must be one per pair of endpoints.
    octile = learnheur.make("GridWorld-v0", connectivity=8)
    ctg = lo.GridCostToGo(OracleHeuristic(), 1.0, domain=octile)
    base = grid.sample_problem(scenario_rng(6200, 1))
    other = base.with_endpoints(base.goal, base.start)
    for q in (base, other):
        alone = grid.problem(q.context["occupancy"], q.start, q.goal)
        np.testing.assert_array_equal(ctg.cell_values(grid, q), ctg.cell_values(grid, alone))


def test_reference_field_is_below_what_ompl_finds(grid):
    """The oracle's field never exceeds the cost of any path BIT* finds (an upper bound of the exact cost)."""
    solved = 0
    for i in range(3):
        p = grid.sample_problem(scenario_rng(6100, i))
        res = lo.plan_with_ompl(grid, p, "BITstar", None, time=1.5, first_solution=False)
        if not res.exact:
            continue
        solved += 1
        ref = lo.reference_field(p.context["occupancy"], res.world.goal)
        assert ref.lookup()(*res.world.start) <= res.cost + 1e-9
        # every path vertex: the field stays below the remaining path length
        seg = [np.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(res.path, res.path[1:])]
        remaining = [sum(seg[i:]) for i in range(len(res.path))]
        at = ref.lookup()
        for (x, y), rest in zip(res.path, remaining):
            assert at(x, y) - res.world.goal_tolerance <= rest + 1e-9
    assert solved >= 2


@pytest.mark.parametrize("planner", ["BITstar", "FMT", "BFMT"])
def test_planners_call_the_field_and_it_stays_below_the_reference(grid, calibrated, planner):
    for i in range(2):
        p = grid.sample_problem(scenario_rng(6200, i))
        res = lo.plan_with_ompl(grid, p, planner, calibrated, time=2.0, samples=500, record=True)
        # FMT*/BFMT may miss a narrow passage with 500 samples: then they say so, and give no path
        assert res.solved if planner == "BITstar" else (res.solved == bool(res.path))
        assert res.heuristic_calls > 0  # the planner really asked for the learned cost-to-go
        ref = lo.reference_field(p.context["occupancy"], res.world.goal)
        returned = res.world.objective.returned
        assert returned and all(v <= ref.values[k] + 1e-9 for k, v in returned.items())


def _state(world, xy):
    s = world.space.allocState()
    s[0], s[1] = xy
    world._kept = [*getattr(world, "_kept", []), s]  # dropping a state frees its C++ memory
    return s


def test_inflated_modes_keep_the_start_admissible_and_until_solution_switches_back(grid, calibrated):
    """BIT* computes its termination bound h(start) once: it must stay admissible in every mode."""
    p = grid.sample_problem(scenario_rng(6400, 0))
    world = lo.OMPLWorld(p)
    huge = lo.Field(np.full(world.occupancy.shape, 1e6), 1.0)  # clips to eps * euclid everywhere
    other = next(
        (r + 0.5, c + 0.5) for r, c in np.argwhere(~world.occupancy) if (r, c) not in (p.start, p.goal)
    )
    g, a, s0 = _state(world, world.goal), _state(world, other), _state(world, world.start)
    ea, es = np.hypot(*np.subtract(other, world.goal)), np.hypot(*np.subtract(world.start, world.goal))
    obj = lo.CostToGoObjective(
        world.si, world.goal, 0.5, None, huge, eps=2.0, inadmissible=True, start=world.start
    )
    assert obj.motionCostHeuristic(a, g).value() == pytest.approx(2 * ea)
    assert obj.motionCostHeuristic(s0, g).value() == pytest.approx(es)  # admissible at the start
    solved = [False]
    until = lo.CostToGoObjective(
        world.si, world.goal, 0.5, None, huge, eps=2.0, inadmissible="until-solution", start=world.start
    )
    until.watch(lambda: solved[0])
    assert [until.motionCostHeuristic(a, g).value() for _ in range(40)] == pytest.approx([2 * ea] * 40)
    assert until.switched_at is None
    solved[0] = True  # asked every 32 queries: within 32 calls the values are admissible, and stay so
    values = [until.motionCostHeuristic(a, g).value() for _ in range(32)]
    assert values[-1] == pytest.approx(ea) and until.switched_at is not None
    solved[0] = False
    assert until.motionCostHeuristic(a, g).value() == pytest.approx(ea)
    with pytest.raises(ValueError, match="inadmissible must be"):
        lo.CostToGoObjective(world.si, world.goal, 0.5, inadmissible="sometimes")
    # End to end: BIT* finds a first solution with inflated values, then the objective turns admissible.
    res = lo.plan_with_ompl(
        grid, p, "BITstar", calibrated, time=0.3, first_solution=False, inadmissible="until-solution"
    )
    obj = res.world.objective
    assert res.solved and res.exact and obj.switched_at is not None and obj.switched_at > 0
    lower, est = calibrated.fields(grid, p)
    admissible = lo.CostToGoObjective(res.world.si, res.world.goal, 0.5, lower, est)
    ga, aa = _state(res.world, res.world.goal), _state(res.world, other)
    assert obj.motionCostHeuristic(aa, ga).value() == admissible.motionCostHeuristic(aa, ga).value()
    # Refining with Euclid alone: after the switch no field is read at all.
    lower, est = calibrated.fields(grid, p)
    plain = lo.CostToGoObjective(
        world.si, world.goal, 0.5, lower, est, inadmissible="until-solution", refine_with_lower=False
    )
    flag = [False]
    plain.watch(lambda: flag[0])
    assert plain.motionCostHeuristic(a, g).value() > ea  # inflated before the solution
    flag[0] = True
    for _ in range(32):
        plain.motionCostHeuristic(a, g)
    calls = plain.calls
    assert plain.motionCostHeuristic(a, g).value() == pytest.approx(ea) and plain.calls == calls
    res = lo.plan_with_ompl(
        grid,
        p,
        "BITstar",
        calibrated,
        time=0.2,
        first_solution=False,
        inadmissible="until-solution",
        refine_with_lower=False,
    )
    assert res.solved and res.world.objective.switched_at is not None


def test_cpp_objective_and_euclidean_baseline(grid):
    p = grid.sample_problem(scenario_rng(6300, 0))
    for h in ("cpp", None, "oracle"):
        res = lo.plan_with_ompl(grid, p, "BITstar", h, time=2.0)
        assert res.solved and res.cost >= np.hypot(*np.subtract(res.world.start, res.world.goal)) - 0.5


@pytest.mark.parametrize("name", ["PRM", "PRMstar", "LazyPRMstar"])
def test_deadlocking_planners_are_refused(grid, name):
    p = grid.sample_problem(scenario_rng(6300, 0))
    with pytest.raises(ValueError, match="deadlocks with a Python objective"):
        lo.plan_with_ompl(grid, p, name)


def test_unknown_planner_and_wrong_domain(grid):
    p = grid.sample_problem(scenario_rng(6300, 0))
    with pytest.raises(ValueError, match="unknown OMPL planner"):
        lo.plan_with_ompl(grid, p, "NoSuchPlanner")
    di = learnheur.make("DoubleIntegrator-v0")
    with pytest.raises(ValueError, match="2-D map domains"):
        lo.plan_with_ompl(di, di.sample_problem(np.random.default_rng(0)))


class _Boom(lo.GridCostToGo):
    def fields(self, domain, problem):
        lower, est = super().fields(domain, problem)

        class Exploding(lo.Field):
            def lookup(self):
                calls = [0]

                def at(x, y):
                    calls[0] += 1
                    if calls[0] > 20:
                        raise RuntimeError("boom in the field")
                    return 0.0

                return at

        return Exploding(lower.values, 1.0), est


def test_an_exception_in_a_callback_is_reraised_after_the_planner_stops(grid, calibrated):
    p = grid.sample_problem(scenario_rng(6300, 1))
    boom = _Boom(calibrated.heuristic, calibrated.scale, calibrated.offset)
    with pytest.raises(RuntimeError, match="boom in the field"):
        lo.plan_with_ompl(grid, p, "BITstar", boom, time=5.0)
    # the interpreter and OMPL are fine afterwards
    assert lo.plan_with_ompl(grid, p, "BITstar", calibrated, time=2.0).solved


def test_without_ompl_learnheur_imports_and_the_integration_names_the_extra():
    code = textwrap.dedent(
        """
        import sys
        sys.modules["ompl"] = None  # as if it were not installed
        import learnheur, learnheur.integrations
        try:
            import learnheur.integrations.ompl
        except ImportError as exc:
            assert 'learnheur[ompl]' in str(exc), exc
            print("ok")
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_300_solves_with_learned_heuristics_no_crash_hang_or_growing_memory(tmp_path):
    """In a subprocess, so that a crash or a hang fails this test instead of killing the test run."""
    # BIT* pruning with Python objectives: it segfaulted on ~1 solve in 100 while our Euclidean bound was
    # math.hypot (one bit above OMPL's distance now and then); half of these solves prune.
    pytest.importorskip("torch")
    script = tmp_path / "stress.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import resource, time
            import learnheur
            from learnheur.data import generate
            from learnheur.data.generation import scenario_rng
            from learnheur.explore import BackwardPHS
            from learnheur.heuristics.learned import LearnedHeuristic
            from learnheur.integrations import ompl as lo
            from learnheur.models import TrainConfig, train

            grid = learnheur.make("GridWorld-v0")
            generate(grid, BackwardPHS(2.0), scenarios=8, seed=3, out=r"{tmp_path}/d", workers=1, progress=False)
            train(r"{tmp_path}/d", r"{tmp_path}/r", TrainConfig(model="paper-cnn", steps=4, batch_size=32, eval_every=2), progress=False)
            learned = LearnedHeuristic(r"{tmp_path}/r")
            ctg = lo.GridCostToGo.calibrate(grid, learned, [grid.sample_problem(scenario_rng(5000, i)) for i in range(3)])
            problems = [grid.sample_problem(scenario_rng(7000, i)) for i in range(10)]
            rss = []
            worst = 0.0
            for n in range(300):
                p = problems[n % len(problems)]
                # learned lower bound with pruning on and off, the Euclidean Python objective with pruning
                # on, the eps-bounded value in motionCostHeuristic (pruning off), and the same until the first
                # solution only (half of those refining with Euclid alone)
                mode = n % 5
                t0 = time.perf_counter()
                inadmissible = True if mode == 3 else ("until-solution" if mode == 4 else False)
                res = lo.plan_with_ompl(grid, p, "BITstar", None if mode == 2 else ctg, time=0.05, samples=200,
                                        inadmissible=inadmissible, prune=(mode in (0, 2)), first_solution=False,
                                        refine_with_lower=(n % 10 != 4))
                worst = max(worst, time.perf_counter() - t0)
                if n in (50, 299):
                    rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
            print("worst", worst, "rss", rss)
            assert worst < 5.0, worst             # a solve of 0.05 s never hangs
            assert rss[1] - rss[0] < 50_000, rss  # kB: no growth beyond noise over 250 solves
            print("ok")
            """
        )
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "ok" in out.stdout


def test_the_euclidean_bound_never_exceeds_omples_distance():
    """BIT* prunes on motionCostHeuristic: a value one rounding step above OMPL's distance is an over-estimate."""
    from ompl import base as ob

    space = ob.RealVectorStateSpace(2)
    a, b = space.allocState(), space.allocState()
    rng = np.random.default_rng(0)
    for x in rng.random((20_000, 4)) * 30:
        a[0], a[1], b[0], b[1] = map(float, x)
        d = space.distance(a, b)
        assert lo._below_distance(a, b) <= d
        assert lo._below_distance(a, b) >= d * (1 - 1e-11)


def test_reference_dijkstra_matches_networkx():
    import math

    import networkx as nx

    from learnheur.integrations.ompl import _dijkstra8

    rng = np.random.default_rng(0)
    for _ in range(5):
        occ = rng.random((12, 15)) < 0.3
        free = [tuple(map(int, rc)) for rc in np.argwhere(~occ)]
        g = nx.Graph()
        g.add_nodes_from(free)
        for r, c in free:
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < 12 and 0 <= cc < 15 and not occ[rr, cc]:
                    if dr and dc and (occ[r + dr, c] or occ[r, c + dc]):
                        continue  # no corner cutting
                    g.add_edge((r, c), (rr, cc), weight=math.hypot(dr, dc))
        exact = nx.single_source_dijkstra_path_length(g, free[0])
        d = _dijkstra8(occ, free[0])
        for cell in free:
            assert d[cell] == pytest.approx(exact.get(cell, math.inf))


def test_ompl_argument_errors_name_the_problem(grid):
    p = grid.sample_problem(scenario_rng(7100, 0))
    for kwargs, message in (
        ({"clearance": 0.7}, "clearance must be in"),
        ({"resolution": 0.0}, "resolution must be in"),
        ({"goal_tolerance": -1.0}, "goal_tolerance must be a positive"),
    ):
        with pytest.raises(ValueError, match=message):
            lo.OMPLWorld(p, **kwargs)
    occ = np.zeros((5, 5), bool)
    occ[4, 4] = True
    with pytest.raises(ValueError, match="lies in a blocked cell"):
        lo.reference_field(occ, (4.5, 4.5))
    with pytest.raises(ValueError, match="prune=True needs an admissible"):
        lo.plan_with_ompl(grid, p, "BITstar", "oracle", time=0.1, prune=True, inadmissible=True)


def test_calibration_with_no_usable_cell_is_refused(grid):
    occ = np.ones((6, 6), bool)
    occ[2, 2] = occ[2, 3] = False  # two free cells, one step apart: nothing 3 or more from the goal
    p = grid.problem(occ, (2, 2), (2, 3))
    with pytest.raises(ValueError, match="no calibration cell is 3.0 or more from its goal"):
        lo.GridCostToGo.calibrate(grid, OracleHeuristic(), [p])


def test_an_unsolved_solve_is_reported_as_such_not_as_a_path(grid):
    occ = np.zeros((8, 8), bool)
    occ[:, 4] = True  # a wall: the goal cannot be reached
    p = grid.problem(occ, (1, 1), (1, 6))
    res = lo.plan_with_ompl(grid, p, "BITstar", None, time=0.3)
    assert not res.solved and not res.exact and res.path == [] and res.cost == math.inf
    assert res.status in ("Approximate solution", "Timeout")
    if res.status == "Approximate solution":
        assert res.approximate_path  # what the planner got nearest to, kept apart from `path`
