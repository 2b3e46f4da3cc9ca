"""Plan queries on one map with a chosen heuristic, side by side with ``h_adm``: the ``learnheur plan`` job.

:func:`plan_queries` runs every query twice, with the domain's admissible ``h_adm`` (optimal, the
reference) and with the chosen heuristic clipped at ``eps``, checks every path against ``eps`` times
the optimum, and reports expansions, cost and wall-clock (the learned field's forward pass
included). :func:`draw_searches` draws both searches of one query: explored cells and path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learnheur.domain import Domain, Problem
from learnheur.experiments.evaluate import BoundViolation
from learnheur.heuristics.base import AdmissibleHeuristic, BoundedHeuristic, Heuristic, WeightedHeuristic
from learnheur.heuristics.landmarks import DifferentialHeuristic
from learnheur.search.astar import SearchResult, astar

__all__ = ["PlanReport", "draw_searches", "plan_queries", "resolve_heuristic"]

_TOL = 1e-9

#: Landmarks of the differential heuristic ``learnheur plan`` compares with, unless told otherwise
#: (the best of 8, 16 and 32 on the 256x256 procedural validation maps, docs/studies/transfer.md).
DEFAULT_LANDMARKS = 32


def resolve_heuristic(spec: str, *, device: str = "cpu", eps: float = 2.0) -> Heuristic:
    """A heuristic from its command-line name.

    ``"h_adm"`` (or ``"manhattan"``, ``"octile"``: the domain's own bound), ``"weighted"`` (weighted A*
    on ``h_adm``; its weight is the search's ``eps``), ``"landmarks"`` or ``"landmarks:K"`` (the
    differential heuristic on ``K`` landmarks, 32 by default), ``"oracle"`` (exact, by an exhaustive
    backward search per goal), ``"pretrained:NAME"`` (a model shipped with learnheur, see
    :func:`learnheur.pretrained.load`), or the path of a run folder or checkpoint.
    """
    from learnheur.heuristics.learned import LearnedHeuristic, OracleHeuristic

    if spec in ("h_adm", "manhattan", "octile", "admissible"):
        return AdmissibleHeuristic()
    if spec == "weighted":
        return WeightedHeuristic(eps)
    if spec == "landmarks" or spec.startswith("landmarks:"):
        k = spec.partition(":")[2] or str(DEFAULT_LANDMARKS)
        if not k.isdigit() or int(k) < 1:
            raise ValueError(f"heuristic {spec!r}: landmarks:K needs a whole number K >= 1")
        return DifferentialHeuristic(int(k))
    if spec == "oracle":
        return OracleHeuristic()
    from learnheur import pretrained

    if pretrained.name_of(spec) is not None:
        return pretrained.load(pretrained.name_of(spec), device=device)
    if not Path(spec).exists():
        raise ValueError(
            f"heuristic {spec!r} is neither h_adm, weighted, landmarks[:K], oracle, pretrained:NAME nor an "
            "existing run folder"
        )
    return LearnedHeuristic(spec, device=device)


class PlanReport(dict):
    """The rows and totals of :func:`plan_queries` (a dict, so it writes as JSON as it is)."""

    def table(self) -> str:
        t = self["totals"]
        lines = [
            f"{t['queries']} queries on {self['map']}, eps {self['eps']:g}",
            f"{'heuristic':<28} {'expanded':>12} {'x h_adm':>8} {'cost/opt':>9} {'max':>7} {'time s':>9} {'x h_adm':>8}",
        ]
        for name, r in t["heuristics"].items():
            lines.append(
                f"{name:<28} {r['expanded']:>12,} {r['expanded_ratio']:>8.3f} {r['cost_mean']:>9.4f} "
                f"{r['cost_max']:>7.3f} {r['time_s']:>9.3f} {r['time_ratio']:>8.3f}"
            )
        return "\n".join(lines)


def plan_queries(
    domain: Domain,
    problems: Sequence[Problem],
    heuristic: Heuristic,
    *,
    eps: float = 2.0,
    name: str | None = None,
    weighted: bool = True,
    landmarks: int = 0,
    map_name: str = "map",
) -> tuple[PlanReport, list[SearchResult], list[SearchResult]]:
    """Solve ``problems`` with ``h_adm`` and with ``heuristic`` clipped at ``eps`` (an admissible
    ``h_adm`` or landmark bound as it is); every cost checked.

    With ``weighted``, weighted A* at the same ``eps`` runs too (the baseline a practitioner would try
    first); with ``landmarks = k``, the differential heuristic on ``k`` landmarks (the strongest
    hand-made admissible bound on a fixed map; its per-map preprocessing counts in its first query's
    time). Returns ``(report, h_adm results, heuristic results)``; raises
    :class:`~learnheur.experiments.evaluate.BoundViolation` if a path costs more than ``eps`` times
    the optimum (a bug, never an expected outcome).
    """
    if not problems:
        raise ValueError("no queries to plan")
    label = name or getattr(heuristic, "name", "heuristic")
    admissible = isinstance(heuristic, (AdmissibleHeuristic, DifferentialHeuristic))
    chosen = heuristic if admissible else BoundedHeuristic(heuristic, eps)
    runs: dict[str, tuple[Heuristic, list[SearchResult]]] = {"h_adm": (AdmissibleHeuristic(), [])}
    if weighted:
        runs[f"weighted A* (w={eps:g})"] = (WeightedHeuristic(eps), [])
    if landmarks:
        runs[f"landmarks ({landmarks})"] = (DifferentialHeuristic(landmarks), [])
    if label not in runs:
        runs[label] = (chosen, [])
    # compile the engine's loops and load the model before timing, on a copy of the first query with a
    # cache of its own: nothing it computes (a field, landmark tables) is reused by the timed searches
    warm = Problem(problems[0].start, problems[0].goal, problems[0].context)
    for h, _ in runs.values():
        astar(domain, warm, h)
    for p in problems:
        for h, out in runs.values():
            out.append(astar(domain, p, h))
    base = runs["h_adm"][1]
    rows = []
    totals: dict[str, Any] = {}
    for hname, (_, res) in runs.items():
        for i, (r, b) in enumerate(zip(res, base)):
            if b.found and (not r.found or r.cost > eps * b.cost + _TOL * (1 + b.cost)):
                raise BoundViolation(f"{hname}: query {i} costs {r.cost}, more than {eps:g} x {b.cost}")
        found = [(r, b) for r, b in zip(res, base) if b.found]
        ratios = [r.cost / b.cost if b.cost > 0 else 1.0 for r, b in found]
        exp = sum(r.expanded for r in res)
        t = sum(r.time_s for r in res)
        totals[hname] = {
            "expanded": exp,
            "cost_mean": float(np.mean(ratios)) if ratios else math.nan,
            "cost_max": float(np.max(ratios)) if ratios else math.nan,
            "time_s": t,
        }
    b_exp = max(1, totals["h_adm"]["expanded"])
    b_t = max(1e-12, totals["h_adm"]["time_s"])
    for v in totals.values():
        v["expanded_ratio"] = v["expanded"] / b_exp
        v["time_ratio"] = v["time_s"] / b_t
    for i, p in enumerate(problems):
        rows.append(
            {
                "query": i,
                "start": list(map(int, np.asarray(p.start).ravel())),
                "goal": list(map(int, np.asarray(p.goal).ravel())),
                **{
                    f"{k}_{hname}": getattr(res[i], k)
                    for hname, (_, res) in runs.items()
                    for k in ("expanded", "cost", "time_s")
                },
            }
        )
    report = PlanReport(
        map=map_name,
        eps=float(eps),
        heuristic=label,
        totals={"queries": len(problems), "heuristics": totals},
        rows=rows,
    )
    return report, base, runs[label][1]


def draw_searches(
    problem: Problem, results: Sequence[tuple[str, SearchResult]], path: str | Path, *, title: str = ""
) -> Path:
    """A PNG of each search of ``problem`` side by side: the map, the cells it expanded, its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    occ = np.asarray(problem.context["occupancy"], dtype=bool)
    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 5.2), squeeze=False)
    for ax, (label, res) in zip(axes[0], results):
        shown = np.ones(occ.shape + (3,))
        shown[occ] = (0.15, 0.15, 0.15)
        cells = np.array([np.asarray(res.states[k]).ravel()[:2] for k in res.closed], dtype=int)
        if len(cells):
            shown[cells[:, 0], cells[:, 1]] = (0.55, 0.75, 0.95)
        ax.imshow(shown, interpolation="nearest")
        if res.path:
            pts = np.array([np.asarray(s).ravel()[:2] for s in res.path])
            ax.plot(pts[:, 1], pts[:, 0], "-", color="tab:red", lw=1.5)
        s, g = np.asarray(problem.start).ravel(), np.asarray(problem.goal).ravel()
        ax.plot(s[1], s[0], "o", color="tab:green", ms=7)
        ax.plot(g[1], g[0], "*", color="tab:red", ms=11)
        ax.set_title(
            f"{label}\n{res.expanded:,} expanded, cost {res.cost:.4g}, {1000 * res.time_s:.1f} ms", fontsize=9
        )
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
