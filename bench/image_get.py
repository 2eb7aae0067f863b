"""CPU and SQL statements of one ``GET /s/{token}/img/{ref}.jpg`` whose picture is already stored
(issue 26): the request's own cost in the web process, no render.

Bots walk the shipped Study A (`--participants`, `--steps` joint steps each) through an in-process
app (SQLite, or PostgreSQL with `--postgres URL`); every picture their pages showed is drawn once
(this process's render thread, not measured), then asked again, measured. "repeat" asks each URL
the way it was asked before; "first" forgets the process's memo of decoded states and marks first
(`app.study.images.forget_memos`: a picture no participant asked this process for). CPU is the
process's minus the test client's thread (`time.process_time` - `time.thread_time`), and, without
the test client's transport, of the ASGI app called directly on an event loop of this thread
(what a server process spends beyond parsing HTTP); statements are SQLAlchemy's cursor
executions (SQLite's BEGIN is one) plus commits and rollbacks.

    MUJOCO_GL=egl .venv/bin/python bench/image_get.py --participants 4 --steps 10
    MUJOCO_GL=egl .venv/bin/python bench/image_get.py --app-root /work/main  # the same on main
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if "--app-root" in sys.argv:  # another checkout's app (an A/B against main), this bench
    ROOT = Path(sys.argv[sys.argv.index("--app-root") + 1]).resolve()
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import app  # noqa: E402, F401  (ROOT's app, before bench/serve.py puts this checkout first)


def counted(engine) -> Counter:  # noqa: ANN001
    """Statements the engine runs from now on, by kind (cursor executions, SQLite's BEGIN among
    them; the driver's commit and rollback)."""
    from sqlalchemy import event

    counts: Counter[str] = Counter()
    event.listen(engine, "before_cursor_execute", lambda *a: counts.update(["execute"]))
    for name in ("commit", "rollback"):
        event.listen(engine, name, lambda *a, name=name: counts.update([name]))
    return counts


def walk(client, participants: int, steps: int) -> list[str]:  # noqa: ANN001
    """The picture URLs the bots' pages showed (action, Before, After)."""
    from app.bots import Bot
    from tests.bots import start, submit

    urls: list[str] = []
    for i in range(participants):
        bot = Bot(np.random.default_rng(i), simulated=True)
        token, page = start(client, "study_a")
        walked = 0
        while page["kind"] != "complete" and walked < steps:
            urls += [page["context"][k] for k in ("image_url", "before_image_url",
                                                  "after_image_url")
                     if page["context"].get(k)]
            walked += page["kind"] == "feedback"
            response = submit(client, token, page, bot.answer(page))
            assert response.status_code == 200, response.text
            page = response.json()
    return urls


def measure(client, urls: list[str], counts: Counter, forget) -> tuple[float, float]:  # noqa: ANN001
    """(CPU ms, statements) per GET of `urls` through the test client, each after `forget()`."""
    before = dict(counts)
    spent = 0.0
    for url in urls:
        forget()
        cpu, client_cpu = time.process_time(), time.thread_time()
        response = client.get(url)
        spent += (time.process_time() - cpu) - (time.thread_time() - client_cpu)
        assert response.status_code == 200, response.text
    statements = sum(counts.values()) - sum(before.values())
    return 1000 * spent / len(urls), statements / len(urls)


def measure_asgi(app, urls: list[str], forget) -> float:  # noqa: ANN001
    """CPU ms per GET of `urls`, the app called directly (no HTTP client), each after
    `forget()`."""

    async def get(path: str) -> None:
        sent: list[dict] = []
        scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
                 "method": "GET", "scheme": "http", "path": path, "raw_path": path.encode(),
                 "query_string": b"", "root_path": "", "headers": [(b"host", b"testserver")],
                 "client": ("127.0.0.1", 1), "server": ("testserver", 80), "app": app}

        async def receive() -> dict:
            return {"type": "http.request", "body": b"", "more_body": False}

        async def send(message: dict) -> None:
            sent.append(message)

        await app(scope, receive, send)
        assert sent[0]["status"] == 200, sent

    async def every() -> float:
        spent = 0.0
        for url in urls:
            forget()
            cpu = time.process_time()
            await get(url)
            spent += time.process_time() - cpu
        return spent

    return 1000 * asyncio.run(every()) / len(urls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=4)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=5, help="measured passes over the URLs")
    parser.add_argument("--postgres", metavar="URL", help="a PostgreSQL server (default SQLite)")
    parser.add_argument("--app-root", help="measure the app of this checkout (default: this one)")
    args = parser.parse_args()
    from serve import drop_database, fresh_database

    from app.main import create_app
    from tests.conftest import TestClient, make_settings, migrate

    with tempfile.TemporaryDirectory() as tmp:
        url = fresh_database(Path(tmp), args.postgres)
        try:
            migrate(url)
            settings = make_settings(url, Path(tmp), studies=[ROOT / "studies" / "study_a.toml"],
                                     update_processes=0, update_workers=2)
            with TestClient(create_app(settings)) as client:
                urls = walk(client, args.participants, args.steps)
                for url_ in urls:  # drawn now (not measured)
                    assert client.get(url_).status_code == 200
                counts = counted(client.app.state.engine)
                forget = getattr(__import__("app.study.images", fromlist=["x"]), "forget_memos",
                                 lambda: None)  # main has none: nothing to forget
                print(f"{Path(app.__file__).parents[1]}: {len(urls)} stored pictures, the "
                      f"least of {args.rounds} passes (the machine's noise only adds)")
                for name, each in (("first", forget), ("repeat", lambda: None)):
                    measure(client, urls, counts, each)  # warm-up pass
                    runs = [measure(client, urls, counts, each) for _ in range(args.rounds)]
                    direct = min(measure_asgi(client.app, urls, each)
                                 for _ in range(args.rounds))
                    cpu = min(r[0] for r in runs)
                    print(f"{name:7s} GET of a stored picture: {cpu:5.2f} CPU ms with the "
                          f"test client, {direct:5.2f} called directly; "
                          f"{runs[0][1]:.1f} statements")
        finally:
            drop_database(url, args.postgres)


if __name__ == "__main__":
    main()
