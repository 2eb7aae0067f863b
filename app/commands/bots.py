"""``implied bots --url URL --study ID -n N [--simulated] [--prolific [STUDY_ID]]``: pilot a
running server.

Each bot walks one whole session through the JSON API over real HTTP (fetching every image a page
shows), like a participant would. The sessions carry the label ``bot:<run>-<i>``, which marks
them excluded (reason ``bot``) from the start, so analysis and exports leave or flag them out
(and payments leave them out). With ``--prolific`` each bot arrives as a Prolific recruit
(24-hex PROLIFIC_PID, STUDY_ID, SESSION_ID): a wrong STUDY_ID is refused first (when the study's
is given), and the link is reopened once on the first action page, which must resume the same
session. Prints per-page timings (the client's, and the server's and its database's from the
Server-Timing header) and PASS/FAIL per session; exits 1 if any session failed.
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
    parser.add_argument(
        "--prolific", nargs="?", const="", default=None, metavar="STUDY_ID",
        help="arrive with Prolific-like ids (PROLIFIC_PID, STUDY_ID, SESSION_ID) and reopen the "
             "link once (resume by PID); STUDY_ID: the study file's [prolific] study_id, then a "
             "wrong one is checked to be refused (default: a random one, which a study with "
             "study_id set refuses)")


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def report(outcomes: list[Outcome]) -> str:
    """The timing table per page kind and one PASS/FAIL line per session."""
    merged: dict[str, list[float]] = defaultdict(list)
    server: dict[str, list[float]] = defaultdict(list)
    db: dict[str, list[float]] = defaultdict(list)
    for o in outcomes:
        for into, source in ((merged, o.timings), (server, o.server), (db, o.db)):
            for name, values in source.items():
                into[name].extend(values)

    def pcts(values: list[float]) -> str:
        return f"{_pct(values, 50):8.1f} {_pct(values, 95):8.1f}" if values else \
            f"{'–':>8s} {'–':>8s}"

    lines = ["ms per request: client = turnaround seen here; server = the app's own (Server-Timing"
             " app); db = its SQL (Server-Timing db)",
             f"{'page':24s} {'count':>6s} {'client50':>8s} {'client95':>8s} {'max':>8s} "
             f"{'server50':>8s} {'server95':>8s} {'db50':>8s} {'db95':>8s}"]
    for name in sorted(merged):
        v = merged[name]
        lines.append(f"{name:24s} {len(v):6d} {_pct(v, 50):8.1f} {_pct(v, 95):8.1f} "
                     f"{max(v):8.1f} {pcts(server.get(name, []))} {pcts(db.get(name, []))}")
    lines.append("")
    for o in outcomes:
        state = "PASS" if o.ok else "FAIL"
        detail = f"code {o.code}" if o.ok else o.error
        checks = f" ({'; '.join(o.checks)})" if o.checks else ""
        lines.append(f"session {o.index + 1}: {state} {o.pages} pages, {o.seconds:.1f} s, "
                     f"{detail}{checks}")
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
    as_recruits = "" if args.prolific is None else \
        f", as Prolific recruits (STUDY_ID {args.prolific or 'random'})"
    print(f"bots: {args.n} sessions of {args.study!r} on {args.url} (run {run_id}, "
          f"label bot:{run_id}-<i>: excluded from analysis{as_recruits})")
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
