"""``implied render-clip --session ID --step T --out F.mp4``: one recorded step as its clip."""

from __future__ import annotations

import argparse
import re
import sys
from functools import partial
from pathlib import Path

from app.config import Settings
from app.db import models
from app.domains.fingerprint import warnings_for

HELP = "render the motion clip of one recorded step (for papers and talks)"


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"(\d{2,4})x(\d{2,4})", text)
    if match is None:
        raise argparse.ArgumentTypeError(f"size {text!r}: expected WIDTHxHEIGHT, e.g. 640x480")
    return int(match[1]), int(match[2])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--session, --step, --out, --size, --fps, --url."""
    parser.add_argument("--session", required=True, type=int, help="session id (admin pages)")
    parser.add_argument("--step", required=True, type=int,
                        help="the session's T-th recorded step, from 1 (the replay's numbering)")
    parser.add_argument("--out", required=True, type=Path,
                        help="file to write: .mp4 (H.264) or .webp (animated)")
    parser.add_argument("--size", type=_size, default=(1280, 960),
                        help="WIDTHxHEIGHT before the table crop (the pages' 1280x960)")
    parser.add_argument("--fps", type=int, default=12, choices=range(12, 16), metavar="12..15")
    parser.add_argument("--url", help="SQLAlchemy URL (default: IMPLIED_DATABASE_URL / SQLite)")


def run(args: argparse.Namespace) -> int:
    """Find the step, regenerate its clip from the stored states, write it."""
    # deferred: loads sqlalchemy
    from sqlalchemy import select

    # deferred: loads scipy, sqlalchemy
    from app.db.engine import make_engine, make_sessionmaker
    from app.study.images import stored_clip_step

    fmt = {".mp4": "mp4", ".webp": "webp"}.get(args.out.suffix.lower())
    if fmt is None:
        print(f"render-clip: --out {args.out}: expected a .mp4 or .webp file", file=sys.stderr)
        return 2
    engine = make_engine(args.url or Settings().database_url)
    try:
        with make_sessionmaker(engine)() as db:
            rows = list(db.scalars(select(models.Step).where(
                models.Step.session_id == args.session).order_by(models.Step.id)))
            if not 1 <= args.step <= len(rows):
                known = f"1..{len(rows)}" if rows else "none (unknown session or no step yet)"
                print(f"render-clip: session {args.session} has no step {args.step}; steps: "
                      f"{known}", file=sys.stderr)
                return 2
            row = rows[args.step - 1]
            found = stored_clip_step(db, args.session, row.episode_id, row.t + 1)
            episode = db.get(models.Episode, row.episode_id)
            _warn_fingerprint(episode.domain, episode.domain_fingerprint)
    finally:
        engine.dispose()
    if found is None:
        print(f"render-clip: step {args.step} of session {args.session} cannot be read",
              file=sys.stderr)
        return 2
    domain, step, before, after = found
    return _write(args, domain, step, before, after, fmt)


def _warn_fingerprint(domain: str, recorded: dict | None) -> None:
    """Say on stderr when the installed domain is not the one the step was recorded with."""
    for line in warnings_for({domain: [recorded] if recorded else []}):
        print(f"render-clip: warning: {line}", file=sys.stderr)


def _write(args: argparse.Namespace, domain: str, step: dict, before: tuple, after: tuple,
           fmt: str) -> int:
    # deferred: loads OpenGL, PIL, fastapi, mujoco, scipy, sqlalchemy
    from app.render.clip import ClipStep, encode_clip, h264_available
    from app.render.renderer import in_render_thread
    from app.web.images import VIEW

    if fmt == "mp4" and not h264_available():
        print("render-clip: this PyAV has no H.264 encoder; write a .webp instead",
              file=sys.stderr)
        return 2
    width, height = args.size
    try:
        data = in_render_thread(partial(encode_clip, domain, ClipStep.of(step), width, height,
                                        args.fps, before, after, fmt, view=VIEW))
    except ValueError as exc:
        print(f"render-clip: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_bytes(data)
    print(f"wrote {args.out} ({fmt}, {width}x{height}, {args.fps} fps, {len(data)} bytes): "
          f"{domain}, robot {step['robot_action']}"
          f"{' (blocked)' if step['robot_blocked'] else ''}, human {step['human_action']}")
    return 0
