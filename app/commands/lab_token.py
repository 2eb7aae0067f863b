"""``implied lab-token STUDY [--label L]``: a new device token for a lab-mode study's robot."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.config import Settings
from app.lab import devices

HELP = "issue a robot device token for a lab-mode study (printed once)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The study and a label for the device."""
    parser.add_argument("study", help="study id (in the database, or in a study file below)")
    parser.add_argument("--study-file", action="append", type=Path, default=[], metavar="FILE",
                        help="load the study from this file when no server has yet (repeat; "
                             "the configured study files IMPLIED_STUDIES are looked in too)")
    parser.add_argument("--label", default="", help="e.g. panda-1")
    parser.add_argument("--url", help="database URL (default: IMPLIED_DATABASE_URL)")


def run(args: argparse.Namespace) -> int:
    """Store the token's hash and print the token."""
    # deferred: loads sqlalchemy
    from app.db.engine import make_engine, make_sessionmaker
    from app.study.known import load_if_unknown

    settings = Settings()
    engine = make_engine(args.url or settings.database_url)
    try:
        with make_sessionmaker(engine)() as db:
            loaded = load_if_unknown(db, args.study, [*args.study_file, *settings.studies])
            token = devices.issue(db, args.study, "cli", args.label)
            db.commit()
    except (ValueError, OSError) as exc:  # UnknownStudy, StudyFileError: one line each
        print(f"lab-token: {exc}", file=sys.stderr)
        return 2
    finally:
        engine.dispose()
    if loaded:
        print(f"lab-token: {loaded}", file=sys.stderr)
    print(token)
    return 0
