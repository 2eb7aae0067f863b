"""Registry of the collaboration domains: ``get_domain(name)`` and ``DOMAINS``."""

from __future__ import annotations

from importlib import import_module

from app.domains.base import AGENTS, WAIT, Action, Agent, Domain, State

__all__ = ["AGENTS", "DOMAINS", "WAIT", "Action", "Agent", "Domain", "State", "get_domain"]

# name -> module that defines `DOMAIN`, an instance satisfying the Domain protocol.
_MODULES = {
    "sandwich": "app.domains.sandwich",
    "block_sorting": "app.domains.block_sorting",
    "pizza": "app.domains.pizza",
}
DOMAINS: tuple[str, ...] = tuple(_MODULES)


def get_domain(name: str) -> Domain:
    """The domain registered as `name`; unknown names raise ValueError listing the valid ones."""
    if name not in _MODULES:
        raise ValueError(f"unknown domain {name!r}; valid: {', '.join(DOMAINS)}")
    return import_module(_MODULES[name]).DOMAIN
