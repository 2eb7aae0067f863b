"""``implied lab-token STUDY [--label L]``: a new device token for a lab-mode study's robot."""

from __future__ import annotations

import argparse

HELP = "issue a robot device token for a lab-mode study (printed once)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The study and a label for the device."""
    parser.add_argument("study", help="study id (loaded by the server at least once)")
    parser.add_argument("--label", default="", help="e.g. panda-1")
    parser.add_argument("--url", help="database URL (default: IMPLIED_DATABASE_URL)")


def run(args: argparse.Namespace) -> int:
    """Store the token's hash and print the token."""
    from app.config import Settings
    from app.db.engine import make_engine, make_sessionmaker
    from app.lab import devices

    url = args.url or Settings().database_url
    engine = make_engine(url)
    try:
        with make_sessionmaker(engine)() as db:
            token = devices.issue(db, args.study, "cli", args.label)
            db.commit()
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    finally:
        engine.dispose()
    print(token)
    return 0
