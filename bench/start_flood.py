"""Start-flood benchmark (issue 20): a flood from one address is limited, a launch passes.

Against a real server with the default start limits on (IMPLIED_START_BURST_* at their
defaults) and the trusted proxy header set, so each simulated client has an address of its own:

1. a flood: `--flood` starts (default 1,500) from ONE address, `--flood-clients` at a time;
2. right after it, a Prolific-style launch: `--launch` starts (default 200), each with its own
   PROLIFIC_PID and address, spread evenly over one second.

Prints how many of the flood got 201 / 429 and, for the launch, the statuses and the client-side
p50/p95/max latency (target: every launch start 201, p95 <= 500 ms).

Run: ``nice -n 10 .venv/bin/python bench/start_flood.py [--backend sqlite|postgres]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.system import live  # noqa: E402
from tests.system.driver import percentile  # noqa: E402

START = f"/api/v1/studies/{live.TINY_STUDY_ID}/sessions"
LIMITS_ON = {"IMPLIED_START_BURST_PER_ADDRESS": "30", "IMPLIED_START_BURST_PER_STUDY": "300",
             "IMPLIED_TRUSTED_PROXY_HEADER": "X-Forwarded-For"}


def flood(base: str, n: int, clients: int) -> tuple[Counter, float]:
    """`n` starts from one address, `clients` at a time: (statuses, seconds)."""
    statuses: Counter = Counter()
    lock = threading.Lock()
    local = threading.local()

    def one(_: int) -> None:
        if not hasattr(local, "client"):
            local.client = httpx.Client(base_url=base, timeout=60)
        response = local.client.post(START, json={"recruitment": {}},
                                     headers={"X-Forwarded-For": "203.0.113.66"})
        with lock:
            statuses[response.status_code] += 1

    started = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        list(pool.map(one, range(n)))
    return statuses, time.perf_counter() - started


def launch(base: str, n: int, spread: float) -> tuple[Counter, list[float]]:
    """`n` recruits, each its own PID and address, starting evenly over `spread` seconds."""
    statuses: Counter = Counter()
    latencies: list[float] = []
    lock = threading.Lock()
    t0 = time.perf_counter() + 0.5

    def one(i: int) -> None:
        with httpx.Client(base_url=base, timeout=60) as client:
            time.sleep(max(0.0, t0 + i * spread / n - time.perf_counter()))
            began = time.perf_counter()
            response = client.post(START, json={"recruitment": {"PROLIFIC_PID": f"{i:024x}"}},
                                   headers={"X-Forwarded-For": f"10.{i // 250}.{i % 250}.1"})
            with lock:
                latencies.append(time.perf_counter() - began)
                statuses[response.status_code] += 1

    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return statuses, latencies


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("sqlite", "postgres"), default="sqlite")
    parser.add_argument("--flood", type=int, default=1500)
    parser.add_argument("--flood-clients", type=int, default=16)
    parser.add_argument("--launch", type=int, default=200)
    parser.add_argument("--spread", type=float, default=1.0)
    parser.add_argument("--workers", type=int, default=2, help="gunicorn workers (postgres)")
    args = parser.parse_args(argv)
    with ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        if args.backend == "sqlite":
            server = stack.enter_context(live.sqlite_server(tmp, extra_env=LIMITS_ON))
        else:
            if not live.postgres_admin_url():
                raise SystemExit("IMPLIED_TEST_POSTGRES_URL is not set")
            server = stack.enter_context(live.postgres_server(tmp, workers=args.workers,
                                                              extra_env=LIMITS_ON))
        statuses, seconds = flood(server.url, args.flood, args.flood_clients)
        print(f"backend {args.backend}: flood of {args.flood} starts from one address in "
              f"{seconds:.1f} s: {dict(statuses)}")
        statuses, latencies = launch(server.url, args.launch, args.spread)
        print(f"launch of {args.launch} recruits over {args.spread:.1f} s: {dict(statuses)}; "
              f"p50 {percentile(latencies, 50):.0f} ms, p95 {percentile(latencies, 95):.0f} ms, "
              f"max {max(latencies) * 1000:.0f} ms (target: all 201, p95 <= 500 ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
