"""What watching a live session costs the server: CPU per participant step, watched or not.

The server runs as in production (uvicorn in a subprocess, a fresh SQLite file or PostgreSQL
database, learner updates in its update processes, `--update-processes`); this process plays a
simulated participant (a `Bot`, simulated human) for `--steps` action/feedback steps of a study.
The baseline run has nobody watching; the watched run has an admin on the live session page
polling it as the dashboard does: htmx asks ``/admin/sessions/<id>/live?since=<stamp>`` every
3 s (`--seconds-per-step` / 3 polls per participant step; a changed stamp answers 200 and swaps
the part, an unchanged one 204), and on every swap the browser fetches the part's chart images it
has no fresh copy of (by the responses' Cache-Control, as a browser does: ``no-store`` fetches
again, ``max-age`` keeps it).

Server CPU is the user + system time of the server's process tree (/proc), read before and after
each run. After each feedback the run waits for the learner update, so both runs do the same
work. Prints CPU per participant step of each run, the difference, the ratio watched / baseline,
and the wall time of the watcher's requests by kind.

    .venv/bin/python bench/live_page.py --steps 30
    .venv/bin/python bench/live_page.py --steps 40 --repeat 2 \
        --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test

Renders (the state pictures and clips of the page) are the render process's and are not fetched
here (bench/render.py measures them).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from rss import _children  # noqa: E402
from serve import drop_database, free_port, fresh_database, start_server  # noqa: E402

from app.bots import parse_server_timing  # noqa: E402
from tests.bots import Bot, start, submit  # noqa: E402

USER, PASSWORD = "bench", "a long bench password"
IMG = re.compile(r'<img src="([^"]+\.svg[^"]*)"')
STAMP = re.compile(r'data-stamp="([^"]+)"')
CSRF = re.compile(r'name="csrf_token" value="([^"]+)"')
TICK = os.sysconf("SC_CLK_TCK")


def tree_cpu(root: int) -> float:
    """User + system CPU seconds of `root` and its live descendants (and their reaped ones)."""
    tree, todo, total = _children(), [root], 0
    while todo:
        pid = todo.pop()
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += sum(int(fields[i]) for i in (11, 12, 13, 14))  # utime stime cutime cstime
        todo += tree.get(pid, [])
    return total / TICK


@dataclass
class Watcher:
    """An admin's browser on the session page: the stamp it has and its image cache."""

    client: httpx.Client
    session_id: int
    stamp: str = ""
    fresh: set[str] = field(default_factory=set)  # URLs the browser may reuse (max-age)
    by_kind: dict[str, list[tuple[float, float]]] = field(default_factory=dict)  # (wall, app)

    def get(self, url: str, **kw) -> httpx.Response:
        t0 = time.perf_counter()
        response = self.client.get(url, **kw)
        kind = url.rsplit("/", 1)[-1].split("?")[0] if ".svg" in url else \
            "live 200" if response.status_code == 200 and "/live" in url else \
            "live 204" if "/live" in url else "page"
        app_ms = parse_server_timing(response.headers.get("server-timing", "")).get("app", 0.0)
        self.by_kind.setdefault(kind, []).append((time.perf_counter() - t0, app_ms / 1000))
        return response

    def open(self) -> None:
        self.swap(self.get(f"/admin/sessions/{self.session_id}").text)

    def poll(self) -> None:
        response = self.get(f"/admin/sessions/{self.session_id}/live",
                            params={"since": self.stamp})
        if response.status_code == 200:
            self.swap(response.text)

    def swap(self, html: str) -> None:
        self.stamp = STAMP.search(html).group(1)
        for url in IMG.findall(html):
            url = url.replace("&amp;", "&")
            if url in self.fresh:
                continue
            response = self.get(url)
            assert response.status_code == 200, (url, response.status_code)
            if "max-age" in response.headers.get("cache-control", ""):
                self.fresh.add(url)


def login(client: httpx.Client) -> None:
    token = CSRF.search(client.get("/admin/login").text).group(1)
    response = client.post("/admin/login", data={"username": USER, "password": PASSWORD,
                                                 "csrf_token": token})
    assert response.status_code in (200, 303), response.text[:300]


def settle(engine, session_id: int, timeout: float = 300.0) -> None:
    """Wait until the session has no learner update queued or running."""
    from sqlalchemy import text

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with engine.connect() as conn:
            waiting = conn.execute(text(
                "SELECT count(*) FROM learner_updates WHERE session_id = :s "
                "AND status IN ('pending', 'running')"), {"s": session_id}).scalar()
        if not waiting:
            return
        time.sleep(0.02)
    raise RuntimeError(f"session {session_id}: learner update still running after {timeout} s")


def session_id(engine, token: str) -> int:
    from sqlalchemy import text

    with engine.connect() as conn:
        return conn.execute(text("SELECT id FROM sessions WHERE token = :t"),
                            {"t": token}).scalar()


def run(base: str, server: int, engine, study: str, steps: int, seed: int, polls: int,
        watch: bool) -> dict:
    """One session to `steps` participant steps; the server's CPU over it, the watcher's
    requests by kind."""
    bot = Bot(np.random.default_rng(seed), simulated=True)
    with httpx.Client(base_url=base, timeout=300) as participant, \
            httpx.Client(base_url=base, timeout=300) as admin:
        token, page = start(participant, study, label=f"bench:{seed}:{watch}")
        watcher = Watcher(admin, session_id(engine, token))
        if watch:
            login(admin)
            watcher.open()
        done, cpu0 = 0, tree_cpu(server)
        while done < steps and page["kind"] != "complete":
            kind = page["kind"]
            response = submit(participant, token, page, bot.answer(page))
            assert response.status_code == 200, response.text
            page = response.json()
            if kind == "feedback":
                settle(engine, watcher.session_id)
                done += 1
            if watch and kind in ("action", "feedback"):
                watcher.poll()  # the stamp changed: a swap, new charts
                if kind == "feedback":
                    for _ in range(max(0, polls - 2)):
                        watcher.poll()  # nothing new: 204
        cpu = tree_cpu(server) - cpu0
    return {"steps": done, "cpu": cpu, "by_kind": watcher.by_kind}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--study", type=Path, default=ROOT / "studies" / "study_a.toml",
                        help="study file (default: studies/study_a.toml)")
    parser.add_argument("--steps", type=int, default=30,
                        help="participant steps per run (default 30)")
    parser.add_argument("--seconds-per-step", type=float, default=9.0,
                        help="participant's seconds per step; the page polls every 3 s "
                             "(default 9: 3 polls a step)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="baseline/watched pairs, alternating (default 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--postgres", help="PostgreSQL server URL (default: a SQLite file)")
    args = parser.parse_args()
    polls = max(2, round(args.seconds_per_step / 3))

    from sqlalchemy import create_engine

    from app.study.config import load_study_file
    from tests.system.live import create_admin

    study_id = load_study_file(args.study)[0].id
    with tempfile.TemporaryDirectory() as tmp:
        url = fresh_database(Path(tmp), args.postgres)
        port = free_port()
        proc = start_server(Path(tmp), port, 0, 4, url, args.study)
        engine = create_engine(url)
        try:
            create_admin(url, USER, PASSWORD)
            results: dict[bool, list[dict]] = {False: [], True: []}
            for r in range(args.repeat):
                for watch in (False, True):
                    results[watch].append(run(f"http://127.0.0.1:{port}", proc.pid, engine,
                                              study_id, args.steps, args.seed + r, polls, watch))
        finally:
            proc.terminate()
            proc.wait(30)
            engine.dispose()
            drop_database(url, args.postgres)

    def per_step(rows: list[dict]) -> float:
        return 1000 * sum(x["cpu"] for x in rows) / max(1, sum(x["steps"] for x in rows))

    base, watched = per_step(results[False]), per_step(results[True])
    steps = sum(x["steps"] for x in results[True])
    kinds: dict[str, list[tuple[float, float]]] = {}
    for row in results[True]:
        for kind, spent in row["by_kind"].items():
            kinds.setdefault(kind, []).extend(spent)
    print(f"study {study_id}, {steps} watched steps in all, {polls} polls a step, "
          f"{sum(len(v) for v in kinds.values())} watcher requests "
          f"({'PostgreSQL' if args.postgres else 'SQLite'})")
    print(f"server CPU, nobody watching: {base:8.1f} ms per participant step")
    print(f"server CPU, watched:         {watched:8.1f} ms per participant step")
    print(f"watching adds:               {watched - base:8.1f} ms per step "
          f"(ratio {watched / base:.2f})")
    for kind, spent in sorted(kinds.items()):
        wall, app = np.median(np.asarray(spent), axis=0) * 1000
        print(f"  {kind:12s} {len(spent):4d} requests, median {wall:6.1f} ms wall, "
              f"{app:6.1f} ms in the app (Server-Timing)")


if __name__ == "__main__":
    main()
