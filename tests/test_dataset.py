"""Dataset generation: determinism, atomic shards, resumption, and the documented on-disk format."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import learnheur
import learnheur.data.generation as gen
from learnheur.data import DatasetError, generate, load_dataset
from learnheur.data.dataset import dataset_summary
from learnheur.explore import BackwardPHS, OptimalPath


def arrays_of(path):
    d = load_dataset(path)
    return d, {
        k: getattr(d, k)
        for k in ("problem_index", "start", "goal", "sample_problem", "state", "cost_to_go", "exact")
    }


def assert_same(a, b):
    (da, xa), (db, xb) = arrays_of(a), arrays_of(b)
    for k in xa:
        np.testing.assert_array_equal(xa[k], xb[k], err_msg=k)
    np.testing.assert_array_equal(da.context["occupancy"], db.context["occupancy"])
    assert da.manifest["dataset_id"] == db.manifest["dataset_id"]


@pytest.fixture
def small():
    return learnheur.make("GridWorld-v0", size=12)


def test_generation_is_deterministic_whatever_the_workers(tmp_path, small):
    generate(
        small,
        BackwardPHS(3.0),
        scenarios=23,
        seed=5,
        out=tmp_path / "a",
        workers=1,
        shard_size=4,
        progress=False,
    )
    generate(
        small,
        BackwardPHS(3.0),
        scenarios=23,
        seed=5,
        out=tmp_path / "b",
        workers=2,
        shard_size=4,
        progress=False,
    )
    assert_same(tmp_path / "a", tmp_path / "b")
    m = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert m["complete"] and m["num_shards"] == 6 and m["domain"]["id"] == "GridWorld-v0"
    assert m["explorer"] == {"name": "phs", "params": {"k_expl": 3.0, "include_open": True}}
    assert m["samples"] == sum(s["samples"] for s in m["shards"]) > 0
    assert 0 < m["exact_samples"] <= m["samples"]
    # the folder's summary, one shard at a time, is the loaded dataset's
    whole = load_dataset(tmp_path / "a").summary()
    streamed = dataset_summary(tmp_path / "a")
    assert streamed.pop("explorer_params") == whole.pop("explorer_params")
    assert streamed == pytest.approx(whole) and streamed["samples"] == m["samples"]


def test_samples_match_a_direct_exploration(tmp_path, small):
    generate(small, OptimalPath(), scenarios=5, seed=2, out=tmp_path, workers=1, progress=False)
    d = load_dataset(tmp_path)
    for i in range(5):
        p = small.sample_problem(gen.scenario_rng(2, i))
        x = OptimalPath().explore(small, p)
        rows = d.sample_problem == i
        assert small.array_to_states(d.state[rows]) == x.states
        np.testing.assert_array_equal(d.cost_to_go[rows], x.cost_to_go)
        np.testing.assert_array_equal(d.context["occupancy"][i], p.context["occupancy"])
        assert d.problem(i, small).start == p.start


def test_interrupted_generation_resumes_with_nothing_lost_or_duplicated(tmp_path, small, monkeypatch):
    generate(
        small,
        BackwardPHS(),
        scenarios=20,
        seed=1,
        out=tmp_path / "ref",
        workers=1,
        shard_size=3,
        progress=False,
    )
    real = gen._run_shard
    calls = []

    def flaky(domain, explorer, seed, lo, hi, path=None, origin=""):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(lo)
        return real(domain, explorer, seed, lo, hi, path, origin)

    monkeypatch.setattr(gen, "_run_shard", flaky)
    with pytest.raises(KeyboardInterrupt):
        generate(
            small,
            BackwardPHS(),
            scenarios=20,
            seed=1,
            out=tmp_path / "run",
            workers=1,
            shard_size=3,
            progress=False,
        )
    m = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert not m["complete"] and len(m["shards"]) == 3
    with pytest.raises(DatasetError, match="unfinished"):
        load_dataset(tmp_path / "run")
    monkeypatch.setattr(gen, "_run_shard", real)
    redo = []
    monkeypatch.setattr(gen, "_run_shard", lambda *a: redo.append(a[3]) or real(*a))
    generate(
        small,
        BackwardPHS(),
        scenarios=20,
        seed=1,
        out=tmp_path / "run",
        workers=1,
        shard_size=3,
        progress=False,
    )
    assert sorted(redo) == [9, 12, 15, 18]  # only the missing shards ran
    assert_same(tmp_path / "ref", tmp_path / "run")


def test_a_shard_written_before_the_manifest_is_adopted(tmp_path, small, monkeypatch):
    generate(
        small,
        BackwardPHS(),
        scenarios=8,
        seed=1,
        out=tmp_path / "ref",
        workers=1,
        shard_size=4,
        progress=False,
    )
    out = tmp_path / "d"
    generate(small, BackwardPHS(), scenarios=8, seed=1, out=out, workers=1, shard_size=4, progress=False)
    m = json.loads((out / "manifest.json").read_text())
    m["shards"] = m["shards"][:1]
    m["complete"] = False
    (out / "manifest.json").write_text(json.dumps(m))
    (out / ".shard-00009.npz.abc.tmp").write_bytes(b"half a file")
    ran = []
    real = gen._run_shard
    monkeypatch.setattr(gen, "_run_shard", lambda *a: ran.append(a[3]) or real(*a))
    generate(small, BackwardPHS(), scenarios=8, seed=1, out=out, workers=1, shard_size=4, progress=False)
    assert ran == []  # the orphan shard was adopted, not recomputed
    assert not list(out.glob("*.tmp"))
    assert_same(out, tmp_path / "ref")
    assert load_dataset(out).num_problems == 8


def test_sigkill_mid_generation_then_resume(tmp_path):
    """A real crash: kill -9 the CLI while it writes, run it again, compare with an uninterrupted run."""
    args = [
        "generate",
        "--size",
        "64",
        "--scenarios",
        "200",
        "--shard-size",
        "2",
        "--workers",
        "1",
        "--quiet",
        "--seed",
        "3",
    ]
    cmd = [sys.executable, "-m", "learnheur.cli", *args]
    proc = subprocess.Popen([*cmd, "--out", str(tmp_path / "crash")], stdout=subprocess.DEVNULL)
    manifest = tmp_path / "crash" / "manifest.json"
    deadline = time.time() + 60
    while time.time() < deadline:
        if manifest.exists() and len(json.loads(manifest.read_text())["shards"]) >= 3:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed = json.loads(manifest.read_text())
    assert not killed["complete"] and len(killed["shards"]) >= 3  # it really died mid-way
    subprocess.run([*cmd, "--out", str(tmp_path / "crash")], check=True, stdout=subprocess.DEVNULL)
    subprocess.run([*cmd, "--out", str(tmp_path / "clean")], check=True, stdout=subprocess.DEVNULL)
    assert_same(tmp_path / "crash", tmp_path / "clean")


def test_another_configuration_in_the_same_folder_is_refused(tmp_path, small):
    generate(small, BackwardPHS(), scenarios=4, seed=1, out=tmp_path, workers=1, progress=False)
    with pytest.raises(DatasetError, match="explorer"):
        generate(small, OptimalPath(), scenarios=4, seed=1, out=tmp_path, workers=1, progress=False)
    with pytest.raises(DatasetError, match="seed"):
        generate(small, BackwardPHS(), scenarios=4, seed=2, out=tmp_path, workers=1, progress=False)


def test_corrupt_shard_is_detected(tmp_path, small):
    generate(small, BackwardPHS(), scenarios=4, seed=1, out=tmp_path, workers=1, progress=False)
    shard = tmp_path / "shard-00000.npz"
    data = bytearray(shard.read_bytes())
    data[-10] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="checksum"):
        load_dataset(tmp_path)


def test_not_a_dataset(tmp_path):
    with pytest.raises(DatasetError, match="no manifest"):
        load_dataset(tmp_path)


def test_documented_format_reads_with_numpy_alone(tmp_path, small):
    generate(small, BackwardPHS(), scenarios=6, seed=1, out=tmp_path, workers=1, shard_size=4, progress=False)
    m = json.loads((tmp_path / "manifest.json").read_text())
    total = 0
    for shard in m["shards"]:
        z = np.load(tmp_path / shard["file"])
        maps = z["context.occupancy"][z["sample_problem"]]
        rows, cols = z["state"].T
        assert not maps[np.arange(len(rows)), rows, cols].any()  # every labelled state is free
        goal_rows = z["goal"][z["sample_problem"]]
        at_goal = (z["state"] == goal_rows).all(axis=1)
        assert (z["cost_to_go"][at_goal] == 0).all() and at_goal.sum() == len(z["problem_index"])
        total += len(z["cost_to_go"])
    assert total == m["samples"]


def test_select_problems_splits_by_scenario(tmp_path, small):
    generate(small, BackwardPHS(), scenarios=10, seed=1, out=tmp_path, workers=1, progress=False)
    d = load_dataset(tmp_path)
    a, b = d.select_problems(np.arange(0, 7)), d.select_problems(np.arange(7, 10))
    assert len(a) + len(b) == len(d) and a.num_problems == 7 and b.num_problems == 3
    assert set(a.problem_index) | set(b.problem_index) == set(range(10))
    np.testing.assert_array_equal(b.cost_to_go, d.cost_to_go[d.sample_problem >= 7])


def test_no_stray_files_after_generation(tmp_path, small):
    generate(small, BackwardPHS(), scenarios=5, seed=1, out=tmp_path, workers=2, shard_size=2, progress=False)
    assert sorted(os.listdir(tmp_path)) == [
        "manifest.json",
        "shard-00000.npz",
        "shard-00001.npz",
        "shard-00002.npz",
    ]


def test_generation_over_a_dask_cluster_matches_one_process(tmp_path, small):
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    )
    with cluster, distributed.Client(cluster) as client:
        generate(
            small,
            BackwardPHS(),
            scenarios=9,
            seed=4,
            out=tmp_path / "dask",
            shard_size=2,
            executor=client.get_executor(),
            progress=False,
        )
    generate(
        small,
        BackwardPHS(),
        scenarios=9,
        seed=4,
        out=tmp_path / "one",
        shard_size=2,
        workers=1,
        progress=False,
    )
    assert_same(tmp_path / "dask", tmp_path / "one")


def _dataset(tmp_path, small, **kw):
    out = tmp_path / "d"
    generate(
        small, BackwardPHS(), scenarios=8, seed=1, out=out, workers=1, shard_size=4, progress=False, **kw
    )
    return out


def _edit_manifest(out, change):
    m = json.loads((out / "manifest.json").read_text())
    change(m)
    (out / "manifest.json").write_text(json.dumps(m))


def test_a_missing_shard_is_named(tmp_path, small):
    out = _dataset(tmp_path, small)
    (out / "shard-00001.npz").unlink()
    with pytest.raises(DatasetError, match=r"shard-00001\.npz: shard listed in the manifest is missing"):
        load_dataset(out)


def test_a_manifest_of_another_format_version_is_refused(tmp_path, small):
    out = _dataset(tmp_path, small)
    _edit_manifest(out, lambda m: m.update(format_version=7))
    with pytest.raises(DatasetError, match="format version 7 .this learnheur reads 1"):
        load_dataset(out)


def test_a_manifest_with_no_shards_is_refused(tmp_path, small):
    out = _dataset(tmp_path, small)
    _edit_manifest(out, lambda m: m.update(shards=[]))
    with pytest.raises(DatasetError, match="has no shards"):
        load_dataset(out)


def test_a_shard_lacking_an_array_is_named(tmp_path, small):
    out = _dataset(tmp_path, small)
    shard = out / "shard-00000.npz"
    with np.load(shard) as z:
        arrays = {k: z[k] for k in z.files if k != "cost_to_go"}
    np.savez_compressed(shard, **arrays)
    with pytest.raises(DatasetError, match=r"shard-00000\.npz: shard lacks the array\(s\) cost_to_go"):
        load_dataset(out, verify=False)  # the checksum would catch it first; the array check too


def test_verify_false_skips_checksums_and_verify_true_catches_them(tmp_path, small):
    out = _dataset(tmp_path, small)
    _edit_manifest(out, lambda m: m["shards"][0].update(sha256="0" * 64))
    with pytest.raises(DatasetError, match="checksum differs"):
        load_dataset(out)
    assert load_dataset(out, verify=False).num_problems == 8


def test_an_unfinished_dataset_loads_only_with_allow_incomplete(tmp_path, small):
    out = _dataset(tmp_path, small)
    _edit_manifest(out, lambda m: m.update(complete=False, shards=m["shards"][:1]))
    with pytest.raises(DatasetError, match=r"generation is unfinished \(1/2 shards\)"):
        load_dataset(out)
    assert load_dataset(out, allow_incomplete=True).num_problems == 4


def test_an_orphan_shard_of_another_seed_is_never_adopted(tmp_path, small):
    other = tmp_path / "other"
    generate(small, BackwardPHS(), scenarios=8, seed=2, out=other, workers=1, shard_size=4, progress=False)
    out = _dataset(tmp_path, small)
    ref = load_dataset(out)
    # the manifest lost shard 1, and a shard of seed 2 (same scenario numbers) sits in its place
    _edit_manifest(out, lambda m: m.update(complete=False, shards=m["shards"][:1]))
    (out / "shard-00001.npz").write_bytes((other / "shard-00001.npz").read_bytes())
    generate(small, BackwardPHS(), scenarios=8, seed=1, out=out, workers=1, shard_size=4, progress=False)
    again = load_dataset(out)
    np.testing.assert_array_equal(again.cost_to_go, ref.cost_to_go)  # recomputed for seed 1
    np.testing.assert_array_equal(again.context["occupancy"], ref.context["occupancy"])


def test_a_resumed_job_estimates_its_time_left_from_its_own_rate(monkeypatch):
    import io

    import learnheur._progress as progress

    clock = iter([0.0, 0.0, 10.0, 20.0, 20.0])
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    out = io.StringIO()
    with progress.Progress(100, "generate", stream=out) as bar:
        bar.resume(80)  # done before: 80 of 100 at once, no rate yet
        bar.update(10)  # 10 in 10 s: the 10 left take 10 s more, not 1 s
    lines = out.getvalue().splitlines()
    assert "80/100" in lines[0] and "eta     ?" in lines[0]
    assert "90/100" in lines[1] and "eta    10s" in lines[1]
