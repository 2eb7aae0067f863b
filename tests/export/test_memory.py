"""The export's memory does not grow with the number of sessions (issue 12, tracemalloc).

One recorded bot session is copied into a 15- and a 30-session database; with batches of 100
rows both exports peak at about one batch (the old export held every table, whole, at once, so
its peak doubled with the sessions).
"""

from __future__ import annotations

import shutil
import tracemalloc

import pytest
from sqlalchemy import create_engine

from app.db.engine import make_engine, make_sessionmaker
from app.export.study import export_study
from tests.export.conftest import bot_study
from tests.export.generate import multiply


@pytest.fixture(scope="module")
def grown(tmp_path_factory):
    """SQLite files with 15 and 30 sessions of the test Study A."""
    tmp = tmp_path_factory.mktemp("memory")
    with bot_study(tmp, (1,)) as (url, _, _):
        pass
    base = url.removeprefix("sqlite:///")
    out = {}
    for sessions in (15, 30):
        path = tmp / f"s{sessions}.sqlite"
        shutil.copyfile(base, path)
        engine = create_engine(f"sqlite:///{path}")
        multiply(engine, sessions - 1)
        engine.dispose()
        out[sessions] = f"sqlite:///{path}"
    return out


def _peak(url: str, out, fmt: str) -> tuple[int, dict[str, int]]:
    engine = make_engine(url)
    try:
        with make_sessionmaker(engine)() as db:
            tracemalloc.start()
            try:
                counts = export_study(db, "test_a", out, fmt)
                peak = tracemalloc.get_traced_memory()[1]
            finally:
                tracemalloc.stop()
    finally:
        engine.dispose()
    return peak, counts


def test_export_memory_is_flat_in_the_number_of_sessions(grown, tmp_path, monkeypatch):
    import pyarrow.parquet  # noqa: F401  (imported before measuring)

    from app.export import tables, writers

    monkeypatch.setattr(tables, "BATCH", 100)
    monkeypatch.setattr(writers, "BATCH", 100)
    _peak(grown[15], tmp_path / "warm", "parquet")  # first-use imports and caches
    peak15, counts15 = _peak(grown[15], tmp_path / "15", "parquet")
    peak30, counts30 = _peak(grown[30], tmp_path / "30", "parquet")
    assert counts30["sessions"] == 30 and counts15["sessions"] == 15
    assert counts30["belief_snapshots"] == 2 * counts15["belief_snapshots"] > 4 * 100
    assert peak30 < 1.25 * peak15, (peak15, peak30)  # held whole, it would double
    assert peak30 < 24 * 2**20
