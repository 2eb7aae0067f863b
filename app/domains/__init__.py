"""The collaboration domains: ``get_plugin(id)``, ``get_domain(id)`` (its rules), ``domain_ids()``.

Domains come from installed packages' ``implied_study.domains`` entry points (app.domains.registry;
the paper's three are declared in the platform's own pyproject.toml) or a ``"module:attr"`` pilot.
"""

from __future__ import annotations

from typing import Any

from app.domains.base import AGENTS, DEFAULT_HANDS, WAIT, Action, Agent, Domain, State, hands_of
from app.domains.plugin import DomainPlugin, MissingLayer
from app.domains.registry import DomainError, Registry

__all__ = ["AGENTS", "DEFAULT_HANDS", "DOMAINS", "WAIT", "Action", "Agent", "Domain", "DomainError",
           "DomainPlugin", "MissingLayer", "State", "domain_ids", "get_domain", "get_plugin",
           "hands_of", "registry", "use_registry"]

_registry: Registry | None = None


def registry() -> Registry:
    """The process's registry of installed domains (discovered on first use)."""
    global _registry
    if _registry is None:
        _registry = Registry()
    return _registry


def use_registry(new: Registry | None) -> Registry | None:
    """Swap the process's registry (tests; None: rediscover); returns the previous one."""
    global _registry
    previous, _registry = _registry, new
    return previous


def get_plugin(name: str) -> DomainPlugin:
    """The plugin of domain `name` (id or ``module:attr``); a DomainError says why not."""
    return registry().get(name)


def get_domain(name: str) -> Domain:
    """The rules of domain `name`; unknown names raise ValueError listing the installed ones."""
    return get_plugin(name).rules


def domain_ids(*layers: str) -> tuple[str, ...]:
    """Installed domain ids that load and provide every one of `layers`, sorted."""
    found = []
    for name in registry().ids():
        try:
            plugin = get_plugin(name)
        except DomainError:
            continue  # reported by `implied domains` and at the study that names it
        if all(getattr(plugin, layer) is not None for layer in layers):
            found.append(name)
    return tuple(found)


def __getattr__(name: str) -> Any:
    """``DOMAINS``: every installed domain id that loads, computed on access (not at import)."""
    if name == "DOMAINS":
        return domain_ids()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
