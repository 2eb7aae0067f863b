"""Lab mode: time from the operator's action entry to the robot command leaving the server.

One server process (uvicorn, SQLite, `tests.system.live.LiveServer`) on Study B as shipped
(`studies/study_b.toml`, its learning parameters, 80-step cut-off) plus a `[lab]` section; a
WebSocket executor in this process that answers `accepted` and `done` at once and notes when each
command arrives; an operator that taps the participant's action (seeded random choice among the
console's actions) as soon as the previous robot action is done, and presses a button on some
steps. Latency = command received by the executor − operator POST sent (same clock). Each entry
closes the previous step (its learner update is queued) and the flow waits for that update before
choosing the robot's action, so the learner update is included.

    nice -n 10 .venv/bin/python bench/lab.py [--steps 40] [--seed 0] [--update-processes N]

Prints p50 / p95 / max of the latency and of the POST's own response time.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import threading
import time
from contextlib import closing
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.bots import Bot, start, submit  # noqa: E402
from tests.system import live  # noqa: E402
from tests.system.adminlogin import operator_client  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
OPERATOR, PASSWORD = "operator", "bench password 123"


class Executor:
    """Answers every command at once; `arrived[id]` = perf_counter() at receipt."""

    def __init__(self, url: str, token: str) -> None:
        self.arrived: dict[str, float] = {}
        self.loop = asyncio.new_event_loop()
        self.ready = threading.Event()
        threading.Thread(target=self.loop.run_until_complete, args=(self._run(url, token),),
                         daemon=True).start()
        self.ready.wait(20)

    async def _run(self, url: str, token: str) -> None:
        import websockets

        async with websockets.connect(url) as ws:
            await ws.send(json.dumps({"type": "hello", "token": token}))
            await ws.recv()
            self.ready.set()
            async for text in ws:
                message = json.loads(text)
                if message.get("type") != "command":
                    continue
                self.arrived[message["id"]] = time.perf_counter()
                ref = {"id": message["id"], "session": message["session"],
                       "step": {k: message["step"][k] for k in ("episode", "t")}}
                await ws.send(json.dumps({"type": "accepted", **ref}))
                await ws.send(json.dumps({"type": "done", **ref}))


def _study(tmp: Path) -> Path:
    text = (ROOT / "studies" / "study_b.toml").read_text()
    path = tmp / "study_b_lab.toml"
    path.write_text(text.replace('id = "study_b"', 'id = "study_b_lab"') +
                    '\n[lab]\naccept_keys = ["g"]\nreject_keys = ["r"]\n')
    return path


def _walk(participant: httpx.Client, token: str, bot: Bot) -> str:
    page = participant.get(f"/api/v1/sessions/{token}").json()
    while page["kind"] not in ("action", "feedback", "complete"):
        page = submit(participant, token, page, bot.answer(page)).json()
    return page["kind"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--update-processes", default=None,
                        help="IMPLIED_UPDATE_PROCESSES of the server (default: the server's)")
    args = parser.parse_args()
    from sqlalchemy import create_engine
    from sqlalchemy.orm import Session

    from app.admin.auth import create_user
    from app.lab import devices

    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        env = ({} if args.update_processes is None
               else {"IMPLIED_UPDATE_PROCESSES": str(args.update_processes)})
        with live.sqlite_server(tmp, studies=[_study(tmp)], extra_env=env) as server:
            engine = create_engine(server.db_url)
            with Session(engine) as db:
                create_user(db, OPERATOR, PASSWORD, "admin")
                device = devices.issue(db, "study_b_lab", "bench")
                db.commit()
            engine.dispose()
            executor = Executor(server.url.replace("http", "ws") + "/lab/ws", device)
            latency, response_ms = [], []
            with httpx.Client(base_url=server.url, timeout=120) as participant, \
                    closing(operator_client(server.url, OPERATOR, PASSWORD, 120)) as operator:
                bot = Bot(np.random.default_rng(args.seed), feedback_skip=0.0)
                token, _page = start(participant, "study_b_lab")
                _walk(participant, token, bot)
                sid = _session_id(server.db_url, token)
                while len(latency) < args.steps:
                    status = operator.get(f"/admin/lab/{sid}/status.json").json()
                    if status["page"] not in ("action", "feedback"):
                        if _walk(participant, token, bot) == "complete":
                            break
                        continue
                    if status["step"] and status["robot"]["status"] != "idle":
                        time.sleep(0.005)
                        continue
                    if status["step"] and rng.random() < 0.5:
                        operator.post(f"/admin/lab/{sid}/press",
                                      data={"button": str(rng.choice(["accept", "reject"]))})
                    if not status["next_actions"]:
                        operator.post(f"/admin/lab/{sid}/close")
                        continue
                    key = str(rng.choice(status["next_actions"]))
                    sent = time.perf_counter()
                    response = operator.post(f"/admin/lab/{sid}/action", data={"action": key})
                    response_ms.append((time.perf_counter() - sent) * 1000)
                    if response.status_code != 200:
                        raise SystemExit(f"entry refused: {response.text}")
                    uid = response.json()["command"]
                    while uid not in executor.arrived:
                        time.sleep(0.001)
                    latency.append((executor.arrived[uid] - sent) * 1000)
            updates = _update_ms(server.db_url)
    _report("entry → command at the executor", latency)
    _report("entry POST response", response_ms)
    _report("learner update compute (inside the above)", updates)


def _session_id(db_url: str, token: str) -> int:
    from sqlalchemy import create_engine, text

    engine = create_engine(db_url)
    with engine.connect() as conn:
        sid = conn.execute(text("SELECT id FROM sessions WHERE token = :t"),
                           {"t": token}).scalar()
    engine.dispose()
    return sid


def _update_ms(db_url: str) -> list[float]:
    """The stored learner updates' compute times (learner_updates.duration_ms)."""
    from sqlalchemy import create_engine, text

    engine = create_engine(db_url)
    with engine.connect() as conn:
        rows = [r[0] for r in conn.execute(text(
            "SELECT duration_ms FROM learner_updates WHERE duration_ms IS NOT NULL"))]
    engine.dispose()
    return rows


def _report(what: str, values: list[float]) -> None:
    v = np.asarray(values)
    print(f"{what}: n={v.size} p50={np.percentile(v, 50):.0f} ms "
          f"p95={np.percentile(v, 95):.0f} ms max={v.max():.0f} ms")


if __name__ == "__main__":
    main()
