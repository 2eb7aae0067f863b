"""``implied bots --url URL --study ID -n N [--simulated]``: pilot a running server.

Each bot walks one whole session through the JSON API over real HTTP (fetching every image a page
shows), like a participant would. The sessions carry the label ``bot:<run>-<i>``, which marks
them excluded (reason ``bot``) from the start, so analysis and exports leave or flag them out.
Prints per-page timings and PASS/FAIL per session; exits 1 if any session failed.
"""

from __future__ import annotations

import argparse
import secrets
import sys
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from app.bots import Outcome

HELP = "pilot a running server with scripted participants through the JSON API"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--url, --study, -n, --simulated, --concurrency, --seed, --max-pages, --timeout."""
    parser.add_argument("--url", required=True, help="base URL of the server, e.g. https://host")
    parser.add_argument("--study", required=True, help="study id")
    parser.add_argument("-n", type=int, default=1, help="number of sessions (default 1)")
    parser.add_argument("--simulated", action="store_true",
                        help="answer as a simulated human (else at random)")
    parser.add_argument("--concurrency", type=int, default=1, help="sessions at once")
    parser.add_argument("--seed", type=int, default=0, help="seed of the bots' choices")
    parser.add_argument("--max-pages", type=int, default=2000, help="give up after this many")
    parser.add_argument("--timeout", type=float, default=60.0, help="per request, seconds")
    parser.add_argument("--no-images", action="store_true", help="do not fetch the images")


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def report(outcomes: list[Outcome]) -> str:
    """The timing table per page kind and one PASS/FAIL line per session."""
    merged: dict[str, list[float]] = defaultdict(list)
    for o in outcomes:
        for name, values in o.timings.items():
            merged[name].extend(values)
    lines = [f"{'page':20s} {'count':>6s} {'p50 ms':>8s} {'p95 ms':>8s} {'max ms':>8s}"]
    for name in sorted(merged):
        v = merged[name]
        lines.append(f"{name:20s} {len(v):6d} {_pct(v, 50):8.1f} {_pct(v, 95):8.1f} "
                     f"{max(v):8.1f}")
    lines.append("")
    for o in outcomes:
        state = "PASS" if o.ok else "FAIL"
        detail = f"code {o.code}" if o.ok else o.error
        lines.append(f"session {o.index + 1}: {state} {o.pages} pages, {o.seconds:.1f} s, "
                     f"{detail}")
    passed = sum(o.ok for o in outcomes)
    lines.append(f"{passed} of {len(outcomes)} sessions passed")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the sessions (``--concurrency`` at a time), print the report."""
    if args.n < 1 or args.concurrency < 1:
        print("bots: -n and --concurrency must be at least 1", file=sys.stderr)
        return 2
    from app.bots import run_bot  # the study layer loads when bots run, not when the CLI starts

    run_id = secrets.token_hex(3)
    print(f"bots: {args.n} sessions of {args.study!r} on {args.url} (run {run_id}, "
          f"label bot:{run_id}-<i>: excluded from analysis)")
    with ThreadPoolExecutor(min(args.concurrency, args.n)) as pool:
        outcomes = list(pool.map(lambda i: run_bot(args, i, run_id), range(args.n)))
    refused = _unknown_study(outcomes)
    if refused:
        print(f"bots: {refused} (the server at {args.url})", file=sys.stderr)
        return 2
    print(report(outcomes))
    return 0 if all(o.ok for o in outcomes) else 1


def _unknown_study(outcomes: list[Outcome]) -> str | None:
    """The server's "unknown study 'X'; known: …" when it refused every start for that."""
    import re

    found = [re.search(r"HTTP 404 .*?(unknown study [^\"}]*)", o.error) for o in outcomes]
    return found[0].group(1) if all(found) else None
