"""The search engine: one best-first loop behind :func:`astar` and the explorers."""

from learnheur.search.astar import SearchResult, astar, best_first
from learnheur.search.many import BatchResult, QueryResult, astar_many

__all__ = ["BatchResult", "QueryResult", "SearchResult", "astar", "astar_many", "best_first"]
