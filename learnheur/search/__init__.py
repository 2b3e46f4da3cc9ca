"""The search engine: one best-first loop behind :func:`astar` and the explorers."""

from learnheur.search.astar import SearchResult, astar, best_first

__all__ = ["SearchResult", "astar", "best_first"]
