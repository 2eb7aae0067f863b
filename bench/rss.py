"""Wall time and peak RSS of a command and every process it starts (joblib workers included)."""

from __future__ import annotations

import os
import subprocess
import threading
import time
from pathlib import Path


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        tree.setdefault(ppid, []).append(int(entry.name))
    return tree


def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def tree_rss_mb(root: int) -> float:
    """Resident memory of `root` and all its descendants now, in MB."""
    tree, todo, total = _children(), [root], 0
    while todo:
        pid = todo.pop()
        total += _rss_kb(pid)
        todo += tree.get(pid, [])
    return total / 1024


def measure(cmd: list[str], env: dict | None = None, cwd: Path | None = None,
            interval: float = 0.2) -> tuple[float, float, int, float]:
    """(wall s, peak RSS MB of the process tree, return code, CPU s) of running `cmd`.

    CPU seconds (user + system, the process and the children it waited for, e.g. joblib's
    workers) are the figure to compare on a shared machine, where wall time mostly measures load.
    """
    import tempfile

    start = time.perf_counter()
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=err,
                                text=True)
        peak = [0.0]
        done = threading.Event()

        def sample() -> None:
            while not done.is_set():
                peak[0] = max(peak[0], tree_rss_mb(proc.pid))
                done.wait(interval)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - start
        done.set()
        sampler.join()
        if proc.returncode != 0:
            err.seek(0)
            print(err.read()[-2000:])
    return wall, peak[0], proc.returncode, usage.ru_utime + usage.ru_stime


def load() -> str:
    """The 1-minute load average: the machine is shared, so figures need it beside them."""
    return f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
