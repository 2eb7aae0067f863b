"""Which domains exist: entry points of installed packages, plus ``module:attr`` pilots.

An installed package declares ``[project.entry-points."implied_study.domains"] my_task =
"my_pkg:PLUGIN"`` (Gymnasium's ``gymnasium.envs`` pattern); the platform's own three domains are
declared the same way in its pyproject.toml. Plugins load on first use. Two distributions
claiming one id, or a plugin that fails to import, make *that id* fail with a message naming
both distributions or carrying the traceback; every other domain keeps working.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import tomllib
import traceback
from dataclasses import dataclass, replace
from importlib import import_module
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path

from app.domains.plugin import DomainError, DomainPlugin, check_plugin

__all__ = ["GROUP", "DomainError", "Registration", "Registry", "load_reference"]

GROUP = "implied_study.domains"
PLATFORM = "implied-study"
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Registration:
    """One declared domain: id, "module:attr" and the distribution (name, version) declaring it."""

    id: str
    value: str
    distribution: str = ""  # "" for a module:attr pilot (unpackaged)
    distribution_version: str = ""

    @property
    def where(self) -> str:
        """``dist==version`` or "unpackaged"."""
        return f"{self.distribution}=={self.distribution_version}" if self.distribution \
            else "unpackaged"


def _registration(ep: EntryPoint) -> Registration:
    dist = getattr(ep, "dist", None)
    name = dist.metadata["Name"] if dist is not None else ""
    return Registration(ep.name, ep.value, name or "", dist.version if dist is not None else "")


def _source_tree_registrations() -> list[Registration]:
    """The platform's own entry points read from its pyproject.toml (stale installed metadata).

    An editable install made before the domains became entry points has no ``implied_study.domains``
    group; the table in pyproject.toml is the one list either way (re-run scripts/setup.sh).
    """
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    if not pyproject.is_file():
        return []
    data = tomllib.loads(pyproject.read_text(encoding="utf-8"))
    table = data.get("project", {}).get("entry-points", {}).get(GROUP, {})
    if table:
        log.warning("the installed implied-study metadata declares no %s entry points; using "
                    "%s (re-run scripts/setup.sh to reinstall)", GROUP, pyproject)
    version = data.get("project", {}).get("version", "")
    return [Registration(k, v, PLATFORM, version) for k, v in table.items()]


def discover(eps: list[EntryPoint] | None = None) -> list[Registration]:
    """Every registration of the group (duplicates of one distribution's declaration dropped)."""
    found = [_registration(ep) for ep in (entry_points(group=GROUP) if eps is None else eps)]
    if eps is None and not any(r.distribution == PLATFORM for r in found):
        found += _source_tree_registrations()
    unique: dict[tuple[str, str, str], Registration] = {}
    for reg in found:  # an editable install can be seen twice on sys.path
        unique.setdefault((reg.id, reg.value, reg.distribution), reg)
    return list(unique.values())


def load_reference(reference: str) -> DomainPlugin:
    """The plugin at ``"module:attr"`` (a pilot domain: recorded as unpackaged)."""
    module_name, sep, attr = reference.partition(":")
    if not sep or not module_name or not attr:
        raise DomainError(f"domain reference {reference!r}: expected 'module:attr'")
    obj = import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return check_plugin(obj, reference)


class Registry:
    """Declared domains by id, loaded on first use; load failures are kept per id."""

    def __init__(self, registrations: list[Registration] | None = None) -> None:
        self._given = registrations
        self._declared: dict[str, list[Registration]] | None = None
        self._loaded: dict[str, DomainPlugin] = {}
        self._failed: dict[str, str] = {}
        self._lock = threading.RLock()

    def declared(self) -> dict[str, list[Registration]]:
        """id -> every registration claiming it (more than one: a conflict)."""
        with self._lock:
            if self._declared is None:
                regs = discover() if self._given is None else self._given
                self._declared = {}
                for reg in regs:
                    self._declared.setdefault(reg.id, []).append(reg)
            return self._declared

    def ids(self) -> tuple[str, ...]:
        """Every declared id, sorted (including ones that fail to load)."""
        return tuple(sorted(self.declared()))

    def get(self, name: str) -> DomainPlugin:
        """The plugin `name` (an id or a ``module:attr`` pilot); DomainError says why not."""
        with self._lock:
            if name in self._loaded:
                return self._loaded[name]
            if ":" in name:
                return self._add_pilot(name)
            if name in self._failed:
                raise DomainError(self._failed[name])
            regs = self.declared().get(name)
            if not regs:
                raise DomainError(f"unknown domain {name!r}; installed: "
                                  f"{', '.join(self.ids()) or 'none'} (`implied domains`)")
            if len({r.distribution for r in regs}) > 1 or len(regs) > 1:
                claims = "; ".join(f"{r.where} ({r.value})" for r in regs)
                self._failed[name] = f"domain {name!r} is declared twice: {claims}"
                raise DomainError(self._failed[name])
            return self._load(regs[0])

    def _load(self, reg: Registration) -> DomainPlugin:
        try:
            plugin = load_reference(reg.value)
            if plugin.id != reg.id:
                raise DomainError(f"entry point {reg.id!r} = {reg.value!r} loads a plugin whose "
                                  f"rules.NAME is {plugin.id!r}")
        except Exception:
            self._failed[reg.id] = (f"domain {reg.id!r} ({reg.value}, {reg.where}) failed to "
                                    f"load:\n{traceback.format_exc()}")
            log.error("%s", self._failed[reg.id])
            raise DomainError(self._failed[reg.id]) from None
        plugin = replace(plugin, distribution=reg.distribution,
                         distribution_version=reg.distribution_version, source=reg.value)
        self._loaded[reg.id] = plugin
        return plugin

    def _add_pilot(self, reference: str) -> DomainPlugin:
        try:
            plugin = replace(load_reference(reference), source=reference)
        except DomainError:
            raise
        except Exception as error:
            raise DomainError(f"domain {reference!r} failed to load:\n"
                              f"{traceback.format_exc()}") from error
        other = self._loaded.get(plugin.id) or (self.declared().get(plugin.id) or [None])[0]
        if other is not None and getattr(other, "source", reference) != reference:
            where = other.where if isinstance(other, Registration) else other.source
            raise DomainError(f"domain {reference!r} has id {plugin.id!r}, already declared by "
                              f"{where}")
        self._loaded[reference] = self._loaded[plugin.id] = plugin
        return plugin

    def failures(self) -> dict[str, str]:
        """id -> why it cannot be used, after trying to load every declared id."""
        for name in self.ids():
            with contextlib.suppress(DomainError):
                self.get(name)
        return dict(self._failed)
