"""``implied export --study ID --format csv|parquet|jsonl --out DIR [--exclude-excluded]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "export a study's data as long-format tables with a data dictionary"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--study, --format, --out, --exclude-excluded, --url."""
    parser.add_argument("--study", required=True, help="study id")
    parser.add_argument("--format", choices=("csv", "parquet", "jsonl"), default="csv")
    parser.add_argument("--out", required=True, type=Path, help="directory to write")
    parser.add_argument("--exclude-excluded", action="store_true",
                        help="leave out sessions marked excluded (default: flag them)")
    parser.add_argument("--url", help="SQLAlchemy URL (default: IMPLIED_DATABASE_URL / SQLite)")


def run(args: argparse.Namespace) -> int:
    """Build the tables, write them, audit the export."""
    from app.admin import audit
    from app.config import Settings
    from app.db import models
    from app.db.engine import make_engine, make_sessionmaker
    from app.export import tables, writers

    engine = make_engine(args.url or Settings().database_url)
    with make_sessionmaker(engine)() as db:
        if db.get(models.Study, args.study) is None:
            print(f"export: unknown study {args.study!r}", file=sys.stderr)
            return 2
        data = tables.build(db, args.study, args.exclude_excluded)
        writers.write_export(data, args.out, args.format, args.study, args.exclude_excluded)
        audit.record(db, "cli", "admin", "export", f"study:{args.study}", format=args.format,
                     exclude_excluded=args.exclude_excluded, out=str(args.out),
                     rows={k: len(v) for k, v in data.items()})
        db.commit()
    engine.dispose()
    counts = ", ".join(f"{k} {len(v)}" for k, v in data.items())
    print(f"wrote {args.out} ({args.format}): {counts}")
    return 0
