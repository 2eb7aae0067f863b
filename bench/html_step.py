"""Server CPU of a joint step through the HTML pages, against the same step through the JSON API
(issue 26): what a participant's browser costs the server, beside what bench/capacity.py's lean
client (JSON API) measures.

Through the HTML pages a step is what the browser does: POST the action form, follow the 303 to
GET the feedback page, POST the feedback form, follow the 303 to GET the next action page (four
requests, each page built and its template rendered). Through the JSON API it is two POSTs whose
answers carry the next page. `--participants` simulated participants walk the shipped Study A in
an in-process app (SQLite, or a fresh PostgreSQL database with `--postgres URL`), the intro pages
through the JSON API, then `--steps` steps each, alternating the two ways participant by
participant (so both share the machine's state). Server CPU is the process's CPU less the test
client's own thread (the bot's choices are made from the flow's page in that thread, so they are
not charged to either way); pictures are not fetched (the same in both ways: bench/step_cost.py).

    .venv/bin/python bench/html_step.py --participants 8 --steps 8
    .venv/bin/python bench/html_step.py --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from capacity import study_file  # noqa: E402
from step_cost import postgres_cpu  # noqa: E402

POSITION = re.compile(r'name="position" value="(\d+)"')


def form_fields(kind: str, position: int, payload: dict) -> dict[str, str]:
    """The form a browser posts for the bot's `payload` (app/study/forms.py reads it back)."""
    fields = {"position": str(position), "kind": kind}
    if kind == "action":
        fields["action"] = payload["action"]
    else:
        feedback = payload.get("feedback")
        fields["feedback"] = "none" if feedback is None else feedback
        for agent in ("robot", "human"):
            for key, ok in payload.get(f"{agent}_labels", {}).items():
                fields[f"{agent}_label:{key}"] = "accept" if ok else "reject"
    return fields


def walk(url: str, participants: int, steps: int, workdir: Path) -> dict[str, list[float]]:
    """CPU seconds (server, PostgreSQL) and steps per way."""
    from app.bots import Bot
    from app.main import create_app
    from app.study import flow
    from tests.bots import start, submit
    from tests.conftest import TestClient, make_settings

    settings = make_settings(url, workdir, studies=[study_file(workdir, clips=False)],
                             update_processes=0, update_workers=4)
    app = create_app(settings)
    totals = {"json": [0.0, 0.0, 0], "html": [0.0, 0.0, 0]}
    with TestClient(app) as client:
        for i in range(-2, participants):  # two warm-up participants
            way = "html" if i % 2 else "json"
            bot = Bot(np.random.default_rng(i + 10), simulated=True)
            token, page = start(client, "study_a")
            while page["kind"] not in ("action", "complete"):
                page = submit(client, token, page, bot.answer(page)).json()
            time.sleep(0.3)
            c0, t0, p0, done = time.process_time(), time.thread_time(), postgres_cpu(), 0
            while page["kind"] in ("action", "feedback") and done < steps:
                payload = bot.answer(page)
                if way == "json":
                    page = submit(client, token, page, payload).json()
                else:
                    response = client.post(f"/s/{token}", data=form_fields(
                        page["kind"], page["position"], payload), follow_redirects=True)
                    assert response.status_code == 200, response.text[:300]
                    shown = int(POSITION.search(response.text).group(1))
                    with app.state.sessionmaker() as db:  # the bot reads the page shown
                        current = flow.current_page(db, token)
                    assert current.position == shown
                    page = {"kind": current.kind, "position": current.position,
                            "context": current.context}
                done += page["kind"] == "action"
            time.sleep(0.5)  # the last learner update, in its thread
            if i >= 0:
                cpu = (time.process_time() - c0) - (time.thread_time() - t0)
                totals[way][0] += cpu
                totals[way][1] += postgres_cpu() - p0
                totals[way][2] += done
    return totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=8)
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--postgres", metavar="URL", help="a PostgreSQL server (default SQLite)")
    args = parser.parse_args()
    from serve import drop_database, fresh_database

    from tests.conftest import migrate

    with tempfile.TemporaryDirectory() as tmp:
        url = fresh_database(Path(tmp), args.postgres)
        try:
            migrate(url)
            totals = walk(url, args.participants, args.steps, Path(tmp))
        finally:
            drop_database(url, args.postgres)
    backend = "PostgreSQL" if args.postgres else "SQLite"
    print(f"\n{backend}, load average {os.getloadavg()[0]:.2f}; server CPU ms per step "
          f"(pictures not fetched):")
    for way, (cpu, pg, n) in totals.items():
        extra = f" + PostgreSQL {1000 * pg / n:.1f}" if args.postgres else ""
        print(f"  {way:5s} {1000 * cpu / n:7.1f}{extra}  ({n} steps)")
    html, json_ = (totals[w][0] / totals[w][2] for w in ("html", "json"))
    print(f"  ratio html / json: {html / json_:.2f}")


if __name__ == "__main__":
    main()
