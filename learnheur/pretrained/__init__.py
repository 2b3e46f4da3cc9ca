"""Models shipped with learnheur: trained, calibrated, loadable offline by name.

Each model is a run folder inside this package (``model.pt``, its calibration and ``heuristic.json``,
``MODEL_CARD.md``: data, training command, measured results, where it helps and where it does not,
licence).

===================================  ====================================================================
name                                 what it serves
===================================  ====================================================================
``gridworld-4``                      ``GridWorld-v0`` (4-connected, unit costs), trained on random 30x30 maps
``gridworld-4-mixed``                the same, fine-tuned on random 30x30 and procedural 64x64 and 128x128
                                     maps of every family in one run
``double-integrator-30``             ``DoubleIntegrator-v0`` (``|v| <= 2``, ``|a| <= 1``), random 30x30 maps
``double-integrator-64``             the same domain on random 64x64 maps at 30 % clutter (its field the
                                     mean over the map's 8 symmetries)
``double-integrator-128``            the same domain on larger maps: 128x128 rooms, bug traps, corridors
                                     and clutter (a narrow U-Net, clipped to its obstacle-aware base)
``double-integrator-128-corridors``  the same on corridor maps alone, its pass over the whole map
``highway-400``                      ``Highway-v0`` (3 lanes, speeds 0-8) on roads of 400 cells and 80 steps
``mp-<class>``                       the MP dataset's classes (``mazes``, ``forest``, ``single-bugtrap``,
                                     ``gaps-and-forest``): 8-connected, every move 1, corner cutting
===================================  ====================================================================

>>> from learnheur import pretrained
>>> pretrained.names()  # doctest: +NORMALIZE_WHITESPACE
['double-integrator-128', 'double-integrator-128-corridors', 'double-integrator-30',
 'double-integrator-64', 'gridworld-4', 'gridworld-4-mixed', 'highway-400', 'mp-forest',
 'mp-gaps-and-forest', 'mp-mazes', 'mp-single-bugtrap']
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["card", "load", "name_of", "names", "path"]

_HERE = Path(__file__).resolve().parent


def names() -> list[str]:
    """The shipped models' names."""
    return sorted(p.name for p in _HERE.iterdir() if (p / "model.pt").is_file())


def name_of(ref: Any) -> str | None:
    """``NAME`` of a checkpoint reference ``"pretrained:NAME"`` (a shipped model), else ``None``."""
    if isinstance(ref, str) and ref.startswith("pretrained:"):
        return ref.split(":", 1)[1]
    return None


def path(name: str) -> Path:
    """The run folder of model ``name`` (a :class:`ValueError` naming the choices if there is none)."""
    folder = _HERE / name
    if not (folder / "model.pt").is_file():
        raise ValueError(f"no pretrained model {name!r}; learnheur ships {', '.join(names()) or 'none'}")
    return folder


def card(name: str) -> str:
    """The model card of ``name`` (markdown)."""
    return (path(name) / "MODEL_CARD.md").read_text()


def load(name: str, **kwargs: Any):
    """``LearnedHeuristic`` of the shipped model ``name`` with the inflation and symmetrisation its
    training recorded (keyword arguments as for :class:`~learnheur.heuristics.LearnedHeuristic`).
    It carries no guarantee alone: plan with ``learnheur.astar(..., eps=2)``."""
    from learnheur.heuristics.learned import LearnedHeuristic

    path(name)  # an unknown name is refused here, naming the shipped ones
    return LearnedHeuristic(f"pretrained:{name}", **kwargs)
