"""Every server process's render load in one folder, so the dashboard shows the whole box (all
gunicorn workers' render queues and refusals), not only the worker that answers the request.

Each process writes its pool's counters (`RenderPool.load`) to ``<folder>/<pid>.json`` every
few seconds; a reader sums the files written within `max_age` seconds and removes older ones
(a process that died). Files are replaced atomically, so a reader never sees half a file.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from pathlib import Path

PUBLISH_SECONDS = 2.0
MAX_AGE_SECONDS = 10.0  # five missed publishes: the process is gone or stuck
SUMMED = ("workers", "busy", "jobs_waiting", "clips_open", "clip_backlog", "clips_refused",
          "clips_late", "stills_asked", "stills_rendered", "clips_asked", "clips_rendered")


class LoadBoard:
    """The folder of per-process render loads."""

    def __init__(self, folder: Path, max_age: float = MAX_AGE_SECONDS) -> None:
        self.folder = Path(folder)
        self.max_age = max_age

    def publish(self, load: Mapping[str, int], pid: int | None = None) -> None:
        """Write this process's load (replacing its previous one)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        pid = os.getpid() if pid is None else pid
        path = self.folder / f"{pid}.json"
        tmp = self.folder / f".tmp-{pid}.json"
        tmp.write_text(json.dumps({"pid": pid, "at": time.time(), **load}))
        os.replace(tmp, path)

    def withdraw(self, pid: int | None = None) -> None:
        """Remove this process's entry (a clean shutdown)."""
        (self.folder / f"{os.getpid() if pid is None else pid}.json").unlink(missing_ok=True)

    def gather(self, now: float | None = None) -> list[dict]:
        """The loads published within `max_age`; older files are removed."""
        now = time.time() if now is None else now
        loads = []
        for path in sorted(self.folder.glob("[0-9]*.json")):
            try:
                load = json.loads(path.read_text())
            except (OSError, ValueError):  # removed or replaced meanwhile
                continue
            if now - float(load.get("at", 0)) > self.max_age:
                path.unlink(missing_ok=True)
                continue
            loads.append(load)
        return loads

    def total(self, own: Mapping[str, int], now: float | None = None) -> dict:
        """`own` (this process, as of now) plus every other fresh process's load, summed."""
        others = [x for x in self.gather(now) if x.get("pid") != os.getpid()]
        return {**{k: sum(int(x.get(k, 0)) for x in [own, *others]) for k in SUMMED},
                "processes": 1 + len(others)}
