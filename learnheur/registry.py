"""Versioned domain ids and the plugin registry.

Domains are registered under versioned ids such as ``GridWorld-v0`` and built with :func:`make`.
Third-party packages (and the in-tree plugins) declare a callable in the entry-point group
``learnheur.domains``; it is called once, the first time the registry is read, and registers its ids::

    # pyproject.toml of a plugin
    [project.entry-points."learnheur.domains"]
    mydomains = "my_package:register_domains"

    # my_package/__init__.py
    def register_domains():
        import learnheur
        learnheur.register("Maze-v0", entry_point="my_package.maze:Maze", size=16)

Discovery is lazy (``import learnheur`` reads no entry point) and forgiving: a plugin that fails to
load is a :class:`PluginWarning` naming it, never an import error.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re
import threading
import warnings
from collections.abc import Callable
from importlib import metadata
from typing import Any

from learnheur.domain import Domain

__all__ = [
    "ENTRY_POINT_GROUP",
    "DomainSpec",
    "PluginWarning",
    "RegistryError",
    "list_domains",
    "make",
    "register",
    "spec",
]

ENTRY_POINT_GROUP = "learnheur.domains"
_ID_RE = re.compile(r"^[A-Za-z][\w.:/-]*-v\d+$")


class RegistryError(ValueError):
    """An unknown id, a conflicting registration or a domain that cannot be built."""


class PluginWarning(UserWarning):
    """A plugin in the ``learnheur.domains`` entry-point group failed to load."""


@dataclasses.dataclass(frozen=True)
class DomainSpec:
    """How to build one registered domain (cf. Gymnasium's ``EnvSpec``)."""

    id: str
    entry_point: str | Callable[..., Domain]
    defaults: dict[str, Any] = dataclasses.field(default_factory=dict)
    plugin: str | None = None

    @property
    def target(self) -> str:
        ep = self.entry_point
        return ep if isinstance(ep, str) else f"{ep.__module__}:{ep.__qualname__}"

    def load(self) -> Callable[..., Domain]:
        ep = self.entry_point
        if not isinstance(ep, str):
            return ep
        module_name, _, attr = ep.partition(":")
        try:
            obj: Any = importlib.import_module(module_name)
            for part in attr.split(".") if attr else []:
                obj = getattr(obj, part)
        except Exception as exc:  # noqa: BLE001 - reported with the id that needs it
            raise RegistryError(f"domain {self.id!r}: cannot load entry point {ep!r}: {exc}") from exc
        return obj


_registry: dict[str, DomainSpec] = {}
_lock = threading.RLock()
_plugins_loaded = False
_loading_plugin: str | None = None


def register(id: str, entry_point: str | Callable[..., Domain], **defaults: Any) -> None:
    """Register a domain under a versioned id.

    Parameters
    ----------
    id
        ``Name-vN``. Bump ``N`` whenever a change alters the problems or costs a domain produces:
        datasets and checkpoints record the id and refuse to mix versions.
    entry_point
        ``"package.module:Class"`` (imported only when the domain is made) or a callable returning a
        :class:`~learnheur.domain.Domain`.
    **defaults
        Keyword arguments passed to the entry point; :func:`make` may override them.

    Registering the same target with the same defaults again is a no-op; a different target or
    different defaults under a taken id raise :class:`RegistryError`.
    """
    if not isinstance(id, str) or not _ID_RE.match(id):
        raise RegistryError(f"domain id {id!r} is not of the form 'Name-vN' (e.g. 'GridWorld-v0')")
    _load_plugins()  # so that a clash with a plugin's id is reported here, not later as a plugin warning
    new = DomainSpec(id, entry_point, dict(defaults), plugin=_loading_plugin)
    with _lock:
        old = _registry.get(id)
        if old is not None:
            if old.target == new.target and old.defaults == new.defaults:
                return
            raise RegistryError(
                f"domain id {id!r} is already registered to {old.target!r} with {old.defaults!r}"
                f"{f' by plugin {old.plugin!r}' if old.plugin else ''}; "
                f"refusing {new.target!r} with {new.defaults!r}: choose a new id or version"
            )
        _registry[id] = new


def _load_plugins() -> None:
    global _plugins_loaded, _loading_plugin
    with _lock:
        if _plugins_loaded:
            return
        _plugins_loaded = True
        try:
            entry_points = metadata.entry_points(group=ENTRY_POINT_GROUP)
        except Exception as exc:  # noqa: BLE001 - broken metadata must not break learnheur
            warnings.warn(
                f"cannot read entry points {ENTRY_POINT_GROUP!r}: {exc}", PluginWarning, stacklevel=3
            )
            return
        seen: set[str] = set()
        for ep in sorted(entry_points, key=lambda e: e.name):
            # Several installs of one distribution can list an entry point twice.
            if ep.value in seen:
                continue
            seen.add(ep.value)
            _loading_plugin = ep.name
            try:
                hook = ep.load()
                if not callable(hook):
                    raise TypeError(f"{ep.value!r} is not callable")
                hook()
            except Exception as exc:  # noqa: BLE001 - a broken plugin is a warning, never a failure
                warnings.warn(
                    f"learnheur plugin {ep.name!r} ({ep.value}) failed to load and was skipped: "
                    f"{type(exc).__name__}: {exc}",
                    PluginWarning,
                    stacklevel=3,
                )
            finally:
                _loading_plugin = None


def _reset_plugins_for_tests() -> None:
    """Forget plugin registrations so that the next registry read discovers them again."""
    global _plugins_loaded
    with _lock:
        for key in [k for k, s in _registry.items() if s.plugin is not None]:
            del _registry[key]
        _plugins_loaded = False


def list_domains() -> list[str]:
    """Sorted ids of every registered domain (plugins included).

    Examples
    --------
    >>> import learnheur
    >>> "GridWorld-v0" in learnheur.list_domains()
    True
    """
    _load_plugins()
    with _lock:
        return sorted(_registry)


def spec(id: str) -> DomainSpec:
    """The :class:`DomainSpec` registered under ``id``."""
    _load_plugins()
    with _lock:
        found = _registry.get(id)
    if found is None:
        known = ", ".join(sorted(_registry)) or "none"
        raise RegistryError(f"unknown domain {id!r}; registered domains: {known}")
    return found


def make(id: str, **overrides: Any) -> Domain:
    """Build the domain registered under ``id``, with its defaults updated by ``overrides``.

    Examples
    --------
    >>> import learnheur
    >>> grid = learnheur.make("GridWorld-v0", size=10)  # the registered defaults, size overridden
    >>> grid.params()["size"], grid.params()["density"], grid.params()["connectivity"]
    ([10, 10], 0.33, 4)
    >>> learnheur.make("GridWorld-v0", colour="red")
    Traceback (most recent call last):
    ...
    learnheur.registry.RegistryError: domain 'GridWorld-v0' takes no parameter 'colour'; it takes: size, ...
    """
    s = spec(id)
    factory = s.load()
    kwargs = {**s.defaults, **overrides}
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        signature = None
    if signature is not None:
        accepts_any = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
        unknown = [k for k in kwargs if k not in signature.parameters and not accepts_any]
        if unknown:
            allowed = ", ".join(p for p in signature.parameters if p != "self")
            raise RegistryError(
                f"domain {id!r} takes no parameter {', '.join(map(repr, unknown))}; it takes: {allowed}"
            )
    try:
        domain = factory(**kwargs)
    except TypeError as exc:
        raise RegistryError(f"cannot make {id!r} with {kwargs!r}: {exc}") from exc
    # A ValueError (bad parameter, malformed map file) already names its problem: it passes unchanged.
    if not isinstance(domain, Domain):
        raise RegistryError(f"entry point of {id!r} returned {type(domain).__name__}, not a learnheur Domain")
    domain.id = id
    return domain
