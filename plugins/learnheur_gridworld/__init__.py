"""The grid world plugin: ``GridWorld-v0`` and readers for MovingAI and MP-dataset maps.

It is registered through the ``learnheur.domains`` entry point exactly as a third-party plugin is
(see ``pyproject.toml``); importing it registers nothing by itself.
"""

from learnheur_gridworld.maps import (
    MapFormatError,
    MovingAIQuery,
    load_map,
    load_movingai_map,
    load_movingai_scen,
    load_mpd,
)

__all__ = [
    "GridWorld",
    "MapFormatError",
    "MovingAIQuery",
    "load_map",
    "load_movingai_map",
    "load_movingai_scen",
    "load_mpd",
    "register_domains",
]


def register_domains() -> None:
    """Entry point of the ``learnheur.domains`` group: registers this plugin's ids."""
    import learnheur

    learnheur.register(
        "GridWorld-v0",
        entry_point="learnheur_gridworld.domain:GridWorld",
        size=30,
        density=0.33,
        connectivity=4,
    )


def __getattr__(name):
    # GridWorld imports learnheur; keep that import out of plugin discovery until it is needed.
    if name == "GridWorld":
        from learnheur_gridworld.domain import GridWorld

        return GridWorld
    raise AttributeError(name)
