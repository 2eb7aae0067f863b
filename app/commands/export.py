"""``implied export --study ID --format csv|parquet|jsonl --out DIR [--derived final|all]
[--identified]``: de-identified by default; --identified adds recruitment ids and payments."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from app.admin import audit
from app.config import Settings
from app.export.folder import FolderRefused

log = logging.getLogger(__name__)
HELP = "export a study's data as long-format tables with a data dictionary"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--study, --format, --out, --exclude-excluded, --derived, --url."""
    parser.add_argument("--study", required=True, help="study id")
    parser.add_argument("--format", choices=("csv", "parquet", "jsonl"), default="csv")
    parser.add_argument("--out", required=True, type=Path, help="directory to write")
    parser.add_argument("--exclude-excluded", action="store_true",
                        help="leave out sessions marked excluded (default: flag them)")
    parser.add_argument("--derived", choices=("final", "all"), default="final",
                        help="derived_labels always holds one final label per unchosen action; "
                             "derived_label_history holds each update's revisions (final) or "
                             "every update's labels, unchanged ones too (all: large)")
    parser.add_argument("--identified", action="store_true",
                        help="add recruitment.* (PROLIFIC_PID ... per session) and payments.* "
                             "(default: de-identified, participants by opaque id only)")
    parser.add_argument("--url", help="SQLAlchemy URL (default: IMPLIED_DATABASE_URL / SQLite)")


def run(args: argparse.Namespace) -> int:
    """Write the tables from one snapshot, then audit the export (or its failure)."""
    # deferred: loads scipy, sqlalchemy
    from app.db.engine import make_engine, make_sessionmaker, read_only
    from app.export.study import export_study
    from app.study.known import UnknownStudy, require_known

    engine = make_engine(args.url or Settings().database_url)
    options = {"format": args.format, "exclude_excluded": args.exclude_excluded,
               "derived": args.derived, "identified": args.identified, "out": str(args.out)}
    try:
        with make_sessionmaker(engine)() as db:
            read_only(db)
            try:
                require_known(db, args.study)
            except UnknownStudy as exc:
                print(f"export: {exc}", file=sys.stderr)
                return 2
            finally:
                db.rollback()
            try:
                counts = export_study(db, args.study, args.out, args.format,
                                      args.exclude_excluded, args.derived,
                                      identified=args.identified)
            except FolderRefused as exc:
                print(f"export: {exc}", file=sys.stderr)
                return 2
            except Exception as exc:  # nothing was written (folder.staged); say it and audit
                log.exception("export of study %r failed", args.study)
                db.rollback()
                audit.record(db, "cli", "admin", "export_failed", f"study:{args.study}",
                             **options, error=f"{type(exc).__name__}: {exc}"[:2000])
                db.commit()
                print(f"export: failed ({type(exc).__name__}: {exc}); nothing was written to "
                      f"{args.out}; the traceback is above", file=sys.stderr)
                return 1
            audit.record(db, "cli", "admin", "export", f"study:{args.study}", **options,
                         rows=counts)
            db.commit()
    finally:
        engine.dispose()
    print(f"wrote {args.out} ({args.format}): "
          + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return 0
