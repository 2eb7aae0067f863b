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
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

HELP = "pilot a running server with scripted participants through the JSON API"
API = "/api/v1"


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


@dataclass
class Outcome:
    """What one bot session did: pass/fail, pages, its code, per-page timings (ms)."""

    index: int
    ok: bool = False
    pages: int = 0
    seconds: float = 0.0
    final: str = ""
    code: str | None = None
    error: str = ""
    timings: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))


def run_bot(args: argparse.Namespace, index: int, run_id: str,
            client: Any = None) -> Outcome:
    """One session from start to its last page; never raises (a failure is an outcome).

    `client` is an httpx.Client to use (e.g. a TestClient on an in-process app); by default one
    is opened on ``args.url``.
    """
    import contextlib

    import httpx
    import numpy as np

    from app.bots import Bot
    from app.study.registry import PAGE_KINDS

    end_pages = {name for name, kind in PAGE_KINDS.items() if kind.submit is None}
    out = Outcome(index)
    bot = Bot(np.random.default_rng([args.seed, index]), simulated=args.simulated)
    started = time.perf_counter()
    opened = httpx.Client(base_url=args.url.rstrip("/"), timeout=args.timeout) \
        if client is None else contextlib.nullcontext(client)
    with opened as client:

        def call(name: str, method: str, url: str, **kw: Any) -> httpx.Response:
            t0 = time.perf_counter()
            response = client.request(method, url, **kw)
            out.timings[name].append((time.perf_counter() - t0) * 1000)
            if response.status_code >= 400:
                raise RuntimeError(f"{name}: HTTP {response.status_code} {response.text[:300]}")
            return response

        try:
            data = call("start session", "POST", f"{API}/studies/{args.study}/sessions",
                        json={"recruitment": {}, "label": f"bot:{run_id}-{index}"}).json()
            token, page = data["token"], data["page"]
            while page["kind"] not in end_pages:
                if out.pages >= args.max_pages:
                    raise RuntimeError(f"not finished after {args.max_pages} pages")
                if not args.no_images:
                    for key in ("image_url", "before_image_url", "after_image_url"):
                        if key in page["context"]:
                            call("image", "GET", page["context"][key])
                body = {"position": page["position"], "kind": page["kind"],
                        "payload": bot.answer(page)}
                page = call(page["kind"], "POST", f"{API}/sessions/{token}/submit",
                            json=body).json()
                out.pages += 1
            out.final = page["kind"]
            out.code = page["context"].get("completion_code")
            out.ok = page["kind"] == "complete"
            if not out.ok:
                out.error = f"ended on {page['kind']}"
        except (httpx.HTTPError, RuntimeError, KeyError, ValueError) as exc:
            out.error = f"{type(exc).__name__}: {exc}"
    out.seconds = time.perf_counter() - started
    return out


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
    run_id = secrets.token_hex(3)
    print(f"bots: {args.n} sessions of {args.study!r} on {args.url} (run {run_id}, "
          f"label bot:{run_id}-<i>: excluded from analysis)")
    with ThreadPoolExecutor(min(args.concurrency, args.n)) as pool:
        outcomes = list(pool.map(lambda i: run_bot(args, i, run_id), range(args.n)))
    print(report(outcomes))
    return 0 if all(o.ok for o in outcomes) else 1
