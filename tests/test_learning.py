"""The learning layer: the paper's network and loss, training, checkpoints, learned heuristics, evaluation."""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import learnheur  # noqa: E402
from learnheur.data import generate  # noqa: E402
from learnheur.experiments import evaluate as evaluate_mod  # noqa: E402
from learnheur.experiments.evaluate import BoundViolation, evaluate  # noqa: E402
from learnheur.explore import BackwardPHS  # noqa: E402
from learnheur.heuristics import BoundedHeuristic, NonFiniteHeuristicError  # noqa: E402
from learnheur.heuristics.learned import LearnedHeuristic, OracleHeuristic  # noqa: E402
from learnheur.models import CheckpointError, PaperCNN, TrainConfig, asymmetric_loss, best_constant, train  # noqa: E402
from learnheur.models.training import _split  # noqa: E402


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "phs"
    generate(
        learnheur.make("GridWorld-v0"),
        BackwardPHS(2.0),
        scenarios=12,
        seed=3,
        out=out,
        workers=1,
        progress=False,
    )
    return out


TINY = dict(model="paper-cnn", steps=6, batch_size=32, eval_every=3, eval_samples=64, checkpoint_every=2)


@pytest.fixture(scope="module")
def run(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "phs"
    train(dataset, out, TrainConfig(**TINY), progress=False)
    return out


def test_paper_cnn_matches_the_papers_table():
    net = PaperCNN()
    convs = list(net.convs)
    assert [c.out_channels for c in convs] == [4, 8, 16, 32, 64, 1]
    assert [c.dilation[0] for c in convs] == [1, 2, 4, 8, 1, 1]
    assert all(c.kernel_size == (3, 3) and c.stride == (1, 1) for c in convs)
    x = torch.zeros(5, 3, 30, 30)
    shapes = []
    for i, conv in enumerate(convs):
        x = conv(x)
        if i in net.pools:
            x = torch.nn.functional.avg_pool2d(x, net.pools[i])
        shapes.append(tuple(x.shape[1:]))
    assert shapes == [(4, 30, 30), (8, 30, 30), (16, 30, 30), (32, 7, 7), (64, 3, 3), (1, 1, 1)]
    assert PaperCNN()(torch.zeros(7, 3, 30, 30)).shape == (7,)


def test_paper_cnn_uses_he_initialisation():
    torch.manual_seed(0)
    conv = PaperCNN().convs[3]
    fan_in = conv.in_channels * 9
    assert conv.weight.std().item() == pytest.approx(math.sqrt(2 / fan_in), rel=0.1)
    assert (conv.bias == 0).all()


@pytest.mark.parametrize("shape", [(2, 3, 32, 32), (2, 3, 30, 31), (2, 4, 30, 30)])
def test_paper_cnn_refuses_other_sizes(shape):
    with pytest.raises(ValueError, match="30, 30"):
        PaperCNN()(torch.zeros(shape))


def test_asymmetric_loss_punishes_over_estimates():
    y = torch.tensor([10.0])
    over = asymmetric_loss(torch.tensor([11.0]), y)  # e = -1
    under = asymmetric_loss(torch.tensor([9.0]), y)  # e = +1
    assert over.item() == pytest.approx(12.25) and under.item() == pytest.approx(2.25)
    assert (over / under).item() == pytest.approx(5.444, rel=1e-3)
    assert asymmetric_loss(torch.tensor([1.0, 3.0]), torch.tensor([2.0, 2.0]), a=0).item() == pytest.approx(
        1.0
    )
    w = torch.tensor([1.0, 0.0])
    assert asymmetric_loss(
        torch.tensor([11.0, 100.0]), torch.tensor([10.0, 0.0]), weight=w
    ).item() == pytest.approx(12.25)


def test_best_constant_minimises_the_loss():
    y = np.random.default_rng(0).uniform(0, 50, 1000)
    c = best_constant(y, -2.5)

    def loss(v):
        e = y - v
        return np.mean(e * e * (np.sign(e) - 2.5) ** 2)

    assert all(loss(c) <= loss(c + d) + 1e-9 for d in (-1, -0.1, 0.1, 1))
    assert c < np.median(y)  # over-estimates cost more, so the best constant sits low


def test_split_is_by_scenario(dataset):
    from learnheur.data import load_dataset

    d = load_dataset(dataset)
    a, b = _split(d, 0.25, seed=0)
    assert set(a.problem_index).isdisjoint(b.problem_index)
    assert len(a) + len(b) == len(d) and b.num_problems == 3


def test_training_writes_curves_checkpoint_and_summary(run):
    rows = (run / "curves.csv").read_text().splitlines()
    assert rows[0].startswith("step,train_loss,test_loss") and len(rows) == 3
    summary = json.loads((run / "summary.json").read_text())
    assert summary["steps"] == 6 and summary["test_problems"] == 2 and summary["train_problems"] == 10
    meta = torch.load(run / "model.pt", weights_only=True)["metadata"]
    assert meta["domain"]["id"] == "GridWorld-v0" and meta["input_shape"] == [3, 30, 30]
    assert meta["model"]["name"] == "paper-cnn" and meta["target"]["transform"] == "divide"
    assert meta["training"]["batch_size"] == 32 and meta["dataset"]["dataset_id"]
    assert meta["encoder"]["name"] == "grid-obstacle-current-goal"


def test_training_is_deterministic_and_resumes_exactly(dataset, run, tmp_path):
    again = tmp_path / "again"
    train(dataset, again, TrainConfig(**TINY), progress=False)
    a = torch.load(run / "model.pt", weights_only=True)["model"]
    b = torch.load(again / "model.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)

    def stop_at_4(step):
        if step == 4:
            raise KeyboardInterrupt

    broken = tmp_path / "broken"
    with pytest.raises(KeyboardInterrupt):
        train(dataset, broken, TrainConfig(**TINY), progress=False, _on_step=stop_at_4)
    assert not (broken / "model.pt").exists() and (broken / "checkpoint.pt").exists()
    train(dataset, broken, TrainConfig(**TINY), progress=False)
    c = torch.load(broken / "model.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], c[k]) for k in a)
    with pytest.raises(CheckpointError, match="another configuration"):
        train(dataset, broken, TrainConfig(**{**TINY, "lr": 0.01}), progress=False)


def test_checkpoint_for_another_map_size_or_domain_is_refused(run):
    h = LearnedHeuristic(run)
    small = learnheur.make("GridWorld-v0", size=20)
    with pytest.raises(CheckpointError, match=r"map size / input shape \[3, 30, 30\] vs \[3, 20, 20\]"):
        learnheur.astar(
            small, small.sample_problem(np.random.default_rng(0)), heuristic=BoundedHeuristic(h, 2.0)
        )
    learnheur.register("GridWorld-v1", entry_point="learnheur_gridworld.domain:GridWorld")
    other = learnheur.make("GridWorld-v1")
    with pytest.raises(CheckpointError, match="domain 'GridWorld-v0' vs 'GridWorld-v1'"):
        h.bind(other, other.sample_problem(np.random.default_rng(0)))


class Evil:
    def __reduce__(self):
        return (print, ("pwned",))


def test_checkpoints_load_without_executing_pickled_code(tmp_path):
    bad = tmp_path / "model.pt"
    torch.save({"format": "learnheur-checkpoint", "format_version": 1, "evil": Evil()}, bad)
    with pytest.raises(CheckpointError, match="is not a learnheur checkpoint"):
        LearnedHeuristic(bad)
    (tmp_path / "junk.pt").write_bytes(pickle.dumps([1, 2], protocol=2))
    with pytest.raises(CheckpointError):
        LearnedHeuristic(tmp_path / "junk.pt")
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        LearnedHeuristic(tmp_path / "nowhere")


def test_learned_heuristic_batches_and_caches(run):
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(5))
    h = LearnedHeuristic(run)
    res = learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0))
    assert 0 < h.forward_passes <= res.expanded  # at most one forward pass per expansion, never per node
    whole = LearnedHeuristic(run, precompute=True, batch_size=4096)
    res2 = learnheur.astar(grid, p, heuristic=BoundedHeuristic(whole, 2.0))
    assert whole.forward_passes == 1  # the whole map in one batch
    assert (res2.path, res2.expanded) == (res.path, res.expanded)  # same values either way


@pytest.mark.parametrize("bad", ["nan", "inf"])
@pytest.mark.parametrize("engine", ["python", "auto"])
def test_non_finite_network_output_is_an_error_naming_the_state(run, monkeypatch, bad, engine):
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(5))
    h = LearnedHeuristic(run)
    monkeypatch.setattr(h, "model", lambda x: torch.full((x.shape[0],), float(bad)))
    with pytest.raises(NonFiniteHeuristicError, match=rf"returned {bad} for state \("):
        learnheur.astar(grid, p, heuristic=BoundedHeuristic(h, 2.0), engine=engine)


def test_evaluate_rows_and_the_eps_one_identity(run):
    grid = learnheur.make("GridWorld-v0")
    res = evaluate(grid, {"phs": LearnedHeuristic(run)}, scenarios=6, seed=99, eps=[1, 2], progress=False)
    names = {(r["heuristic"], r["eps"]) for r in res["rows"]}
    assert names == {(n, e) for n in ("h_adm", "oracle", "phs") for e in (1.0, 2.0)}
    fields = {
        "heuristic",
        "eps",
        "expanded_total",
        "expanded_ratio_total",
        "expanded_ratio_mean",
        "cost_ratio_mean",
        "cost_ratio_max",
        "optimal_fraction",
        "time_search_s",
        "time_heuristic_s",
        "neural_astar_hmean",
    }
    assert all(fields <= set(r) for r in res["rows"])
    at1 = [r for r in res["rows"] if r["eps"] == 1.0]
    assert len({r["expanded_total"] for r in at1}) == 1
    oracle2 = next(r for r in res["rows"] if r["heuristic"] == "oracle" and r["eps"] == 2.0)
    assert oracle2["expanded_ratio_total"] < 1 and oracle2["cost_ratio_max"] == 1.0


def test_evaluate_fails_loudly_on_a_bound_violation(monkeypatch):
    from learnheur.heuristics import Heuristic

    class Unclipped(Heuristic):
        """A broken 'bounded' heuristic that passes an over-estimating value straight through."""

        def __init__(self, inner, eps):
            self.inner, self.eps = inner, eps

        def bind(self, domain, problem, direction="forward"):
            rng = np.random.default_rng(0)
            return lambda states: [0.0 if s == problem.goal else float(rng.uniform(0, 1000)) for s in states]

    monkeypatch.setattr(evaluate_mod, "BoundedHeuristic", Unclipped)
    grid = learnheur.make("GridWorld-v0", size=12, density=0.45)
    with pytest.raises(BoundViolation):
        evaluate(grid, {}, scenarios=40, seed=1, eps=[1.5], progress=False)


def test_oracle_is_exact(grid):
    p = grid.sample_problem(np.random.default_rng(1))
    values = OracleHeuristic().bind(grid, p)([p.start, p.goal])
    assert values == [learnheur.astar(grid, p).cost, 0.0]


def test_symmetrize_is_refused_for_a_per_state_model(run):
    with pytest.raises(ValueError, match="map-shaped"):
        LearnedHeuristic(run, symmetrize=True)


def test_astar_refuses_an_unbounded_learned_heuristic_and_bounds_it_with_eps(run):
    grid = learnheur.make("GridWorld-v0")
    p = grid.sample_problem(np.random.default_rng(11))
    h = LearnedHeuristic(run)
    with pytest.raises(ValueError, match=r"carries no guarantee: pass eps"):
        learnheur.astar(grid, p, h)
    opt = learnheur.astar(grid, p)
    via_eps = learnheur.astar(grid, p, h, eps=2.0)
    via_method = learnheur.astar(grid, p, h.bounded(2.0))
    via_class = learnheur.astar(grid, p, BoundedHeuristic(h, 2.0))
    assert (via_eps.path, via_eps.expanded) == (via_method.path, via_method.expanded)
    assert (via_eps.path, via_eps.expanded) == (via_class.path, via_class.expanded)
    assert via_eps.cost <= 2.0 * opt.cost
    raw = learnheur.astar(grid, p, h, eps=math.inf)  # on purpose: the raw values, no bound
    assert raw.found
    with pytest.raises(ValueError, match="eps must be"):
        learnheur.astar(grid, p, h, eps=0.5)
