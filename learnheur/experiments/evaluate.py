"""Evaluation of heuristics on held-out scenarios, with the eps bound checked on every search."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from learnheur._progress import Progress
from learnheur.data.generation import scenario_rng
from learnheur.domain import Domain, Problem
from learnheur.heuristics.base import AdmissibleHeuristic, BoundedHeuristic, Heuristic
from learnheur.heuristics.learned import OracleHeuristic
from learnheur.search.astar import SearchResult, astar

__all__ = ["BoundViolation", "evaluate", "neural_astar_metrics", "summarise"]

_TOL = 1e-9


class BoundViolation(RuntimeError):
    """A search returned a path costlier than eps x optimal: a bug, never an expected outcome.

    Not an ``AssertionError``: it is raised whatever ``python -O`` says, and a broad
    ``except AssertionError`` never swallows it."""


def neural_astar_metrics(expanded, cost, base_expanded, base_cost) -> dict[str, float]:
    """Neural A*'s metrics of searches against the ``h_adm`` searches of the same problems:
    ``opt`` = % optimal paths, ``exp`` = mean % of expansions saved, ``hmean`` = their harmonic mean."""
    exp, base = np.asarray(expanded, dtype=np.float64), np.asarray(base_expanded, dtype=np.float64)
    cost, opt = np.asarray(cost, dtype=np.float64), np.asarray(base_cost, dtype=np.float64)
    o = 100 * float(np.mean(np.abs(cost - opt) <= _TOL * (1 + opt)))
    e = 100 * float(np.mean(np.maximum(0.0, 1.0 - exp / np.maximum(base, 1))))
    return {"opt": o, "exp": e, "hmean": 0.0 if o + e == 0 else 2 * o * e / (o + e)}


def summarise(
    name: str, eps: float, results: Sequence[SearchResult], baseline: Sequence[SearchResult]
) -> dict[str, Any]:
    """One row of metrics for heuristic ``name`` at ``eps`` against the ``h_adm`` runs ``baseline``."""
    exp = np.array([r.expanded for r in results], dtype=np.float64)
    base = np.array([r.expanded for r in baseline], dtype=np.float64)
    cost = np.array([r.cost for r in results])
    opt = np.array([r.cost for r in baseline])
    ratio = np.where(opt > 0, cost / np.where(opt > 0, opt, 1), 1.0)
    optimal = np.abs(cost - opt) <= _TOL * (1 + opt)
    na = neural_astar_metrics(exp, cost, base, opt)
    t_all = sum(r.time_s for r in results)
    t_h = sum(r.time_heuristic_s for r in results)
    return {
        "heuristic": name,
        "eps": eps,
        "scenarios": len(results),
        "expanded_mean": float(exp.mean()),
        "expanded_median": float(statistics.median(exp)),
        "expanded_total": int(exp.sum()),
        "expanded_ratio_total": float(exp.sum() / base.sum()),
        "expanded_ratio_mean": float(np.mean(exp / np.maximum(base, 1))),
        "cost_ratio_mean": float(ratio.mean()),
        "cost_ratio_max": float(ratio.max()),
        "optimal_fraction": float(optimal.mean()),
        "reopened_total": int(sum(r.reopened for r in results)),
        # Neural A*'s metrics: Opt = % optimal paths, Exp = mean % of expansions saved vs A*, Hmean of both.
        "neural_astar_opt": na["opt"],
        "neural_astar_exp": na["exp"],
        "neural_astar_hmean": na["hmean"],
        "time_total_s": t_all,
        "time_search_s": t_all - t_h,
        "time_heuristic_s": t_h,
    }


def evaluate(
    domain: Domain,
    heuristics: Mapping[str, Heuristic],
    *,
    scenarios: int = 100,
    seed: int = 1000,
    eps: Sequence[float] = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5),
    oracle: bool = True,
    problems: Sequence[Problem] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run A* with every heuristic clipped to ``[h_adm, eps * h_adm]`` on held-out scenarios.

    ``h_adm`` (the baseline, identical at every eps) and, with ``oracle``, the exact cost-to-go clipped
    the same way are always included. Scenario ``i`` is drawn with ``scenario_rng(seed, i)``; pick a
    seed no training set used, or pass ``problems``.

    Every search is checked: its cost must not exceed eps x optimal (else :class:`BoundViolation`),
    and at eps = 1 every heuristic must expand exactly what ``h_adm`` expands and return its path.

    Returns ``{"rows": [...], "per_scenario": {...}, "meta": {...}}``: one row per heuristic and eps
    (see :func:`summarise` for the fields) and per-scenario expansions and costs for plots.
    """
    eps = [float(e) for e in eps]
    if any(not (e >= 1 and math.isfinite(e)) for e in eps):
        raise ValueError(f"every eps must be a finite number >= 1, got {eps}")
    if problems is None:
        problems = [domain.sample_problem(scenario_rng(seed, i)) for i in range(scenarios)]
    named: dict[str, Heuristic] = dict(heuristics)
    if oracle:
        named = {"oracle": OracleHeuristic(), **named}
    if "h_adm" in named:
        raise ValueError("'h_adm' is the built-in baseline; give your heuristic another name")

    t0 = time.perf_counter()
    baseline = []
    per: dict[str, dict[str, Any]] = {"h_adm": {}}
    runs: dict[tuple[str, float], list[SearchResult]] = {}
    total = len(problems) * (1 + len(named) * len(eps))
    with Progress(total, "evaluate", enabled=progress, unit=" searches") as bar:
        for p in problems:
            baseline.append(astar(domain, p, AdmissibleHeuristic()))
            bar.update(1)
        for name, h in named.items():
            for e in eps:
                results = []
                for p, base in zip(problems, baseline):
                    r = astar(domain, p, BoundedHeuristic(h, e))
                    if not r.found or r.cost > e * base.cost + _TOL * (1 + base.cost):
                        raise BoundViolation(
                            f"{name} at eps={e}: cost {r.cost} > {e} x optimal {base.cost} on problem "
                            f"start={p.start!r} goal={p.goal!r}"
                        )
                    exact = e == 1.0 and h.clip_bound() is None  # at eps 1 the clip is its lower bound
                    if exact and (r.path != base.path or r.expanded != base.expanded):
                        raise BoundViolation(
                            f"{name} at eps=1 does not search exactly as h_adm (start={p.start!r})"
                        )
                    results.append(r)
                    bar.update(1)
                runs[(name, e)] = results
    rows = [summarise("h_adm", e, baseline, baseline) for e in eps]
    rows += [summarise(name, e, runs[(name, e)], baseline) for name in named for e in eps]
    per["h_adm"] = {"expanded": [r.expanded for r in baseline], "cost": [r.cost for r in baseline]}
    for name in named:
        per[name] = {
            f"{e:g}": {
                "expanded": [r.expanded for r in runs[(name, e)]],
                "cost": [r.cost for r in runs[(name, e)]],
            }
            for e in eps
        }
    return {
        "rows": rows,
        "per_scenario": per,
        "meta": {
            "domain": {"id": domain.id, "params": domain.params()},
            "scenarios": len(problems),
            "seed": seed,
            "eps": eps,
            "heuristics": ["h_adm", *named],
            "seconds": round(time.perf_counter() - t0, 2),
        },
    }
