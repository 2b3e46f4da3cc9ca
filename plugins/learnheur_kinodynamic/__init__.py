"""The kinodynamic plugin: ``DoubleIntegrator-v0``, a point mass with bounded speed and acceleration.

It is the second domain shipped with learnheur and the worked example of the plugin guide
(``docs/plugin-guide.md``): it is registered through the ``learnheur.domains`` entry point exactly as
a third-party package would be (see ``pyproject.toml``), and nothing in ``learnheur`` names it.
"""

__all__ = ["DoubleIntegrator", "register_domains"]


def register_domains() -> None:
    """Entry point of the ``learnheur.domains`` group: registers this plugin's ids."""
    import learnheur

    learnheur.register(
        "DoubleIntegrator-v0",
        entry_point="learnheur_kinodynamic.double_integrator:DoubleIntegrator",
        size=30,
        density=0.2,
        max_speed=2,
        max_accel=1,
    )


def __getattr__(name):
    # The domain module imports learnheur; keep that import out of plugin discovery until it is needed.
    if name == "DoubleIntegrator":
        from learnheur_kinodynamic.double_integrator import DoubleIntegrator

        return DoubleIntegrator
    raise AttributeError(name)
