"""Heuristics for the search engine: admissible, bounded and (with torch) learned."""

from learnheur.heuristics.base import (
    AdmissibleHeuristic,
    BatchFn,
    BoundedHeuristic,
    FunctionHeuristic,
    Heuristic,
    NonFiniteHeuristicError,
    ZeroHeuristic,
    as_heuristic,
)

__all__ = [
    "AdmissibleHeuristic",
    "BatchFn",
    "BoundedHeuristic",
    "FunctionHeuristic",
    "Heuristic",
    "NonFiniteHeuristicError",
    "ZeroHeuristic",
    "as_heuristic",
]
