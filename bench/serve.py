"""Load benchmark: the server in a subprocess (uvicorn), N concurrent simulated participants.

Each participant walks Study A through the JSON API (consent → demographics → instructions →
preference → `--steps` action/feedback steps), fetching every image the pages show (render
included), with `--think` seconds (±50 %) between pages like a person reading. Prints p50/p95 of
the turnaround per endpoint and the learner-update time the server stored; the N=1 run is the
baseline the N=50 run is compared with (ratio of p95s, same process).

    .venv/bin/python bench/serve.py --participants 1 50 --steps 12 --think 1.0
    .venv/bin/python bench/serve.py --participants 200 --steps 6 --think 10 \
        --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test
    .venv/bin/python bench/serve.py --participants 1 200 --arrival --spread 1 --think 0

`--arrival` is a Prolific launch: every participant, with its own PROLIFIC_PID, opens the start
page, starts a session, consents (the balanced assignment) and answers the demographics.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.bots import parse_server_timing  # noqa: E402
from tests.bots import Bot  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fresh_database(workdir: Path, postgres: str | None) -> str:
    """A new SQLite file in `workdir`, or a new database on the PostgreSQL server `postgres`."""
    if not postgres:
        return f"sqlite:///{workdir / 'bench.sqlite'}"
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    name = f"implied_bench_{os.getpid()}_{int(time.time())}"
    engine = create_engine(postgres, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    engine.dispose()
    return make_url(postgres).set(database=name).render_as_string(hide_password=False)


def drop_database(url: str, postgres: str | None) -> None:
    """Drop the PostgreSQL database `fresh_database` made (SQLite files go with the temp dir)."""
    if not postgres:
        return
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    engine = create_engine(postgres, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{make_url(url).database}" WITH (FORCE)'))
    engine.dispose()


def start_server(workdir: Path, port: int, pool: int, update_workers: int,
                 url: str, study: Path | None = None) -> subprocess.Popen:
    """Migrate the fresh database `url` and start uvicorn on it (Study A unless `study`)."""
    study = study or ROOT / "studies" / "study_a.toml"
    env = {**os.environ, "IMPLIED_DATABASE_URL": url, "IMPLIED_VAR_DIR": str(workdir),
           "IMPLIED_STUDIES": json.dumps([str(study)]),
           "IMPLIED_RENDER_POOL_SIZE": str(pool), "IMPLIED_UPDATE_WORKERS": str(update_workers),
           "IMPLIED_START_BURST_PER_ADDRESS": "0",  # all participants come from 127.0.0.1
           "IMPLIED_START_BURST_PER_STUDY": "0",  # (bench/start_flood.py measures the limits)
           "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    py = sys.executable
    subprocess.run([py, "-m", "app.cli", "migrate", "--url", url], check=True, env=env, cwd=ROOT,
                   stdout=subprocess.DEVNULL)
    proc = subprocess.Popen(
        [py, "-m", "uvicorn", "--factory", "app.main:create_app", "--host", "127.0.0.1",
         "--port", str(port), "--log-level", "warning", "--no-access-log",
         "--timeout-keep-alive", "120"],
        env=env, cwd=ROOT)
    return wait_healthy(proc, port, seconds=90, poll=0.3)


def wait_healthy(proc: subprocess.Popen, port: int, seconds: float, poll: float
                 ) -> subprocess.Popen:
    """`proc` once its /healthz answers 200; killed (and an error) after `seconds`."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=2).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(poll)
    proc.kill()
    raise RuntimeError("server did not become healthy")


ARRIVAL = ("consent", "demographics")  # the pages of a launch's arrival (before instructions)


async def participant(client: httpx.AsyncClient, index: int, steps: int, think: float,
                      timings: dict[str, list[float]], arrival: bool = False,
                      delay: float = 0.0) -> None:
    """One simulated participant through `steps` joint steps (`arrival`: as a Prolific recruit,
    the landing page, start, consent and demographics only, `delay` seconds after the launch)."""
    rng = np.random.default_rng(index)
    bot = Bot(rng, simulated=True)

    async def timed(name: str, method: str, url: str, **kw) -> httpx.Response:
        t0 = time.perf_counter()
        response = await client.request(method, url, **kw)
        timings[name].append((time.perf_counter() - t0) * 1000)
        server = parse_server_timing(response.headers.get("server-timing", ""))
        if "app" in server:
            timings[f"{name} [server]"].append(server["app"])
        response.raise_for_status()
        return response

    async def pause() -> None:
        if think > 0:
            await asyncio.sleep(think * (0.5 + rng.random()))

    recruitment = {"PROLIFIC_PID": f"{index:024x}"} if arrival else {}
    if arrival:
        await asyncio.sleep(delay)
        await timed("GET landing", "GET", "/start/study_a", params=recruitment)
    data = (await timed("POST sessions", "POST", "/api/v1/studies/study_a/sessions",
                        json={"recruitment": recruitment, "label": f"bench-{index}"})).json()
    token, page = data["token"], data["page"]
    done = 0
    while page["kind"] != "complete" and (page["kind"] in ARRIVAL if arrival else done < steps):
        for key in ("image_url", "before_image_url", "after_image_url"):
            if key in page["context"]:
                await timed("GET image", "GET", page["context"][key])
        await pause()
        body = {"position": page["position"], "kind": page["kind"],
                "payload": bot.answer(page)}
        done += page["kind"] == "feedback"
        page = (await timed(f"submit {page['kind']}", "POST",
                            f"/api/v1/sessions/{token}/submit", json=body)).json()


def update_times(url: str) -> list[float]:
    from sqlalchemy import create_engine, text

    engine = create_engine(url)
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT duration_ms FROM learner_updates "
                                 "WHERE status = 'done'")).scalars().all()
    engine.dispose()
    return [float(r) for r in rows]


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


async def run(n: int, steps: int, think: float, pool: int, update_workers: int,
              postgres: str | None = None, arrival: bool = False,
              spread: float = 0.0) -> dict[str, list[float]]:
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        url = fresh_database(Path(tmp), postgres)
        proc = start_server(Path(tmp), port, pool, update_workers, url)
        try:
            timings: dict[str, list[float]] = defaultdict(list)
            limits = httpx.Limits(max_connections=n + 10)
            async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=60,
                                         limits=limits) as client:
                t0 = time.perf_counter()
                delays = np.random.default_rng(n).uniform(0, spread, n)
                await asyncio.gather(*(participant(client, i, steps, think, timings, arrival,
                                                   float(delays[i]))
                                       for i in range(n)))
                wall = time.perf_counter() - t0
            await asyncio.sleep(1.0)
            timings["learner update (server)"] = update_times(url)
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
            drop_database(url, postgres)
    walk = (f"arrival (landing, start, consent, demographics) within {spread}s" if arrival
            else f"{steps} steps each")
    print(f"\n{'PostgreSQL' if postgres else 'SQLite'}: N={n} participants, {walk}, "
          f"think {think}s, render pool {pool}, update threads {update_workers}, "
          f"wall {wall:.1f}s, load average {os.getloadavg()[0]:.2f}")
    print(f"{'endpoint':28s} {'count':>6s} {'p50 ms':>8s} {'p95 ms':>8s} {'max ms':>8s}")
    for name in sorted(timings):
        values = timings[name]
        print(f"{name:28s} {len(values):6d} {pct(values, 50):8.1f} {pct(values, 95):8.1f} "
              f"{max(values) if values else float('nan'):8.1f}")
    return timings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, nargs="+", default=[1, 50])
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--think", type=float, default=1.0)
    parser.add_argument("--pool", type=int, default=2)
    parser.add_argument("--update-workers", type=int, default=4)
    parser.add_argument("--postgres", metavar="URL",
                        help="run on a fresh database of this PostgreSQL server (default: SQLite)")
    parser.add_argument("--arrival", action="store_true",
                        help="a launch: each participant (with a PROLIFIC_PID) opens the landing "
                             "page, starts, consents and answers the demographics, then stops")
    parser.add_argument("--spread", type=float, default=0.0, metavar="S",
                        help="arrivals uniform over the first S seconds (default: all at once)")
    args = parser.parse_args()
    results = {n: asyncio.run(run(n, args.steps, args.think, args.pool, args.update_workers,
                                  args.postgres, args.arrival, args.spread))
               for n in args.participants}
    if len(results) > 1:
        base, *rest = args.participants
        requests = [k for k in results[base]
                    if k != "learner update (server)" and not k.endswith("[server]")]
        for n in rest:
            p95 = statistics.fmean(pct(results[n][k], 95) / pct(results[base][k], 95)
                                   for k in requests if results[base][k] and results[n][k])
            print(f"\nN={n}: mean p95 ratio vs N={base}: {p95:.2f}x")
    for n, timings in results.items():
        client = [v for k in timings if k in requests_of(timings) for v in timings[k]]
        server = [v for k in timings if k.endswith("[server]") for v in timings[k]]
        print(f"N={n}: all requests p95 {pct(client, 95):.1f} ms client-side, "
              f"{pct(server, 95):.1f} ms server-side")


def requests_of(timings: dict[str, list[float]]) -> list[str]:
    """Client-side request timings (not the server-side or learner entries)."""
    return [k for k in timings if k != "learner update (server)" and not k.endswith("[server]")]


if __name__ == "__main__":
    main()
