"""The driving plugin: ``Highway-v0``, an ego vehicle among moving traffic on a space-time lattice.

Registered through the ``learnheur.domains`` entry point like any third-party plugin
(``pyproject.toml``); nothing in ``learnheur`` names it.
"""

__all__ = ["GOAL", "Highway", "register_domains"]


def register_domains() -> None:
    """Entry point of the ``learnheur.domains`` group: registers this plugin's ids."""
    import learnheur

    learnheur.register("Highway-v0", entry_point="learnheur_driving.highway:Highway")


def __getattr__(name):
    # The domain module imports learnheur; keep that import out of plugin discovery until it is needed.
    if name in ("Highway", "GOAL"):
        from learnheur_driving import highway

        return getattr(highway, name)
    raise AttributeError(name)
