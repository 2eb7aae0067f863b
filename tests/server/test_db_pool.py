"""PostgreSQL connections are kept, not opened per request, up to the pool's size (issue 26).

With an overflow, a connection past the pool's size was closed when it came back: under load
(more requests in flight than the pool held) every such request opened a new backend, and on
2 cores that churn took the box over at 350-400 participants (docs/server.md, capacity).
"""

from __future__ import annotations

from contextlib import ExitStack

import pytest
from sqlalchemy import event, text

from app.config import Settings
from app.db.engine import DB_POOL_SIZE, make_engine


def connects_over_two_bursts(engine, width: int) -> list[int]:
    """New DBAPI connections opened by each of two bursts of `width` connections at once."""
    opened: list[int] = [0, 0]
    burst = [0]
    event.listen(engine, "connect", lambda *_: opened.__setitem__(burst[0], opened[burst[0]] + 1))
    for burst[0] in (0, 1):
        with ExitStack() as stack:
            for _ in range(width):
                stack.enter_context(engine.connect()).execute(text("SELECT 1"))
    return opened


@pytest.mark.postgres
def test_a_burst_as_wide_as_the_pool_opens_no_connection_the_second_time(db_url):
    if db_url.startswith("sqlite"):
        pytest.skip("PostgreSQL's pool")
    engine = make_engine(db_url, pool_size=12)
    try:
        assert connects_over_two_bursts(engine, 12) == [12, 0]
        assert engine.pool.size() == 12 and engine.pool.checkedin() == 12
    finally:
        engine.dispose()


def test_the_servers_pool_size_is_a_setting():
    assert Settings(db_pool_size=7).db_pool_size == 7
    assert Settings().db_pool_size == DB_POOL_SIZE
    with pytest.raises(ValueError):
        Settings(db_pool_size=0)
