"""A per-map safeguard: check a learned heuristic on a map once, then use it there only if it helps.

A model trained on some maps can make search slower on a map unlike them. :class:`Safeguarded` runs
a short trial the first time it meets a map: a few random queries of that map (drawn by the domain's
``sample_state`` as its sampler draws endpoints, connected, seeded by the map's hash, never the
user's queries), planned with ``h_adm``
and with the learned field at each candidate inflation factor, at the same ``eps``. It keeps the
factor with the fewest expansions whose mean cost stays within ``target_cost`` times optimal and
whose expansions stay below ``max_ratio`` times ``h_adm``'s. The candidates build on the strongest
admissible bound at hand: by default, on a reversible domain (a grid), landmarks
(:class:`~learnheur.heuristics.DifferentialHeuristic`, built once per map), else a base-clipped
model's own base (``clip="base"``), else ``h_adm``. The factors are clipped to ``[bound, eps *
bound]``; the bound alone is one more candidate, admissible and so optimal, and weighted A* on it at
each of ``weights`` too: on a map where the field does not help, the bound, or the bound slightly
weighted, often still does. Where no candidate passes, it plans on that map with ``h_adm`` alone. The decision is recorded with
the map's SHA-256 (in memory, and in a JSON file when ``store`` is given), so it is made once per map
and applied automatically from then on.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learnheur._io import file_sha256, read_json, write_json_atomic
from learnheur.domain import Domain, Problem
from learnheur.heuristics.base import (
    AdmissibleHeuristic,
    BatchFn,
    BoundedHeuristic,
    Heuristic,
    WeightedHeuristic,
)

__all__ = ["DEFAULT_FACTORS", "DEFAULT_LANDMARKS", "DEFAULT_WEIGHTS", "Safeguarded", "map_sha256"]

#: The inflation factors a trial tries (1: the model's own values).
DEFAULT_FACTORS = (1.0, 1.1, 1.2, 1.3, 1.5, 2.0)

#: The weights of weighted A* on the admissible bound that a trial also tries.
DEFAULT_WEIGHTS = (1.05, 1.1)

#: Landmarks of the ``bound="auto"`` landmark bound on reversible domains (the best of 8, 16 and 32
#: on 256x256 procedural validation maps, docs/studies/transfer.md).
DEFAULT_LANDMARKS = 32


def map_sha256(domain: Domain, problem: Problem) -> str:
    """SHA-256 of what makes a map a map: the domain's id and parameters and every context array."""
    h = hashlib.sha256()
    h.update(json.dumps([domain.id, domain.params()], sort_keys=True, default=str).encode())
    for name in sorted(problem.context):
        a = np.ascontiguousarray(np.asarray(problem.context[name]))
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class Safeguarded(Heuristic):
    """A learned heuristic, eps-bounded, that falls back to an admissible bound on maps where it does not help.

    Guarantee
    ---------
    On every map the heuristic is either the inner model eps-bounded (``clip(f * h_learned, lo, eps *
    lo)``, ``lo`` the admissible ``bound`` given, else its clip's lower bound: ``h_adm`` or its base),
    that admissible bound alone, ``w``
    times that bound or ``h_adm`` for a ``w <= eps`` of ``weights`` (within ``w`` times the optimum),
    or ``h_adm`` itself, so every path costs at most ``eps`` times the optimum whatever the trial
    decided (pass it to :func:`learnheur.astar` without ``eps``). The trial only chooses among them;
    it bounds expansions in the statistical sense of its queries, not per query.

    Parameters
    ----------
    inner
        A :class:`~learnheur.heuristics.LearnedHeuristic` (any heuristic with ``with_inflation``).
    eps
        The suboptimality bound of every search, ``>= 1``.
    goals, starts
        The trial: ``goals`` random goals of the map, ``starts`` random starts each, connected to
        the goal (one field per goal, so the trial costs ``goals`` forward passes).
    factors
        Inflation factors to try (:data:`DEFAULT_FACTORS`).
    weights
        Weights of weighted A* on the admissible bound to try as well (:data:`DEFAULT_WEIGHTS`);
        those above ``eps`` are left out, ``()`` tries none.
    target_cost
        Largest mean cost / optimal the trial accepts (default 1.01).
    max_ratio
        A factor is kept only if its total expansions are below ``max_ratio`` times ``h_adm``'s
        (default 0.95: a field that saves less than 5 % is not worth its forward passes).
    confidence
        And only if, resampling the trial's goals (bootstrap, 1000 draws), the ``confidence``
        quantile of that ratio is below 1: the saving must hold for other queries of the map, not
        only for these. ``None``: the point estimate alone.
    bound
        An admissible heuristic to build on instead of the model's own clip bound, for example a
        :class:`~learnheur.heuristics.DifferentialHeuristic`: the factors are then clipped to
        ``[bound, eps * bound]``, the bound alone is the ``"base"`` candidate and ``weights`` weight
        it. ``None``: the model's clip bound (its base, else ``h_adm``). ``"auto"`` (the default):
        on a reversible domain, with the compiled engine, landmarks
        (``DifferentialHeuristic(DEFAULT_LANDMARKS)``, a table per map of ``k + 1`` exhaustive
        searches; on the shared MovingAI maps 0.170 of Manhattan's expansions behind the safeguard,
        against 0.818 on Manhattan), else ``None``.
    store
        A JSON file that keeps the decisions across processes (written atomically); ``None`` keeps
        them in memory only. Decisions made for another model (checkpoint bytes), eps or trial are
        not reused.
    seed
        Mixed with the map's hash to draw the trial's queries.

    Examples
    --------
    >>> import learnheur
    >>> from learnheur.heuristics import Safeguarded
    >>> h = Safeguarded(learnheur.pretrained.load("gridworld-4"), eps=2)  # doctest: +SKIP
    >>> learnheur.astar(grid, problem, h).cost  # doctest: +SKIP
    """

    def __init__(
        self,
        inner: Any,
        eps: float,
        *,
        goals: int = 12,
        starts: int = 4,
        factors: Sequence[float] = DEFAULT_FACTORS,
        weights: Sequence[float] = DEFAULT_WEIGHTS,
        target_cost: float = 1.01,
        max_ratio: float = 0.95,
        confidence: float | None = 0.9,
        bound: Heuristic | str | None = "auto",
        store: str | os.PathLike | None = None,
        seed: int = 0,
    ):
        if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps >= 1.0):
            raise ValueError(f"eps must be a finite number >= 1, got {eps!r}")
        if not hasattr(inner, "with_inflation"):
            raise TypeError(f"{inner!r} has no with_inflation(): pass a LearnedHeuristic")
        factors = tuple(float(f) for f in factors)
        if not factors or any(not (math.isfinite(f) and f > 0) for f in factors):
            raise ValueError(f"factors must be finite numbers > 0, got {factors!r}")
        weights = tuple(float(w) for w in weights)
        if any(not (math.isfinite(w) and w > 1.0) for w in weights):
            raise ValueError(f"weights must be finite numbers > 1, got {weights!r}")
        if int(goals) < 1 or int(starts) < 1:
            raise ValueError("goals and starts must be >= 1")
        if not target_cost >= 1.0 or not max_ratio > 0:
            raise ValueError("target_cost must be >= 1 and max_ratio > 0")
        if confidence is not None and not 0.5 <= confidence < 1:
            raise ValueError(f"confidence must be in [0.5, 1) or None, got {confidence!r}")
        if bound is not None and bound != "auto" and not (isinstance(bound, Heuristic) and bound.admissible):
            raise ValueError(f"bound must be an admissible learnheur Heuristic, 'auto' or None, got {bound!r}")
        self.confidence = None if confidence is None else float(confidence)
        self.inner = inner
        self.bound = bound
        self.eps = float(eps)
        self.goals, self.starts = int(goals), int(starts)
        self.factors = factors
        self.weights = tuple(w for w in weights if w <= self.eps)
        self.target_cost = float(target_cost)
        self.max_ratio = float(max_ratio)
        self.store = None if store is None else Path(store)
        self.seed = int(seed)
        self.name = f"{getattr(inner, 'name', 'h')}@eps={self.eps:g}+safeguard"
        self._decisions: dict[str, dict[str, Any]] = {}
        # the model's own admissible bound (its clip's base), if any; the user's bound replaces it
        self._own_base = inner.clip_bound() if hasattr(inner, "clip_bound") else None
        self._landmarks = None  # the "auto" bound, made on first use
        self._lock = threading.Lock()
        self._lower = AdmissibleHeuristic()
        self._bounded: dict[Any, Heuristic] = {}
        self._model_sha256: str | None = None

    # ------------------------------------------------------------------ the decision
    def settings(self) -> dict[str, Any]:
        """The trial's settings with the model's SHA-256: what a stored decision must match to be reused."""
        if self._model_sha256 is None:  # hashed once: the model file is read the first time only
            model = getattr(self.inner, "checkpoint", None)
            if model is not None and os.path.isdir(model):
                model = os.path.join(model, "model.pt")
            self._model_sha256 = file_sha256(model) if model and os.path.isfile(model) else repr(self.inner)
        made = {
            "model_sha256": self._model_sha256,
            "symmetrize": bool(getattr(self.inner, "symmetrize", False)),
            "eps": self.eps,
            "goals": self.goals,
            "starts": self.starts,
            "factors": list(self.factors),
            "target_cost": self.target_cost,
            "max_ratio": self.max_ratio,
            "confidence": self.confidence,
            "seed": self.seed,
        }
        if self._own_base is not None or self.bound is not None:
            # only then: decisions stored before the base was a candidate stay valid
            made["base_bound"] = True
        if self.bound == "auto":
            made["bound"] = f"auto (landmarks {DEFAULT_LANDMARKS} on reversible domains)"
        elif self.bound is not None:
            made["bound"] = repr(self.bound)
        if self.weights:  # likewise
            made["weights"] = list(self.weights)
        return made

    def decision(self, domain: Domain, problem: Problem) -> dict[str, Any]:
        """The decision for ``problem``'s map (made now if this map is new): ``{"map_sha256",
        "factor"`` (``None``: no factor), ``"bound"`` (with no factor: ``"base"``, the model's base
        bound, or ``"h_adm"``), ``"weight"`` (``None``, or weighted A*'s weight on that bound),
        ``"choice"`` (the winner's key in ``"tried"``, or ``"h_adm"``), ``"expansion_ratio"``, ``"mean_cost"``, ``"queries"``, ...``}``."""
        cached = problem.cache.get(("learnheur.safeguard", id(self)))
        if cached is not None:
            return cached
        digest = map_sha256(domain, problem)
        with self._lock:
            made = self._decisions.get(digest)
            if made is None:
                made = self._load(digest)
            if made is None:
                made = self._trial(domain, problem, digest)
                self._save(digest, made)
            self._decisions[digest] = made
        problem.cache[("learnheur.safeguard", id(self))] = made
        return made

    def _load(self, digest: str) -> dict[str, Any] | None:
        if self.store is None or not self.store.is_file():
            return None
        try:
            record = read_json(self.store)
        except (OSError, ValueError) as exc:
            raise ValueError(
                f"{self.store} is not a safeguard store ({exc}): delete it to start afresh"
            ) from None
        made = record.get("maps", {}).get(digest) if isinstance(record, dict) else None
        if made is not None and made.get("trial") == self.settings():
            return made
        return None

    def _save(self, digest: str, made: dict[str, Any]) -> None:
        if self.store is None:
            return
        record = read_json(self.store) if self.store.is_file() else {"maps": {}}
        record.setdefault("maps", {})[digest] = made
        write_json_atomic(self.store, record)

    def _queries(self, domain: Domain, problem: Problem, digest: str) -> list[Problem]:
        """The trial's queries: ``goals`` goals, ``starts`` starts each, drawn by the domain's
        ``sample_state`` (as its sampler draws them) and kept where ``connected`` (if the domain has
        it) says the goal is reachable."""
        rng = np.random.default_rng([self.seed, int(digest[:15], 16)])
        connected = getattr(domain, "connected", None)
        out: list[Problem] = []
        for _gi in range(self.goals):
            goal = domain.sample_state(problem, rng, role="goal")
            if goal is None:
                return []
            found, tries = 0, 0
            while found < self.starts and tries < 50 * self.starts:
                tries += 1
                start = domain.sample_state(problem, rng, role="start")
                if start == goal or (connected is not None and not connected(problem, start, goal)):
                    continue
                out.append(problem.with_endpoints(start, goal))
                found += 1
        return out

    def _trial(self, domain: Domain, problem: Problem, digest: str) -> dict[str, Any]:
        from learnheur.search import astar, astar_many

        queries = self._queries(domain, problem, digest)
        base = astar_many(domain, queries)
        keep = [i for i in range(len(queries)) if base.status[i] == "found" and base.cost[i] > 0]
        queries = [queries[i] for i in keep]
        made: dict[str, Any] = {
            "map_sha256": digest,
            "factor": None,
            "bound": "h_adm",
            "weight": None,
            "choice": "h_adm",
            "queries": len(queries),
            "expansion_ratio": 1.0,
            "mean_cost": 1.0,
            "trial": self.settings(),
            "tried": {},
        }
        if not queries:
            made["why"] = "no connected random queries on this map: h_adm"
            return made
        optimal = base.cost[keep]
        h_adm_exp = base.expanded[keep].astype(np.float64)
        h_adm_total = float(h_adm_exp.sum())
        # goal of each query (the trial draws them goal by goal), for resampling whole goals
        index: dict = {}
        goal_ids = np.array([index.setdefault(domain.key(q.goal), len(index)) for q in queries])
        draws = np.random.default_rng([self.seed, 1, int(digest[:15], 16)]).integers(
            0, goal_ids.max() + 1, size=(1000, goal_ids.max() + 1)
        )
        boot_base = np.maximum(np.bincount(goal_ids, weights=h_adm_exp)[draws].sum(axis=1), 1)
        # (name in "tried", heuristic, what the decision records if it wins)
        base = self._base(domain)
        bound_name = "h_adm" if base is None else "base"
        candidates: list[tuple[str, Heuristic, dict[str, Any]]] = [
            (f"{f:g}", self._clipped(f, domain), {"factor": f, "bound": None}) for f in self.factors
        ]
        if base is not None:
            candidates.append(("base", base, {"bound": "base"}))
        candidates += [
            (f"w{w:g}", self._weighted(w, domain), {"bound": bound_name, "weight": w}) for w in self.weights
        ]
        best = None
        for name, h, fields in candidates:
            res = [astar(domain, q, h) for q in queries]
            exp = np.array([r.expanded for r in res], dtype=np.float64)
            ratio = float(exp.sum() / max(h_adm_total, 1))
            upper = ratio
            if self.confidence is not None:
                boot = np.bincount(goal_ids, weights=exp)[draws].sum(axis=1) / boot_base
                upper = float(np.quantile(boot, self.confidence))
            mean_cost = float(np.mean([r.cost / c for r, c in zip(res, optimal)]))
            made["tried"][name] = {
                "expansion_ratio": round(ratio, 4),
                "expansion_ratio_upper": round(upper, 4),
                "mean_cost": round(mean_cost, 5),
            }
            ok = mean_cost <= self.target_cost + 1e-12 and ratio < self.max_ratio and upper < 1.0
            if ok and (best is None or ratio < best[0]):
                best = (ratio, mean_cost, dict(fields, choice=name))
        if best is None:
            made["why"] = (
                f"no factor kept mean cost <= {self.target_cost:g} with expansions < {self.max_ratio:g}x h_adm's"
                + (f" (and < 1x at confidence {self.confidence:g})" if self.confidence is not None else "")
                + ": h_adm"
            )
        else:
            made.update(best[2], expansion_ratio=round(best[0], 4), mean_cost=round(best[1], 5))
        return made

    def _given(self, domain: Domain) -> Heuristic | None:
        """The user's ``bound`` for ``domain``, ``"auto"`` resolved (landmarks on a reversible
        domain when the compiled engine is there), else ``None``."""
        if self.bound != "auto":
            return self.bound
        from learnheur.search import compiled

        if not (getattr(domain.specs, "reversible", False) and compiled.available()):
            return None
        if self._landmarks is None:
            from learnheur.heuristics.landmarks import DifferentialHeuristic

            self._landmarks = DifferentialHeuristic(DEFAULT_LANDMARKS)
        return self._landmarks

    def _base(self, domain: Domain) -> Heuristic | None:
        """The admissible bound the candidates build on: the user's (resolved), else the model's base."""
        given = self._given(domain)
        return given if given is not None else self._own_base

    def _clipped(self, factor: float, domain: Domain) -> BoundedHeuristic:
        given = self._given(domain)
        key = (factor, id(given))
        h = self._bounded.get(key)
        if h is None:
            h = self._bounded[key] = BoundedHeuristic(self.inner.with_inflation(factor), self.eps, given)
        return h

    def _weighted(self, weight: float, domain: Domain) -> WeightedHeuristic:
        """Weighted A* on the strongest admissible bound: the user's or the model's base, else ``h_adm``."""
        base = self._base(domain)
        key = ("w", weight, id(base))
        h = self._bounded.get(key)
        if h is None:
            h = self._bounded[key] = WeightedHeuristic(weight, base if base is not None else self._lower)
        return h

    def _chosen(self, domain: Domain, problem: Problem) -> Heuristic:
        made = self.decision(domain, problem)
        if made["factor"] is not None:
            return self._clipped(float(made["factor"]), domain)
        if made.get("weight") is not None:
            return self._weighted(float(made["weight"]), domain)
        base = self._base(domain)
        return base if made.get("bound") == "base" and base is not None else self._lower

    # ------------------------------------------------------------------ the Heuristic protocol
    def bind(self, domain: Domain, problem: Problem, *, direction: str = "forward") -> BatchFn:
        return self._chosen(domain, problem).bind(domain, problem, direction=direction)

    def array_form(self, domain, problem, graph, *, direction="forward"):
        return self._chosen(domain, problem).array_form(domain, problem, graph, direction=direction)
