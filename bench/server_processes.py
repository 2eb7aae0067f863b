"""Memory (RSS) and CPU of every process of a running server, by role, under a short load.

Starts the server with its production defaults (render pool and update processes as
app/config.py sets them, full-size pictures) and the shipped Study A: either the single-process
default (uvicorn, SQLite) or gunicorn with `--workers` uvicorn workers on PostgreSQL. Samples
every process of the server's tree every 0.5 s while `--participants` simulated participants
(threads) each walk `--steps` action/feedback steps, fetching every picture a page shows, and
prints per role (gunicorn master, worker, render process, update process, multiprocessing's
resource tracker): how many, RSS at idle after start-up and at its peak, and CPU seconds over
the load (and per participant step). A render process is told from an update process by the GL
library it has loaded (/proc/<pid>/maps).

    .venv/bin/python bench/server_processes.py                      # uvicorn + SQLite
    .venv/bin/python bench/server_processes.py --workers 2 \\
        --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from rss import _children, _rss_kb  # noqa: E402

from tests.bots import Bot, start, submit  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")
GL_LIBS = ("libEGL", "libOSMesa", "libGLX", "libmujoco")
IMAGES = ("image_url", "before_image_url", "after_image_url")


def tree(root: int) -> list[int]:
    """`root` and every descendant."""
    children, todo, found = _children(), [root], []
    while todo:
        pid = todo.pop()
        found.append(pid)
        todo += children.get(pid, [])
    return found


def role(pid: int, root: int) -> str:
    """What a server process is: master, worker, render, update or tracker."""
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        maps = Path(f"/proc/{pid}/maps").read_text() if "spawn_main" in cmd else ""
    except OSError:
        return "gone"
    if "resource_tracker" in cmd:
        return "tracker"
    if "spawn_main" in cmd:
        return "render" if any(lib in maps for lib in GL_LIBS) else "update"
    if pid == root and "gunicorn" in cmd:
        return "master"
    return "worker"


def cpu_seconds(pid: int) -> float:
    """User + system CPU of `pid` itself."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICK


class Sampler(threading.Thread):
    """Peak RSS per process of the server's tree, sampled every `interval` s."""

    def __init__(self, root: int, interval: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.root, self.interval = root, interval
        self.peak: dict[int, float] = defaultdict(float)
        self.roles: dict[int, str] = {}
        self.cpu: dict[int, float] = {}
        self.done = threading.Event()

    def sample(self) -> dict[int, float]:
        now = {}
        for pid in tree(self.root):
            if pid not in self.roles:
                self.roles[pid] = role(pid, self.root)
            now[pid] = _rss_kb(pid) / 1024
            self.peak[pid] = max(self.peak[pid], now[pid])
            self.cpu[pid] = cpu_seconds(pid)
        return now

    def run(self) -> None:
        while not self.done.wait(self.interval):
            self.sample()


def participant(base: str, study: str, index: int, steps: int, errors: list[str]) -> int:
    """One simulated participant for `steps` steps (pictures fetched); the steps done."""
    bot, done = Bot(np.random.default_rng(index), simulated=True), 0
    try:
        with httpx.Client(base_url=base, timeout=600) as client:
            token, page = start(client, study, label=f"bench:processes-{index}")
            while done < steps and page["kind"] != "complete":
                for key in IMAGES:
                    if key in page["context"]:
                        client.get(page["context"][key]).raise_for_status()
                response = submit(client, token, page, bot.answer(page))
                response.raise_for_status()
                done += page["kind"] == "feedback"
                page = response.json()
    except (httpx.HTTPError, KeyError) as exc:
        errors.append(f"participant {index}: {exc}")
    return done


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=1,
                        help="1: uvicorn alone; more: gunicorn with uvicorn workers")
    parser.add_argument("--postgres", help="PostgreSQL server URL (default: a SQLite file)")
    parser.add_argument("--participants", type=int, default=4)
    parser.add_argument("--steps", type=int, default=8, help="steps per participant")
    parser.add_argument("--study", type=Path, default=ROOT / "studies" / "study_a.toml")
    args = parser.parse_args()

    from app.config import Settings
    from app.study.config import load_study_file
    from tests.system import live

    defaults = Settings.model_fields
    production = {  # undo the test harness's small pictures and missing render pool
        "IMPLIED_RENDER_POOL_SIZE": str(defaults["render_pool_size"].default),
        "IMPLIED_RENDER_WIDTH": str(defaults["render_width"].default),
        "IMPLIED_RENDER_HEIGHT": str(defaults["render_height"].default),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    study_id = load_study_file(args.study)[0].id
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        if args.postgres:
            os.environ["IMPLIED_TEST_POSTGRES_URL"] = args.postgres
            url = stack.enter_context(live.fresh_postgres("implied_bench"))
        else:
            url = f"sqlite:///{Path(tmp) / 'bench.sqlite'}"
        live.migrate(url)
        live.preload_studies(url, [args.study])
        srv = live.LiveServer(url, Path(tmp) / "server", studies=[args.study],
                              workers=args.workers, extra_env=production)
        srv.start(timeout=600)  # every worker spawns and warms its pools first
        stack.callback(srv.stop)
        root = srv.proc.pid
        time.sleep(5)  # the pools spawn and warm up
        sampler = Sampler(root)
        idle = sampler.sample()
        cpu0 = dict(sampler.cpu)
        sampler.start()
        errors: list[str] = []
        steps = [0] * args.participants
        t0 = time.perf_counter()

        def walk(i: int) -> None:
            steps[i] = participant(srv.url, study_id, i, args.steps, errors)

        threads = [threading.Thread(target=walk, args=(i,)) for i in range(args.participants)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
        sampler.done.set()
        sampler.join()
        sampler.sample()

    total_steps = max(1, sum(steps))
    rows: dict[str, list[int]] = defaultdict(list)
    for pid, r in sampler.roles.items():
        rows[r].append(pid)
    backend = "PostgreSQL" if args.postgres else "SQLite"
    server_kind = f"gunicorn -w {args.workers}" if args.workers > 1 else "uvicorn (1 process)"
    print(f"{server_kind}, {backend}, {args.study.name}: {args.participants} participants x "
          f"{args.steps} steps ({sum(steps)} steps in {wall:.0f} s), load "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'role':8s} {'count':>5s} {'idle RSS MB':>12s} {'peak RSS MB':>12s} "
          f"{'CPU s':>7s} {'CPU ms/step':>12s} {'all, ms/step':>13s}   (per process; all: the "
          "role's processes together)")
    total_idle = total_peak = 0.0
    for r in ("master", "worker", "render", "update", "tracker"):
        pids = rows.get(r, [])
        if not pids:
            continue
        idle_mb = [idle[p] for p in pids if p in idle] or [0.0]  # spawned later: no idle
        peak_mb = [sampler.peak[p] for p in pids]
        cpu = [sampler.cpu.get(p, 0.0) - cpu0.get(p, 0.0) for p in pids]
        total_idle += sum(idle[p] for p in pids if p in idle)
        total_peak += sum(peak_mb)
        print(f"{r:8s} {len(pids):5d} {np.mean(idle_mb):12.0f} {np.mean(peak_mb):12.0f} "
              f"{np.mean(cpu):7.1f} {1000 * np.mean(cpu) / total_steps:12.1f} "
              f"{1000 * sum(cpu) / total_steps:13.1f}")
    print(f"all {len(sampler.roles)} processes: {total_idle:.0f} MB idle, {total_peak:.0f} MB "
          "at their peaks (RSS counts shared pages in each process)")
    for e in errors:
        print("error:", e)


if __name__ == "__main__":
    main()
