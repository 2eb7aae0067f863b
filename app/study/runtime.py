"""What the flow takes from the server running it: its settings and the objects its requests share.

`create_app` attaches one `FlowRuntime` to its database engine; the flow, the learner updates and
the belief history read it with `runtime_of(db)`. A session on an engine nobody attached (a
script, a test's own engine) gets the defaults: the settings' own (app.config), no shared cache
and no wake-up signal (waiters poll).
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session

from app.config import Settings


@dataclass(frozen=True)
class FlowSettings:
    """The server settings the flow reads; each default is the one `app.config.Settings` has."""

    update_wait_seconds: float = Settings.model_fields["update_wait_seconds"].default

    @classmethod
    def of(cls, settings: Settings) -> FlowSettings:
        """The flow's part of the server's settings."""
        return cls(update_wait_seconds=settings.update_wait_seconds)


@dataclass(frozen=True)
class FlowRuntime:
    """The settings, the cache of built feedback sets (app.study.beliefs.OptionsCache) and the
    condition a stored learner update notifies (app.study.updates) of one app's database."""

    settings: FlowSettings = FlowSettings()
    options_cache: Any = None
    update_done: threading.Condition | None = None


DEFAULT = FlowRuntime()
_ATTACHED: weakref.WeakKeyDictionary[Any, FlowRuntime] = weakref.WeakKeyDictionary()


def attach(engine: Any, runtime: FlowRuntime) -> FlowRuntime:
    """Make `runtime` the one every session on `engine` reads."""
    _ATTACHED[engine] = runtime
    return runtime


def runtime_of(db: Session) -> FlowRuntime:
    """The runtime attached to `db`'s engine, else the defaults."""
    return _ATTACHED.get(db.get_bind(), DEFAULT)
