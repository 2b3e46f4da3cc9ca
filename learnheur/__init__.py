"""learnheur: learned, eps-admissible heuristics for search-based planners.

The layers, in the order data flows through them:

* :mod:`learnheur.domain` and :mod:`learnheur.registry`: the model of a system and its plugins;
* :mod:`learnheur.search`: the one best-first engine (:func:`astar`, :func:`astar_many` for many queries);
* :mod:`learnheur.explore`: backward PHS and its baselines turn problems into labelled samples;
* :mod:`learnheur.data`: datasets on disk, generated over any ``concurrent.futures.Executor``;
* :mod:`learnheur.heuristics`: admissible, bounded and learned heuristics;
* :mod:`learnheur.pretrained`: models shipped with the package, loadable offline by name.

``import learnheur`` needs only numpy and networkx; torch and ompl are imported by the layers that use them.
"""

from learnheur import pretrained
from learnheur.domain import Domain, DomainSpecs, Problem, Queries
from learnheur.registry import list_domains, make, register
from learnheur.search import BatchResult, SearchResult, astar, astar_many

__version__ = "0.1.0.dev0"

__all__ = [
    "BatchResult",
    "Domain",
    "DomainSpecs",
    "Problem",
    "Queries",
    "SearchResult",
    "__version__",
    "astar",
    "astar_many",
    "list_domains",
    "make",
    "pretrained",
    "register",
]
