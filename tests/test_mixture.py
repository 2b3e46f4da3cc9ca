"""One map-shaped model trained on several datasets (map sizes, families) at once."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from test_field_model import TINY  # noqa: E402  (the tiny map-shaped run, no preset choices)

import learnheur  # noqa: E402
from learnheur.data.generation import generate  # noqa: E402
from learnheur.explore import BackwardPHS  # noqa: E402
from learnheur.models.checkpoint import CheckpointError  # noqa: E402
from learnheur.models.training import TrainConfig, _FieldMix, _FieldTask, train  # noqa: E402


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("mix")
    made = {}
    for name, domain, n in (
        ("small", learnheur.make("GridWorld-v0", size=12, density=0.25), 16),
        ("large", learnheur.make("GridWorld-v0", size=24, density=0.2, family="rooms"), 8),
        ("eight", learnheur.make("GridWorld-v0", size=12, connectivity=8), 4),
        ("di", learnheur.make("DoubleIntegrator-v0", size=12), 3),
    ):
        generate(domain, BackwardPHS(2.0), scenarios=n, seed=5, out=root / name, workers=1, progress=False)
        made[name] = root / name
    return made


def _mix(datasets):
    from learnheur.data.fields import load_field_data

    parts = []
    for name in ("small", "large"):
        m = json.loads((datasets[name] / "manifest.json").read_text())["domain"]
        domain = learnheur.make(m["id"], **m["params"])
        _, inputs, labels = load_field_data(datasets[name], domain, exact_only=False)
        parts.append(_FieldTask(domain, inputs, labels))
    return _FieldMix(parts)


def test_batches_hold_equal_cells_and_every_problem_is_drawn_about_equally(datasets):
    mix = _mix(datasets)
    assert mix.cells == [144, 576] and mix.batch_sizes(8) == [8, 2]
    assert mix.problems == 24 and len(mix) == sum(len(t) for t in mix.parts)
    seen = [np.zeros(16), np.zeros(8)]
    for step in range(4000):
        part, (idx, element) = mix.draw(np.random.default_rng([0, step]), 8)
        assert len(idx) == (8, 2)[part] and element == 0
        np.add.at(seen[part], idx, 1)
    per_problem = np.concatenate(seen) / 4000
    assert per_problem.min() > 0.75 * per_problem.mean() and per_problem.max() < 1.25 * per_problem.mean()


def test_the_mixed_loss_is_its_parts_loss_and_the_test_set_covers_every_part(datasets):
    from learnheur.models.zoo import build_model

    mix = _mix(datasets)
    torch.manual_seed(0)
    model = build_model("field-cnn", _FieldTask.input_shape(mix.parts[0].domain), scale=mix.scale).eval()
    dev, fmt = torch.device("cpu"), torch.contiguous_format
    with torch.no_grad():
        for i, part in enumerate(mix.parts):
            batch = (np.array([0, 1]), 0)
            assert float(mix.loss(model, (i, batch), mix.scale, -2.5, dev, fmt)) == float(
                part.loss(model, batch, part.scale, -2.5, dev, fmt)  # in its own scale
            )
        test = mix.test_set(0, 12)
        pred, y = mix.predict(model, test, mix.scale, dev, fmt)
    assert [len(t[0]) for t in test[0]] == [8, 4]  # 12 shared as 16 : 8
    # the same labels (a part's predict reads them in field order, its test set in label order)
    assert torch.equal(y.sort().values, test[1].sort().values) and pred.shape == y.shape
    assert np.isclose(mix.scale, np.concatenate([t.y for t in mix.parts]).mean())


def test_a_run_on_two_datasets_records_both_resumes_and_serves_both_sizes(datasets, tmp_path):
    from learnheur.heuristics import LearnedHeuristic

    pair = [datasets["small"], datasets["large"]]
    s = train(pair, tmp_path / "r", TrainConfig(**TINY), progress=False)
    assert [d["path"] for d in s["dataset"]] == [str(p) for p in pair]
    assert s["train_problems"] + s["test_problems"] == 24 and s["steps"] == 6
    assert np.isfinite(s["final"]["test_loss"])
    again = train(pair, tmp_path / "r", TrainConfig(**TINY), progress=False)  # finished: nothing to do
    assert again["steps"] == 6
    with pytest.raises(CheckpointError, match="another configuration or dataset"):
        train(pair[::-1], tmp_path / "r", TrainConfig(**TINY), progress=False)
    h = LearnedHeuristic(tmp_path / "r")
    for size in (12, 24):
        grid = learnheur.make("GridWorld-v0", size=size)
        p = grid.sample_problem(np.random.default_rng(1))
        r = learnheur.astar(grid, p, h, eps=2)
        assert r.status == "found" and h.field(grid, p).shape == (1, size, size)


@pytest.mark.parametrize(
    "names, match",
    [
        (("small", "eight"), "connectivity"),
        (("small", "di"), "domain 'GridWorld-v0' vs 'DoubleIntegrator-v0'"),
    ],
)
def test_datasets_that_cannot_share_a_model_are_refused_naming_what_differs(datasets, tmp_path, names, match):
    with pytest.raises(ValueError, match="cannot train with") as info:
        train([datasets[n] for n in names], tmp_path / "r", TrainConfig(**TINY), progress=False)
    assert match in str(info.value)


def test_several_datasets_need_a_map_shaped_model_and_no_separate_test_set(datasets, tmp_path):
    pair = [datasets["small"], datasets["large"]]
    with pytest.raises(ValueError, match="map-shaped models only"):
        train(pair, tmp_path / "a", TrainConfig(**dict(TINY, model="paper-cnn")), progress=False)
    with pytest.raises(ValueError, match="data_test serves one"):
        train(pair, tmp_path / "b", TrainConfig(**TINY), data_test=datasets["small"], progress=False)
    with pytest.raises(ValueError, match="at least one"):
        train([], tmp_path / "c", TrainConfig(**TINY), progress=False)


def test_the_cli_takes_data_twice(datasets, tmp_path):
    from learnheur.cli import main

    args = [
        "train",
        "--data",
        str(datasets["small"]),
        "--data",
        str(datasets["large"]),
        "--model",
        "field-cnn",
    ]
    args += ["--steps", "2", "--batch-size", "2", "--eval-every", "2", "--no-calibrate", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "r")]) == 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert len(summary["dataset"]) == 2
