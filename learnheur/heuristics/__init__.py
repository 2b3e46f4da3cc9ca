"""Heuristics for the search engine: admissible, landmark (differential), bounded, learned (needs torch
when used) and the oracle."""

from learnheur.heuristics.base import (
    AdmissibleHeuristic,
    BatchFn,
    BoundedHeuristic,
    FunctionHeuristic,
    Heuristic,
    NonFiniteHeuristicError,
    WeightedHeuristic,
    ZeroHeuristic,
    as_heuristic,
)
from learnheur.heuristics.landmarks import DifferentialHeuristic
from learnheur.heuristics.learned import (  # torch is imported on first use only
    FieldBaseBound,
    LearnedHeuristic,
    OracleHeuristic,
)
from learnheur.heuristics.safeguard import Safeguarded, map_sha256

__all__ = [
    "AdmissibleHeuristic",
    "BatchFn",
    "BoundedHeuristic",
    "DifferentialHeuristic",
    "FieldBaseBound",
    "FunctionHeuristic",
    "Heuristic",
    "LearnedHeuristic",
    "NonFiniteHeuristicError",
    "OracleHeuristic",
    "Safeguarded",
    "WeightedHeuristic",
    "ZeroHeuristic",
    "as_heuristic",
    "map_sha256",
]
