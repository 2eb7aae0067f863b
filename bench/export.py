"""Export benchmark (issue 12): store size, export time and peak RSS per format, participants'
p95 during an export against the same run without one.

Input: a Study A database built through the flow by `bench/study_db.py` (60 participants). Each
export runs as ``implied export`` in its own process (peak RSS of that process tree). Then a
server (uvicorn) on a copy of the database serves `--live` new simulated participants twice:
without an export (the baseline), and while exports run back to back; the ratio of their p95s
is printed (same process, same machine load).

    .venv/bin/python bench/export.py --db var/bench/study_a.sqlite --live 6 --steps 8
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.rss import load, measure  # noqa: E402
from bench.serve import free_port, participant, pct, wait_healthy  # noqa: E402

PY = sys.executable


def store(db: Path) -> str:
    """Size of the SQLite store and its largest tables' row counts."""
    import sqlite3

    size = sum(p.stat().st_size for p in db.parent.glob(db.name + "*")) / 1e6
    con = sqlite3.connect(db)
    try:
        counts = {t: con.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                  for t in ("sessions", "steps", "learner_updates", "derived_labels",
                            "belief_snapshots", "unchosen_labels")}
        completed = con.execute("SELECT count(*) FROM sessions WHERE status = 'completed'"
                                ).fetchone()[0]
    finally:
        con.close()
    return (f"store {size:.1f} MB, {completed} completed sessions; "
            + ", ".join(f"{k} {v}" for k, v in counts.items()))


def export_once(url: str, fmt: str, out: Path, derived: str = "final"
                ) -> tuple[float, float, float]:
    """(seconds, peak RSS MB, CPU seconds) of one ``implied export`` process."""
    shutil.rmtree(out, ignore_errors=True)
    wall, peak, code, cpu = measure(
        [PY, "-m", "app.cli", "export", "--study", "study_a", "--format", fmt, "--out", str(out),
         "--url", url, "--derived", derived], cwd=ROOT)
    if code != 0:
        raise RuntimeError(f"export {fmt} failed")
    return wall, peak, cpu


def start_server(db: Path, port: int) -> subprocess.Popen:
    """uvicorn on `db` (already migrated), as `scripts/serve.sh` runs it."""
    import os

    env = {**os.environ, "IMPLIED_DATABASE_URL": f"sqlite:///{db}",
           "IMPLIED_VAR_DIR": str(db.parent / "var"),
           "IMPLIED_STUDIES": f'["{ROOT / "studies" / "study_a.toml"}"]',
           "IMPLIED_RENDER_POOL_SIZE": "1"}
    proc = subprocess.Popen([PY, "-m", "uvicorn", "--factory", "app.main:create_app", "--host",
                             "127.0.0.1", "--port", str(port), "--log-level", "warning",
                             "--no-access-log"], env=env, cwd=ROOT)
    return wait_healthy(proc, port, seconds=120, poll=0.5)


async def live(port: int, n: int, steps: int, think: float, first: int) -> list[float]:
    """Submission times (ms) of `n` new participants walking `steps` steps."""
    timings: dict[str, list[float]] = defaultdict(list)
    async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=120) as client:
        await asyncio.gather(*(participant(client, first + i, steps, think, timings)
                               for i in range(n)))
    return [v for k, vs in timings.items() if k.startswith("submit") and "[server]" not in k
            for v in vs]


def during_export(db: Path, n: int, steps: int, think: float, fmt: str) -> dict[str, float]:
    """Participants' p95 without an export, then while exports run back to back."""
    port = free_port()
    server = start_server(db, port)
    exports = 0
    try:
        quiet = asyncio.run(live(port, n, steps, think, first=1000))
        with tempfile.TemporaryDirectory() as tmp:
            stop = [False]

            def loop() -> None:
                nonlocal exports
                while not stop[0]:
                    subprocess.run([PY, "-m", "app.cli", "export", "--study", "study_a",
                                    "--format", fmt, "--out", f"{tmp}/x", "--url",
                                    f"sqlite:///{db}"], cwd=ROOT, check=True,
                                   stdout=subprocess.DEVNULL)
                    exports += 1

            import threading

            thread = threading.Thread(target=loop, daemon=True)
            thread.start()
            time.sleep(2.0)  # the export is reading when the participants start
            busy = asyncio.run(live(port, n, steps, think, first=2000))
            stop[0] = True
            thread.join()
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(30)
        except subprocess.TimeoutExpired:
            server.kill()
    return {"p95_quiet": pct(quiet, 95), "p95_export": pct(busy, 95),
            "max_export": max(busy), "n_submits": len(busy), "exports": exports}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--db", type=Path, default=ROOT / "var" / "bench" / "study_a.sqlite")
    parser.add_argument("--formats", nargs="+", default=["csv", "parquet", "jsonl"])
    parser.add_argument("--live", type=int, default=6, help="participants during the export")
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--think", type=float, default=0.5)
    parser.add_argument("--no-live", action="store_true", help="skip the participants' p95 run")
    args = parser.parse_args()
    if not args.db.exists():
        sys.exit(f"{args.db} missing: build it with bench/study_db.py")
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "copy.sqlite"
        shutil.copyfile(args.db, db)
        url = f"sqlite:///{db}"
        print(store(db), f"({load()})")
        for fmt in args.formats:
            wall, peak, cpu = export_once(url, fmt, Path(tmp) / fmt)
            size = sum(p.stat().st_size for p in (Path(tmp) / fmt).iterdir()) / 1e6
            print(f"export {fmt:8s} --derived final: {wall:6.1f} s wall, {cpu:6.1f} s CPU, "
                  f"peak RSS {peak:6.0f} MB, "
                  f"{size:.1f} MB written ({load()})")
        wall, peak, cpu = export_once(url, "csv", Path(tmp) / "all", derived="all")
        rows = sum(1 for _ in (Path(tmp) / "all" / "derived_label_history.csv").open()) - 1
        print(f"export csv      --derived all:   {wall:6.1f} s wall, {cpu:6.1f} s CPU, "
              f"peak RSS {peak:6.0f} MB, "
              f"{rows} derived-label rows (the whole-history table)")
        if args.no_live:
            return
        result = during_export(db, args.live, args.steps, args.think, "parquet")
        print(f"participants' submissions: p95 {result['p95_quiet']:.0f} ms without an export, "
              f"{result['p95_export']:.0f} ms during {result['exports']} back-to-back parquet "
              f"exports (max {result['max_export']:.0f} ms, {result['n_submits']} submissions): "
              f"ratio {result['p95_export'] / result['p95_quiet']:.2f}x ({load()})")


if __name__ == "__main__":
    main()
