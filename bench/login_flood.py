"""Login flood benchmark (issue 20): participants' write latency with and without 16 attackers.

A few participants start sessions and answer their consent page in a loop (two writes each
round) against a real server; the same loop runs again while `--attackers` clients POST wrong
passwords to /admin/login as fast as they are answered, a fresh random username each time.
Prints participants' write p50/p95/max without and with the flood, their ratio (target: p95
with the flood <= 2x without), and what the attackers got (401 = verified, 429 = refused).

``--distributed`` lifts the per-address limit (IMPLIED_ADMIN_LOGIN_MAX_FAILURES_CLIENT) so every
attempt reaches a password check, as a flood from many addresses would; without it the
attackers, all on 127.0.0.1, are refused by the per-address limit after 50 failures.

Run: ``nice -n 10 .venv/bin/python bench/login_flood.py [--backend sqlite|postgres]
[--seconds 10] [--participants 4] [--attackers 16] [--distributed]``
"""

from __future__ import annotations

import argparse
import secrets
import sys
import tempfile
import threading
import time
from collections import Counter
from contextlib import ExitStack
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.system import live  # noqa: E402
from tests.system.adminlogin import csrf_field  # noqa: E402
from tests.system.driver import percentile  # noqa: E402

START = f"/api/v1/studies/{live.TINY_STUDY_ID}/sessions"


def participant_writes(base: str, stop: threading.Event, out: list[float]) -> None:
    """Start a session and answer its consent page, again and again; each write's seconds."""
    from tests.bots import Bot

    bot = Bot(np.random.default_rng(0))
    with httpx.Client(base_url=base, timeout=120) as client:
        while not stop.is_set():
            t0 = time.perf_counter()
            started = client.post(START, json={"recruitment": {}})
            out.append(time.perf_counter() - t0)
            started.raise_for_status()
            data = started.json()
            page = data["page"]
            t0 = time.perf_counter()
            answered = client.post(f"/api/v1/sessions/{data['token']}/submit", json={
                "position": page["position"], "kind": page["kind"], "payload": bot.answer(page)})
            out.append(time.perf_counter() - t0)
            answered.raise_for_status()


def attacker(base: str, stop: threading.Event, statuses: Counter, lock: threading.Lock) -> None:
    """Wrong passwords for random usernames, each with the login form's fresh CSRF token."""
    with httpx.Client(base_url=base, timeout=120) as client:
        token = csrf_field(client.get("/admin/login").text)
        while not stop.is_set():
            response = client.post("/admin/login", data={
                "username": secrets.token_hex(6), "password": "wrong-password-123",
                "csrf_token": token}, follow_redirects=False)
            token = csrf_field(response.text) or token
            with lock:
                statuses[response.status_code] += 1


def phase(base: str, seconds: float, participants: int, attackers: int) -> tuple[list, Counter]:
    """Participants' write latencies over `seconds`, with `attackers` flooding the login."""
    stop, lock = threading.Event(), threading.Lock()
    latencies: list[float] = []
    statuses: Counter = Counter()
    threads = [threading.Thread(target=attacker, args=(base, stop, statuses, lock), daemon=True)
               for _ in range(attackers)]
    for thread in threads:
        thread.start()
    if attackers:
        time.sleep(1.0)  # let the flood build up before measuring
    writers = [threading.Thread(target=participant_writes, args=(base, stop, latencies),
                                daemon=True) for _ in range(participants)]
    for thread in writers:
        thread.start()
    time.sleep(seconds)
    stop.set()
    for thread in writers + threads:
        thread.join(150)
    return latencies, statuses


def line(name: str, values: list[float]) -> str:
    return (f"{name:<14} writes {len(values):>5}  p50 {percentile(values, 50):7.1f} ms  "
            f"p95 {percentile(values, 95):7.1f} ms  max {max(values) * 1000:7.1f} ms")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("sqlite", "postgres"), default="sqlite")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--participants", type=int, default=4)
    parser.add_argument("--attackers", type=int, default=16)
    parser.add_argument("--workers", type=int, default=2, help="gunicorn workers (postgres)")
    parser.add_argument("--distributed", action="store_true",
                        help="no per-address limit: every attempt reaches a password check")
    args = parser.parse_args(argv)
    env = {"IMPLIED_ADMIN_LOGIN_MAX_FAILURES_CLIENT": "100000000"} if args.distributed else {}
    with ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        if args.backend == "sqlite":
            server = stack.enter_context(live.sqlite_server(tmp, extra_env=env))
        else:
            if not live.postgres_admin_url():
                raise SystemExit("IMPLIED_TEST_POSTGRES_URL is not set")
            server = stack.enter_context(live.postgres_server(tmp, workers=args.workers,
                                                              extra_env=env))
        print(f"backend {args.backend}, {args.participants} participants, {args.attackers} "
              f"attackers, {args.seconds:.0f} s per phase, distributed {args.distributed}")
        quiet, _ = phase(server.url, args.seconds, args.participants, 0)
        flooded, statuses = phase(server.url, args.seconds, args.participants, args.attackers)
        print(line("no flood", quiet))
        print(line("login flood", flooded))
        ratio = percentile(flooded, 95) / percentile(quiet, 95)
        print(f"p95 ratio {ratio:.2f} (target <= 2.00); attackers' answers {dict(statuses)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
