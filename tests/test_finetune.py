"""Fine-tuning: a run can start from a trained model (a shipped one included) on other maps."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

import learnheur  # noqa: E402
from learnheur.data import generate  # noqa: E402
from learnheur.explore import BackwardPHS  # noqa: E402
from learnheur.models import CheckpointError, TrainConfig, train  # noqa: E402
from learnheur.models.checkpoint import load_checkpoint  # noqa: E402


@pytest.fixture(scope="module")
def rooms_data(tmp_path_factory):
    """A user's own maps: rooms and doors, 40x40 (the shipped model saw random 30x30 maps)."""
    out = tmp_path_factory.mktemp("ft") / "data"
    generate(
        learnheur.make("GridWorld-v0", size=40, family="rooms"),
        BackwardPHS(),
        scenarios=6,
        seed=3,
        out=out,
        progress=False,
    )
    return out


def test_fine_tuning_starts_from_the_shipped_weights(rooms_data, tmp_path):
    cfg = TrainConfig(init="pretrained:gridworld-4", steps=2, batch_size=2, lr=1e-12, calibrate=False)
    train(rooms_data, tmp_path / "run", cfg, progress=False)
    tuned = load_checkpoint(tmp_path / "run")
    shipped = load_checkpoint(learnheur.pretrained.path("gridworld-4"))
    meta = tuned["metadata"]
    assert meta["init"]["from"] == "pretrained:gridworld-4" and len(meta["init"]["model_sha256"]) == 64
    assert (
        meta["model"]["name"] == "field-unet"
        and meta["model"]["params"] == shipped["metadata"]["model"]["params"]
    )
    for name, w in shipped["model"].items():  # lr 1e-12: the weights are the shipped ones
        if w.dtype.is_floating_point and "running_" not in name:  # batch statistics move with any lr
            assert torch.allclose(tuned["model"][name], w, atol=1e-6), name
    h = learnheur.heuristics.LearnedHeuristic(tmp_path / "run", inflation=1.0)
    grid = learnheur.make("GridWorld-v0", size=40, family="rooms")
    p = grid.sample_problem(__import__("numpy").random.default_rng(0))
    assert learnheur.astar(grid, p, h, eps=2).cost <= 2 * learnheur.astar(grid, p).cost


def test_fine_tuning_refuses_another_model_or_domain(rooms_data, tmp_path):
    with pytest.raises(CheckpointError, match="not a paper-cnn"):
        train(
            rooms_data,
            tmp_path / "a",
            TrainConfig(init="pretrained:gridworld-4", model="paper-cnn", steps=1),
            progress=False,
        )
    with pytest.raises(CheckpointError, match="DoubleIntegrator-v0"):
        train(
            rooms_data,
            tmp_path / "b",
            TrainConfig(init="pretrained:double-integrator-30", steps=1),
            progress=False,
        )
    with pytest.raises(ValueError, match="no pretrained model"):
        train(rooms_data, tmp_path / "c", TrainConfig(init="pretrained:nope", steps=1), progress=False)
