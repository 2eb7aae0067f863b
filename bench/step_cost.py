"""CPU of one joint step by stage (issue 26's capacity model): page building, submission logic,
database, robot choice, learner update, stills, clip frames, encoding.

Part 1, the request path: `--participants` bots walk the shipped Study A through the JSON API of
an in-process app (SQLite, or a fresh PostgreSQL database with `--postgres URL`), `--steps`
joint steps each, the learner updates in this process (`UPDATE_PROCESSES=0`). Wrappers charge
each stage the CPU time of its own thread (`time.thread_time`), exclusive of the stages nested
inside it (a query made while building a page is the database's): the flow's page builder,
the submission (`flow.apply`), SQL statements (SQLAlchemy cursor events: the driver's and
SQLAlchemy's own work in this process; the driver's begin, commit, rollback and ping too), the
robot's action draw (`beliefs.robot_choice`), the learner update (`updates.compute`) and
what the update does around it (`updates.run_update`: the history's feedback sets, storing).
"HTTP and framework" is what the app's threads used beyond those (routing, pydantic, JSON,
Starlette); the test client's own CPU (the main thread) is left out. PostgreSQL's backends
are read from /proc (every postgres process of the machine: run it when nothing else uses it).

Part 2, the media of the same steps, drawn again one by one in this process at the server's
sizes (1280×960 stills, table view; the clip at `clip_size`), as a render worker would: per
step one GL render of the state after, its two overlays and JPEG encodes (the After picture and
the next action page's), and the clip: frames, then the H.264 encode. (The Before picture is
the previous step's untagged After: no draw of its own.)

    .venv/bin/python bench/step_cost.py --participants 4 --steps 10
    .venv/bin/python bench/step_cost.py --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

# one thread each, as in the render workers (llvmpipe) and so that numpy's CPU is the caller's
for _name in ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from capacity import cpu_of, processes  # noqa: E402


class Stages:
    """Exclusive thread CPU per stage: a nested stage's time is not its caller's."""

    def __init__(self) -> None:
        self.cpu: Counter[str] = Counter()
        self._local = threading.local()
        self._lock = threading.Lock()

    def _stack(self) -> list[list]:
        if not hasattr(self._local, "stack"):
            self._local.stack = []
        return self._local.stack

    def enter(self, name: str) -> None:
        stack, now = self._stack(), time.thread_time()
        if stack:
            self._charge(stack[-1][0], now - stack[-1][1])
        stack.append([name, now])

    def leave(self) -> None:
        stack, now = self._stack(), time.thread_time()
        if stack:
            name, since = stack.pop()
            self._charge(name, now - since)
            if stack:
                stack[-1][1] = now

    def _charge(self, name: str, seconds: float) -> None:
        with self._lock:
            self.cpu[name] += seconds

    def wrap(self, owner: object, attr: str, name: str, saved: list) -> None:
        function = getattr(owner, attr)

        def timed(*args, **kwargs):
            self.enter(name)
            try:
                return function(*args, **kwargs)
            finally:
                self.leave()

        saved.append((owner, attr, function))
        setattr(owner, attr, timed)


@contextmanager
def instrumented(stages: Stages, engine):  # noqa: ANN001
    """The request path's stages wrapped (and unwrapped on exit)."""
    from sqlalchemy import event

    from app.study import beliefs, current, flow, updates
    from app.web import images as web_images

    saved: list = []
    stages.wrap(current, "page_of", "page building", saved)
    stages.wrap(flow, "apply", "submission logic", saved)
    stages.wrap(beliefs, "robot_choice", "robot choice (belief sample)", saved)
    stages.wrap(updates, "compute", "learner update", saved)
    stages.wrap(updates, "run_update", "learner update: history, storing", saved)
    stages.wrap(web_images, "image_state", "image lookup", saved)

    def before(*_args) -> None:
        stages.enter("database")

    def after(*_args) -> None:
        stages.leave()

    def failed(_context) -> None:
        stages.leave()

    for method in ("do_begin", "do_commit", "do_rollback", "do_ping"):  # outside the cursor
        stages.wrap(engine.dialect, method, "database", saved)
    event.listen(engine, "before_cursor_execute", before)
    event.listen(engine, "after_cursor_execute", after)
    event.listen(engine, "handle_error", failed)
    try:
        yield
    finally:
        event.remove(engine, "before_cursor_execute", before)
        event.remove(engine, "after_cursor_execute", after)
        event.remove(engine, "handle_error", failed)
        for owner, attr, function in saved:
            setattr(owner, attr, function)


def postgres_cpu() -> float:
    return sum(cpu_of(p) for p, (_, name) in processes().items() if name.startswith("postgres"))


def request_path(url: str, participants: int, steps: int, workdir: Path
                 ) -> tuple[dict, int, dict, int]:
    """(CPU seconds by stage, steps done) of the participants' walk; then (CPU seconds by
    stage, requests) of asking every picture their pages showed again (drawn once before, so
    served from the cache: the request's own cost, no render)."""
    from app.bots import Bot
    from app.main import create_app
    from tests.bots import start, submit
    from tests.conftest import TestClient, make_settings

    settings = make_settings(url, workdir, studies=[ROOT / "studies" / "study_a.toml"],
                             update_processes=0, update_workers=4)
    app = create_app(settings)
    stages = Stages()
    done = 0
    spent: Counter[str] = Counter()
    total = client_cpu = pg = 0.0

    def snapshot() -> tuple:
        return time.process_time(), time.thread_time(), postgres_cpu(), Counter(stages.cpu)

    urls: list[str] = []
    with TestClient(app) as client, instrumented(stages, app.state.engine):
        for i in range(-2, participants):  # two warm-up participants (JIT, first queries)
            bot = Bot(np.random.default_rng(i + 2), simulated=True)
            token, page = start(client, "study_a")
            walked, begun = 0, None
            while page["kind"] != "complete" and walked < steps:
                if begun is None and page["kind"] == "action":  # the intro pages are not steps
                    begun = snapshot()
                urls += [page["context"][k] for k in ("image_url", "after_image_url")
                         if page["context"].get(k)]  # (Before is the previous action page's)
                walked += page["kind"] == "feedback"
                response = submit(client, token, page, bot.answer(page))
                assert response.status_code == 200, response.text
                page = response.json()
            time.sleep(0.5)  # the last step's learner update, in its thread
            end = snapshot()
            if i < 0:
                urls.clear()
                continue
            total += end[0] - begun[0]
            client_cpu += end[1] - begun[1]
            pg += end[2] - begun[2]
            spent.update({k: v - begun[3][k] for k, v in end[3].items()})
            done += walked
        for url_ in urls:  # drawn now, in this process's render thread (not measured)
            assert client.get(url_).status_code == 200
        begun = snapshot()
        for url_ in urls:
            client.get(url_)
        end = snapshot()
    images = {k: v - begun[3][k] for k, v in end[3].items() if v - begun[3][k] > 0}
    images["HTTP and framework"] = (end[0] - begun[0]) - (end[1] - begun[1]) - sum(images.values())
    cpu = dict(spent)
    cpu["HTTP and framework"] = total - client_cpu - sum(cpu.values())
    if url.startswith("postgresql"):
        cpu["PostgreSQL backends"] = pg
        images["PostgreSQL backends"] = end[2] - begun[2]
    return cpu, done, images, len(urls)


def update_growth(url: str) -> list[tuple[int, str, float, int]]:
    """(block step bucket of 10, implication, mean learner update ms as the server timed it,
    updates): how the update's cost grows with the block's history."""
    from sqlalchemy import create_engine, text

    engine = create_engine(url)
    with engine.connect() as conn:
        rows = conn.execute(text(
            "SELECT (s.n / 10) * 10 AS bucket, u.implication, AVG(u.duration_ms), COUNT(*) "
            "FROM learner_updates u JOIN steps s ON s.id = u.step_id WHERE u.status = 'done' "
            "GROUP BY bucket, u.implication ORDER BY u.implication, bucket")).all()
    engine.dispose()
    return [(int(b), str(i), float(ms), int(c)) for b, i, ms, c in rows]


def media_path(url: str, limit: int) -> tuple[dict, int]:
    """(CPU seconds by media stage, steps drawn): the stored steps' stills and clips."""
    from sqlalchemy import create_engine, select
    from sqlalchemy.orm import Session

    from app.db.models import Episode, Step
    from app.render import _encode, as_state, scene_module, view_rows
    from app.render.clip import ClipStep, clip_frames, clip_size, encode_mp4
    from app.render.overlay import draw_overlays
    from app.render.renderer import render_frame
    from app.study.images import marks

    engine = create_engine(url)
    with Session(engine) as db:
        rows = db.execute(select(Step, Episode.domain).join(Episode, Episode.id == Step.episode_id)
                          .limit(limit)).all()
        db.expunge_all()
    engine.dispose()
    cpu: Counter[str] = Counter()
    width, height = 1280, 960
    cw, ch = clip_size(width, height)

    def timed(name: str, function, *args):  # noqa: ANN001, ANN202
        t0 = time.process_time()
        result = function(*args)
        cpu[name] += time.process_time() - t0
        return result

    first = rows[0]
    render_frame(first[1], as_state(first[1], first[0].state_after), 64, 48, (0, 48))  # context
    for step, domain in rows:
        state = as_state(domain, step.state_after)
        tags = marks(domain, step.state_before, {"robot_action": step.robot_action,
                                                 "human_action": step.human_action,
                                                 "robot_blocked": step.robot_blocked,
                                                 "state_after": step.state_after})
        frame = timed("stills: GL render", render_frame, domain, state, width, height,
                      view_rows(domain, height, "table"))
        scene = scene_module(domain)
        # as the render worker draws them (encode_frames): one layout for both overlays
        images = timed("stills: labels", draw_overlays, frame, scene, state, (tags, ()))
        for image in images:
            timed("stills: JPEG encoding", _encode, image, "jpeg")
        clip = ClipStep.of({"state_before": step.state_before, "state_after": step.state_after,
                            "robot_action": step.robot_action, "human_action": step.human_action,
                            "robot_blocked": step.robot_blocked})
        images = timed("clip: frames (GL, IK, labels)", clip_frames, domain, clip, cw, ch, None,
                       (), tags, (0, 1), "table")
        timed("clip: H.264 encoding", encode_mp4, images, 12)
    return dict(cpu), len(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=4)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--postgres", metavar="URL", help="a PostgreSQL server (default SQLite)")
    parser.add_argument("--media-steps", type=int, default=20, help="steps whose media are drawn")
    args = parser.parse_args()
    from serve import drop_database, fresh_database

    from tests.conftest import migrate

    with tempfile.TemporaryDirectory() as tmp:
        url = fresh_database(Path(tmp), args.postgres)
        try:
            migrate(url)
            cpu, steps, images, asked = request_path(url, args.participants, args.steps,
                                                     Path(tmp))
            media, drawn = media_path(url, args.media_steps)
            growth = update_growth(url)
        finally:
            drop_database(url, args.postgres)
    backend = "PostgreSQL" if args.postgres else "SQLite"
    print(f"\n{backend}: {steps} steps by {args.participants} simulated participants "
          f"(request path), media of {drawn} steps; load average {os.getloadavg()[0]:.2f}")
    print(f"{'stage':34s} {'CPU ms per step':>16s}")
    for name, seconds in sorted(cpu.items(), key=lambda kv: -kv[1]):
        print(f"{name:34s} {1000 * seconds / steps:16.1f}")
    print(f"{'request path, all':34s} {1000 * sum(cpu.values()) / steps:16.1f}")
    print(f"GET image served from the cache, {asked / steps:.1f} a step (CPU ms per request):")
    for name, seconds in sorted(images.items(), key=lambda kv: -kv[1]):
        print(f"  {name:32s} {1000 * seconds / asked:16.2f}")
    print(f"  {'all':32s} {1000 * sum(images.values()) / asked:16.2f}")
    for name, seconds in media.items():
        print(f"{name:34s} {1000 * seconds / drawn:16.1f}")
    stills = sum(v for k, v in media.items() if k.startswith("stills"))
    clip = sum(v for k, v in media.items() if k.startswith("clip"))
    print(f"{'stills, all':34s} {1000 * stills / drawn:16.1f}")
    print(f"{'clip, all':34s} {1000 * clip / drawn:16.1f}")
    print("learner update (server-timed wall ms, mean) by the block's step index:")
    for bucket, implication, ms, count in growth:
        print(f"  {implication:18s} steps {bucket:3d}-{bucket + 9:<3d} {ms:8.1f} ms ({count})")


if __name__ == "__main__":
    main()
