"""Explorers that turn problems into labelled samples: backward PHS and its baselines."""

from learnheur.explore.explorers import (
    EXPLORERS,
    BackwardDijkstra,
    BackwardPHS,
    Exploration,
    Explorer,
    OptimalPath,
    Sample,
    from_search,
    make_explorer,
)

__all__ = [
    "EXPLORERS",
    "BackwardDijkstra",
    "BackwardPHS",
    "Exploration",
    "Explorer",
    "OptimalPath",
    "Sample",
    "from_search",
    "make_explorer",
]
