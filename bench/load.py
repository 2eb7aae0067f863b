"""Load benchmark: N simulated participants complete whole sessions over HTTP against a real server.

Prints throughput and p50/p95/p99 latency per endpoint for N participants at once (default 50),
the ratio of each p95 to the same endpoint's p95 with one participant (baseline, same process),
and with ``--ramp`` the largest N (of the levels tried) whose overall p95 stays under 300 ms.
Participants think between pages (``--think`` mean seconds, exponential; 0 = hammer the server).
Every run also checks the DB holds exactly what was submitted. Backends: ``sqlite`` (one uvicorn
worker) and ``postgres`` (gunicorn with ``--workers`` uvicorn workers; needs
IMPLIED_TEST_POSTGRES_URL). Each level runs ``--rounds`` sessions per participant.

Run: ``.venv/bin/python bench/load.py [--backend sqlite|postgres] [-n 50] [--think 1.0]
[--ramp 10,25,50,75,100] [--images]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from contextlib import ExitStack
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.system import live  # noqa: E402
from tests.system.checks import check_all, wait_for_updates  # noqa: E402
from tests.system.driver import Participant, Recorder, percentile  # noqa: E402

P95_TARGET_MS = 300.0


def run_level(server: live.LiveServer, n: int, rounds: int, think: float, images: bool,
              seed: int) -> tuple[Recorder, float, list]:
    """`n` participants at once, each running `rounds` sessions; (recorder, seconds, ledgers)."""
    recorder = Recorder()
    ledgers: list = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def one(i: int) -> None:
        try:
            for r in range(rounds):
                ledger = Participant(server.url, live.TINY_STUDY_ID, seed + i * 100 + r,
                                     recorder, images=images, think=think).run()
                with lock:
                    ledgers.append(ledger)
        except BaseException as exc:  # reported after the level
            errors.append(exc)

    started = time.perf_counter()
    threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(n)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    elapsed = time.perf_counter() - started
    if errors:
        raise errors[0]
    return recorder, elapsed, ledgers


def overall_p95(recorder: Recorder) -> float:
    return percentile([s for _, status, s in recorder.rows if status < 500], 95)


def report(title: str, recorder: Recorder, elapsed: float, sessions: int,
           baseline: dict[str, float] | None) -> None:
    """One table: endpoint, count, p50/p95/p99 ms, ratio of p95 to the baseline's p95."""
    rows = recorder.rows
    print(f"\n{title}: {len(rows)} requests, {sessions} sessions in {elapsed:.1f} s = "
          f"{len(rows) / elapsed:.1f} req/s, {sessions * 60 / elapsed:.1f} sessions/min, "
          f"5xx: {len(recorder.server_errors())}")
    print(f"{'endpoint':<24}{'count':>7}{'p50 ms':>9}{'p95 ms':>9}{'p99 ms':>9}{'p95/base':>10}")
    for endpoint, values in sorted(recorder.by_endpoint().items()):
        p95 = percentile(values, 95)
        ratio = f"{p95 / baseline[endpoint]:.2f}" if baseline and endpoint in baseline else "-"
        print(f"{endpoint:<24}{len(values):>7}{percentile(values, 50):>9.1f}{p95:>9.1f}"
              f"{percentile(values, 99):>9.1f}{ratio:>10}")
    print(f"{'all':<24}{len(rows):>7}{'':>9}{overall_p95(recorder):>9.1f}")


def verify(server: live.LiveServer, ledgers: list) -> None:
    """Fail loudly if the DB does not hold exactly what the participants submitted."""
    statuses = wait_for_updates(server.db_url, timeout=600)
    problems, expected, stored = check_all(server.db_url, ledgers)
    ok = not problems and stored == expected and set(statuses) <= {"done"}
    print(f"records submitted {sum(expected.values())}, stored {sum(stored.values())}, "
          f"updates {statuses}: {'exact' if ok else 'MISMATCH'}")
    if not ok:
        raise SystemExit("\n".join(problems[:20]) or f"{expected} != {stored}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("sqlite", "postgres"), default="sqlite")
    parser.add_argument("-n", type=int, default=50, help="participants at once")
    parser.add_argument("--workers", type=int, default=2, help="gunicorn workers (postgres)")
    parser.add_argument("--rounds", type=int, default=1, help="sessions per participant")
    parser.add_argument("--think", type=float, default=1.0, help="mean think time per page, s")
    parser.add_argument("--ramp", default="", help="comma-separated N levels to search")
    parser.add_argument("--images", action="store_true", help="also fetch each action image")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)

    with ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        if args.backend == "sqlite":
            server = stack.enter_context(live.sqlite_server(tmp))
        else:
            if not live.postgres_admin_url():
                raise SystemExit("IMPLIED_TEST_POSTGRES_URL is not set")
            server = stack.enter_context(live.postgres_server(tmp, workers=args.workers))
        print(f"backend {args.backend}, think {args.think} s, images {args.images}, "
              f"server {' '.join(server.command()[:2])}")
        try:
            run_all(server, args)
        except BaseException:
            print(f"--- server log (end) ---\n{server.log(8000)}", file=sys.stderr)
            raise
    return 0


def run_all(server: live.LiveServer, args: argparse.Namespace) -> None:
    """Baseline, the N level, the ramp, then the exact-storage check."""
    base, elapsed, ledgers = run_level(server, 1, 2, args.think, args.images, args.seed)
    baseline = {k: percentile(v, 95) for k, v in base.by_endpoint().items()}
    report("baseline N=1", base, elapsed, len(ledgers), None)
    rec, elapsed, more = run_level(server, args.n, args.rounds, args.think, args.images,
                                   args.seed + 10_000)
    report(f"N={args.n}", rec, elapsed, len(more), baseline)
    ledgers += more
    best = None
    for level in [int(x) for x in args.ramp.split(",") if x.strip()]:
        rec, elapsed, more = run_level(server, level, args.rounds, args.think, args.images,
                                       args.seed + 20_000 + level * 1000)
        ledgers += more
        p95 = overall_p95(rec)
        print(f"ramp N={level}: p95 {p95:.1f} ms, {len(rec.rows) / elapsed:.1f} req/s, "
              f"5xx {len(rec.server_errors())}")
        if p95 < P95_TARGET_MS and not rec.server_errors():
            best = level
        else:
            break
    if args.ramp:
        print(f"max N with p95 < {P95_TARGET_MS:.0f} ms (levels tried): {best}")
    verify(server, ledgers)


if __name__ == "__main__":
    sys.exit(main())
