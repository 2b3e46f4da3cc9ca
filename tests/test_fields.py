"""The compact training data of map-shaped models equals the dense fields it replaces.

Reference: every sample row loaded at once (``load_dataset``) and written into dense ``(P, V, H, W)``
target and mask arrays, as training did before the labels were read shard by shard."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import learnheur
import learnheur.data.fields as fields
from learnheur.data import generate, load_dataset
from learnheur.data.dataset import iter_shards
from learnheur.data.fields import FieldInputs, FieldLabels, load_field_data
from learnheur.explore import BackwardDijkstra, BackwardPHS

DOMAINS = {
    "DoubleIntegrator-v0": (dict(size=10, density=0.2), BackwardPHS(2.0)),
    "Highway-v0": (dict(goal_distance=30, horizon=12, max_speed=5, lanes=2), BackwardDijkstra()),
    "GridWorld-v0": (dict(size=12), BackwardPHS(3.0)),
}


@pytest.fixture(scope="module", params=sorted(DOMAINS))
def case(request, tmp_path_factory):
    params, explorer = DOMAINS[request.param]
    domain = learnheur.make(request.param, **params)
    out = tmp_path_factory.mktemp("fields") / request.param
    generate(domain, explorer, scenarios=7, seed=11, out=out, workers=1, shard_size=3, progress=False)
    return domain, out


def _dense_reference(domain, data, exact_only):
    _, base = domain.field_inputs(data.context, data.goal)
    target = np.zeros(base.shape, np.float32)
    mask = np.zeros(base.shape, bool)
    rows = np.flatnonzero(data.exact) if exact_only else np.arange(len(data))
    slot, r, c = domain.field_index(data.state[rows])
    inside = slot >= 0
    p = data.sample_problem[rows][inside]
    target[p, slot[inside], r[inside], c[inside]] = data.cost_to_go[rows][inside]
    mask[p, slot[inside], r[inside], c[inside]] = True
    return target, mask


@pytest.mark.parametrize("exact_only", [False, True])
def test_labels_read_shard_by_shard_equal_the_dense_fields(case, exact_only):
    domain, out = case
    data = load_dataset(out)
    problems, inputs, labels = load_field_data(out, domain, exact_only=exact_only)
    assert len(problems) == 0 and problems.num_problems == data.num_problems == labels.num_problems == 7
    np.testing.assert_array_equal(problems.goal, data.goal)
    target, mask = _dense_reference(domain, data, exact_only)
    rows = np.arange(data.num_problems)
    got_t, got_m = labels.dense(rows)
    np.testing.assert_array_equal(got_m, mask)
    np.testing.assert_array_equal(got_t, target)
    assert len(labels) == int(mask.sum()) == labels.count(rows)
    assert sorted(labels.values(rows)) == sorted(target[mask])
    # a subset of problems, in any order, is the same rows of the dense arrays
    pick = np.array([5, 0, 3])
    t, m = labels.dense(pick)
    np.testing.assert_array_equal(t, target[pick])
    np.testing.assert_array_equal(m, mask[pick])
    # the inputs, whatever their storage, are exactly the domain's
    x, base = inputs.batch(rows)
    want_x, want_base = domain.field_inputs(data.context, data.goal)
    np.testing.assert_array_equal(x, want_x)
    np.testing.assert_array_equal(base, want_base)
    assert x.dtype == base.dtype == np.float32


def test_double_integrator_inputs_are_held_as_float16():
    """Its inputs and bounds are step counts and their power-of-two scalings: float16 holds them."""
    di = learnheur.make("DoubleIntegrator-v0", size=16, max_speed=3)
    rng = np.random.default_rng(0)
    problems = [di.sample_problem(rng) for _ in range(4)]
    ctx = {"occupancy": np.stack([p.context["occupancy"] for p in problems])}
    goal = di.states_to_array([p.goal for p in problems])
    inputs = FieldInputs.compute(di, ctx, goal)
    assert inputs.x.dtype == inputs.base.dtype == np.float16
    x, base = inputs.batch(np.arange(4))
    want_x, want_base = di.field_inputs(ctx, goal)
    np.testing.assert_array_equal(x, want_x)
    np.testing.assert_array_equal(base, want_base)


class _Inputs:
    """field_inputs whose second chunk holds a value float16 cannot hold exactly."""

    def field_inputs(self, context, goal):
        n = len(goal)
        x = np.ones((n, 1, 2, 2), np.float32) * goal[:, :1, None, None]
        base = np.ones((n, 1, 2, 2), np.float32) * 2.0
        base[goal[:, 0] == 3] = 0.1
        return x, base


def test_inputs_fall_back_to_float32_when_float16_would_round(monkeypatch):
    monkeypatch.setattr(fields, "CHUNK", 2)
    goal = np.arange(6)[:, None]
    inputs = FieldInputs.compute(_Inputs(), {}, goal)
    assert inputs.x.dtype == np.float16 and inputs.base.dtype == np.float32
    x, base = inputs.batch(np.arange(6))
    want_x, want_base = _Inputs().field_inputs({}, goal)
    np.testing.assert_array_equal(x, want_x)
    np.testing.assert_array_equal(base, want_base)


def test_shards_in_order_make_the_whole_dataset(case):
    _, out = case
    data = load_dataset(out)
    starts, n = [], 0
    for first, shard in iter_shards(out):
        assert first == n
        starts.append(shard.start)
        np.testing.assert_array_equal(shard.goal, data.goal[first : first + shard.num_problems])
        n += shard.num_problems
    np.testing.assert_array_equal(np.concatenate(starts), data.start)
    light = load_dataset(out, samples=False)
    assert len(light) == 0 and light.num_problems == data.num_problems
    for k, v in data.context.items():
        np.testing.assert_array_equal(light.context[k], v)


def test_a_field_too_large_for_int32_positions_is_refused(case):
    domain, _ = case
    with pytest.raises(ValueError, match="int32"):
        FieldLabels.from_parts(domain, (2**16, 2**8, 2**8), [], exact_only=False)


def test_gathered_labels_are_the_dense_fields_labels(case):
    domain, out = case
    _, _, labels = load_field_data(out, domain, exact_only=False)
    rows = np.array([4, 1, 6])
    which, pos, value = labels.gather(rows)
    target, mask = labels.dense(rows)
    flat_t, flat_m = target.reshape(len(rows), -1), mask.reshape(len(rows), -1)
    assert flat_m[which, pos].all() and len(pos) == int(mask.sum())
    np.testing.assert_array_equal(flat_t[which, pos], value)


def test_the_loss_read_at_the_labels_is_the_dense_loss_under_every_symmetry(case):
    """Training turns the inputs and turns the prediction back; against turning the labels and
    their mask too (the dense form), for each element of the domain's symmetry group."""
    import torch

    from learnheur.domain import D4
    from learnheur.models.losses import asymmetric_loss
    from learnheur.models.training import _FieldTask
    from learnheur.models.zoo import build_model

    domain, out = case
    _, inputs, labels = load_field_data(out, domain, exact_only=False)
    task = _FieldTask(domain, inputs, labels, augment=True)
    torch.manual_seed(0)
    model = build_model("field-cnn", _FieldTask.input_shape(domain), scale=task.scale).eval()
    group = {"d4": len(D4), "mirror": 2, None: 1}[domain.specs.field_symmetry]
    idx = np.array([0, 3, 5])
    for element in range(group):
        x, base, target, mask = task.arrays(idx)
        if element and domain.specs.field_symmetry == "mirror":
            x = domain.mirror_fields(x, "input")
            base, target, mask = (domain.mirror_fields(v, "field") for v in (base, target, mask))
        elif element:
            x = domain.turn_fields(x, element, "input")
            base, target, mask = (domain.turn_fields(v, element, "field") for v in (base, target, mask))
        with torch.no_grad():
            dense = asymmetric_loss(model(x, base)[mask] / task.scale, target[mask] / task.scale, -2.5)
            got = task.loss(
                model, (idx, element), task.scale, -2.5, torch.device("cpu"), torch.contiguous_format
            )
        assert float(got) == pytest.approx(float(dense), rel=1e-5)


def test_a_state_labelled_twice_keeps_its_later_label(case):
    import dataclasses

    domain, out = case
    data = load_dataset(out)
    i = 0
    twice = dataclasses.replace(
        data,
        sample_problem=np.append(data.sample_problem, data.sample_problem[i]),
        state=np.concatenate([data.state, data.state[i : i + 1]]),
        cost_to_go=np.append(data.cost_to_go, data.cost_to_go[i] + 100.0),
        exact=np.append(data.exact, data.exact[i]),
    )
    _, inputs, once = load_field_data(out, domain, exact_only=False)
    labels = FieldLabels.from_parts(domain, inputs.field_shape, [twice], exact_only=False)
    assert len(labels) == len(once)
    target, _ = labels.dense(np.arange(data.num_problems))
    slot, r, c = domain.field_index(data.state[i : i + 1])
    if slot[0] >= 0:
        assert target[data.sample_problem[i], slot[0], r[0], c[0]] == np.float32(data.cost_to_go[i] + 100.0)


@given(
    st.lists(st.lists(st.integers(0, 40), max_size=12), min_size=1, max_size=6),
    st.sampled_from([41, 2000]),  # a count over the positions, and the sorting branch (few labels)
)
def test_labels_twice_finds_a_position_labelled_twice_within_a_problem(problems, size):
    flat = np.array([x for p in problems for x in p], dtype=np.int32)
    count = np.array([len(p) for p in problems])
    expected = any(len(set(p)) < len(p) for p in problems)  # across problems a position may repeat
    assert fields._labels_twice(flat, count, size) == expected


@given(st.lists(st.integers(0, 5), max_size=8), st.lists(st.integers(0, 4), min_size=6, max_size=6))
def test_values_are_the_labels_gather_returns(rows, counts):
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    n = int(offsets[-1])
    labels = FieldLabels((1, 3, 3), offsets, np.arange(n, dtype=np.int32) % 9, np.arange(n, dtype=np.float32))
    got = labels.values(np.array(rows, dtype=np.int64))
    assert got.dtype == np.float32 and np.array_equal(got, labels.gather(np.array(rows, dtype=np.int64))[2])
