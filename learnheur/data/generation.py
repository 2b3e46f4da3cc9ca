"""Dataset generation over any :class:`concurrent.futures.Executor`, resumable and deterministic.

Scenario ``i`` is drawn with ``numpy.random.default_rng([seed, i])``, so the dataset depends on the
seed alone, never on the number of workers or the order in which shards finish. Shards are fixed
ranges of scenarios, written atomically as they complete, and the manifest is rewritten (atomically)
after each one: an interrupted run loses at most the shards in flight, and running the same command
again finishes the dataset without recomputing or duplicating anything.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime
import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

import learnheur
from learnheur._io import file_sha256, write_json_atomic
from learnheur._progress import Progress
from learnheur.data.dataset import (
    FORMAT,
    FORMAT_VERSION,
    ORIGIN,
    DatasetError,
    load_manifest,
    pack_shard,
    write_shard,
)
from learnheur.domain import Domain
from learnheur.explore.explorers import Explorer
from learnheur.registry import make

__all__ = ["generate", "scenario_rng"]


def scenario_rng(seed: int, index: int) -> np.random.Generator:
    """The generator that draws scenario ``index`` of a dataset seeded with ``seed``."""
    return np.random.default_rng([int(seed), int(index)])


def _shard_name(i: int) -> str:
    return f"shard-{i:05d}.npz"


def _run_shard(
    domain: Domain,
    explorer: Explorer,
    seed: int,
    lo: int,
    hi: int,
    path: str | None = None,
    origin: str = "",
) -> tuple[dict[str, np.ndarray] | None, float, str | None, dict[str, Any] | None]:
    """Worker task: draw and explore scenarios ``[lo, hi)``.

    With ``path`` the worker writes the shard itself (atomically) and returns ``(None, seconds,
    sha256, summary)``, so compression runs in parallel and no arrays travel back; without it
    (a remote executor that may not share the file system) it returns ``(arrays, seconds, None, None)``.
    """
    t0 = time.perf_counter()
    explorations = [
        explorer.explore(domain, domain.sample_problem(scenario_rng(seed, i))) for i in range(lo, hi)
    ]
    arrays = pack_shard(domain, list(range(lo, hi)), explorations)
    arrays[ORIGIN] = np.array(origin)  # which configuration made the shard (checked before adopting it)
    seconds = time.perf_counter() - t0
    if path is None:
        return arrays, seconds, None, None
    sha = write_shard(Path(path), arrays)
    return None, seconds, sha, _summary(arrays)


def _config(domain: Domain, explorer: Explorer, scenarios: int, seed: int, shard_size: int) -> dict[str, Any]:
    return {
        "domain": {"id": domain.id, "params": domain.params()},
        "explorer": {"name": explorer.name, "params": explorer.params()},
        "scenarios": int(scenarios),
        "seed": int(seed),
        "shard_size": int(shard_size),
    }


def _origin(config: dict[str, Any]) -> str:
    """The digest of a dataset configuration that every shard carries."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()


def _totals(manifest: dict[str, Any]) -> None:
    shards = manifest["shards"]
    manifest["samples"] = sum(s["samples"] for s in shards)
    manifest["exact_samples"] = sum(s["exact_samples"] for s in shards)
    manifest["problems_done"] = sum(s["problems"] for s in shards)


def generate(
    domain: Domain | str,
    explorer: Explorer,
    *,
    scenarios: int,
    seed: int,
    out: str | os.PathLike,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    shard_size: int = 32,
    progress: bool = True,
) -> dict[str, Any]:
    """Explore ``scenarios`` sampled problems and write the samples to the dataset folder ``out``.

    Parameters
    ----------
    domain
        A domain made by :func:`learnheur.make`, or its id.
    explorer
        :class:`~learnheur.explore.BackwardPHS`, :class:`~learnheur.explore.OptimalPath`, ...
    scenarios, seed
        How many problems, and the seed they are drawn from (``k_scen`` in the paper).
    executor
        Where shards run: any ``concurrent.futures.Executor`` (a ``dask.distributed`` client's
        ``get_executor()`` spreads them over a cluster). By default a process pool of ``workers``
        processes (``os.cpu_count()``), or the calling process when ``workers == 1``.
    shard_size
        Scenarios per shard (the unit of work, of atomic writes and of resumption).

    Returns
    -------
    dict
        The manifest, as written to ``out/manifest.json``.

    Raises
    ------
    DatasetError
        If ``out`` holds a dataset of another configuration.
    """
    if isinstance(domain, str):
        domain = make(domain)
    if domain.id is None:
        raise ValueError(
            "generate needs a domain made with learnheur.make(id, ...): its id goes into the manifest"
        )
    if scenarios < 1:
        raise ValueError(f"scenarios must be >= 1, got {scenarios}")
    if shard_size < 1:
        raise ValueError(f"shard_size must be >= 1, got {shard_size}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = _config(domain, explorer, scenarios, seed, shard_size)
    # Round-trip through JSON so that comparison with a stored manifest is exact (tuples vs lists).
    config = json.loads(json.dumps(config))
    num_shards = -(-scenarios // shard_size)

    manifest_path = out / "manifest.json"
    if manifest_path.exists():
        manifest = load_manifest(out)
        old = {k: manifest.get(k) for k in config}
        if old != config:
            diff = [k for k in config if old[k] != config[k]]
            raise DatasetError(
                f"{out} already holds a dataset with another {', '.join(diff)}: "
                f"{ {k: old[k] for k in diff} } vs { {k: config[k] for k in diff} }; use another --out"
            )
    else:
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "learnheur_version": learnheur.__version__,
            **config,
            "num_shards": num_shards,
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "complete": False,
            "shards": [],
        }
    for stale in out.glob(".shard-*.tmp"):  # temporaries of an interrupted write
        stale.unlink()

    done = {s["index"] for s in manifest["shards"]}
    # A shard renamed into place just before a crash, but not yet in the manifest: adopt it if sound.
    for i in range(num_shards):
        f = out / _shard_name(i)
        if i not in done and f.exists():
            entry = _adopt(f, i, shard_size, scenarios, _origin(config))
            if entry is not None:
                manifest["shards"].append(entry)
                done.add(i)
    pending = [i for i in range(num_shards) if i not in done]

    def record(i: int, result) -> None:
        arrays, seconds, sha, summary = result
        f = out / _shard_name(i)
        if arrays is not None:  # a remote worker sent the arrays: write them here
            sha = write_shard(f, arrays)
            summary = _summary(arrays)
        manifest["shards"].append(_entry(i, f.name, summary, sha, seconds))
        manifest["shards"].sort(key=lambda e: e["index"])
        _totals(manifest)
        write_json_atomic(manifest_path, manifest)

    _totals(manifest)
    write_json_atomic(manifest_path, manifest)
    bounds = {i: (i * shard_size, min((i + 1) * shard_size, scenarios)) for i in pending}
    origin = _origin(config)
    desc = f"{explorer.name} {domain.id}"
    with Progress(num_shards, desc, enabled=progress, unit=" shards") as bar:
        bar.resume(len(done), postfix=f"{manifest['samples']} samples")
        if workers == 1 and executor is None:
            for i in pending:
                record(i, _run_shard(domain, explorer, seed, *bounds[i], str(out / _shard_name(i)), origin))
                bar.update(1, postfix=f"{manifest['samples']} samples")
        else:
            own = executor is None
            ex = cf.ProcessPoolExecutor(max_workers=workers) if own else executor
            try:
                # A local pool writes its shards itself (in parallel); a user's executor may run on
                # machines without this file system, so its workers send the arrays back.
                futures = {
                    ex.submit(
                        _run_shard,
                        domain,
                        explorer,
                        seed,
                        *bounds[i],
                        str(out / _shard_name(i)) if own else None,
                        origin,
                    ): i
                    for i in pending
                }
                try:
                    for fut in cf.as_completed(futures):
                        record(futures[fut], fut.result())
                        bar.update(1, postfix=f"{manifest['samples']} samples")
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
            finally:
                if own:
                    ex.shutdown(wait=True, cancel_futures=True)

    manifest["complete"] = True
    manifest["dataset_id"] = _dataset_id(manifest)
    write_json_atomic(manifest_path, manifest)
    return manifest


def _summary(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """What the manifest records of a shard's arrays."""
    pi = arrays["problem_index"]
    return {
        "scenarios": [int(pi[0]), int(pi[-1]) + 1] if len(pi) else [0, 0],
        "problems": int(len(pi)),
        "samples": int(len(arrays["cost_to_go"])),
        "exact_samples": int(arrays["exact"].sum()),
    }


def _entry(i: int, name: str, summary: dict[str, Any], sha: str, seconds: float | None) -> dict[str, Any]:
    return {
        "index": i,
        "file": name,
        **summary,
        "seconds": None if seconds is None else round(seconds, 4),
        "sha256": sha,
    }


def _adopt(f: Path, i: int, shard_size: int, scenarios: int, origin: str) -> dict[str, Any] | None:
    """A shard file found where no manifest entry lists it: adopted only if this configuration made it
    (same domain, explorer, seed and sizes) and it holds the expected scenarios, else deleted."""
    lo, hi = i * shard_size, min((i + 1) * shard_size, scenarios)
    try:
        with np.load(f) as z:
            arrays = {k: z[k] for k in ("problem_index", "cost_to_go", "exact", ORIGIN)}
    except Exception:  # noqa: BLE001 - an unreadable leftover, or one of unknown origin, is recomputed
        with contextlib.suppress(OSError):
            f.unlink()
        return None
    if str(arrays[ORIGIN]) != origin or arrays["problem_index"].tolist() != list(range(lo, hi)):
        f.unlink()
        return None
    return _entry(i, f.name, _summary(arrays), file_sha256(f), None)


def _dataset_id(manifest: dict[str, Any]) -> str:
    """A content identity: the configuration and every shard's checksum."""
    ident = {k: manifest[k] for k in ("domain", "explorer", "scenarios", "seed", "shard_size")}
    ident["shards"] = [s["sha256"] for s in manifest["shards"]]
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:16]
