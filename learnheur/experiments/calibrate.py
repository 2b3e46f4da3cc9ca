"""Choosing a learned heuristic's inflation factor on held-out scenarios.

A model trained with the asymmetric loss errs low on purpose (over-estimates cost it 5.4 times more
than under-estimates), and an under-estimating heuristic expands more than it needs to. Multiplying
its values by a factor ``s >= 1`` before the eps clip removes part of that caution. The clip keeps the
guarantee for every ``s`` (cost at most eps x optimal); what ``s`` trades is *mean* path cost against
expansions, and that trade is measured here, on scenarios no training set used, never on the test set.

:func:`calibrate_inflation` runs A* with ``clip(s * h, h_adm, eps * h_adm)`` for each candidate ``s``
and picks the one with the fewest total expansions whose mean cost stays within ``target_cost`` x
optimal (and, with ``min_optimal``, whose share of optimal paths stays at or above it). :func:`save_calibration` writes the result beside the checkpoint, bound to its exact bytes
(SHA-256); ``LearnedHeuristic(checkpoint, inflation="calibrated")`` reads it back and refuses a
calibration made for another checkpoint.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from statistics import NormalDist, stdev
from typing import Any

from learnheur._progress import Progress
from learnheur.data.generation import scenario_rng
from learnheur.domain import Domain, Problem
from learnheur.experiments.evaluate import BoundViolation
from learnheur.heuristics.base import BoundedHeuristic
from learnheur.heuristics.calibration import (
    CalibrationError,
    calibration_path,
    load_calibration,
    save_calibration,
)
from learnheur.search.astar import astar

__all__ = [
    "CalibrationError",
    "BOUND_METHODS",
    "DEFAULT_FACTORS",
    "calibrate_inflation",
    "calibration_path",
    "choose_factor",
    "cost_ratio_bound",
    "load_calibration",
    "save_calibration",
]

#: The default of ``confidence`` everywhere (``calibrate_inflation``, ``learnheur calibrate``,
#: training's calibration, ``reproduce``): ``None``, the mean cost itself is held to the target.
DEFAULT_CONFIDENCE: float | None = None

#: Candidate factors tried by default.
DEFAULT_FACTORS = (1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.75, 2.0)
_TOL = 1e-9


#: How :func:`cost_ratio_bound` takes its bound: ``"normal"`` (the normal approximation) or
#: ``"bootstrap-t"`` (the studentized bootstrap, which keeps its level on skewed ratios).
BOUND_METHODS = ("normal", "bootstrap-t")
_BOOTSTRAP_RESAMPLES = 4000


def cost_ratio_bound(
    ratios: Sequence[float], confidence: float | None, predict: int | None = None, method: str = "normal"
) -> tuple[float, float, float]:
    """``(mean, standard error, bound)`` of per-problem cost ratios; the bound is the one-sided upper
    confidence bound ``mean + z * se`` at ``confidence`` (``None``: the mean itself).

    ``predict`` (a number of problems ``m``): the one-sided upper *prediction* bound of the mean over
    ``m`` fresh problems instead, ``mean + z * s * sqrt(1/n + 1/m)`` (``s`` the ratios' standard
    deviation, ``n`` their number). A budget judged on a finite test set has that set's sampling
    noise on top of the held-out set's: with ``n = 200``, ``m = 100`` the margin is 1.7x the
    confidence bound's. ``se`` is reported as the held-out mean's standard error either way.

    ``method="normal"`` takes ``z`` from the normal distribution. Cost ratios are skewed (most paths
    optimal, a tail of longer ones), and there the normal bounds cover less than their level: in a
    simulation of such ratios (``tests/test_calibration_bounds.py``) a 100-problem test mean exceeded
    the 90 % prediction bound of 200 held-out ratios 14 % of the time, and the 90 % confidence bound
    25 %. ``method="bootstrap-t"`` takes the quantile from the studentized bootstrap instead
    (4,000 resamples of the ratios from a fixed seed, so the bound is a function of the ratios):
    the statistic ``(mean* - mean) / (s~* / sqrt(n))`` for the confidence bound, and
    ``(mean of m* - mean of n*) / (s~* sqrt(1/n + 1/m))`` for the prediction bound, ``s~*`` the
    resample's deviation regularised as ``sqrt(s*^2 + s^2 / n)`` so that a resample of optimal paths
    alone stays finite. It tracks the skew and keeps its level in the same simulation (10 % at 90 %);
    where the tail is a handful of paths it is conservative: one longer path (x1.1) among 200 gives a
    95 % prediction bound of 1.0146, the normal one 1.0019. Ratios that are all equal bound
    themselves."""
    if method not in BOUND_METHODS:
        raise ValueError(f"method must be one of {', '.join(BOUND_METHODS)}, got {method!r}")
    n = len(ratios)
    mean = sum(ratios) / n
    sd = stdev(ratios) if n > 1 else 0.0
    se = sd / math.sqrt(n)
    if confidence is None or sd == 0.0:
        return mean, se, mean
    spread = se if predict is None else sd * math.sqrt(1.0 / n + 1.0 / predict)
    if method == "normal":
        return mean, se, mean + NormalDist().inv_cdf(confidence) * spread
    return mean, se, mean + _bootstrap_t_quantile(ratios, mean, sd, confidence, predict) * spread


def _bootstrap_t_quantile(
    ratios: Sequence[float], mean: float, sd: float, confidence: float, predict: int | None
) -> float:
    """The studentized bootstrap's multiplier of :func:`cost_ratio_bound`'s spread (``mean`` and
    ``sd``: the ratios' own, as the caller computed them)."""
    import numpy as np

    x = np.asarray(ratios, dtype=np.float64)
    n, var = len(x), sd * sd
    rng = np.random.default_rng(0)
    stats = []
    for lo in range(0, _BOOTSTRAP_RESAMPLES, 500):  # chunks: a resample matrix of at most 500 rows
        v = x[rng.integers(0, n, (min(500, _BOOTSTRAP_RESAMPLES - lo), n))]
        scale = np.sqrt(v.var(axis=1, ddof=1) + var / n)
        if predict is None:
            stats.append((v.mean(axis=1) - mean) / (scale / math.sqrt(n)))
        else:
            f = x[rng.integers(0, n, (len(v), predict))]
            stats.append((f.mean(axis=1) - v.mean(axis=1)) / (scale * math.sqrt(1.0 / n + 1.0 / predict)))
    t = np.concatenate(stats)
    # an upper bound on the mean is mean - q(1 - c) * se; a prediction bound mean + q(c) * spread
    return float(-np.quantile(t, 1.0 - confidence)) if predict is None else float(np.quantile(t, confidence))


def choose_factor(
    table: Sequence[dict[str, Any]], target_cost: float, min_optimal: float | None = None
) -> tuple[dict[str, Any], bool]:
    """The rule of :func:`calibrate_inflation` over its table's rows (``factor``, ``expanded_total``,
    ``cost_ratio_mean``, ``cost_ratio_bound`` and, with ``min_optimal``, ``optimal_fraction``): the row
    with the fewest expansions among those whose cost bound is within ``target_cost`` (and whose
    share of optimal paths is at least ``min_optimal``), and ``True``; where none is, the row of the
    least mean cost, and ``False``."""
    ok = [
        row
        for row in table
        if row["cost_ratio_bound"] <= target_cost + _TOL
        and (min_optimal is None or row["optimal_fraction"] >= min_optimal - _TOL)
    ]
    if ok:
        return min(ok, key=lambda row: (row["expanded_total"], row["factor"])), True
    return min(
        table, key=lambda row: (row["cost_ratio_mean"], -row.get("optimal_fraction", 0.0), row["factor"])
    ), False


def calibrate_inflation(
    domain: Domain,
    checkpoint: str | os.PathLike,
    *,
    eps: float = 2.0,
    target_cost: float = 1.01,
    factors: Sequence[float] = DEFAULT_FACTORS,
    scenarios: int = 100,
    seed: int = 2000,
    problems: Sequence[Problem] | None = None,
    confidence: float | None = DEFAULT_CONFIDENCE,
    predict: int | None = None,
    bound_method: str = "normal",
    min_optimal: float | None = None,
    symmetrize: bool = False,
    clip: str = "h_adm",
    device: str = "cpu",
    progress: bool = True,
) -> dict[str, Any]:
    """Pick the inflation factor of ``checkpoint``'s model on held-out scenarios.

    For every factor ``s`` in ``factors`` (1 is always tried), A* with
    ``BoundedHeuristic(LearnedHeuristic(checkpoint, inflation=s), eps)`` solves the same problems
    (``scenario_rng(seed, i)`` for ``i < scenarios``, or ``problems``); the chosen factor is the one
    with the fewest total expansions among those whose mean cost over optimal is at most
    ``target_cost``, ties going to the smaller factor. If none qualifies (not even ``s = 1``), the
    factor with the lowest mean cost is chosen and ``"met": False`` says so.

    ``confidence`` (e.g. 0.9): compare the one-sided upper confidence bound of the mean cost,
    ``mean + z * standard error`` (normal approximation over the scenarios), with ``target_cost``
    instead of the mean itself: a smaller, safer factor when the held-out set is small or noisy.

    ``predict`` (with ``confidence``; a number of problems ``m``): compare the upper *prediction* bound
    of the mean cost over ``m`` fresh problems instead (:func:`cost_ratio_bound`): the factor to
    choose when the budget will be judged on a test set of ``m`` problems, whose own sampling noise
    the confidence bound leaves out.

    ``bound_method``: ``"normal"`` or ``"bootstrap-t"``, how either bound is taken
    (:func:`cost_ratio_bound`; the bootstrap keeps its level on skewed cost ratios).

    ``min_optimal`` (e.g. 0.95): a factor qualifies only if it also returns an optimal path (cost equal
    to A*'s on ``h_adm``) on at least this share of the problems: Neural A*'s *Opt* metric, held on
    held-out data. Pass ``target_cost=math.inf`` to hold this criterion alone.

    ``symmetrize``: calibrate the heuristic ``LearnedHeuristic(checkpoint, symmetrize=True)`` (the
    mean field over the map's 8 rotations and reflections); the choice is recorded and serves only
    a heuristic built the same way.

    ``clip``: calibrate ``LearnedHeuristic(checkpoint, clip=clip)``: values clipped to
    ``[h_adm, eps h_adm]`` (``"h_adm"``) or to ``[base, eps base]`` with the bound the field builds on
    (``"base"``, map-shaped models); recorded, and served only to a heuristic with the same clip.

    Use a ``seed`` that neither training nor evaluation uses (the default 2000 is apart from
    ``generate``'s default 0 and ``evaluate``'s 1000).

    Returns ``{"factor", "met", "eps", "target_cost", "min_optimal", "scenarios", "seed", "table"}``, the
    table holding one row per factor (total expansions, their ratio to ``h_adm``'s, mean and max cost
    ratio, the share of optimal paths;
    ``weighted_astar``: the row is weighted A* on the clip's bound (``h_adm`` or the base) with weight
    ``eps``, which happens to a ``factor`` model, never below its base, at every factor >= eps).
    """
    from learnheur.heuristics.learned import LearnedHeuristic

    if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps >= 1):
        raise ValueError(f"eps must be a finite number >= 1, got {eps!r}")
    if not (isinstance(target_cost, (int, float)) and not math.isnan(target_cost) and target_cost >= 1):
        raise ValueError(
            f"target_cost must be a number >= 1 (a ratio to the optimal cost), got {target_cost!r}"
        )
    cands = sorted({1.0, *(float(f) for f in factors)})
    if any(not (math.isfinite(f) and f > 0) for f in cands):
        raise ValueError(f"every factor must be a finite number > 0, got {list(factors)}")
    if confidence is not None and not (isinstance(confidence, (int, float)) and 0.5 <= confidence < 1):
        raise ValueError(f"confidence must be in [0.5, 1), got {confidence!r}")
    if predict is not None:
        if confidence is None:
            raise ValueError("predict needs a confidence: the prediction bound is taken at that level")
        if isinstance(predict, bool) or not isinstance(predict, int) or predict < 1:
            raise ValueError(f"predict must be a number of problems >= 1, got {predict!r}")
    if bound_method not in BOUND_METHODS:
        raise ValueError(f"bound_method must be one of {', '.join(BOUND_METHODS)}, got {bound_method!r}")
    if min_optimal is not None and not (
        isinstance(min_optimal, (int, float)) and not isinstance(min_optimal, bool) and 0 <= min_optimal <= 1
    ):
        raise ValueError(f"min_optimal must be a share in [0, 1], got {min_optimal!r}")
    if problems is None:
        if scenarios < 1:
            raise ValueError(f"scenarios must be >= 1, got {scenarios}")
        problems = [domain.sample_problem(scenario_rng(seed, i)) for i in range(scenarios)]
    learned = LearnedHeuristic(checkpoint, device=device, symmetrize=symmetrize, inflation=1.0, clip=clip)
    learned.check(domain)
    # A ``factor`` model is never below its base (>= h_adm), so at a factor >= eps every value clips to
    # eps * h_lower: that row is weighted A* on the clip's bound, the model plays no part in it.
    never_below = learned.kind == "field" and learned.metadata["model"]["params"].get("param") == "factor"
    table = []
    with Progress(len(problems) * (1 + len(cands)), "calibrate", enabled=progress, unit=" searches") as bar:
        optimal = []
        for p in problems:
            optimal.append(astar(domain, p))
            bar.update(1)
        base = max(1, sum(r.expanded for r in optimal))
        for f in cands:
            learned.inflation = f  # the field stays cached on each problem; only the values scale
            expanded, ratios, n_opt = 0, [], 0
            for p, o in zip(problems, optimal):
                r = astar(domain, p, BoundedHeuristic(learned, eps))
                if not r.found or r.cost > eps * o.cost + _TOL * (1 + o.cost):
                    raise BoundViolation(
                        f"eps bound broken at factor {f} on start={p.start!r} goal={p.goal!r}"
                    )
                expanded += r.expanded
                ratios.append(r.cost / o.cost if o.cost > 0 else 1.0)
                n_opt += abs(r.cost - o.cost) <= _TOL * (1 + o.cost)
                bar.update(1)
            mean, se, bound = cost_ratio_bound(ratios, confidence, predict, bound_method)
            table.append(
                {
                    "factor": f,
                    "expanded_total": expanded,
                    "expanded_ratio_total": expanded / base,
                    "cost_ratio_mean": mean,
                    "cost_ratio_se": se,
                    "cost_ratio_bound": bound,
                    "cost_ratio_max": max(ratios),
                    "optimal_fraction": n_opt / len(problems),
                    "weighted_astar": bool(never_below and f >= eps),
                }
            )
    best, met = choose_factor(table, target_cost, min_optimal)
    return {
        "factor": best["factor"],
        "met": met,
        "eps": float(eps),
        "target_cost": float(target_cost) if math.isfinite(target_cost) else None,  # None: no cost criterion
        "confidence": confidence,
        "predict": predict,
        "bound_method": bound_method,
        "min_optimal": min_optimal,
        "symmetrize": bool(symmetrize),
        "clip": clip,
        "scenarios": len(problems),
        "seed": seed,
        "domain": {"id": domain.id, "params": domain.params()},
        "table": table,
    }
