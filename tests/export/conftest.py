"""Export tests run on SQLite (the PostgreSQL schema is covered by the migration tests)."""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from tests.admin.conftest import admin_app
from tests.bots import Bot, run_session


@contextmanager
def bot_study(tmp: Path, seeds: tuple[int, ...]) -> Iterator[tuple[str, Any, list]]:
    """A migrated SQLite file with one bot session of the test Study A per seed, updates done."""
    from tests.conftest import make_settings, migrate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient
    url = f"sqlite:///{tmp / 'study.sqlite'}"
    migrate(url)
    with TestClient(admin_app(make_settings(url, tmp))) as client:
        records = [run_session(client, "test_a", Bot(np.random.default_rng(s))) for s in seeds]
        wait_for_updates(client)
        yield url, client, records


def wait_for_updates(client, tries: int = 600) -> None:
    """The belief updates run off the request path: let the last ones finish."""
    from sqlalchemy import func, select

    from app.db.models import LearnerUpdate

    for _ in range(tries):
        with client.app.state.sessionmaker() as db:
            pending = db.scalar(select(func.count()).select_from(LearnerUpdate)
                                .where(LearnerUpdate.status != "done"))
        if not pending:
            return
        time.sleep(0.05)
    raise AssertionError("learner updates did not finish")
