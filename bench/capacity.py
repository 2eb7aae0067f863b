"""Capacity: the largest number of participants one server sustains at a think time, measured
with a load generator that is checked not to be the bottleneck (issue 26).

The server (uvicorn on SQLite, or gunicorn with `--workers` uvicorn workers on PostgreSQL)
runs the shipped Study A at the pages' real picture size. `--client-procs` processes of
`bench/lean_client.py` (raw HTTP/1.1 on asyncio, one keep-alive connection per participant)
drive the participants: each fetches every picture and clip its pages show once and thinks
`--think` s (±50 %) on the action and feedback pages, `--intro-think` s on the others (so the
load is the steps', not the consent pages'). Participants are added level by level
(`--levels`), arriving spread over one think time; each level settles for `--settle` s and is
measured over the next `--window` s (requests that start in the window).

A level **holds** when every request kind but the clip has client-side p95 ≤ `--p95` ms (300;
judged where the window holds at least 5 of that kind),
nothing failed (5xx other than a clip's 503, or a broken connection), and, with clips on, at
least `--clips-served` (90 %) of the feedback pages showed their clip (a refused or late clip
is a 503 and the participant sees the stills; the client asks again after 2.5 s and 5 s while
the page is open, as static/clip.js does). The search stops at the first level that does not hold;
the answer is the last level that held.

A level is **REFUSED** (not counted either way) when the load generator may have been the
bottleneck: a client process used ≥ 80 % of one core in the window (its event loop queues and
every timing includes that queue), or the client processes together used more than half the
CPU the server did (on a shared box the client then takes the server's cores).

CPU is read from /proc for the server's process tree (web processes, render and update
workers), the PostgreSQL backends, the clients, and the whole machine (the rest is "other":
not quiet when large). Per step = per accepted feedback submission.

    .venv/bin/python bench/capacity.py --levels 25,50 --window 30 --settle 15   # a smoke run
    .venv/bin/python bench/capacity.py --clips off --levels 100,200,300,400,500,600
    .venv/bin/python bench/capacity.py --backend postgres --workers 4 --clips on \\
        --levels 50,100,150,200
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import queue as queue_module
import sys
import tempfile
import time
from collections import defaultdict
from contextlib import ExitStack
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from lean_client import Plan, client_main  # noqa: E402

from tests.system import live  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")
CLIENT_BUSY = 0.8  # of one core, per client process
CLIENT_SHARE = 0.5  # of the server's CPU, all client processes together
MIN_COUNT = 5  # requests of a kind in the window before its p95 is judged
CLIP_ROWS = ("GET clip", "GET clip again", "clip shown")  # media the page never waits for


def cpu_of(pid: int) -> float:
    """User + system CPU seconds of `pid` and of the children it has reaped (0 when it is
    gone): a PostgreSQL backend that exits within a window leaves its CPU in the postmaster's,
    not nowhere (a group's sum over live processes fell, even below zero, when backends came
    and went)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return 0.0
    return sum(int(v) for v in fields[11:15]) / TICK  # utime, stime, cutime, cstime


def processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command name) of every process."""
    found = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                text = Path(entry.path, "stat").read_text()
            except (FileNotFoundError, ProcessLookupError):
                continue
            name = text[text.index("(") + 1:text.rindex(")")]
            found[int(entry.name)] = (int(text.rsplit(")", 1)[1].split()[1]), name)
    return found


def tree(root: int, table: dict[int, tuple[int, str]]) -> set[int]:
    """`root` and all its descendants."""
    children = defaultdict(list)
    for pid, (ppid, _) in table.items():
        children[ppid].append(pid)
    found, todo = set(), [root]
    while todo:
        pid = todo.pop()
        found.add(pid)
        todo.extend(children[pid])
    return found


def machine_busy() -> float:
    """CPU seconds the whole machine has been busy (all cores, /proc/stat)."""
    values = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = values[3] + values[4]  # idle + iowait
    return (sum(values[:8]) - idle) / TICK


class CpuMeter:
    """CPU seconds by group (server, postgres, each client, machine) at one moment."""

    def __init__(self, server_pid: int, client_pids: list[int]) -> None:
        self.server_pid = server_pid
        self.client_pids = client_pids

    def sample(self) -> dict[str, float]:
        table = processes()
        server = tree(self.server_pid, table)
        postgres = {p for p, (_, name) in table.items() if name.startswith("postgres")}
        sample = {"server": sum(cpu_of(p) for p in server),
                  "postgres": sum(cpu_of(p) for p in postgres - server),
                  "machine": machine_busy(), "time": time.monotonic()}
        for k, pid in enumerate(self.client_pids):
            sample[f"client{k}"] = cpu_of(pid)
        sample["client parent"] = cpu_of(os.getpid())  # this process: receives the records
        return sample


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def study_file(workdir: Path, clips: bool) -> Path:
    """The shipped Study A, with `motion = false` when clips are off."""
    source = (ROOT / "studies" / "study_a.toml").read_text()
    if clips:
        return ROOT / "studies" / "study_a.toml"
    lines = source.splitlines()
    first_table = next(i for i, line in enumerate(lines) if line.startswith("["))
    lines.insert(first_table, "motion = false\n")
    path = workdir / "study_a.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def server_env(args: argparse.Namespace, media: Path | None) -> dict[str, str]:
    workers = 1 if args.backend == "sqlite" else args.workers
    pool = args.pool if args.pool is not None else 2 * workers  # the setting's 2 per process
    env = {"IMPLIED_RENDER_POOL_SIZE": str(max(1, -(-pool // workers))),
           "IMPLIED_RENDER_WIDTH": "1280", "IMPLIED_RENDER_HEIGHT": "960",
           "IMPLIED_UPDATE_WORKERS": "4", "IMPLIED_CLIP_WAIT_SECONDS": str(args.clip_wait),
           "IMPLIED_UPDATE_PROCESSES": str(args.update_processes if workers == 1 else 1),
           "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    if media is not None:
        env["IMPLIED_VAR_DIR"] = str(media)
    return env


def schedule(levels: list[int], args: argparse.Namespace, t0: float
             ) -> tuple[list[tuple[int, float]], list[tuple[int, float, float]]]:
    """Start times of every participant, and (level, window start, window end) of each level."""
    rng = np.random.default_rng(7)
    starts, windows, at, previous = [], [], t0, 0
    for level in levels:
        ramp = args.think
        for index in range(previous, level):
            starts.append((index, at + float(rng.uniform(0, ramp))))
        begin = at + ramp + args.settle
        windows.append((level, begin, begin + args.window))
        at, previous = begin + args.window, level
    return starts, windows


def analyse(rows: list[tuple], level: int, window: tuple[float, float], before: dict,
            after: dict, args: argparse.Namespace) -> dict:
    """One level's figures and verdict."""
    begin, end = window
    seconds = after["time"] - before["time"]
    inside = [r for r in rows if begin <= r[1] < end]
    by_name: dict[str, list[tuple]] = defaultdict(list)
    for row in inside:
        by_name[row[0]].append(row)
    cpu = {k: after[k] - before[k] for k in after if k != "time"}
    clients = {k: v for k, v in cpu.items() if k.startswith("client")}
    steps = sum(1 for r in by_name.get("submit feedback", ()) if r[3] == 200)
    lag = [r[2] for r in by_name.pop("lag", [])]
    failed = [r for name, rs in by_name.items() for r in rs
              if r[3] >= 500 and not (name in CLIP_ROWS and r[3] == 503)]
    clips = by_name.get("clip shown", [])  # asked again as the page does until it is left
    served = [r for r in clips if r[3] == 200]
    first = by_name.get("GET clip", [])
    first_share = sum(r[3] == 200 for r in first) / len(first) if first else 1.0
    table = {}
    for name, rs in sorted(by_name.items()):
        ok = [r for r in rs if r[3] < 500]
        server_ms = [r[4] for r in ok if r[4] >= 0]
        table[name] = (len(rs), pct([r[2] for r in ok], 50), pct([r[2] for r in ok], 95),
                       pct(server_ms, 95))
    slow = {n: v[2] for n, v in table.items()
            if n not in CLIP_ROWS and v[0] >= MIN_COUNT and v[2] > args.p95}
    clip_share = len(served) / len(clips) if clips else 1.0
    refused = []
    busiest = max(clients.values(), default=0.0) / seconds
    if busiest >= CLIENT_BUSY:
        refused.append(f"a client process used {busiest:.0%} of a core (limit {CLIENT_BUSY:.0%})")
    server_cpu = cpu["server"] + cpu["postgres"]
    if sum(clients.values()) > CLIENT_SHARE * server_cpu:
        refused.append(f"the clients used {sum(clients.values()):.1f} CPU s against the "
                       f"server's {server_cpu:.1f} (limit {CLIENT_SHARE:.0%})")
    return {"level": level, "seconds": seconds, "table": table, "steps": steps, "cpu": cpu,
            "clients": clients, "lag_p95": pct(lag, 95), "failed": len(failed),
            "slow": slow, "clip_share": clip_share, "clips": len(clips), "refused": refused,
            "first_share": first_share,
            "holds": not failed and not slow and clip_share >= args.clips_served}


def report(result: dict, args: argparse.Namespace) -> None:
    s = result["seconds"]
    cpu = result["cpu"]
    other = cpu["machine"] - cpu["server"] - cpu["postgres"] - sum(result["clients"].values())
    steps = result["steps"]
    print(f"\nN={result['level']}: {steps / s:.1f} steps/s over {s:.0f} s, "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"  CPU cores busy: server {cpu['server'] / s:.2f}, postgres {cpu['postgres'] / s:.2f}"
          f", clients {sum(result['clients'].values()) / s:.2f} (busiest "
          f"{max(result['clients'].values(), default=0) / s:.2f}, loop lag p95 "
          f"{result['lag_p95']:.1f} ms), other {other / s:.2f}")
    if steps:
        print(f"  per step: server {1000 * cpu['server'] / steps:.0f} CPU ms, postgres "
              f"{1000 * cpu['postgres'] / steps:.0f}, clients "
              f"{1000 * sum(result['clients'].values()) / steps:.0f}")
    print(f"  {'request':22s} {'count':>6s} {'p50 ms':>8s} {'p95 ms':>8s} {'server p95':>11s}")
    for name, (count, p50, p95, server) in result["table"].items():
        print(f"  {name:22s} {count:6d} {p50:8.1f} {p95:8.1f} {server:11.1f}")
    if result["clips"]:
        print(f"  clips shown: {result['clip_share']:.0%} of {result['clips']} feedback pages "
              f"({result['first_share']:.0%} at the first ask; the rest 503: refused or later "
              f"than the wait bound, asked again after 2.5 s and 5 s while the page was open)")
    if result["refused"]:
        print("  REFUSED: " + "; ".join(result["refused"]))
    else:
        verdict = "holds" if result["holds"] else "does not hold"
        why = [f"{n} p95 {v:.0f} ms" for n, v in result["slow"].items()]
        why += [f"{result['failed']} failed"] if result["failed"] else []
        why += ([f"clips delivered {result['clip_share']:.0%}"]
                if result["clip_share"] < args.clips_served else [])
        print(f"  p95 ≤ {args.p95:.0f} ms: {verdict}" + (f" ({', '.join(why)})" if why else ""))


def media_report(rows: list[tuple], drawn: int) -> None:
    """Media asked over the whole run against the files the shared store gained (a file is one
    render; an approximation: a prefetched picture asked after the end, or two processes drawing
    one file at once, are not told apart; bench/media_cache.py counts exactly in one process)."""
    asked = sum(1 for r in rows if r[0] in ("GET image", "GET clip") and r[3] in (200, 503))
    if asked:
        print(f"\nmedia over the run: {asked} asked, {drawn} drawn (files the shared store "
              f"gained; the prefetch draws the next page's picture before it is asked)")


def count_files(folder: Path) -> int:
    media = folder / "media"
    if not media.is_dir():
        return 0
    return sum(1 for sub in os.scandir(media) if sub.is_dir()
               for f in os.scandir(sub.path) if not f.name.startswith(".tmp-"))


def start_server(stack: ExitStack, tmp: Path, args: argparse.Namespace, study: Path,
                 env: dict[str, str]) -> live.LiveServer:
    """A migrated fresh database and the server on it, stopped when `stack` closes (several
    workers each warming a render pool start slowly on a busy machine: up to 4 minutes)."""
    if args.backend == "sqlite":
        url, workers = f"sqlite:///{tmp / 'live.sqlite'}", 1
        live.migrate(url)
    else:
        if not live.postgres_admin_url():
            raise SystemExit("IMPLIED_TEST_POSTGRES_URL is not set")
        url, workers = stack.enter_context(live.fresh_postgres("implied_capacity")), args.workers
        live.migrate(url)
        live.preload_studies(url, [study])
    server = live.LiveServer(url, tmp / "server", studies=[study], workers=workers,
                             extra_env=env)
    stack.callback(server.stop)
    return server.start(timeout=240)


def run(args: argparse.Namespace) -> int | None:
    """Start the server, ramp the levels, print each; the largest level that held."""
    levels = sorted(int(x) for x in args.levels.split(","))
    with ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        var = Path(args.media) if args.media else tmp / "var"
        study = study_file(tmp, args.clips == "on")
        env = server_env(args, var)
        server = start_server(stack, tmp, args, study, env)
        print(f"{args.backend}, {server.workers} server process(es), render pool "
              f"{env['IMPLIED_RENDER_POOL_SIZE']} per process, clips {args.clips}, think "
              f"{args.think} s (intro pages {args.intro_think} s), {args.client_procs} client "
              f"processes, load average {os.getloadavg()[0]:.2f} before the start")
        t0 = time.time() + 3.0
        starts, windows = schedule(levels, args, t0)
        ctx = multiprocessing.get_context("spawn")
        results: queue_module.Queue = ctx.Queue()
        stop = ctx.Event()
        end = windows[-1][2] + 1.0
        clients = []
        for k in range(args.client_procs):
            plan = Plan("127.0.0.1", server.port, "study_a", args.think, args.intro_think,
                        [s for s in starts if s[0] % args.client_procs == k], end,
                        seed=args.seed)
            proc = ctx.Process(target=client_main, args=(plan, results, stop), daemon=True)
            proc.start()
            clients.append(proc)
        meter = CpuMeter(server.proc.pid, [c.pid for c in clients])
        files_at_start = count_files(var)
        rows: list[tuple] = []
        done = 0
        best: int | None = None

        def drain(until: float) -> None:
            nonlocal done
            while time.time() < until and done < len(clients):
                try:
                    batch = results.get(timeout=max(0.05, min(1.0, until - time.time())))
                except queue_module.Empty:
                    continue
                if batch is None:
                    done += 1
                else:
                    rows.extend(batch)

        try:
            for level, begin, finish in windows:
                drain(begin)
                before = meter.sample()
                drain(finish)
                after = meter.sample()
                drain(finish + 2.0)  # the window's last records
                result = analyse(rows, level, (begin, finish), before, after, args)
                report(result, args)
                if result["refused"]:
                    continue
                if not result["holds"]:
                    break
                best = level
        finally:
            stop.set()
            drain(time.time() + 10)
            for proc in clients:
                proc.join(5)
                if proc.is_alive():
                    proc.terminate()
        media_report(rows, count_files(var) - files_at_start)
        print(f"\nlargest N with every request's p95 ≤ {args.p95:.0f} ms (clips {args.clips}, "
              f"{args.backend}, {server.workers} process(es)): {best}")
        return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("sqlite", "postgres"), default="sqlite")
    parser.add_argument("--workers", type=int, default=2, help="gunicorn workers (postgres)")
    parser.add_argument("--clips", choices=("on", "off"), default="off")
    parser.add_argument("--media", metavar="DIR",
                        help="the server's var dir (keep it to rerun on a warm media store)")
    parser.add_argument("--levels", default="50,100,200,300,400,500")
    parser.add_argument("--think", type=float, default=10.0)
    parser.add_argument("--intro-think", type=float, default=1.0)
    parser.add_argument("--settle", type=float, default=20.0)
    parser.add_argument("--window", type=float, default=60.0)
    parser.add_argument("--client-procs", type=int, default=2)
    parser.add_argument("--pool", type=int, default=None,
                        help="render workers in all (default: 2 per server process, as deployed)")
    parser.add_argument("--update-processes", type=int, default=2)
    parser.add_argument("--clip-wait", type=float, default=3.0,
                        help="the server's CLIP_WAIT_SECONDS (its default)")
    parser.add_argument("--p95", type=float, default=300.0)
    parser.add_argument("--clips-served", type=float, default=0.9)
    parser.add_argument("--seed", type=int, default=1)
    run(parser.parse_args())


if __name__ == "__main__":
    main()
