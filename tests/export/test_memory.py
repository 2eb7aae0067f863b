"""The export's memory does not grow with the number of sessions (issue 12, tracemalloc).

One recorded bot session is copied into a 15- and a 30-session database; with batches of 100
rows both exports peak at about one batch (the old export held every table, whole, at once, so
its peak doubled with the sessions). The exports are measured in a fresh interpreter:
tracemalloc counts every thread's allocations, and a test worker may still run threads an
earlier test started (a learner update importing numba allocated ~8 MB in one CI run).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest
from sqlalchemy import create_engine

from app.db.engine import make_engine, make_sessionmaker
from app.export.study import export_study
from tests.export.conftest import bot_study
from tests.export.generate import multiply

pytestmark = pytest.mark.slow  # minutes on 2 cores: out of the fast tier (docs/testing.md)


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


def _measure(urls: list[str], out: Path) -> None:
    """In a fresh interpreter: a warm-up export, then each URL's peak and counts, as JSON."""
    import pyarrow.parquet  # noqa: F401  (imported before measuring)

    from app.export import rows, writers

    rows.BATCH = writers.BATCH = 100
    _peak(urls[0], out / "warm", "parquet")  # first-use imports and caches
    print(json.dumps([_peak(url, out / str(i), "parquet") for i, url in enumerate(urls)]))


def test_export_memory_is_flat_in_the_number_of_sessions(grown, tmp_path):
    code = ("import sys, json; from pathlib import Path; from tests.export.test_memory import "
            "_measure; _measure(json.loads(sys.argv[1]), Path(sys.argv[2]))")
    done = subprocess.run([sys.executable, "-c", code, json.dumps([grown[15], grown[30]]),
                           str(tmp_path)], capture_output=True, text=True, timeout=600,
                          cwd=Path(__file__).resolve().parents[2], check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    (peak15, counts15), (peak30, counts30) = json.loads(done.stdout.strip().splitlines()[-1])
    assert counts30["sessions"] == 30 and counts15["sessions"] == 15
    assert counts30["belief_snapshots"] == 2 * counts15["belief_snapshots"] > 4 * 100
    assert peak30 < 1.25 * peak15, (peak15, peak30)  # held whole, it would double
    assert peak30 < 24 * 2**20
