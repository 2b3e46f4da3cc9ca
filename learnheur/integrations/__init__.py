"""Bridges from learnheur's heuristics to other planners.

* :mod:`learnheur.integrations.ompl`: the learned cost-to-go inside OMPL's planners (BIT*, FMT*, ...),
  as an ``OptimizationObjective``. Needs ``pip install "learnheur[ompl]"``.

Importing this package imports no third-party planner.
"""
