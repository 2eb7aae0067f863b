"""The render card sums every server process's render load (each gunicorn worker publishes its
pool's counters to a shared folder), and forgets a process that stopped publishing."""

from __future__ import annotations

import json
import os
import time

from tests.admin.conftest import login


def test_the_board_sums_fresh_processes_and_removes_a_stale_one(tmp_path):
    from app.render.board import LoadBoard

    board = LoadBoard(tmp_path / "render-load", max_age=10)
    board.publish({"workers": 1, "busy": 1, "clips_refused": 4, "stills_asked": 7}, pid=11)
    board.publish({"workers": 1, "busy": 0, "clips_refused": 1, "stills_asked": 3}, pid=12)
    stale = tmp_path / "render-load" / "13.json"
    stale.write_text(json.dumps({"pid": 13, "at": time.time() - 60, "clips_refused": 100}))
    own = {"workers": 2, "busy": 2, "clips_refused": 0, "stills_asked": 5}
    total = board.total(own)
    assert total["processes"] == 3 and total["workers"] == 4 and total["busy"] == 3
    assert total["clips_refused"] == 5 and total["stills_asked"] == 15
    assert not stale.exists()  # a process that died is removed, not summed
    board.withdraw(pid=11)
    assert board.total(own)["processes"] == 2


def test_the_overview_card_counts_the_other_workers(client):
    from app.render.board import LoadBoard

    login(client)
    board: LoadBoard = client.app.state.load_board
    deadline = time.time() + 30
    while not (board.folder / f"{os.getpid()}.json").exists():  # this app's own publish
        assert time.time() < deadline, "the app never published its render load"
        time.sleep(0.1)
    board.publish({"workers": 1, "busy": 1, "jobs_waiting": 2, "clips_open": 0,
                   "clip_backlog": 2, "clips_refused": 6, "clips_late": 1, "stills_asked": 0,
                   "stills_rendered": 0, "clips_asked": 0, "clips_rendered": 0},
                  pid=os.getpid() + 100000)  # another gunicorn worker
    html = client.get("/admin/").text
    assert "Render load (all 2 server processes)" in html
    assert "Clips refused: 6; clips not ready in time: 1" in html
